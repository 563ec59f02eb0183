r"""Entropy-minimising search of the invariant angle (Shakeri & Zhang 2016, Sec. III-B; Finlayson et al. 2009).

Angles are in degrees, ``theta`` the projection direction of eq. 13 that removes illumination
(:mod:`illuminv_torch.chromaticity.projection`), searched in ``[0, 180)`` (the minimum of :func:`invariant_angle`).
A coarse sweep every ``coarse_step`` degrees on the 2-D histogram (:func:`coarse_sweep`), then a window of
``+- refine`` degrees every ``step`` around the coarse curve's parabolic minimum on the per-pixel entropy
(:func:`fine_search`), refined by a parabola (:func:`hard_argmin`); the settings: :mod:`.settings`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from .._checks import check_angles, check_chromaticity, check_finite, check_image
from .histogram import (
    ChromaHistogram,
    ChromaPoints,
    chroma_points,
    entropy_from_histogram,
    histogram_from_points,
    pixel_entropy,
    sweep_entropy,
)  # fmt: skip
from .settings import AngleSearch, Histogram

__all__ = [
    "CONFIDENCE_EXCLUSION", "CONFIDENCE_SCALE", "TRUSTED_CONFIDENCE", "AngleEstimate", "coarse_sweep",
    "confidence", "fine_search", "full_sweep_size", "hard_argmin", "invariant_angle", "window_grid",
]  # fmt: skip

CONFIDENCE_EXCLUSION = 10.0
"""Degrees: the rival of a minimum is the lowest entropy at least this far from it (on the half-circle)."""
CONFIDENCE_SCALE = 0.05
"""Nats: the entropy margin of the minimum over its rival at which the confidence reaches 1."""
TRUSTED_CONFIDENCE = 0.5
"""The layer mixes ``I'`` into ``I''`` only from this :attr:`AngleEstimate.confidence` on; below, it treats the
image like an achromatic one (``I''`` falls back to ``nu``)."""


class AngleEstimate(NamedTuple):
    """Result of :func:`invariant_angle`.

    Attributes:
        angle: ``(B,)`` the invariant angle in degrees in ``[0, 180)``.
        entropy: ``(B, A)`` the (penalised, ``H + prior.penalty``, nats) curve reported: on the given ``angles``,
            the window around ``center``, or the coarse sweep of a full search.
        angles: the angles of ``entropy``, ``(A,)`` when shared by the batch, ``(B, A)`` when per image.
        achromatic: ``(B,)`` bool, the images without chromaticity
            (:func:`~illuminv_torch.chromaticity.is_achromatic` on the searched pixels), given the fallback angle.
        confidence: ``(B,)`` in ``[0, 1]``, :func:`confidence` on the searched curve: 0 for achromatic images, 1
            for a fixed angle on a chromatic image. Not differentiable.
    """

    angle: torch.Tensor
    entropy: torch.Tensor
    angles: torch.Tensor
    achromatic: torch.Tensor
    confidence: torch.Tensor


def full_sweep_size(search: AngleSearch = AngleSearch(), half_width: float | None = None) -> int:
    """Angles one full sweep evaluates: ``round(180 / coarse_step)`` coarse plus ``2 floor(half_width / step) + 1``
    fine, ``half_width`` the fine window's (default ``search.refine``; a tracker's is ``search.window``).

    Example:
        >>> full_sweep_size()
        105
    """
    half_width = search.refine if half_width is None else half_width
    return max(round(180.0 / search.coarse_step), 1) + 2 * math.floor(half_width / search.step + 1e-9) + 1


def window_grid(center: torch.Tensor, half_width: float, step: float) -> torch.Tensor:
    """``(B, A)`` angles ``c + k step``, ``|k step| <= half_width``, around each centre ``c`` ``(B,)`` snapped to
    the multiples of ``step`` (as are the default coarse angles), so windowed and full searches share angles.

    Example:
        >>> window_grid(torch.tensor([10.2]), 1.0, 0.5)
        tensor([[ 9.0000,  9.5000, 10.0000, 10.5000, 11.0000]])
    """
    n = math.floor(half_width / step + 1e-9)
    offsets = torch.arange(-n, n + 1, dtype=center.dtype, device=center.device) * step
    return (torch.round(center / step) * step).unsqueeze(-1) + offsets


def hard_argmin(entropy: torch.Tensor, grid: torch.Tensor, step: float | None) -> tuple[torch.Tensor, torch.Tensor]:
    r"""``(angle, index)`` ``(B,)``: the argmin of the curve ``entropy`` ``(B, A)`` on ``grid`` (``(A,)`` or
    ``(B, A)``, spacing ``step`` degrees), refined by the parabola through its neighbours, in ``[0, 180)``.

    With :math:`h_-, h_0, h_+` the curve at the minimum and its neighbours the angle moves by
    :math:`\delta \cdot \mathrm{step}`, :math:`\delta = \frac{1}{2} (h_- - h_+) / (h_- - 2 h_0 + h_+)` clamped to
    ``[-1/2, 1/2]``; not at the grid's ends, where the curvature is not positive, or for ``step=None``.

    Example:
        >>> grid = torch.arange(0.0, 180.0, 2.0)
        >>> hard_argmin(((grid - 37.3) ** 2)[None], grid, 2.0)[0]
        tensor([37.3000])
    """
    idx = entropy.argmin(dim=-1, keepdim=True)
    best = grid[idx] if grid.ndim == 1 else grid.gather(-1, idx)
    a = entropy.shape[-1]
    if step is not None and a >= 3:
        neighbours = (idx + torch.arange(-1, 2, device=idx.device)).clamp(0, a - 1)
        hm, h0, hp = entropy.gather(-1, neighbours).split(1, dim=-1)
        curv = hm - 2.0 * h0 + hp
        interior = (idx > 0) & (idx < a - 1) & (curv > 0)
        delta = torch.where(interior, 0.5 * (hm - hp) / curv, 0.0)
        best = best + delta.clamp(-0.5, 0.5) * step
    return torch.remainder(best, 180.0).view(-1), idx.view(-1)


def _circular_soft_argmin(entropy: torch.Tensor, grid: torch.Tensor, temperature: float) -> torch.Tensor:
    """Soft argmin on the half-circle: the angle of the softmax(-H/T)-weighted mean of ``(cos 2θ, sin 2θ)``."""
    w = torch.softmax(-entropy / temperature, dim=-1)
    two = torch.deg2rad(2.0 * grid)
    s = (w * torch.sin(two)).sum(dim=-1)
    c = (w * torch.cos(two)).sum(dim=-1)
    return torch.remainder(torch.rad2deg(torch.atan2(s, c)) / 2.0, 180.0)


def confidence(entropy: torch.Tensor, grid: torch.Tensor, angle: torch.Tensor, achromatic: torch.Tensor) -> torch.Tensor:
    """``(B,)`` in ``[0, 1]``: how clearly the minimum of a searched curve beats its rival, without gradient.

    ``clamp((H_rival - H_min) / CONFIDENCE_SCALE, 0, 1)``, ``H_min`` the lowest value of ``entropy`` ``(B, A)`` and
    ``H_rival`` its lowest value at least :data:`CONFIDENCE_EXCLUSION` degrees (on the half-circle) from ``angle``
    ``(B,)``, or where no angle of ``grid`` is that far (a window), the lower end point; 0 where ``achromatic``.
    """
    with torch.no_grad():
        d = torch.remainder(grid - angle.unsqueeze(-1).to(grid.dtype), 180.0)
        far = torch.minimum(d, 180.0 - d) >= CONFIDENCE_EXCLUSION
        rival = torch.where(far.any(dim=-1), torch.where(far, entropy, math.inf).amin(dim=-1),
                            torch.minimum(entropy[..., 0], entropy[..., -1]))
        conf = torch.nan_to_num(((rival - entropy.amin(dim=-1)) / CONFIDENCE_SCALE).clamp(0.0, 1.0), nan=0.0)
        return torch.where(achromatic, 0.0, conf)


def fine_search(
    points: ChromaPoints,
    hist: ChromaHistogram,
    grid: torch.Tensor,
    step: float | None,
    search: AngleSearch,
    histogram: Histogram,
    chromaticity: str,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(angle, entropy, index)``: the minimum of the penalised entropy on ``grid`` (per pixel for ``"fixed"``, on
    the 2-D histogram for ``"finlayson"``), the curve and the grid index of its hard minimum; the angle is
    :func:`hard_argmin` (parabola over ``step``, or none for ``None``) or, with ``search.soft``, the soft argmin.
    """
    if histogram.estimator == "fixed":
        entropy = pixel_entropy(points, hist, grid, histogram.fine_bins)
    else:
        entropy = entropy_from_histogram(hist, grid, histogram.estimator)
    if search.prior is not None:
        entropy = entropy + search.prior.penalty(grid, chromaticity)
    with torch.no_grad():
        angle, index = hard_argmin(entropy, grid, step)
    if search.soft:
        angle = _circular_soft_argmin(entropy, grid, search.temperature)
    return angle, entropy, index


