r"""The keypoint image of an RGB batch: :func:`keypoint_image`, what SIFT and ORB take across light.

:math:`\nu` of the layer at a keypoint cut-off (:data:`KEYPOINT_CUTOFF` cycles per image width, above the
layer's 2.3 for place recognition) and the 8-bit stage :func:`~illuminv_torch.to_uint8` with its defaults (robust
min-max, contrast-limited global histogram equalisation at clip 3, binomial smoothing of size 3). Chosen by
leave-one-camera-out on the TILDE fixed cameras, SIFT and ORB together (its held-out table: ``docs/results.md``,
"Keypoint output across light"; ``benchmarks/keypoints_loco.py``).
"""

from __future__ import annotations

import torch

from .._checks import check_image
from ..layer import IlluminationInvariant
from ..wiener import WienerSettings
from .uint8 import DEFAULT_CLIP, DEFAULT_SMOOTH, check_smooth, to_uint8

__all__ = ["KEYPOINT_CUTOFF", "keypoint_image"]

#: Wiener cut-off of the keypoint image in cycles per image width, chosen by leave-one-camera-out (the candidates
#: and their numbers: ``docs/results.md``, "Keypoint output across light").
KEYPOINT_CUTOFF: float = 8.0


def keypoint_image(
    image: torch.Tensor,
    cutoff: float = KEYPOINT_CUTOFF,
    clip: float | None = DEFAULT_CLIP,
    smooth: int | None = DEFAULT_SMOOTH,
) -> torch.Tensor:
    r"""8-bit keypoint images of an RGB batch: :math:`\nu` at the keypoint cut-off, then :func:`to_uint8`.

    .. math::
        u = B_k * \mathrm{eq}_{\mathrm{clip}}\big(\mathrm{round}(a\,\nu_c + b)\big)

    with :math:`\nu_c` the layer's Wiener log reflectance at ``cutoff`` cycles per width, :math:`a, b` mapping its
    0.5th / 99.5th percentiles to 0 / 255 and :math:`\mathrm{eq}_{\mathrm{clip}}` the contrast-limited global
    histogram equalisation of :func:`~illuminv_torch.to_uint8` and :math:`B_k` its binomial smoothing of size
    :math:`k`. Not differentiable (8-bit output).

    Args:
        image: RGB (or grey) in :math:`[0, 1]`, :math:`(B, 3, H, W)` or :math:`(B, 1, H, W)`.
        cutoff: Wiener cut-off in cycles per image width (> 0).
        clip: clip limit of the equalisation (>= 1; ``None``: full equalisation).
        smooth: size of the binomial smoothing of the codes, 3 or 5 (``None``: none).

    Returns:
        ``torch.uint8`` :math:`(B, 1, H, W)` on the input's device.

    Example:
        >>> keypoint_image(torch.rand(2, 3, 48, 64)).shape
        torch.Size([2, 1, 48, 64])
    """
    image = check_image(image, "image", channels=(1, 3))
    check_smooth(smooth)
    with torch.no_grad():
        nu = IlluminationInvariant(WienerSettings(cutoff=cutoff), output="nu").to(image.device)(image)
    return to_uint8(nu, clip=clip, smooth=smooth)
