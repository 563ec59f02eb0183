"""Entropy-minimising search of the invariant angle (Shakeri & Zhang 2016, Sec. III-B; Finlayson et al. 2009).

Angles are in degrees in the convention of :mod:`illuminv_torch.chromaticity.projection`: ``theta`` is the
projection direction of eq. 13 that removes illumination; the search space is ``[0, 180)``.

Full sweep (no ``angles``, no ``center``): a coarse sweep of ``[0, 180)`` every ``coarse_step`` degrees
(default 2) on the 2-D histogram (``method="histogram"`` of :mod:`illuminv_torch.angle.entropy`), then a fine
sweep every ``step`` degrees (default 0.5) over ``+- refine`` degrees (default 4) around the coarse minimum with
``method="pixels"`` (the ``"finlayson"`` baseline stays on the histogram), and a parabolic fit through the
fine minimum and its two neighbours (a sub-step estimate, moved by at most half a step): 90 + 17 = 107 angles
instead of 360 for the same 0.5 deg grid. A window search (``center``) is the fine stage alone.

With a ``prior`` (:class:`~illuminv_torch.angle.prior.AnglePrior`, by default the sRGB prior
:data:`~illuminv_torch.angle.prior.DEFAULT_PRIOR`), every stage minimises the penalised curve
``H(theta) + prior.penalty(theta)`` instead of the entropy ``H``: the coarse sweep, the fine window, the parabola,
the soft argmin and the confidence. ``prior=None`` is the plain entropy search of the paper.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from .._checks import check_finite, check_image
from ..chromaticity.log_chromaticity import (
    DEFAULT_DARK,
    DEFAULT_EPS,
    DEFAULT_SATURATED,
)
from .entropy import (
    DEFAULT_BINS,
    DEFAULT_CHROMA_POOL,
    DEFAULT_ESTIMATOR,
    DEFAULT_FINE_BINS,
    DEFAULT_MAX_PIXELS,
    DEFAULT_SPAN,
    ChromaHistogram,
    _angle_grid,
    _check_histogram_args,
    _check_method,
    _chroma_points,
    _histogram,
    _pixel_entropy,
    _subsample,
    _sweep_entropy,
    entropy_from_histogram,
)
from .prior import DEFAULT_PRIOR, AnglePrior, penalised, prior_for_kind

__all__ = [
    "CONFIDENCE_EXCLUSION",
    "CONFIDENCE_SCALE",
    "DEFAULT_COARSE_STEP",
    "DEFAULT_FALLBACK_ANGLE",
    "DEFAULT_REFINE",
    "DEFAULT_STEP",
    "DEFAULT_TEMPERATURE",
    "DEFAULT_WINDOW",
    "TRUSTED_CONFIDENCE",
    "AngleEstimate",
    "full_sweep_size",
    "invariant_angle",
]

DEFAULT_STEP = 0.5
"""Resolution of the fine sweep and of windowed searches, degrees (refined further by a parabolic fit)."""
DEFAULT_COARSE_STEP = 2.0
"""Spacing of the coarse full sweep, degrees."""
DEFAULT_REFINE = 4.0
"""Half-width of the fine sweep of a full search around the coarse minimum, degrees (twice the coarse step)."""
DEFAULT_WINDOW = 3.0
"""Half-width of a windowed search around ``center``, degrees (13 angles at the default step)."""
DEFAULT_TEMPERATURE = 0.01
"""Temperature of the soft argmin, nats of entropy: ``softmax(-H / T)`` weights the candidate angles. Small
against the rise of the curve over a +- 4 deg window (0.4-0.9 nats on the synthetic scenes), so the weight sits
on the few angles next to the minimum while the result stays a smooth function of the image."""
CONFIDENCE_EXCLUSION = 10.0
"""Degrees: the rival of a minimum is the lowest entropy at least this far from it (on the half-circle)."""
CONFIDENCE_SCALE = 0.05
"""Nats: the entropy margin of the minimum over its rival at which the confidence reaches 1 (see
:class:`AngleEstimate`)."""
TRUSTED_CONFIDENCE = 0.5
"""The layer mixes ``I'`` into ``I''`` only for images whose :attr:`AngleEstimate.confidence` is at least this
(an entropy margin of half :data:`CONFIDENCE_SCALE`); below, it treats the image like an achromatic one
(``I''`` falls back to ``nu``)."""
DEFAULT_FALLBACK_ANGLE = 120.0
"""Angle returned for achromatic images, where no direction is better than another: close to the closed-form
angle of typical narrow-band cameras (122.4 deg for peaks 610/540/450 nm, band ratios)."""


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


def full_sweep_size(
    step: float = DEFAULT_STEP, coarse_step: float = DEFAULT_COARSE_STEP, refine: float = DEFAULT_REFINE
) -> int:
    """Number of angles one full sweep evaluates: ``180 / coarse_step`` coarse plus ``2 refine / step + 1`` fine
    (107 with the defaults).

    Args:
        step: fine resolution in degrees.
        coarse_step: coarse spacing in degrees.
        refine: half-width of the fine sweep in degrees.

    Returns:
        The number of angles whose entropy a full sweep computes.
    """
    cpu = torch.device("cpu")
    return (
        _coarse_grid(coarse_step, torch.float64, cpu).numel() + _offsets(refine, step, torch.float64, cpu).numel()
    )


def _coarse_grid(coarse_step: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    n = max(round(180.0 / coarse_step), 1)
    return torch.arange(n, dtype=dtype, device=device) * (180.0 / n)


def _offsets(window: float, step: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    n = math.floor(window / step + 1e-9)
    return torch.arange(-n, n + 1, dtype=dtype, device=device) * step


def _confidence(
    entropy: torch.Tensor, grid: torch.Tensor, angle: torch.Tensor, flat: torch.Tensor
) -> torch.Tensor:
    """``(B,)`` confidence of :class:`AngleEstimate` from a ``(B, A)`` curve on an ``(A,)``/``(B, A)`` grid."""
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
        return torch.where(flat, torch.zeros_like(conf), conf)


def _circular_soft_argmin(entropy: torch.Tensor, grid: torch.Tensor, temperature: float) -> torch.Tensor:
    """Soft argmin on the half-circle: angle of the softmax(-H/T)-weighted mean of ``(cos 2 theta, sin 2 theta)``."""
    w = torch.softmax(-entropy / temperature, dim=-1)
    two = torch.deg2rad(2.0 * grid)
    s = (w * torch.sin(two)).sum(dim=-1)
    c = (w * torch.cos(two)).sum(dim=-1)
    return torch.remainder(torch.rad2deg(torch.atan2(s, c)) / 2.0, 180.0)


def _hard_argmin(
    entropy: torch.Tensor, grid: torch.Tensor, step: float | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Grid argmin, refined by a parabola through its neighbours when the grid is uniform (``step`` given).

    Returns:
        ``(angle (B,), index (B,))``.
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


class _Search(NamedTuple):
    angle: torch.Tensor
    entropy: torch.Tensor
    angles: torch.Tensor
    index: torch.Tensor
    evaluated: int


class _Options(NamedTuple):
    """Search settings shared by :func:`invariant_angle` and the tracker."""

    step: float
    coarse_step: float
    refine: float
    soft: bool
    temperature: float
    estimator: str
    fine_bins: int
    chroma_pool: int = DEFAULT_CHROMA_POOL
    prior: AnglePrior | None = None


def _fine_entropy(
    chi: torch.Tensor, w: torch.Tensor, hist: ChromaHistogram, grid: torch.Tensor, opt: _Options
) -> torch.Tensor:
    """The fine-stage entropy ``(B, A)`` on ``grid`` (not penalised: see :func:`~.prior.penalised`)."""
    if opt.estimator == "fixed":
        return _pixel_entropy(chi, w, hist, grid, opt.fine_bins)
    return entropy_from_histogram(hist, grid, opt.estimator)


def _coarse_sweep(hist: ChromaHistogram, coarse_step: float, estimator: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``(grid (A,), entropy (B, A))`` of the coarse sweep (no gradient: it only picks the fine window; not
    penalised).

    The ``"fixed"`` estimator uses a cached sparse Radon operator for the shared grid (one sparse matrix
    product per batch).
    """
    coarse = _coarse_grid(coarse_step, hist.mass.dtype, hist.mass.device)
    with torch.no_grad():
        if estimator == "fixed":
            return coarse, _sweep_entropy(hist, coarse.numel())
        return coarse, entropy_from_histogram(hist, coarse, estimator)


