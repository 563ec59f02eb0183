"""Entropy-minimising search of the invariant angle (Shakeri & Zhang 2016, Sec. III-B; Finlayson et al. 2009).

Angles are in degrees in the convention of :mod:`illuminv_torch.chromaticity.projection`: ``theta`` is the
projection direction of eq. 13 that removes illumination; the search space is ``[0, 180)``. The settings are an
:class:`~illuminv_torch.angle.AngleSearch` (how the curve is searched) and a
:class:`~illuminv_torch.angle.Histogram` (how the entropy is estimated, :mod:`illuminv_torch.angle.histogram`).

Full sweep (no ``angles``, no ``center``): a coarse sweep of ``[0, 180)`` every ``coarse_step`` degrees
(default 2) on the 2-D histogram, then a fine sweep every ``step`` degrees (default 0.5) over ``+- refine``
degrees (default 3.5) around the coarse minimum with the per-pixel entropy (the ``"finlayson"`` baseline stays on
the histogram), and a parabolic fit through the fine minimum and its two neighbours (a sub-step estimate, moved
by at most half a step): 90 + 15 = 105 angles instead of 360 for the same 0.5 deg grid. The fine window is
centred on the parabolic minimum of the coarse curve (:func:`refine_center`, snapped to the ``step`` lattice),
not on its grid minimum: +- 3.5 deg around it returned the angle of the former +- 4 deg window around the
grid minimum on 1075 of 1079 images (``benchmarks/refine_window.py``, ``docs/performance.md``, "Angle
search") with 15 fine angles instead of 17. A window search (``center``) is the fine stage alone, over
``+- window``.

With a ``prior`` (:class:`~illuminv_torch.angle.prior.AnglePrior`, by default the sRGB prior
:data:`~illuminv_torch.angle.prior.DEFAULT_PRIOR`), every stage minimises the penalised curve
``H(theta) + prior.penalty(theta)`` instead of the entropy ``H``: the coarse sweep, the fine window, the parabola,
the soft argmin and the confidence. ``prior=None`` is the plain entropy search of the paper.

The stages (:func:`coarse_sweep`, :func:`window_search`, :func:`full_search`, :func:`hard_argmin`,
:func:`confidence`) are public for :mod:`illuminv_torch.angle.tracking`, which runs them per video stream.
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
)
from .prior import AnglePrior, penalised, prior_for_chromaticity
from .settings import AngleSearch, Histogram

__all__ = [
    "CONFIDENCE_EXCLUSION",
    "CONFIDENCE_SCALE",
    "TRUSTED_CONFIDENCE",
    "AngleEstimate",
    "SearchResult",
    "coarse_grid",
    "coarse_sweep",
    "confidence",
    "fine_entropy",
    "full_search",
    "full_sweep_size",
    "hard_argmin",
    "invariant_angle",
    "refine_center",
    "window_grid",
    "window_offsets",
    "window_search",
    "with_fallback",
]

CONFIDENCE_EXCLUSION = 10.0
"""Degrees: the rival of a minimum is the lowest entropy at least this far from it (on the half-circle)."""
CONFIDENCE_SCALE = 0.05
"""Nats: the entropy margin of the minimum over its rival at which the confidence reaches 1 (see
:class:`AngleEstimate`)."""
TRUSTED_CONFIDENCE = 0.5
"""The layer mixes ``I'`` into ``I''`` only for images whose :attr:`AngleEstimate.confidence` is at least this
(an entropy margin of half :data:`CONFIDENCE_SCALE`); below, it treats the image like an achromatic one
(``I''`` falls back to ``nu``)."""


class AngleEstimate(NamedTuple):
    """Result of :func:`invariant_angle`.

    Attributes:
        angle: ``(B,)`` the invariant angle in degrees in ``[0, 180)`` (module convention).
        entropy: ``(B, A)`` the curve that was searched last: the given ``angles``, the window around
            ``center``, or the coarse sweep of a full search; with a prior, the penalised curve
            ``H + prior.penalty`` (nats) that the search minimised.
        angles: the ``A`` angles of ``entropy``: ``(A,)`` when shared by the batch (given ``angles``, coarse
            sweep), ``(B, A)`` when per image (a window around a per-image ``center``).
        achromatic: ``(B,)`` bool, the images that carry no chromaticity
            (:func:`~illuminv_torch.chromaticity.is_achromatic` with its default tolerances, decided on the
            pixels the search used, i.e. after ``max_pixels`` subsampling) and got the fallback angle.
        confidence: ``(B,)`` in ``[0, 1]``, how clearly the minimum beats its rival:
            ``clamp((H_rival - H_min) / CONFIDENCE_SCALE, 0, 1)`` with ``H_min`` the lowest value of the
            searched curve (``entropy``, penalised by the prior if one is given: a far minimum that the prior
            outweighs is no rival) and ``H_rival`` the lowest value at least
            :data:`CONFIDENCE_EXCLUSION` (10) degrees away from the returned angle; where no searched angle is
            that far (a window search), the lower of the curve's two end points. 0 for achromatic images, 1 for
            a fixed angle on a chromatic image. Not differentiable (computed without gradient). The layer
            trusts an ``I'`` only from ``confidence >= TRUSTED_CONFIDENCE`` (0.5).
    """

    angle: torch.Tensor
    entropy: torch.Tensor
    angles: torch.Tensor
    achromatic: torch.Tensor
    confidence: torch.Tensor


class SearchResult(NamedTuple):
    """One search stage (:func:`window_search`, :func:`full_search`).

    Attributes:
        angle: ``(B,)`` the angle found (hard, or soft with ``AngleSearch.soft``), not reduced by a fallback.
        entropy: ``(B, A)`` the penalised curve searched.
        angles: its angles, ``(A,)`` or ``(B, A)``.
        index: ``(B,)`` the grid index of the curve's minimum.
        evaluated: the number of angles whose entropy was computed per image.
    """

    angle: torch.Tensor
    entropy: torch.Tensor
    angles: torch.Tensor
    index: torch.Tensor
    evaluated: int


def full_sweep_size(search: AngleSearch = AngleSearch()) -> int:
    """Number of angles one full sweep evaluates: ``180 / coarse_step`` coarse plus ``2 refine / step + 1`` fine
    (105 with the defaults).

    Args:
        search: the search settings (``step``, ``coarse_step``, ``refine``).

    Returns:
        The number of angles whose entropy a full sweep computes.

    Example:
        >>> full_sweep_size()
        105
    """
    cpu = torch.device("cpu")
    return (
        coarse_grid(search.coarse_step, torch.float64, cpu).numel()
        + window_offsets(search.refine, search.step, torch.float64, cpu).numel()
    )


def coarse_grid(coarse_step: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """The coarse sweep's angles: ``n = round(180 / coarse_step)`` angles ``k 180 / n`` in ``[0, 180)``."""
    n = max(round(180.0 / coarse_step), 1)
    return torch.arange(n, dtype=dtype, device=device) * (180.0 / n)


