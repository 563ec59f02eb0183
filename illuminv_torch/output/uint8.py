r"""The 8-bit output stage for keypoint pipelines: :func:`to_uint8`.

A representation such as :math:`I''` is a float image of free scale (log units, or standardised). SIFT,
ORB and image files need 8 bits. :func:`to_uint8` maps each image in up to three steps, all relative to the
image:

1. (``highpass``) subtract a Gaussian blur that halves at ``highpass`` cycles per image width
   (:math:`\sigma = 0.187\,w / c`);
2. a robust min-max to the codes 0..255 (the ``low``-th percentile to 0, the ``high``-th to 255, clipped,
   rounded): independent of the scale and offset and of a few extreme pixels;
3. (``equalize``) global histogram equalisation of those codes (OpenCV's ``equalizeHist``): the code of a pixel
   becomes :math:`\mathrm{round}(255\,(C(v) - C(v_0)) / (N - C(v_0)))` with :math:`C` the cumulative histogram,
   :math:`v_0` the lowest code present and :math:`N` the pixel count; a monotone map, so the output depends only
   on the order of the values: the same for any increasing function of the input (gain, offset, gamma of
   :math:`I''`).

The defaults (no high-pass, equalisation on) are the keypoint output chosen by leave-one-camera-out on the
TILDE fixed cameras for SIFT and ORB (``docs/results.md``, "Keypoint output across light";
``benchmarks/keypoints_loco.py``). ``equalize=False, highpass=None`` is the plain conversion the evaluation
applies to every representation before matching and into image files.

CPU tensors without grad take an OpenCV path (``cv2.GaussianBlur`` on the area-downsampled image,
``cv2.addWeighted`` to 8 bits, ``cv2.equalizeHist``); CUDA tensors, and tensors that require grad, the torch
path. Both take the percentiles of the same regular subsample (every :math:`k`-th pixel in raster order, at most
:data:`PERCENTILE_SAMPLES` of them) and compute the same codes, except where :math:`a x + b` lies within float
rounding of a half code (tested: at most 1 in 10\ :sup:`4` pixels differ).
"""

from __future__ import annotations

import math

import torch

from .._checks import check_image
from ..fusion.mask import downsample_factor, gaussian_blur_large

__all__ = ["DEFAULT_EQUALIZE", "DEFAULT_HIGHPASS", "PERCENTILE_SAMPLES", "to_uint8"]

_HALF_GAIN = math.sqrt(math.log(2.0) / 2.0) / math.pi  # a Gaussian of sigma px halves at this / sigma cycles/px

#: High-pass of the keypoint output in cycles per image width (``None``: none), chosen by leave-one-camera-out.
DEFAULT_HIGHPASS: float | None = None

#: Global histogram equalisation of the 8-bit codes, chosen by leave-one-camera-out.
DEFAULT_EQUALIZE: bool = True

#: The percentiles are those of a regular subsample of at most this many pixels per image.
PERCENTILE_SAMPLES = 1 << 14