def _window(
    chi: torch.Tensor, w: torch.Tensor, hist: ChromaHistogram, center: torch.Tensor, window: float, opt: _Options
) -> _Search:
    """Fine search every ``step`` degrees over ``center +- window`` (per image).

    The centre is snapped to the lattice of multiples of ``step`` (as are the default coarse angles), so every
    search samples the same angles and windowed and full searches agree where their windows overlap.
    """
    snapped = torch.round(center.detach().to(chi.dtype) / opt.step) * opt.step
    grid = snapped.unsqueeze(-1) + _offsets(window, opt.step, chi.dtype, chi.device)
    entropy = penalised(_fine_entropy(chi, w, hist, grid, opt), grid, opt.prior)
    angle, idx = _hard_argmin(entropy.detach(), grid.detach(), opt.step)
    if opt.soft:
        angle = _circular_soft_argmin(entropy, grid, opt.temperature)
    return _Search(angle, entropy, grid, idx, grid.shape[-1])


def _full(chi: torch.Tensor, w: torch.Tensor, hist: ChromaHistogram, opt: _Options) -> tuple[_Search, _Search]:
    """Coarse sweep on the histogram, then the fine window of ``+- opt.refine`` around its minimum.

    Returns:
        ``(result, fine)``: the result carries the coarse curve and the total count; ``fine`` the fine window.
    """
    coarse, coarse_h = _coarse_sweep(hist, opt.coarse_step, opt.estimator)
    coarse_h = penalised(coarse_h, coarse, opt.prior)
    start = coarse.gather(0, coarse_h.argmin(dim=-1))
    fine = _window(chi, w, hist, start, opt.refine, opt)
    return _Search(fine.angle, coarse_h, coarse, fine.index, coarse.numel() + fine.evaluated), fine


