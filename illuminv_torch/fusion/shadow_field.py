r"""Shadow compensation from the illuminant coordinate of the log-chromaticity (the layer's default; not in the
paper).

The shadow-free invariant :math:`I'` (eq. 13) projects the log-chromaticity :math:`\chi'` orthogonally to the
illumination direction :math:`e`; the coordinate it discards, :math:`L = \chi' \cdot e` (the projection at
:math:`\theta - 90°`), is the one a shadow moves. Inside one material (one value of :math:`I'`), a cast shadow
changes the log intensity :math:`f` by :math:`\Delta f` and :math:`L` by :math:`\Delta L = c\, \Delta f` with one
:math:`c` for the whole image (the sun and sky spectra; eq. 10), whereas the achromatic texture, shading and
albedo of the surface change :math:`f` alone. So, per image, on copies of :math:`f, I', L` blurred by
:math:`\sigma` (a fraction of the shorter side, :data:`DEFAULT_FIELD_SIGMA`), with the pixels grouped into
:data:`DEFAULT_FIELD_BINS` quantile bins :math:`k` of :math:`I'` (materials of one shadow-free chroma) and the
within-bin covariances pooled over the bins,

.. math::
    a = \frac{\sum_k \mathrm{cov}_k(f, L)}{\sum_k \mathrm{var}_k(f)}, \qquad
    \beta = \frac{\sum_k \mathrm{cov}_k(f, L)}{\sum_k \mathrm{var}_k(L)}, \qquad R^2 = a\, \beta,

:math:`a` the change of :math:`L` per unit of :math:`f` within a material, :math:`R^2` the share of the
within-material variation of :math:`f` that :math:`L` explains, and :math:`\beta` the change of :math:`f` per unit
of :math:`L` (the least-squares prediction of :math:`f` from :math:`L`). The **evidence** that the image holds
cast shadows is

.. math:: g = \big[(a - a_0)/(a_1 - a_0)\big]_0^1 \, \big[(R^2 - r_0)/(r_1 - r_0)\big]_0^1

(:data:`EVIDENCE_SLOPE` :math:`= (a_0, a_1)`, :data:`EVIDENCE_R2` :math:`= (r_0, r_1)`): brightness that
varies with the illuminant's colour, in the sense of a shadow (the darker side bluer, :math:`a > 0`), and
explaining much of the within-material variation. The **illumination field** is the brightness that the
shadowed pixels lack,

.. math:: u = \min\big(0,\ \beta\, (L - L_{\mathrm{lit}}(I'))\big),

with :math:`L_{\mathrm{lit}}(I')` the :data:`DEFAULT_LIT_QUANTILE` quantile of :math:`L` in each bin (the sunlit
end of the material), interpolated linearly in :math:`I'` between the bins' median :math:`I'` (no contours at bin
borders), and the compensated log image is :math:`\tilde f = f - t\, g\, u`, with :math:`t` the per-image trust
in :math:`I'` (0 for achromatic images: :math:`\tilde f = f`). The layer's :math:`\nu` is then the Wiener
reflectance of :math:`\tilde f`, and the trust fusion mixes in :math:`I'` only with that evidence (:math:`t g`).

Why :math:`\beta` and not :math:`1/a`: after the blur, the within-material variance of :math:`f` still holds the
surfaces' achromatic albedo (it dilutes :math:`a`), while :math:`L` varies little but for the light; on the
labelled shadow photos of ``tests/data/shadow_pairs.json`` :math:`1/\beta` gave :math:`c` = 0.82 / 0.35 / 0.41 /
0.36 against 0.85 / 0.35 / 0.46 / 0.35 measured between the labelled lit and shadowed patches (``27``, ``28``,
``70-5``, ``88``), :math:`a` gave 0.53 / 0.25 / 0.33 / 0.33 (an over-correction by up to 1.6x).

What it does not do: the field is smooth (:math:`\sigma`), so a shadow's plateau is removed but its sharp outline
stays in :math:`\nu` as a thin edge; a dark material that is bluer than the other materials of its
:math:`I'` bin is brightened where the evidence is on. Images without the evidence (overcast, urban, night
frames: all 130 TILDE frames and 196 of the 200 Gardens Point day_right frames, ``docs/shadow_evidence.py``) are
left exactly as they are.

Where the paper is silent (it has no shadow compensation; its eq. 14 fuses :math:`\nu` and :math:`I'` directly),
the constants were chosen on the 6 labelled shadow photos other than the demo's ``27`` and ``88``, with the
evidence of the Gardens Point and TILDE tuning frames beside them, and checked on the tuning splits
(``docs/results.md``, "Shadow compensation").

The statistics are computed on the image block-averaged by an integer :math:`s` to 32-63 pixels on its shorter side
(at least :math:`\lfloor \sigma / 3\,\mathrm{px} \rfloor`; the residual blur is then 0.5-0.7 px there, the blocks
themselves being most of the smoothing), so their cost does not grow with the image (an image whose grid has
under 16 pixels per bin, e.g. under about 12 x 12 pixels, gets no evidence), and :math:`u` is upsampled
bilinearly, only for the images whose evidence is above 0 (docs/performance.md, "Shadow compensation"). On a 64-px
grid the bands of the labelled photos differ by at most 0.03.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from .._checks import check_image, check_shadow_field_args, check_trust, compute_dtype
from .._color import to_grey
from ..chromaticity import DEFAULT_EPS, projection_weights
from ._resample import BilinearUp
from .mask import downsample_factor, gaussian_blur_gemm

__all__ = [
    "DEFAULT_FIELD_BINS",
    "DEFAULT_FIELD_SIGMA",
    "DEFAULT_LIT_QUANTILE",
    "EVIDENCE_R2",
    "EVIDENCE_SLOPE",
    "ShadowField",
    "compensate_shadows",
    "shadow_field",
]

#: :math:`\sigma` of the blur before the statistics, a fraction of the shorter image side (6.4 px at 320 px).
DEFAULT_FIELD_SIGMA: float = 0.02
#: the number of quantile bins of :math:`I'` (groups of one shadow-free chroma).
DEFAULT_FIELD_BINS: int = 8
#: the quantile of :math:`L` within a bin taken as the material's sunlit value.
DEFAULT_LIT_QUANTILE: float = 0.8
#: :math:`(a_0, a_1)`: the evidence ramps from 0 to 1 as :math:`a` goes from 0.15 to 0.25.
EVIDENCE_SLOPE: tuple[float, float] = (0.15, 0.25)
#: :math:`(r_0, r_1)`: the evidence ramps from 0 to 1 as :math:`R^2` goes from 0.4 to 0.6.
EVIDENCE_R2: tuple[float, float] = (0.4, 0.6)

_EXPOSED = (2.0 / 255.0, 253.0 / 255.0)  # blocks with a channel outside are left out (black, clipped)
_VAR_FLOOR = 1e-8  # (log units)^2: a flat image has no within-bin variance
_GRID = 32  # the statistics run on the image area-averaged to about this many pixels on its shorter side
_MIN_PER_BIN = 16  # grid pixels per bin below which the regression means nothing: no evidence (tiny images)


class ShadowField(NamedTuple):
    """The result of :func:`shadow_field` (all in the compute dtype of the image)."""

    field: torch.Tensor
    """:math:`u \\le 0`, the brightness in log units that the shadowed pixels lack, :math:`(B, 1, H, W)`."""
    evidence: torch.Tensor
    """:math:`g \\in [0, 1]`, the evidence that the image holds cast shadows, :math:`(B,)`."""
    slope: torch.Tensor
    """:math:`a`, the change of :math:`L` per unit of :math:`f` within a material, :math:`(B,)`."""
    r2: torch.Tensor
    """:math:`R^2 = a \\beta`, :math:`(B,)`."""


def _area_down(x: torch.Tensor, s: int) -> torch.Tensor:
    """The mean of every ``s x s`` block of ``x`` ``(B, C, H, W)``, the last ``H mod s`` rows and ``W mod s``
    columns left out: one read of ``x`` (the rows of a block are summed in place of a strided copy)."""
    b, c, h, w = x.shape
    hs, ws = h // s, w // s
    rows = x[:, :, : hs * s].reshape(b * c, hs, s, w).sum(dim=2)  # a sum, not a mean: no upcast copy
    return rows[..., : ws * s].reshape(b, c, hs, ws, s).sum(dim=-1) / (s * s)


def _ramp(x: torch.Tensor, bounds: tuple[float, float]) -> torch.Tensor:
    return ((x - bounds[0]) / (bounds[1] - bounds[0])).clamp(0.0, 1.0)


def _bin_sums(values: torch.Tensor, index: torch.Tensor, bins: int) -> torch.Tensor:
    """Per image and bin, the sum of ``values`` ``(B, N)`` over the pixels of each bin ``index`` ``(B, N)``."""
    return values.new_zeros(values.shape[0], bins).scatter_add(1, index, values)


def _lit_reference(
    light: torch.Tensor, index: torch.Tensor, weight: torch.Tensor, counts: torch.Tensor, q: float
) -> torch.Tensor:
    """Per image and bin, the ``q`` quantile of ``light`` over the bin's exposed pixels ``(B, bins)``, given their
    ``counts`` ``(B, bins)`` (linear interpolation between order statistics; a bin without pixels gets the largest
    of the others)."""
    bins = counts.shape[1]
    n = light.shape[1]
    span = (light.amax(1, keepdim=True) - light.amin(1, keepdim=True)).detach() + 1.0
    left_out = weight <= 0  # sorted past every bin
    key = (index + bins * left_out).to(light.dtype) * span + (light - light.amin(1, keepdim=True)).detach()
    order = torch.argsort(key, dim=1)
    ordered = light.gather(1, order)
    start = torch.cumsum(counts, 1) - counts
    pos = start + q * (counts - 1.0).clamp_min(0.0)
    lo = pos.floor().clamp(0, n - 1)
    hi = (lo + 1.0).minimum((start + counts - 1.0).clamp_min(0.0)).clamp(0, n - 1)
    frac = (pos - lo).clamp(0.0, 1.0)
    ref = ordered.gather(1, lo.long()) * (1.0 - frac) + ordered.gather(1, hi.long()) * frac
    filled = counts > 0
    fallback = torch.where(filled, ref, torch.full_like(ref, -torch.inf)).amax(1, keepdim=True)
    return torch.where(filled, ref, torch.where(torch.isfinite(fallback), fallback, torch.zeros_like(fallback)))


def _bucket(x: torch.Tensor, edges: torch.Tensor) -> torch.Tensor:
    """Per row, the number of ``edges`` ``(B, K)`` below each value of ``x`` ``(B, N)``: ``torch.searchsorted``
    for a few edges, as a comparison count (no gradient; exportable to ONNX, which has no searchsorted)."""
    return (x.detach().unsqueeze(-1) > edges.detach().unsqueeze(1)).sum(-1)


def _interpolate(x: torch.Tensor, knots: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    """The piecewise-linear function through ``(knots, values)`` ``(B, K)``, knots ascending, at ``x`` ``(B, N)``
    (constant beyond the end knots)."""
    k = knots.shape[1]
    right = _bucket(x, knots).clamp(1, k - 1)
    left = right - 1
    x0, x1 = knots.gather(1, left), knots.gather(1, right)
    y0, y1 = values.gather(1, left), values.gather(1, right)
    t = ((x - x0) / (x1 - x0).clamp_min(1e-12)).clamp(0.0, 1.0)
    return y0 + t * (y1 - y0)


def shadow_field(
    image: torch.Tensor,
    angle: torch.Tensor,
    chromaticity: str = "band_ratio",
    sigma: float = DEFAULT_FIELD_SIGMA,
    bins: int = DEFAULT_FIELD_BINS,
    eps: float = 1.0 / 255.0,
) -> ShadowField:
    r"""The illumination field :math:`u` and the shadow evidence :math:`g` of each image (module docstring).

    Args:
        image: RGB :math:`(B, 3, H, W)` in :math:`[0, 1]`.
        angle: the invariant angle :math:`\theta` of each image in degrees, :math:`(B,)` (:math:`I'` at
            :math:`\theta`, :math:`L` at :math:`\theta - 90°`).
        chromaticity: ``"band_ratio"`` (eq. 11, default) or ``"geometric_mean"``.
        sigma: the blur :math:`\sigma` as a fraction of the shorter side (default :data:`DEFAULT_FIELD_SIGMA`).
        bins: the number of quantile bins of :math:`I'`, at least 2 (default :data:`DEFAULT_FIELD_BINS`).
        eps: the offset of the log grey image :math:`f = \log(g + \epsilon)` (eq. 2; the layer's ``eps``).

    Returns:
        A :class:`ShadowField` ``(field, evidence, slope, r2)``.

    Shape:
        - image: :math:`(B, 3, H, W)`; angle: :math:`(B,)`.
        - field: :math:`(B, 1, H, W)`; evidence, slope, r2: :math:`(B,)`.

    Example:
        >>> x = torch.rand(2, 3, 32, 48)
        >>> result = shadow_field(x, torch.full((2,), 120.0))
        >>> result.field.shape, bool((result.field <= 0).all())
        (torch.Size([2, 1, 32, 48]), True)
    """
    image = check_image(image, "image", channels=(3,))
    check_shadow_field_args(angle, image.shape[0], sigma, bins, eps)
    small, evidence, slope, r2 = _small_field(
        image.to(compute_dtype(image.dtype)), angle, chromaticity, sigma, bins, eps
    )
    return ShadowField(_upsample(small, image.shape[-2:]), evidence, slope, r2)


def _upsample(small: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """The small field at the image's size, bilinearly (the grid covers the image but the at most ``s - 1`` far
    rows and columns that :func:`_area_down` leaves out, a stretch of under ``s / H``)."""
    return BilinearUp.apply(small, tuple(size), False) if tuple(size) != small.shape[-2:] else small


def _small_field(
    x: torch.Tensor, angle: torch.Tensor, chromaticity: str, sigma: float, bins: int, eps: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(u on the small grid, g, a, R^2)`` of an RGB batch in the compute dtype (the module docstring)."""
    b, _, h, w = x.shape
    sigma_px = max(sigma * min(h, w), 0.5)
    s = max(downsample_factor(sigma_px), min(h, w) // _GRID)
    small = _area_down(x, s) if s > 1 else x
    angle = angle.to(x.dtype)
    logs = torch.log(small.clamp_min(DEFAULT_EPS))
    weights = torch.stack(
        [projection_weights(angle, chromaticity), projection_weights(angle - 90.0, chromaticity)], 1
    )
    maps = torch.cat([torch.log(to_grey(small) + eps), torch.einsum("bkc,bchw->bkhw", weights, logs)], 1)
    hs, ws = maps.shape[-2:]
    sigma_small = math.sqrt(max(sigma_px**2 - (s * s - 1) / 12.0, 0.25)) / s  # the area average is a box of s
    maps = gaussian_blur_gemm(maps, sigma_small).reshape(b, 3, hs * ws)
    f, sf, light = maps.unbind(1)
    exposed = (small.amin(1) > _EXPOSED[0]) & (small.amax(1) < _EXPOSED[1])
    weight = exposed.reshape(b, hs * ws).to(f.dtype)
    # the quantiles of I' at j / (2 bins): odd j the bins' medians (the knots of L_lit), even j their edges
    levels = torch.arange(1, 2 * bins, dtype=f.dtype, device=f.device) / (2 * bins)
    quantiles = torch.quantile(sf, levels, dim=1).t()
    index = _bucket(sf, quantiles[:, 1::2]).clamp(0, bins - 1)
    counts = _bin_sums(weight, index, bins)
    centred = [
        v - (_bin_sums(v * weight, index, bins) / counts.clamp_min(1.0)).gather(1, index) for v in (f, light)
    ]
    df, dl = centred[0] * weight, centred[1] * weight
    cov = (df * dl).sum(1)
    var_f, var_l = (df * df).sum(1).clamp_min(_VAR_FLOOR), (dl * dl).sum(1).clamp_min(_VAR_FLOOR)
    slope, beta = cov / var_f, cov / var_l
    r2 = slope * beta
    evidence = _ramp(slope, EVIDENCE_SLOPE) * _ramp(r2, EVIDENCE_R2)
    if hs * ws < _MIN_PER_BIN * bins:  # a few pixels per bin fit any slope: no evidence from a tiny image
        evidence = torch.zeros_like(evidence)
    ref = _lit_reference(light, index, weight, counts, DEFAULT_LIT_QUANTILE)
    lit = _interpolate(sf, quantiles[:, 0::2], ref)
    field = (beta.clamp_min(0.0)[:, None] * (light - lit)).clamp(max=0.0).reshape(b, 1, hs, ws)
    return field, evidence, slope, r2


def compensate_shadows(
    f: torch.Tensor,
    image: torch.Tensor,
    angle: torch.Tensor,
    trust: torch.Tensor | None = None,
    chromaticity: str = "band_ratio",
    eps: float = 1.0 / 255.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    r""":math:`\tilde f = f - t\, g\, u`: the log image with the plateaus of its cast shadows lifted (module doc).

    Args:
        f: the log grey image of ``image`` (eq. 2), :math:`(B, 1, H, W)`.
        image: RGB :math:`(B, 3, H, W)` in :math:`[0, 1]`.
        angle: the invariant angle of each image in degrees, :math:`(B,)`.
        trust: per-image :math:`t \in [0, 1]`, :math:`(B,)`; ``None``: 1. Images with :math:`t = 0` are returned
            as they are and nothing is computed for them.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        eps: the offset of :math:`f` (the layer's ``eps``).

    Returns:
        ``(f_tilde, evidence)``: :math:`\tilde f` :math:`(B, 1, H, W)` and :math:`t g` :math:`(B,)` (0 where
        :math:`t = 0`).

    Shape:
        - f: :math:`(B, 1, H, W)`; image: :math:`(B, 3, H, W)`; angle, trust: :math:`(B,)`.

    Example:
        >>> x = torch.rand(2, 3, 32, 48)
        >>> f = torch.log(x.mean(1, keepdim=True) + 1 / 255)
        >>> f2, g = compensate_shadows(f, x, torch.full((2,), 120.0), torch.zeros(2))
        >>> torch.equal(f2, f), g.tolist()
        (True, [0.0, 0.0])
    """
    f = check_image(f, "f", channels=(1,), value_range=None)
    image = check_image(image, "image", channels=(3,))
    if f.shape[0] != image.shape[0] or f.shape[-2:] != image.shape[-2:]:
        raise ValueError(
            f"f and image must be of one batch and size, got {tuple(f.shape)} and {tuple(image.shape)}"
        )
    b = f.shape[0]
    check_shadow_field_args(angle, b, DEFAULT_FIELD_SIGMA, DEFAULT_FIELD_BINS, eps)
    if trust is not None:
        check_trust(trust, b)
    x = image.to(compute_dtype(image.dtype))
    if torch.compiler.is_compiling():  # torch.compile / torch.export: every image, no data-dependent shapes
        small, evidence, _, _ = _small_field(x, angle, chromaticity, DEFAULT_FIELD_SIGMA, DEFAULT_FIELD_BINS, eps)
        gain = evidence.to(f.dtype) * (1.0 if trust is None else trust.to(f.dtype))
        return f - _upsample(small, f.shape[-2:]).to(f.dtype) * gain.view(-1, 1, 1, 1), gain
    # eager: nothing is computed for the images with t = 0 and nothing upsampled for those with t g = 0
    rows = torch.arange(b, device=f.device) if trust is None else torch.nonzero(trust > 0).flatten()
    if rows.numel() == 0:
        return f, f.new_zeros(b)
    whole = rows.numel() == b
    parts = (x, angle) if whole else (x[rows], angle[rows])
    small, evidence, _, _ = _small_field(*parts, chromaticity, DEFAULT_FIELD_SIGMA, DEFAULT_FIELD_BINS, eps)
    gain = evidence.to(f.dtype)
    if trust is not None:
        gain = gain * trust[rows].to(f.dtype)
    gains = f.new_zeros(b).index_add(0, rows, gain)
    on = torch.nonzero(gain > 0).flatten()  # a host sync on CUDA
    if on.numel() == 0:
        return f, gains
    correction = _upsample(small[on], f.shape[-2:]).to(f.dtype) * gain[on].view(-1, 1, 1, 1)
    return f.index_add(0, rows[on], -correction), gains