def coarse_sweep(
    hist: ChromaHistogram, search: AngleSearch, estimator: str, chromaticity: str, half_width: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(grid (A,), entropy (B, A), window (B, A'))``: the penalised curve on ``[0, 180)`` every
    ``search.coarse_step`` degrees (no gradient) and the fine window of ``+- half_width`` around its parabolic
    minimum."""
    grid, entropy = sweep_entropy(hist, search.coarse_step, estimator)
    if search.prior is not None:
        entropy = entropy + search.prior.penalty(grid, chromaticity)
    center = hard_argmin(entropy, grid, 180.0 / grid.numel())[0]
    return grid, entropy, window_grid(center, half_width, search.step)


def invariant_angle(
    image: torch.Tensor,
    angles: torch.Tensor | None = None,
    center: float | torch.Tensor | None = None,
    chromaticity: str = "band_ratio",
    search: AngleSearch = AngleSearch(),
    histogram: Histogram = Histogram(),
) -> AngleEstimate:
    r"""The projection angle of eq. 13 that minimises the entropy of the shadow-free image, per image.

    .. math:: \theta^* = \arg\min_\theta \; H(I'(\theta)) + \mathrm{prior}(\theta)

    On the given ``angles``, a window ``center +- search.window`` (tracking, Sec. III-B), or by default the
    coarse-to-fine sweep of ``[0, 180)``. The soft argmin (``search.soft``) is the circular mean of the angles
    weighted by ``softmax(-H / temperature)`` (179 and 1 deg average to 0 deg), differentiable w.r.t. the image.

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        angles: candidate angles in degrees, ``(A,)`` or ``(B, A)``; excludes ``center``.
        center: window centre in degrees, a float or ``(B,)``.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        search: how the curve is searched, an :class:`~illuminv_torch.angle.AngleSearch`.
        histogram: how the entropy is estimated, a :class:`~illuminv_torch.angle.Histogram`.

    Returns:
        An :class:`AngleEstimate`, ``angle`` and ``entropy`` in the dtype of ``image``.

    Raises:
        ValueError: both ``angles`` and ``center``, or a ``center`` of the wrong shape or not finite.

    Shape:
        - image: :math:`(B, 3, H, W)`; angle :math:`(B,)`; entropy :math:`(B, A)`

    Example:
        >>> invariant_angle(torch.rand(2, 3, 32, 32)).angle.shape
        torch.Size([2])
    """
    image = check_image(image)
    if angles is not None and center is not None:
        raise ValueError("give either angles or center (a window search), not both")
    check_chromaticity(chromaticity)
    # no autocast inside: the histograms and projections keep the input's compute dtype (bf16 would move the angle)
    with torch.autocast(image.device.type, enabled=False):
        points = chroma_points(image, chromaticity, histogram, histogram.chroma_pool)
        chi = points.chi
        hist = histogram_from_points(points, histogram)
        step = search.step
        if angles is not None:
            grid, step = check_angles(angles, chi.shape[0], chi), None
        elif center is not None:
            centers = center if isinstance(center, torch.Tensor) else torch.tensor(float(center))
            if centers.ndim > 1 or (centers.ndim == 1 and centers.shape[0] not in (1, chi.shape[0])):
                raise ValueError(f"center must be a float or a (B,) tensor, got shape {tuple(centers.shape)}")
            check_finite(centers, "center")
            centers = centers.detach().to(device=chi.device, dtype=chi.dtype).reshape(-1).expand(chi.shape[0])
            grid = window_grid(centers, search.window, step)
        else:
            coarse, coarse_h, grid = coarse_sweep(hist, search, histogram.estimator, chromaticity, search.refine)
        angle, entropy, _ = fine_search(points, hist, grid, step, search, histogram, chromaticity)
        if angles is None and center is None:  # a full search reports its coarse curve
            entropy, grid = coarse_h, coarse
        angle = torch.where(points.achromatic, float(search.fallback_angle) % 180.0, angle)
        conf = confidence(entropy, grid, angle, points.achromatic).to(image.dtype)
    return AngleEstimate(angle.to(image.dtype), entropy.to(image.dtype), grid, points.achromatic, conf)
