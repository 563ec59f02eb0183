r"""Shadow compensation from the illuminant coordinate of the log-chromaticity (not in the paper).

:math:`L` projects the log-chromaticity at :math:`\theta - 90°` (:math:`I'`, eq. 13, at :math:`\theta`). In one
material a cast shadow changes the log intensity :math:`f` by :math:`\Delta f` and :math:`L` by :math:`c\,\Delta f`
(eq. 10); texture, shading and albedo change :math:`f` alone. On :math:`f, I', L` blurred by :math:`\sigma`, with
the exposed pixels in quantile bins :math:`k` of :math:`I'` and pooled within-bin (co)variances,

.. math::
    a = \frac{\sum_k \mathrm{cov}_k(f, L)}{\sum_k \mathrm{var}_k(f)}, \qquad
    \beta = \frac{\sum_k \mathrm{cov}_k(f, L)}{\sum_k \mathrm{var}_k(L)}, \qquad R^2 = a\, \beta .

The shadow **evidence** :math:`g` and the illumination **field** :math:`u` are

.. math::
    g = \big[\tfrac{a - a_0}{a_1 - a_0}\big]_0^1 \big[\tfrac{R^2 - r_0}{r_1 - r_0}\big]_0^1, \qquad
    u = \min\big(0,\ \beta\, (L - L_{\mathrm{lit}}(I'))\big),

with :math:`(a_0, a_1)` = :data:`EVIDENCE_SLOPE`, :math:`(r_0, r_1)` = :data:`EVIDENCE_R2` and
:math:`L_{\mathrm{lit}}` the :data:`DEFAULT_LIT_QUANTILE` quantile of :math:`L` per bin (an empty bin takes the
largest of the others), linear in :math:`I'` between the bins' medians. The statistics run on the image
block-averaged to 32-63 pixels on its shorter side; a grid with under 16 pixels per bin gets :math:`g = 0`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from .. import compiled
from .._cache import tensor_cache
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

#: :math:`\sigma` of the blur before the statistics, a fraction of the shorter image side.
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
_MIN_PER_BIN = 16  # grid pixels per bin below which the regression means nothing: no evidence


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


def shadow_field(
    image: torch.Tensor,
    angle: torch.Tensor,
    chromaticity: str = "band_ratio",
    sigma: float = DEFAULT_FIELD_SIGMA,
    bins: int = DEFAULT_FIELD_BINS,
    eps: float = 1.0 / 255.0,
) -> ShadowField:
    r"""The illumination field :math:`u` and the shadow evidence :math:`g` of each image (see the module doc).

    Args:
        image: RGB :math:`(B, 3, H, W)` in :math:`[0, 1]`.
        angle: the invariant angle :math:`\theta` of each image in degrees, :math:`(B,)`.
        chromaticity: ``"band_ratio"`` (eq. 11, default) or ``"geometric_mean"``.
        sigma: the blur :math:`\sigma` as a fraction of the shorter side (default :data:`DEFAULT_FIELD_SIGMA`).
        bins: the number of quantile bins of :math:`I'`, at least 2 (default :data:`DEFAULT_FIELD_BINS`).
        eps: the offset of the log grey image :math:`f = \log(\mathrm{grey} + \epsilon)` (eq. 2).

    Returns:
        A :class:`ShadowField` ``(field, evidence, slope, r2)``.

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