def _step(n: int) -> int:
    return max(1, -(-n // PERCENTILE_SAMPLES))


def _scale(lo: float, hi: float) -> tuple[float, float]:
    """``(a, b)`` with ``a * lo + b = 0`` and ``a * hi + b = 255``; ``(0, 0)`` for a constant image."""
    if not hi - lo > 1e-12:
        return 0.0, 0.0
    a = 255.0 / (hi - lo)
    return a, -lo * a


def _torch_codes(x: torch.Tensor, low: float, high: float, highpass: float | None) -> torch.Tensor:
    """Steps 1-2 in torch: the ``(B, 1, H, W)`` uint8 codes."""
    if highpass is not None:
        x = x - gaussian_blur_large(x, _HALF_GAIN * x.shape[-1] / highpass)
    flat = x.flatten(1)
    q = torch.tensor([low / 100.0, high / 100.0], dtype=torch.float64, device=x.device)
    lo, hi = torch.quantile(flat[:, :: _step(flat.shape[1])].double(), q, dim=1).cpu().tolist()
    codes = []
    for i in range(x.shape[0]):
        a, b = _scale(lo[i], hi[i])
        codes.append(torch.round(x[i] * a + b).clamp_(0, 255).to(torch.uint8))
    return torch.stack(codes)


def _torch_equalize(codes: torch.Tensor) -> torch.Tensor:
    """Step 3 in torch, OpenCV's ``equalizeHist`` LUT per image of ``(B, 1, H, W)`` uint8 codes."""
    b = codes.shape[0]
    flat = codes.flatten(1).long()
    n = flat.shape[1]
    hist = torch.zeros(b, 256, dtype=torch.long, device=codes.device).scatter_add_(1, flat, torch.ones_like(flat))
    cum = hist.cumsum(1)
    first = (hist > 0).long().argmax(1, keepdim=True)  # the lowest code present
    base = cum.gather(1, first)
    scale = (255.0 / (n - base).clamp_min(1).float()).float()
    lut = torch.round((cum - base).float() * scale).clamp_(0, 255)
    lut = torch.where(base == n, first.float().expand(-1, 256), lut)  # a constant image keeps its code
    return lut.to(torch.uint8).gather(1, flat).view_as(codes)


def _cv_image(x, low: float, high: float, highpass: float | None, equalize: bool):
    """Steps 1-3 of one ``(H, W)`` float32 NumPy image with OpenCV (the CPU path)."""
    import cv2
    import numpy as np

    blur = x
    if highpass is not None:
        sigma = _HALF_GAIN * x.shape[-1] / highpass
        s = downsample_factor(sigma)
        h, w = x.shape
        small = cv2.resize(x, (w // s, h // s), interpolation=cv2.INTER_AREA) if s > 1 else x
        sigma_s = math.sqrt(max(sigma**2 - (s * s - 1) / 12.0, 0.25)) / s  # gaussian_blur_large's residual
        radius = max(1, math.ceil(3.0 * sigma_s))
        blur = cv2.GaussianBlur(small, (2 * radius + 1, 2 * radius + 1), sigma_s, borderType=cv2.BORDER_REFLECT)
        if s > 1:
            blur = cv2.resize(blur, (w, h), interpolation=cv2.INTER_LINEAR)
    step = _step(x.size)
    sample = x.ravel()[::step].astype(np.float64)
    if highpass is not None:
        sample -= blur.ravel()[::step]
    m = sample.size
    pos = [low / 100.0 * (m - 1), high / 100.0 * (m - 1)]
    ranks = sorted({math.floor(p) for p in pos} | {math.ceil(p) for p in pos})
    part = np.partition(sample, ranks)

    def percentile(p: float) -> float:
        f, c = math.floor(p), math.ceil(p)
        t, vf, vc = p - f, float(part[f]), float(part[c])
        return vf + (vc - vf) * t if t < 0.5 else vc - (vc - vf) * (1.0 - t)

    a, b = _scale(percentile(pos[0]), percentile(pos[1]))
    if highpass is None:
        codes = cv2.addWeighted(x, a, x, 0.0, b, dtype=cv2.CV_8U)
    else:
        codes = cv2.addWeighted(x, a, blur, -a, b, dtype=cv2.CV_8U)
    return cv2.equalizeHist(codes) if equalize else codes


def _cv_path_exact(image: torch.Tensor, highpass: float | None) -> bool:
    """Whether the OpenCV path computes the torch path's codes: a CPU tensor without grad whose sides the
    high-pass's area factor divides (OpenCV's and torch's area averages differ on partial windows)."""
    if image.device.type != "cpu" or image.requires_grad:
        return False
    if highpass is None:
        return True
    s = downsample_factor(_HALF_GAIN * image.shape[-1] / highpass)
    return image.shape[-2] % s == 0 and image.shape[-1] % s == 0


def to_uint8(
    image: torch.Tensor,
    equalize: bool = DEFAULT_EQUALIZE,
    low: float = 0.5,
    high: float = 99.5,
    highpass: float | None = DEFAULT_HIGHPASS,
) -> torch.Tensor:
    r"""8-bit images of a single-channel batch: (``highpass``) high-pass, robust min-max, (``equalize``)
    global histogram equalisation.

    The keypoint output of the layer: ``to_uint8(IlluminationInvariant()(x))`` is what SIFT and ORB take
    (:math:`u = \mathrm{eq}(\mathrm{round}(a x + b))`, :math:`a x + b` mapping the ``low``-th percentile of
    the (high-passed) image to 0 and the ``high``-th to 255, clipped).

    Args:
        image: float :math:`(B, 1, H, W)` of any scale (e.g. ``IlluminationInvariant()(x)``); finite.
        equalize: apply the global histogram equalisation (OpenCV's ``equalizeHist``) to the codes.
        low: percentile (0..100) mapped to 0.
        high: percentile (0..100) mapped to 255.
        highpass: first subtract a Gaussian blur that halves at ``highpass`` cycles per image width (> 0;
            ``None``: no high-pass).

    Returns:
        ``torch.uint8`` :math:`(B, 1, H, W)` on the input's device; a constant image gives all zeros.

    Raises:
        ValueError: not one channel (the message names the conversion to make first), not 4-D, non-finite
            values, or a bad ``low`` / ``high`` / ``highpass``.
        TypeError: not a floating-point tensor.

    Example:
        >>> to_uint8(torch.randn(2, 1, 32, 48)).dtype
        torch.uint8
    """
    if isinstance(image, torch.Tensor) and image.ndim == 4 and image.shape[1] != 1:
        raise ValueError(
            f"to_uint8 takes one channel (B, 1, H, W); got {image.shape[1]} channels (shape {tuple(image.shape)}): "
            "convert first, e.g. IlluminationInvariant()(x) or kornia.color.rgb_to_grayscale(x)"
        )
    image = check_image(image, "image", channels=(1,), value_range=None)
    if not 0 <= low < high <= 100:
        raise ValueError(f"need 0 <= low < high <= 100, got low={low}, high={high}")
    if highpass is not None and not highpass > 0:
        raise ValueError(f"highpass must be > 0 or None, got {highpass}")
    if image.shape[0] == 0:
        return torch.zeros(image.shape, dtype=torch.uint8, device=image.device)
    if _cv_path_exact(image, highpass):
        import numpy as np

        x = image.float().contiguous().numpy()
        out = np.stack([_cv_image(x[i, 0], low, high, highpass, equalize) for i in range(x.shape[0])])
        return torch.from_numpy(out[:, None])
    codes = _torch_codes(image.detach().float(), low, high, highpass)
    return _torch_equalize(codes) if equalize else codes
