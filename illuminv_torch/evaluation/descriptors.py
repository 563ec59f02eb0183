"""Global image descriptors without learned weights, for place recognition by ZNCC.

Every descriptor is a zero-mean, unit-norm vector per image, so the dot product of two descriptors is their
zero-mean normalised cross-correlation (ZNCC) in ``[-1, 1]``.

* ``thumbnail`` — the representation downsampled (area average) to a small thumbnail (default 64 x 32).
* ``patchnorm`` — SeqSLAM's patch normalisation (Milford & Wyeth 2012): the thumbnail with each
  non-overlapping ``patch x patch`` block normalised to zero mean and unit variance.
* ``hog`` — Dalal-Triggs HOG (8 x 8 cells, 2 x 2-cell blocks, 9 bins) on a 128 x 64 thumbnail.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F

__all__ = ["DESCRIPTORS", "describe", "hog_descriptor", "patch_normalised_descriptor", "thumbnail_descriptor"]


def _unit(x: torch.Tensor) -> torch.Tensor:
    x = x.flatten(1).double()
    x = x - x.mean(1, keepdim=True)
    return (x / x.norm(dim=1, keepdim=True).clamp_min(1e-12)).float()


def _thumb(rep: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    if rep.ndim != 4 or rep.shape[1] != 1:
        raise ValueError(f"descriptors take a (B, 1, H, W) representation, got {tuple(rep.shape)}")
    return F.interpolate(rep.float(), size=size, mode="area")


def thumbnail_descriptor(rep: torch.Tensor, size: tuple[int, int] = (32, 64)) -> torch.Tensor:
    """Zero-mean unit-norm thumbnail.

    Args:
        rep: a representation batch.
        size: thumbnail ``(H, W)``.

    Returns:
        Descriptors.

    Shape:
        - rep: :math:`(B, 1, H, W)`
        - Output: :math:`(B, h w)`.
    """
    return _unit(_thumb(rep, size))


def patch_normalised_descriptor(
    rep: torch.Tensor, size: tuple[int, int] = (32, 64), patch: int = 8
) -> torch.Tensor:
    """SeqSLAM patch-normalised thumbnail (blocks of ``patch x patch`` to zero mean, unit variance).

    Args:
        rep: a representation batch.
        size: thumbnail ``(H, W)``; each side must be a multiple of ``patch``.
        patch: block side in thumbnail pixels.

    Returns:
        Descriptors.

    Shape:
        - rep: :math:`(B, 1, H, W)`
        - Output: :math:`(B, h w)`.
    """
    if size[0] % patch or size[1] % patch:
        raise ValueError(f"thumbnail size {size} must be a multiple of patch {patch}")
    t = _thumb(rep, size)
    b = t.shape[0]
    blocks = t.view(b, size[0] // patch, patch, size[1] // patch, patch)
    mean = blocks.mean(dim=(2, 4), keepdim=True)
    std = blocks.std(dim=(2, 4), keepdim=True).clamp_min(1e-6)
    return _unit((blocks - mean) / std)


def hog_descriptor(
    rep: torch.Tensor, size: tuple[int, int] = (64, 128), cell: int = 8, bins: int = 9
) -> torch.Tensor:
    """Dalal-Triggs HOG of the thumbnail: unsigned gradients, ``bins`` orientation bins per ``cell x cell``
    cell (linear vote between neighbouring bins), 2 x 2-cell blocks at a one-cell stride, L2-Hys (clip 0.2).

    The thumbnail is first scaled by its own robust range (1st..99th percentile), so the descriptor does not
    depend on the representation's scale.

    Args:
        rep: a representation batch.
        size: thumbnail ``(H, W)``, multiples of ``cell``.
        cell: cell side in pixels.
        bins: orientation bins over 0..180 degrees.

    Returns:
        Descriptors (zero-mean, unit-norm HOG vectors).

    Shape:
        - rep: :math:`(B, 1, H, W)`
        - Output: :math:`(B, D)`.
    """
    if size[0] % cell or size[1] % cell:
        raise ValueError(f"thumbnail size {size} must be a multiple of cell {cell}")
    t = _thumb(rep, size).double()
    flat = t.flatten(1)
    lo = flat.quantile(0.01, dim=1).view(-1, 1, 1, 1)
    hi = flat.quantile(0.99, dim=1).view(-1, 1, 1, 1)
    t = (t - lo) / (hi - lo).clamp_min(1e-12)
    p = F.pad(t, (1, 1, 1, 1), mode="replicate")
    gx = p[..., 1:-1, 2:] - p[..., 1:-1, :-2]
    gy = p[..., 2:, 1:-1] - p[..., :-2, 1:-1]
    mag = torch.hypot(gx, gy)
    pos = torch.remainder(torch.atan2(gy, gx), math.pi) / math.pi * bins - 0.5
    low = torch.floor(pos)
    frac = pos - low
    hist = torch.zeros(t.shape[0], bins, *t.shape[2:], dtype=t.dtype)
    hist.scatter_add_(1, torch.remainder(low, bins).long(), mag * (1 - frac))
    hist.scatter_add_(1, torch.remainder(low + 1, bins).long(), mag * frac)
    cells = F.avg_pool2d(hist, cell) * cell * cell
    blocks = cells.unfold(2, 2, 1).unfold(3, 2, 1)  # (B, bins, ch-1, cw-1, 2, 2)
    blocks = blocks.permute(0, 2, 3, 1, 4, 5).flatten(3)
    blocks = blocks / (blocks.norm(dim=-1, keepdim=True) + 1e-6)
    blocks = blocks.clamp(max=0.2)
    blocks = blocks / (blocks.norm(dim=-1, keepdim=True) + 1e-6)
    return _unit(blocks)


DESCRIPTORS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "thumbnail": thumbnail_descriptor,
    "patchnorm": patch_normalised_descriptor,
    "hog": hog_descriptor,
}
"""Descriptor name -> ``(B, 1, H, W) -> (B, D)`` with default settings."""


def describe(rep: torch.Tensor, descriptor: str = "thumbnail") -> torch.Tensor:
    """Apply the named descriptor of :data:`DESCRIPTORS`.

    Raises:
        ValueError: unknown descriptor name.
    """
    if descriptor not in DESCRIPTORS:
        raise ValueError(f"unknown descriptor {descriptor!r}; choose from {', '.join(DESCRIPTORS)}")
    return DESCRIPTORS[descriptor](rep)