def _given(
    chi: torch.Tensor, w: torch.Tensor, hist: ChromaHistogram, angles: torch.Tensor, opt: _Options
) -> _Search:
    """Search the given angles as they are (no refinement: their spacing is unknown)."""
    grid = _angle_grid(angles, chi.shape[0], chi)
    entropy = penalised(_fine_entropy(chi, w, hist, grid, opt), grid, opt.prior)
    angle, idx = _hard_argmin(entropy.detach(), grid.detach(), None)
    if opt.soft:
        angle = _circular_soft_argmin(entropy, grid, opt.temperature)
    return _Search(angle, entropy, grid, idx, grid.shape[-1])


def _check_chroma_pool(chroma_pool: int) -> None:
    if isinstance(chroma_pool, bool) or not isinstance(chroma_pool, int) or chroma_pool not in (1, 2):
        raise ValueError(
            f"chroma_pool must be 1 (every pixel) or 2 (2 x 2 blocks, 4:2:0 chroma), got {chroma_pool!r}"
        )


def _check_prior(prior: AnglePrior | None) -> None:
    if prior is not None and not isinstance(prior, AnglePrior):
        raise TypeError(f"prior must be an AnglePrior or None, got {type(prior).__name__}")


def _check_search_args(step: float, coarse_step: float, refine: float, window: float, temperature: float) -> None:
    pairs = (("step", step), ("coarse_step", coarse_step), ("window", window), ("refine", refine))
    for name, value in (*pairs, ("temperature", temperature)):
        if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    if coarse_step > 90.0:
        raise ValueError(f"coarse_step must be <= 90 degrees, got {coarse_step}")
    if step > refine:
        raise ValueError(f"step ({step}) must not exceed refine ({refine})")


