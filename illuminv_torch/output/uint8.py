r"""The 8-bit output stage for keypoint pipelines: :func:`to_uint8`.

A representation such as :math:`I''` is a float image of free scale (log units, or standardised). SIFT,
ORB and image files need 8 bits. With ``local=True`` (default) :func:`to_uint8` is a local contrast
normalisation in three steps, all relative to the image size:

1. a high-pass: subtract a Gaussian blur that halves at :data:`DEFAULT_HIGHPASS` cycles per image width
   (:math:`\sigma = 0.187\,w / 40`, 3 px at 640 px). The layer's :math:`\nu` keeps everything above
   2.3 cycles per width, the band whole-image place recognition needs; keypoint detectors and descriptors
   work at a few pixels and match better without the coarser bands (measured: correct SIFT matches night vs
   day on the TILDE tuning frames 763 without, 977 with; ``docs/results.md``, "8-bit output");
2. a robust min-max to :math:`[0, 1]` (the 0.5th percentile to 0, the 99.5th to 1, clipped: independent of the
   scale and offset and of a few extreme pixels);
3. CLAHE (``kornia.enhance.equalize_clahe``, 8 x 8 tiles, clip limit :data:`DEFAULT_CLIP`), then rounding.

``local=False`` is step 2 alone: the plain conversion the evaluation applies to every representation before
SIFT and into image files. The defaults were chosen on the TILDE tuning frames (``--day-offset 1``).
"""

from __future__ import annotations

import math

import kornia
import torch

from .._checks import check_image
from ..fusion.mask import gaussian_blur_large

__all__ = ["DEFAULT_CLIP", "DEFAULT_HIGHPASS", "to_uint8"]

_HALF_GAIN = math.sqrt(math.log(2.0) / 2.0) / math.pi  # a Gaussian of sigma px halves at this / sigma cycles/px

#: CLAHE clip limit of the local contrast normalisation, chosen on the tuning split (2 and 4 matched less).
DEFAULT_CLIP: float = 3.0

#: High-pass of the local contrast normalisation in cycles per image width, chosen on the tuning split (10, 20,
#: 40, 60, 90 tried).
DEFAULT_HIGHPASS: float = 40.0

#: Images with a side below this (16 px: 2 px per tile) skip the local normalisation (too few pixels per tile).
_MIN_LOCAL_SIDE = 16
_QUANTILE_SAMPLES = 1 << 20  # torch.quantile's input limit is 16M; a regular subsample of 1M is plenty


def _percentiles(values: torch.Tensor, low: float, high: float) -> tuple[torch.Tensor, torch.Tensor]:
    step = max(1, values.shape[1] // _QUANTILE_SAMPLES)
    q = torch.tensor([low / 100.0, high / 100.0], dtype=values.dtype, device=values.device)
    lo, hi = torch.quantile(values[:, ::step], q, dim=1)
    return lo.view(-1, 1, 1, 1), hi.view(-1, 1, 1, 1)


def to_uint8(
    image: torch.Tensor,
    local: bool = True,
    clip: float = DEFAULT_CLIP,
    low: float = 0.5,
    high: float = 99.5,
    highpass: float | None = DEFAULT_HIGHPASS,
) -> torch.Tensor:
    """8-bit images of a single-channel batch: (``local``) high-pass, robust min-max, (``local``) CLAHE.

    Args:
        image: float :math:`(B, 1, H, W)` of any scale (e.g. ``IlluminationInvariant()(x)``); finite.
        local: apply the local contrast normalisation (the high-pass and CLAHE with 8 x 8 tiles, clip limit
            ``clip``; CLAHE is skipped for images with a side under 16 px).
        clip: CLAHE clip limit (> 0).
        low: percentile (0..100) mapped to 0.
        high: percentile (0..100) mapped to 255.
        highpass: with ``local``, first subtract a Gaussian blur that halves at ``highpass`` cycles per image
            width (> 0; ``None``: no high-pass).

    Returns:
        ``torch.uint8`` :math:`(B, 1, H, W)` on the input's device; a constant image gives all zeros.

    Example:
        >>> to_uint8(torch.randn(2, 1, 32, 48)).dtype
        torch.uint8
    """
    image = check_image(image, "image", channels=(1,), value_range=None)
    if not 0 <= low < high <= 100:
        raise ValueError(f"need 0 <= low < high <= 100, got low={low}, high={high}")
    if not clip > 0:
        raise ValueError(f"clip must be > 0, got {clip}")
    if highpass is not None and not highpass > 0:
        raise ValueError(f"highpass must be > 0 or None, got {highpass}")
    x = image.detach().float()
    if local and highpass is not None:
        x = x - gaussian_blur_large(x, _HALF_GAIN * x.shape[-1] / highpass)
    lo, hi = _percentiles(x.flatten(1), low, high)
    span = hi - lo
    unit = ((x - lo) / span.clamp_min(1e-12)).clamp(0.0, 1.0) * (span > 1e-12)
    if local and min(x.shape[-2:]) >= _MIN_LOCAL_SIDE:
        unit = kornia.enhance.equalize_clahe(unit, clip_limit=float(clip), grid_size=(8, 8))
    return (unit * 255.0 + 0.5).clamp(0, 255).to(torch.uint8)
