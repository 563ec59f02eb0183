"""The one grey conversion every stage uses."""

from __future__ import annotations

import torch

__all__ = ["GREY_WEIGHTS", "to_grey"]

#: Rec. 601 luma weights (those of ``kornia.color.rgb_to_grayscale``).
GREY_WEIGHTS = (0.299, 0.587, 0.114)


def to_grey(x: torch.Tensor) -> torch.Tensor:
    """``(B, 3, H, W)`` RGB -> ``(B, 1, H, W)`` grey with :data:`GREY_WEIGHTS`; a 1-channel input is returned as is."""
    if x.shape[1] == 1:
        return x
    r, g, b = GREY_WEIGHTS
    return x[:, 0:1] * r + x[:, 1:2] * g + x[:, 2:3] * b