def compensate_shadows(
    f: torch.Tensor,
    image: torch.Tensor,
    angle: torch.Tensor,
    trust: torch.Tensor | None = None,
    chromaticity: str = "band_ratio",
    eps: float = 1.0 / 255.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    r""":math:`\tilde f = f - t\, g\, u`: the log image with the plateaus of its cast shadows lifted, :math:`t` the
    per-image trust in :math:`I'`.

    Args:
        f: the log grey image of ``image`` (eq. 2), :math:`(B, 1, H, W)`.
        image: RGB :math:`(B, 3, H, W)` in :math:`[0, 1]`.
        angle: the invariant angle of each image in degrees, :math:`(B,)`.
        trust: per-image :math:`t \in [0, 1]`, :math:`(B,)`; ``None``: 1.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        eps: the offset of :math:`f`.

    Returns:
        ``(f_tilde, evidence)``: :math:`\tilde f` :math:`(B, 1, H, W)` and :math:`t g` :math:`(B,)`.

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
    check_shadow_field_args(angle, f.shape[0], DEFAULT_FIELD_SIGMA, DEFAULT_FIELD_BINS, eps)
    if trust is not None:
        check_trust(trust, f.shape[0])
    eager = not torch.compiler.is_compiling()  # the skips below are data-dependent (host syncs on CUDA)
    if trust is not None and eager and not bool(trust.any()):
        return f, f.new_zeros(f.shape[0])
    x = image.to(compute_dtype(image.dtype))
    small, evidence, _, _ = _small_field(x, angle, chromaticity, DEFAULT_FIELD_SIGMA, DEFAULT_FIELD_BINS, eps)
    gain = evidence.to(f.dtype) if trust is None else evidence.to(f.dtype) * trust.to(f.dtype)
    if not eager:  # torch.compile / torch.export: every image, no data-dependent shapes
        return f - _upsample(small, f.shape[-2:]).to(f.dtype) * gain.view(-1, 1, 1, 1), gain
    return _lift_shadows(f, small, gain), gain


def _lift_shadows(f: torch.Tensor, small: torch.Tensor, gain: torch.Tensor) -> torch.Tensor:
    """``f - gain u``, the small field ``u`` upsampled to the size of ``f``, for the images with ``gain > 0``."""
    on = torch.nonzero(gain > 0).flatten()  # only the images with t g > 0 are upsampled
    if on.numel() == 0:
        return f
    if f.dtype == small.dtype and compiled.usable(f, small, gain):
        from ..compiled import fusion as compiled_fusion  # lazy: numba is imported only when used

        return compiled_fusion.subtract_field(f, small, gain, on)
    correction = _upsample(small[on], f.shape[-2:]).to(f.dtype) * gain[on].view(-1, 1, 1, 1)
    return f.index_add(0, on, -correction)


def _upsample(small: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """The small field bilinearly upsampled to ``size``."""
    return BilinearUp.apply(small, tuple(size), False) if tuple(size) != small.shape[-2:] else small


@tensor_cache(maxsize=16)
def _quantile_ranks(
    n: int, bins: int, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(below, above, weight)`` of the quantiles at ``j / (2 bins)`` of ``n`` values, as :func:`torch.quantile`."""
    ranks = torch.arange(1, 2 * bins, dtype=dtype, device=device) / (2 * bins) * (n - 1)
    below = ranks.long()
    return below, ranks.ceil().long(), ranks - below


def _small_field(
    x: torch.Tensor, angle: torch.Tensor, chromaticity: str, sigma: float, bins: int, eps: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(u on the small grid, g, a, R^2)`` of an RGB batch in the compute dtype."""
    b, _, h, w = x.shape
    sigma_px = max(sigma * min(h, w), 0.5)
    s = max(downsample_factor(sigma_px), min(h, w) // _GRID)
    hs, ws, n = h // s, w // s, (h // s) * (w // s)
    small = x
    if s > 1:  # the mean of each s x s block (the far H mod s rows and W mod s columns left out)
        rows = x[:, :, : hs * s].reshape(b * 3, hs, s, w).sum(dim=2)
        small = rows[..., : ws * s].reshape(b, 3, hs, ws, s).sum(dim=-1) / (s * s)
    # f, I' (the projection at theta) and L (at theta - 90), blurred (the block average is a box of s)
    angle = angle.to(x.dtype)
    weights = projection_weights(torch.stack([angle, angle - 90.0], 1), chromaticity)
    logs = torch.log(small.clamp_min(DEFAULT_EPS))
    projected = torch.bmm(weights, logs.reshape(b, 3, n)).view(b, 2, hs, ws)
    maps = torch.cat([torch.log(to_grey(small) + eps), projected], 1)
    sigma_small = math.sqrt(max(sigma_px**2 - (s * s - 1) / 12.0, 0.25)) / s
    maps = gaussian_blur_gemm(maps, sigma_small).view(b, 3, n)
    f, sf, light = maps.unbind(1)
    lo, hi = torch.aminmax(small, dim=1)
    exposed = ((lo > _EXPOSED[0]) & (hi < _EXPOSED[1])).view(b, n)
    weight = exposed.to(f.dtype)
    # the quantiles of I' at j / (2 bins): odd j the bins' medians (the knots of L_lit), even j their edges
    below, above, between = _quantile_ranks(n, bins, f.dtype, f.device)
    ordered = sf.sort(dim=1).values
    quantiles = torch.lerp(ordered.index_select(1, below), ordered.index_select(1, above), between)
    knots = quantiles[:, 0::2]
    # per pixel the number of quantiles below it (they ascend): half of it, rounded down, is its bin (the edges
    # below it), rounded up its segment of the interpolation between the knots (the knots below it)
    below_pixel = (sf.unsqueeze(-1) > quantiles.unsqueeze(1)).sum(-1)
    index = below_pixel // 2
    # the pooled within-bin (co)variances of f and L over the exposed pixels
    zeros = weight.new_zeros(b, bins)
    counts = zeros.scatter_add(1, index, weight)
    per_bin = counts.clamp_min(1.0)
    mean_f = (zeros.scatter_add(1, index, f * weight) / per_bin).gather(1, index)
    mean_l = (zeros.scatter_add(1, index, light * weight) / per_bin).gather(1, index)
    d_f, d_l = (f - mean_f) * weight, (light - mean_l) * weight
    cov = (d_f * d_l).sum(1)
    var_f, var_l = (d_f * d_f).sum(1).clamp_min(_VAR_FLOOR), (d_l * d_l).sum(1).clamp_min(_VAR_FLOOR)
    slope, beta = cov / var_f, cov / var_l
    r2 = slope * beta
    a0, a1 = EVIDENCE_SLOPE
    r0, r1 = EVIDENCE_R2
    evidence = ((slope - a0) / (a1 - a0)).clamp(0.0, 1.0) * ((r2 - r0) / (r1 - r0)).clamp(0.0, 1.0)
    if n < _MIN_PER_BIN * bins:  # a few pixels per bin fit any slope: no evidence from a tiny image
        evidence = torch.zeros_like(evidence)
    # L_lit of each bin: its DEFAULT_LIT_QUANTILE quantile of L, from one sort by (bin, L), the left-out last
    with torch.no_grad():
        least, most = torch.aminmax(light, dim=1, keepdim=True)
        span = most - least + 1.0
        key = torch.where(exposed, index, index + bins).to(light.dtype) * span + (light - least)
    ordered = light.gather(1, key.argsort(dim=1))
    end = counts.cumsum(1)
    start = end - counts
    pos = start + DEFAULT_LIT_QUANTILE * (counts - 1.0)
    first = pos.floor().clamp_min(0.0)
    second = torch.minimum(first + 1.0, end - 1.0).clamp_min(0.0)
    frac = pos - first
    ref = ordered.gather(1, first.long()) * (1.0 - frac) + ordered.gather(1, second.long()) * frac
    empty = counts == 0
    fallback = ref.masked_fill(empty, -torch.inf).amax(1, keepdim=True).nan_to_num(neginf=0.0)
    ref = torch.where(empty, fallback, ref)
    # L_lit(I'): piecewise linear through (knots, ref), constant beyond the end knots
    right = ((below_pixel + 1) // 2).clamp(1, bins - 1)
    left = right - 1
    x0, x1 = knots.gather(1, left), knots.gather(1, right)
    y0, y1 = ref.gather(1, left), ref.gather(1, right)
    t = ((sf - x0) / (x1 - x0).clamp_min(1e-12)).clamp(0.0, 1.0)
    lit = y0 + t * (y1 - y0)
    field = (beta.clamp_min(0.0).unsqueeze(1) * (light - lit)).clamp(max=0.0).view(b, 1, hs, ws)
    return field, evidence, slope, r2
