"""The evaluation's 8-bit conversion: :func:`illuminv_torch.to_uint8` (plain robust min-max) as a NumPy image."""

from __future__ import annotations

import numpy as np
import torch

from ..output.uint8 import to_uint8 as _to_uint8

__all__ = ["to_uint8"]


def to_uint8(image: torch.Tensor, low: float = 0.5, high: float = 99.5) -> np.ndarray:
    """The plain robust min-max of :func:`illuminv_torch.to_uint8` (no equalisation) of one image, as the
    ``(H, W)`` array OpenCV takes.

    The robust min-max (the ``low``-th percentile to 0, the ``high``-th to 255, clipped) makes the result
    independent of the representation's scale and offset and of a few extreme pixels; a constant image maps to
    all zeros. Every representation goes through it before SIFT and into image files.

    Args:
        image: one single-channel image, :math:`(1, H, W)` or :math:`(H, W)`.
        low: lower percentile (0..100).
        high: upper percentile (0..100).

    Returns:
        The 8-bit image, shape ``(H, W)``.
    """
    if image.ndim == 3 and image.shape[0] != 1:
        raise ValueError(f"to_uint8 takes a (1, H, W) or (H, W) image, got {tuple(image.shape)}")
    batch = image.reshape(1, 1, *image.shape[-2:])
    return _to_uint8(batch, equalize=False, low=low, high=high, highpass=None, smooth=None)[0, 0].cpu().numpy()