def window_offsets(half_width: float, step: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Offsets ``k step`` of a window search, ``|k step| <= half_width`` (``2 floor(half_width / step) + 1``)."""
    n = math.floor(half_width / step + 1e-9)
    return torch.arange(-n, n + 1, dtype=dtype, device=device) * step


def window_grid(center: torch.Tensor, half_width: float, step: float) -> torch.Tensor:
    """``(B, A)`` angles of the windows ``center +- half_width`` every ``step`` degrees, each centre snapped to the
    lattice of multiples of ``step`` (as are the default coarse angles), so that every search samples the same
    angles and windowed and full searches agree where their windows overlap."""
    snapped = torch.round(center.detach() / step) * step
    return snapped.unsqueeze(-1) + window_offsets(half_width, step, center.dtype, center.device)


def refine_center(entropy: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """``(B,)`` centre of the fine window of a full sweep: the parabolic minimum (:func:`hard_argmin`) of the
    coarse curve ``entropy`` ``(B, A)`` on its uniform grid ``(A,)`` of ``[0, 180)``; the grid minimum where it
    is the first or last angle."""
    return hard_argmin(entropy.detach(), grid, 180.0 / grid.numel())[0]


def confidence(
    entropy: torch.Tensor, grid: torch.Tensor, angle: torch.Tensor, achromatic: torch.Tensor
) -> torch.Tensor:
    """``(B,)`` confidence of :class:`AngleEstimate` from a ``(B, A)`` curve on an ``(A,)``/``(B, A)`` grid.

    Args:
        entropy: the (penalised) curve searched.
        grid: its angles in degrees.
        angle: ``(B,)`` the angle returned.
        achromatic: ``(B,)`` bool, the images that get confidence 0.

    Returns:
        The confidence in ``[0, 1]``, without gradient.
    """
    with torch.no_grad():
        h = entropy.detach()
        g = grid.detach().expand_as(h)
        d = torch.remainder(g - angle.detach().unsqueeze(-1).to(g.dtype), 180.0)
        d = torch.minimum(d, 180.0 - d)
        far = d >= CONFIDENCE_EXCLUSION
        inf = torch.full_like(h, float("inf"))
        rival = torch.where(far, h, inf).amin(dim=-1)
        edges = torch.minimum(h[..., 0], h[..., -1])
        rival = torch.where(far.any(dim=-1), rival, edges)
        conf = ((rival - h.amin(dim=-1)) / CONFIDENCE_SCALE).clamp(0.0, 1.0)
        conf = torch.nan_to_num(conf, nan=0.0)
        return torch.where(achromatic, torch.zeros_like(conf), conf)


def _circular_soft_argmin(entropy: torch.Tensor, grid: torch.Tensor, temperature: float) -> torch.Tensor:
    """Soft argmin on the half-circle: angle of the softmax(-H/T)-weighted mean of ``(cos 2 theta, sin 2 theta)``."""
    w = torch.softmax(-entropy / temperature, dim=-1)
    two = torch.deg2rad(2.0 * grid)
    s = (w * torch.sin(two)).sum(dim=-1)
    c = (w * torch.cos(two)).sum(dim=-1)
    return torch.remainder(torch.rad2deg(torch.atan2(s, c)) / 2.0, 180.0)


def hard_argmin(
    entropy: torch.Tensor, grid: torch.Tensor, step: float | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Grid argmin, refined by a parabola through its neighbours when the grid is uniform (``step`` given).

    Args:
        entropy: ``(B, A)`` curve.
        grid: its angles, ``(A,)``, ``(1, A)`` or ``(B, A)``.
        step: the grid's spacing in degrees, or ``None`` (no refinement).

    Returns:
        ``(angle (B,), index (B,))``, the angle reduced to ``[0, 180)``.
    """
    idx = entropy.argmin(dim=-1)
    g = grid.expand_as(entropy)
    best = g.gather(-1, idx.unsqueeze(-1)).squeeze(-1)
    a = entropy.shape[-1]
    if step is None or a < 3:
        return torch.remainder(best, 180.0), idx
    im = (idx - 1).clamp(0, a - 1)
    ip = (idx + 1).clamp(0, a - 1)
    hm = entropy.gather(-1, im.unsqueeze(-1)).squeeze(-1)
    h0 = entropy.gather(-1, idx.unsqueeze(-1)).squeeze(-1)
    hp = entropy.gather(-1, ip.unsqueeze(-1)).squeeze(-1)
    curv = hm - 2.0 * h0 + hp
    interior = (idx > 0) & (idx < a - 1) & (curv > 0)
    delta = torch.where(interior, 0.5 * (hm - hp) / torch.where(interior, curv, torch.ones_like(curv)), 0.0)
    return torch.remainder(best + delta.clamp(-0.5, 0.5) * step, 180.0), idx


def fine_entropy(
    points: ChromaPoints, hist: ChromaHistogram, grid: torch.Tensor, histogram: Histogram
) -> torch.Tensor:
    """The fine-stage entropy ``(B, A)`` on ``grid``: per pixel for ``"fixed"``, on the 2-D histogram for
    ``"finlayson"`` (not penalised: see :func:`~illuminv_torch.angle.prior.penalised`)."""
    if histogram.estimator == "fixed":
        return pixel_entropy(points, hist, grid, histogram.fine_bins)
    return entropy_from_histogram(hist, grid, histogram.estimator)


def coarse_sweep(hist: ChromaHistogram, coarse_step: float, estimator: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``(grid (A,), entropy (B, A))`` of the coarse sweep (no gradient: it only picks the fine window; not
    penalised).

    The ``"fixed"`` estimator uses the cached sparse Radon operator for the shared grid
    (:func:`~illuminv_torch.angle.histogram.sweep_entropy`: one sparse matrix product per batch).
    """
    coarse = coarse_grid(coarse_step, hist.mass.dtype, hist.mass.device)
    with torch.no_grad():
        if estimator == "fixed":
            return coarse, sweep_entropy(hist, coarse.numel())
        return coarse, entropy_from_histogram(hist, coarse, estimator)


def _argmin(entropy: torch.Tensor, grid: torch.Tensor, step: float | None, search: AngleSearch) -> SearchResult:
    """The hard (or, with ``search.soft``, soft) argmin of a penalised curve."""
    angle, idx = hard_argmin(entropy.detach(), grid.detach(), step)
    if search.soft:
        angle = _circular_soft_argmin(entropy, grid, search.temperature)
    return SearchResult(angle, entropy, grid, idx, grid.shape[-1])


def window_search(
    points: ChromaPoints,
    hist: ChromaHistogram,
    center: torch.Tensor,
    half_width: float,
    search: AngleSearch,
    histogram: Histogram,
    prior: AnglePrior | None,
) -> SearchResult:
    """Fine search every ``search.step`` degrees over ``center +- half_width`` (per image, :func:`window_grid`).

    Args:
        points: the search's points.
        hist: their histogram (or its frame, for the ``"fixed"`` estimator).
        center: ``(B,)`` window centres in degrees.
        half_width: the window's half-width in degrees.
        search: the search settings (``step``, ``soft``, ``temperature``).
        histogram: the entropy settings.
        prior: the prior in the chromaticity's convention (:func:`~illuminv_torch.angle.prior.prior_for_chromaticity`),
            or ``None``.

    Returns:
        The :class:`SearchResult` of the window.
    """
    grid = window_grid(center.to(points.chi.dtype), half_width, search.step)
    entropy = penalised(fine_entropy(points, hist, grid, histogram), grid, prior)
    return _argmin(entropy, grid, search.step, search)


def full_search(
    points: ChromaPoints,
    hist: ChromaHistogram,
    search: AngleSearch,
    histogram: Histogram,
    prior: AnglePrior | None,
    refine: float,
) -> tuple[SearchResult, SearchResult]:
    """Coarse sweep on the histogram, then the fine window of ``+- refine`` around its minimum
    (:func:`refine_center`).

    Args:
        points: the search's points.
        hist: their histogram (with its mass).
        search: the search settings.
        histogram: the entropy settings.
        prior: the prior in the chromaticity's convention, or ``None``.
        refine: the fine window's half-width in degrees (``search.refine``; the tracker's ``search.window``).

    Returns:
        ``(result, fine)``: the result carries the coarse curve and the total count; ``fine`` the fine window.
    """
    coarse, coarse_h = coarse_sweep(hist, search.coarse_step, histogram.estimator)
    coarse_h = penalised(coarse_h, coarse, prior)
    fine = window_search(points, hist, refine_center(coarse_h, coarse), refine, search, histogram, prior)
    return SearchResult(fine.angle, coarse_h, coarse, fine.index, coarse.numel() + fine.evaluated), fine


def with_fallback(angle: torch.Tensor, achromatic: torch.Tensor, fallback_angle: float) -> torch.Tensor:
    """``fallback_angle`` (reduced to [0, 180)) where ``achromatic``; gradients flow only through the others."""
    return torch.where(achromatic, torch.full_like(angle, float(fallback_angle) % 180.0), angle)


def invariant_angle(
    image: torch.Tensor,
    angles: torch.Tensor | None = None,
    center: float | torch.Tensor | None = None,
    chromaticity: str = "band_ratio",
    search: AngleSearch = AngleSearch(),
    histogram: Histogram = Histogram(),
) -> AngleEstimate:
    """The projection angle of eq. 13 that minimises the entropy of the shadow-free image, per image.

    Three modes: explicit ``angles`` (searched as given); a window ``center +- search.window`` every
    ``search.step`` degrees (tracking, Sec. III-B: "only around the detected angle from the previous image"); or,
    by default, the full coarse-to-fine sweep of ``[0, 180)`` described in :mod:`illuminv_torch.angle.search`.
    The hard estimate is the grid minimum, refined by a parabola on uniform grids (window, full sweep).
    ``search.soft`` returns instead the soft argmin of the (fine) curve: the ``softmax(-H / temperature)``-
    weighted circular mean of the angles on the doubled-angle circle (179 and 1 deg average to 0 deg),
    differentiable w.r.t. the image (and given angles). Achromatic images
    (:func:`~illuminv_torch.chromaticity.is_achromatic` with default tolerances), whose entropy carries no
    direction, get ``search.fallback_angle``; the result is always finite. No host sync besides the input
    checks. The ``search.prior`` (default: the sRGB prior, :data:`~illuminv_torch.angle.prior.DEFAULT_PRIOR`) is
    added to the curve of every stage (module docstring); ``AngleSearch(prior=None)`` searches the entropy alone
    (the paper; for linear or raw-sensor input, whose angle is the sensor's own).

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        angles: candidate angles in degrees, ``(A,)`` or ``(B, A)``; excludes ``center``.
        center: window centre in degrees, a float or ``(B,)``.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        search: how the curve is searched, an :class:`~illuminv_torch.angle.AngleSearch`.
        histogram: how the entropy is estimated, a :class:`~illuminv_torch.angle.Histogram`.

    Returns:
        An :class:`AngleEstimate` ``(angle, entropy, angles, achromatic, confidence)``; ``angle`` and
        ``entropy`` in the dtype of ``image``.

    Shape:
        - image: :math:`(B, 3, H, W)`
        - angle: :math:`(B,)`; entropy :math:`(B, A)`; angles :math:`(A,)` or :math:`(B, A)`

    Example:
        >>> x = torch.rand(2, 3, 32, 32)
        >>> invariant_angle(x).angle.shape
        torch.Size([2])
    """
    image = check_image(image)
    if angles is not None and center is not None:
        raise ValueError("give either angles or center (a window search), not both")
    check_chromaticity(chromaticity)
    prior = prior_for_chromaticity(search.prior, chromaticity)
    # no autocast inside: the histograms and projections keep the input's compute dtype (bf16 would move the angle)
    with torch.autocast(image.device.type, enabled=False):
        points = chroma_points(image, chromaticity, histogram, histogram.chroma_pool)
        chi = points.chi
        hist = histogram_from_points(points, histogram)
        if angles is not None:
            grid = check_angles(angles, chi.shape[0], chi)
            entropy = penalised(fine_entropy(points, hist, grid, histogram), grid, prior)
            found = _argmin(entropy, grid, None, search)
        elif center is not None:
            centers = center if isinstance(center, torch.Tensor) else torch.tensor(float(center))
            if centers.ndim > 1 or (centers.ndim == 1 and centers.shape[0] not in (1, chi.shape[0])):
                raise ValueError(f"center must be a float or a (B,) tensor, got shape {tuple(centers.shape)}")
            check_finite(centers, "center")
            centers = centers.to(device=chi.device, dtype=chi.dtype).reshape(-1).expand(chi.shape[0])
            found = window_search(points, hist, centers, search.window, search, histogram, prior)
        else:
            found = full_search(points, hist, search, histogram, prior, search.refine)[0]
        angle = with_fallback(found.angle, points.achromatic, search.fallback_angle)
        conf = confidence(found.entropy, found.angles, angle, points.achromatic).to(image.dtype)
    return AngleEstimate(
        angle.to(image.dtype), found.entropy.to(image.dtype), found.angles, points.achromatic, conf
    )
