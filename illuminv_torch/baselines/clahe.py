r"""CLAHE (Zuiderveld 1994), the contrast equalisation practitioners put in front of day/night retrieval.

Two forms: :func:`clahe_opencv` (OpenCV's, on the 8-bit luma; the reference) and :func:`clahe_kornia`
(``kornia.enhance.equalize_clahe``, differentiable, on the float luma). Both use a clip limit of 2 and
8 x 8 tiles by default (OpenCV's conventional setting); the tiles are a fixed fraction of the image, so the
method is scale-free.
"""

from __future__ import annotations

import kornia
import numpy as np
import torch
from torch import nn

from .._checks import check_image
from .._color import to_grey

__all__ = ["CLAHE", "clahe_kornia", "clahe_opencv"]


def _grey(image: torch.Tensor) -> torch.Tensor:
    image = check_image(image, "image", channels=(1, 3))
    return to_grey(image) if image.shape[1] == 3 else image


def clahe_opencv(image: torch.Tensor, clip: float = 2.0, tiles: int = 8) -> torch.Tensor:
    """OpenCV CLAHE of the 8-bit luma, returned as float in :math:`[0, 1]` (no gradient).

    Args:
        image: :math:`(B, 3, H, W)` RGB or :math:`(B, 1, H, W)` grey in :math:`[0, 1]`.
        clip: clip limit.
        tiles: tiles per side.

    Returns:
        :math:`(B, 1, H, W)` float32.
    """
    import cv2  # OpenCV only when this baseline is used: the core stays light (tests/test_package.py)

    grey = _grey(image)
    clahe = cv2.createCLAHE(clipLimit=clip, tileGridSize=(int(tiles), int(tiles)))
    codes = (grey.detach().float().cpu().clamp(0, 1) * 255.0 + 0.5).to(torch.uint8).numpy()
    out = np.stack([clahe.apply(c[0])[None] for c in codes]).astype(np.float32) / 255.0
    return torch.from_numpy(out).to(grey.device)


def clahe_kornia(image: torch.Tensor, clip: float = 2.0, tiles: int = 8) -> torch.Tensor:
    """kornia's differentiable CLAHE of the float luma (``slow_and_differentiable=True`` when it needs grad);
    arguments as :func:`clahe_opencv`; returns :math:`(B, 1, H, W)` in :math:`[0, 1]`."""
    grey = _grey(image)
    return kornia.enhance.equalize_clahe(
        grey,
        clip_limit=float(clip),
        grid_size=(int(tiles), int(tiles)),
        slow_and_differentiable=grey.requires_grad,
    )


class CLAHE(nn.Module):
    """:func:`clahe_kornia` as a module (differentiable).

    Args:
        clip: clip limit.
        tiles: tiles per side.
    """

    def __init__(self, clip: float = 2.0, tiles: int = 8) -> None:
        super().__init__()
        self.clip, self.tiles = float(clip), int(tiles)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return clahe_kornia(image, self.clip, self.tiles)