def invariant_angle(
    image: torch.Tensor,
    angles: torch.Tensor | None = None,
    window: float | None = None,
    center: float | torch.Tensor | None = None,
    soft: bool = False,
    temperature: float = DEFAULT_TEMPERATURE,
    step: float = DEFAULT_STEP,
    coarse_step: float = DEFAULT_COARSE_STEP,
    refine: float = DEFAULT_REFINE,
    estimator: str = DEFAULT_ESTIMATOR,
    kind: str = "band_ratio",
    bins: int = DEFAULT_BINS,
    span: float = DEFAULT_SPAN,
    fine_bins: int = DEFAULT_FINE_BINS,
    max_pixels: int | None = DEFAULT_MAX_PIXELS,
    fallback_angle: float = DEFAULT_FALLBACK_ANGLE,
    eps: float = DEFAULT_EPS,
    dark: float = DEFAULT_DARK,
    saturated: float = DEFAULT_SATURATED,
    chroma_pool: int = DEFAULT_CHROMA_POOL,
    prior: AnglePrior | None = DEFAULT_PRIOR,
) -> AngleEstimate:
    """The projection angle of eq. 13 that minimises the entropy of the shadow-free image, per image.

    Three modes: explicit ``angles`` (searched as given); a window ``center +- window`` every ``step``
    degrees (tracking, Sec. III-B: "only around the detected angle from the previous image"); or, by
    default, the full coarse-to-fine sweep of ``[0, 180)`` described in :mod:`illuminv_torch.angle.search`.
    The hard estimate is the grid minimum, refined by a parabola on uniform grids (window, full sweep).
    ``soft=True`` returns instead the soft argmin of the (fine) curve: the ``softmax(-H / temperature)``-
    weighted circular mean of the angles on the doubled-angle circle (179 and 1 deg average to 0 deg),
    differentiable w.r.t. the image (and given angles). Achromatic images
    (:func:`~illuminv_torch.chromaticity.is_achromatic` with default tolerances), whose entropy carries no
    direction, get ``fallback_angle``; the result is always finite. No host sync besides the input checks.
    The ``prior`` (default: the sRGB prior, :data:`~illuminv_torch.angle.prior.DEFAULT_PRIOR`) is added to the
    curve of every stage (module docstring); ``prior=None`` searches the entropy alone (the paper; for linear
    or raw-sensor input, whose angle is the sensor's own).

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        angles: candidate angles in degrees, ``(A,)`` or ``(B, A)``; excludes ``center``.
        window: half-width of the window around ``center`` in degrees (default :data:`DEFAULT_WINDOW` = 3);
            only with ``center``.
        center: window centre in degrees, a float or ``(B,)``.
        soft: return the differentiable soft argmin instead of the hard minimum.
        temperature: soft-argmin temperature in nats (default :data:`DEFAULT_TEMPERATURE`).
        step: fine / window resolution in degrees (default :data:`DEFAULT_STEP` = 0.5).
        coarse_step: coarse sweep spacing in degrees (default :data:`DEFAULT_COARSE_STEP` = 2).
        refine: half-width of the fine sweep in degrees (default :data:`DEFAULT_REFINE` = 4).
        estimator: ``"fixed"`` (default) or ``"finlayson"`` (see :mod:`illuminv_torch.angle.entropy`).
        kind: chromaticity, ``"band_ratio"`` (default) or ``"geometric_mean"``.
        bins: cells per axis of the 2-D histogram (default 128).
        span: histogram half-width in standard deviations (default 2).
        fine_bins: 1-D bins of the fine, per-pixel stage (default 512).
        max_pixels: subsample larger images (default 16384; ``None``: every pixel).
        fallback_angle: angle of achromatic images (default :data:`DEFAULT_FALLBACK_ANGLE` = 120).
        eps: floor before the logarithm.
        dark: chromaticity-mask dark threshold.
        saturated: chromaticity-mask saturation threshold.
        chroma_pool: 2 (default, :data:`~illuminv_torch.angle.entropy.DEFAULT_CHROMA_POOL`): search on the
            mean colours of 2 x 2 blocks (the chroma resolution of 4:2:0 JPEG); 1: on single pixels.
        prior: an :class:`~illuminv_torch.angle.prior.AnglePrior` whose penalty is added to the entropy
            (default :data:`~illuminv_torch.angle.prior.DEFAULT_PRIOR`, the sRGB angle), or ``None``.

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
    if window is not None and center is None:
        raise ValueError("window needs center: it is the half-width of the search around center")
    win = DEFAULT_WINDOW if window is None else window
    _check_search_args(step, coarse_step, max(refine, step) if center is not None else refine, win, temperature)
    if center is not None and step > win:
        raise ValueError(f"step ({step}) must not exceed window ({win})")
    _check_histogram_args(bins, span, kind, max_pixels, eps, dark, saturated)
    _check_method(estimator, "histogram", fine_bins)
    _check_chroma_pool(chroma_pool)
    _check_prior(prior)
    prior = prior_for_kind(prior, kind)
    opt = _Options(step, coarse_step, refine, bool(soft), temperature, estimator, fine_bins, chroma_pool, prior)
    # no autocast inside: the histograms and projections keep the input's compute dtype (bf16 would move the angle)
    with torch.autocast(image.device.type, enabled=False):
        x = _subsample(image, max_pixels, chroma_pool, dark, saturated)
        chi, w, flat = _chroma_points(x, kind, eps, dark, saturated)
        hist = _histogram(chi, w, bins, span)
        if angles is not None:
            found = _given(chi, w, hist, angles, opt)
        elif center is not None:
            centers = center if isinstance(center, torch.Tensor) else torch.tensor(float(center))
            if centers.ndim > 1 or (centers.ndim == 1 and centers.shape[0] not in (1, x.shape[0])):
                raise ValueError(f"center must be a float or a (B,) tensor, got shape {tuple(centers.shape)}")
            check_finite(centers, "center")
            centers = centers.to(device=x.device, dtype=x.dtype).reshape(-1).expand(x.shape[0])
            found = _window(chi, w, hist, centers, win, opt)
        else:
            found = _full(chi, w, hist, opt)[0]
        angle = _fallback(found.angle, flat, fallback_angle)
        confidence = _confidence(found.entropy, found.angles, angle, flat).to(image.dtype)
    return AngleEstimate(angle.to(image.dtype), found.entropy.to(image.dtype), found.angles, flat, confidence)


def _fallback(angle: torch.Tensor, flat: torch.Tensor, fallback_angle: float) -> torch.Tensor:
    """``fallback_angle`` (reduced to [0, 180)) where ``flat``; gradients flow only through the others."""
    return torch.where(flat, torch.full_like(angle, float(fallback_angle) % 180.0), angle)
