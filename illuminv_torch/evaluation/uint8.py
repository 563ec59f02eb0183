"""The documented conversion of a representation to an 8-bit image (for SIFT, HOG and files on disk)."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["to_uint8"]


def to_uint8(image: torch.Tensor, low: float = 0.5, high: float = 99.5) -> np.ndarray:
    """Robust min-max to ``uint8``: the ``low``-th percentile maps to 0, the ``high``-th to 255, clipped.

    The percentiles make the result independent of the representation's scale and offset (log-domain outputs
    such as ``nu`` included) and of a few extreme pixels. A constant image maps to all zeros.

    Args:
        image: one single-channel image.
        low: lower percentile (0..100).
        high: upper percentile (0..100).

    Returns:
        The 8-bit image, shape ``(H, W)``.

    Shape:
        - image: :math:`(1, H, W)` or :math:`(H, W)`.
    """
    array = image.detach().cpu().double().numpy()
    if array.ndim == 3:
        if array.shape[0] != 1:
            raise ValueError(f"to_uint8 takes a (1, H, W) or (H, W) image, got {tuple(image.shape)}")
        array = array[0]
    lo, hi = np.percentile(array, [low, high])
    if hi - lo < 1e-12:
        return np.zeros(array.shape, dtype=np.uint8)
    return np.clip((array - lo) * (255.0 / (hi - lo)) + 0.5, 0, 255).astype(np.uint8)
