r"""Gradient-domain shadow removal from the log image (Finlayson, Hordley, Lu & Drew, PAMI 2006).

An edge of the log intensity :math:`f` that is absent from the shadow-free invariant :math:`I'` (eq. 13) is an
illumination edge: a shadow boundary changes the brightness but, at the invariant angle, not :math:`I'`. The
classic method (Finlayson et al., "On the removal of shadows from images", PAMI 28(1), 2006, Sec. 5) zeroes
the gradients of the log image at such edges and reintegrates (a Poisson equation). Here, per pixel, with
:math:`L` the log-chromaticity projected on the illuminant direction (the angle :math:`\theta - 90°`, the
coordinate that :math:`I'` discards) and all gradients taken on Gaussian-smoothed copies,

.. math::
    s = \mathrm{dilate}\Big(\underbrace{\sigma_{\mathrm{logistic}}\big(4 (|\nabla f| / \overline{|\nabla f|}
    - a)\big)}_{\text{a strong edge of } f} \cdot
    \underbrace{\big[c / \kappa\big]_0^1 \big[2 - c / c_{\max}\big]_0^1}_{\text{the dark side is bluer}}
    \cdot \underbrace{\Big[1 - \frac{|\nabla I'|}{\rho\, |\nabla L|}\Big]_0^1}_{\text{chroma moves along the light}}
    \Big), \qquad \tilde f = f - R\big(t\, s\, \nabla f\big),

with :math:`c = \nabla L \cdot \nabla f / |\nabla f|^2` the change of :math:`L` per unit change of :math:`f`,
:math:`c_{\max} = 1.5`, :math:`R` the least-squares reintegration of
:func:`~illuminv_torch.fusion.poisson.reintegrate` (DCT Poisson solve, zero mean, so :math:`\tilde f` keeps the mean of :math:`f`), ``dilate`` a max filter of radius
:math:`\lceil 4\sigma/3 \rceil` (penumbrae are wider than the detected ridge) and :math:`t \in [0, 1]` the
per-image trust in :math:`I'`. The layer's :math:`\nu` is then the Wiener reflectance of :math:`\tilde f`.

Why the middle factor: a shadow's side is lit by the sky alone, bluer (hotter) than the sun, so with Wien's
model (eq. 10) :math:`L` falls together with :math:`f` into the shadow (:math:`\nabla L \cdot \nabla f > 0`;
:math:`\Delta L / \Delta f` = 0.7-1.05 in the rendered narrow-band scene of the tests, 6000 K sun and 12000 K
sky). Edges
between grey materials (:math:`\nabla L \approx 0`) and half of all chromatic material edges (the other sign)
are kept; an edge whose :math:`L` changes much more than its :math:`f` (:math:`c > 2 c_{\max}`) is a chromatic
edge of nearly constant brightness, not a shadow, and is kept too. Without this factor -- only "strong in
:math:`f`, weak in :math:`I'`", the test of Finlayson et al. -- 14-33 % of the pixels of urban day frames were
marked, and the tuning tables collapsed (``docs/results.md``).

Where this deviates from Finlayson et al. and why:

* Soft, differentiable weights instead of thresholded Canny edge maps and a binary morphological closing, so
  the layer stays differentiable (the max filter has a subgradient).
* The two chromatic tests above instead of "weak in :math:`I'`" alone (see above).
* The strength test is relative to the image's mean gradient (:math:`a`, scale-free in contrast and
  resolution); the chromatic tests compare gradients in their common unit (all are natural-log ratios), so
  a noisy :math:`I'` (dark or nearly grey image) has strong gradients everywhere and removes nothing.
* The trust :math:`t` gates it per image: an achromatic image or an untrusted angle (:math:`t = 0`) gives
  :math:`\tilde f = f` exactly.

The constants were chosen on 6 of the 8 labelled shadow photos of ``tests/data/shadow_pairs.json`` (all but
``27.png`` and ``88.png``, the demo's) at 120 deg, with the fraction of marked pixels of Gardens Point and TILDE
day frames beside them, and checked on the tuning splits of the place-recognition and matching tables
(``docs/results.md``).
"""

from __future__ import annotations

import math

import torch

from .._checks import check_shadow_edge_inputs, check_trust
from .mask import gaussian_blur_gemm
from .poisson import forward_differences, reintegrate

__all__ = [
    "DEFAULT_EDGE_LIGHT",
    "DEFAULT_EDGE_RATIO",
    "DEFAULT_EDGE_SIGMA",
    "DEFAULT_EDGE_THRESHOLD",
    "remove_shadow_edges",
    "shadow_edge_weight",
]

#: :math:`\sigma` of the smoothing before the gradients, as a fraction of the shorter image side (2.6 px at 256 px).
DEFAULT_EDGE_SIGMA: float = 0.01
#: :math:`a`: an edge of :math:`f` counts as strong above this multiple of the image's mean gradient magnitude.
DEFAULT_EDGE_THRESHOLD: float = 2.5
#: :math:`\rho`: the chroma change must lie along the light: :math:`|\nabla I'|` below :math:`\rho |\nabla L|`.
DEFAULT_EDGE_RATIO: float = 0.5
#: :math:`\kappa`: the change of :math:`L` along :math:`\nabla f` counts fully from :math:`\kappa |\nabla f|` on.
DEFAULT_EDGE_LIGHT: float = 0.3

#: a shadow darkens: beyond this change of :math:`L` per unit of :math:`f` (1.5-2x the Wien values of the module
#: doc) the weight falls, to 0 at twice it, so a chromatic edge of nearly constant brightness is no shadow edge
_LIGHT_MAX = 1.5
_GRADIENT_FLOOR = 1e-4  # log units per pixel: the mean gradient of a (nearly) flat image


def _dilate(x: torch.Tensor, radius: int) -> torch.Tensor:
    """Max filter of a ``(2 radius + 1)`` square (borders: the window is clipped), ``F.max_pool2d(x, 2 radius + 1,
    1, radius)``, separable, by ``4 radius`` shifted maxima (fast path, tested equal; see docs/performance.md,
    Fusion and chromaticity)."""
    for dim in (-1, -2):
        out = x
        n = x.shape[dim]
        for k in range(1, min(radius, n - 1) + 1):
            lo, hi = x.narrow(dim, 0, n - k), x.narrow(dim, k, n - k)
            out = torch.cat([torch.maximum(out.narrow(dim, 0, n - k), hi), out.narrow(dim, n - k, k)], dim)
            out = torch.cat([out.narrow(dim, 0, k), torch.maximum(out.narrow(dim, k, n - k), lo)], dim)
        x = out
    return x


def shadow_edge_weight(
    f: torch.Tensor,
    shadow_free: torch.Tensor,
    light: torch.Tensor,
    sigma: float = DEFAULT_EDGE_SIGMA,
    threshold: float = DEFAULT_EDGE_THRESHOLD,
    ratio: float = DEFAULT_EDGE_RATIO,
    along: float = DEFAULT_EDGE_LIGHT,
) -> torch.Tensor:
    r"""The shadow-edge weight :math:`s \in [0, 1]` of the module docstring.

    Args:
        f: log grey image, :math:`(B, 1, H, W)`, at least 2 x 2.
        shadow_free: the shadow-free invariant :math:`I'` of the same image at the angle :math:`\theta`,
            ``shadow_free(image, theta)``.
        light: :math:`L`, the log-chromaticity projected on the illuminant direction,
            ``shadow_free(image, theta - 90)``.
        sigma: smoothing :math:`\sigma` as a fraction of the shorter side (default :data:`DEFAULT_EDGE_SIGMA`).
        threshold: :math:`a` (default :data:`DEFAULT_EDGE_THRESHOLD`).
        ratio: :math:`\rho` (default :data:`DEFAULT_EDGE_RATIO`).
        along: :math:`\kappa` (default :data:`DEFAULT_EDGE_LIGHT`).

    Returns:
        :math:`s`, :math:`(B, 1, H, W)`: 1 on shadow edges, 0 on material edges and flat regions.

    Shape:
        - f, shadow_free, light: :math:`(B, 1, H, W)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> f, sf, light = torch.randn(1, 1, 16, 16), torch.randn(1, 1, 16, 16), torch.randn(1, 1, 16, 16)
        >>> shadow_edge_weight(f, sf, light).shape
        torch.Size([1, 1, 16, 16])
    """
    values = {"sigma": sigma, "threshold": threshold, "ratio": ratio, "along": along}
    f, shadow_free, light = check_shadow_edge_inputs(f, shadow_free, light, values)
    sigma_px = max(sigma * min(f.shape[-2:]), 0.5)
    (fx, ix, lx), (fy, iy, ly) = (
        g.unbind(1) for g in forward_differences(gaussian_blur_gemm(torch.cat([f, shadow_free, light], dim=1), sigma_px))
    )
    floor = _GRADIENT_FLOOR**2
    f2 = fx.square() + fy.square() + floor
    grad_f = torch.sqrt(f2)
    strong = torch.sigmoid(4.0 * (grad_f / grad_f.mean(dim=(-2, -1), keepdim=True) - threshold))
    light_per_f = (lx * fx + ly * fy) / f2  # the change of L per unit change of f along grad f
    bluer = torch.clamp(light_per_f / along, 0.0, 1.0) * torch.clamp(2.0 - light_per_f / _LIGHT_MAX, 0.0, 1.0)
    grad_light = torch.sqrt(lx.square() + ly.square() + floor)
    aligned = torch.clamp(1.0 - torch.sqrt(ix.square() + iy.square() + floor) / (ratio * grad_light), 0.0, 1.0)
    radius = max(1, math.ceil(4.0 * sigma_px / 3.0))
    return _dilate((strong * bluer * aligned).unsqueeze(1), radius)


def remove_shadow_edges(
    f: torch.Tensor,
    shadow_free: torch.Tensor,
    light: torch.Tensor,
    trust: torch.Tensor | None = None,
    sigma: float = DEFAULT_EDGE_SIGMA,
    threshold: float = DEFAULT_EDGE_THRESHOLD,
    ratio: float = DEFAULT_EDGE_RATIO,
    along: float = DEFAULT_EDGE_LIGHT,
) -> torch.Tensor:
    r""":math:`\tilde f = f - R(t\, s\, \nabla f)`: the log image with its shadow edges reintegrated away.

    Args:
        f: log grey image, :math:`(B, 1, H, W)`, at least 2 x 2.
        shadow_free: :math:`I'` of the same image at the angle :math:`\theta`.
        light: :math:`L` at :math:`\theta - 90` (see :func:`shadow_edge_weight`).
        trust: per-image :math:`t \in [0, 1]`, :math:`(B,)`; ``None``: 1 for every image. 0 returns :math:`f`.
        sigma: smoothing :math:`\sigma` as a fraction of the shorter side.
        threshold: :math:`a`, see :func:`shadow_edge_weight`.
        ratio: :math:`\rho`, see :func:`shadow_edge_weight`.
        along: :math:`\kappa`, see :func:`shadow_edge_weight`.

    Returns:
        :math:`\tilde f`, :math:`(B, 1, H, W)`, with the mean of :math:`f` per image.

    Shape:
        - f, shadow_free, light: :math:`(B, 1, H, W)`; trust: :math:`(B,)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> f, sf, light = torch.randn(2, 1, 16, 16), torch.randn(2, 1, 16, 16), torch.randn(2, 1, 16, 16)
        >>> torch.equal(remove_shadow_edges(f, sf, light, torch.zeros(2)), f)
        True
    """
    values = {"sigma": sigma, "threshold": threshold, "ratio": ratio, "along": along}
    f, shadow_free, light = check_shadow_edge_inputs(f, shadow_free, light, values)
    index = None  # the images with t > 0; those with t = 0 are returned as they are (nothing solved)
    if trust is not None:
        check_trust(trust, f.shape[0])
        index = torch.nonzero(trust > 0).flatten()
        if index.numel() == 0:
            return f
        if index.numel() == f.shape[0]:
            index = None
    parts = (f, shadow_free, light) if index is None else (f[index], shadow_free[index], light[index])
    weight = shadow_edge_weight(*parts, sigma, threshold, ratio, along)
    if trust is not None:
        weight = weight * (trust if index is None else trust[index]).to(f.dtype).view(-1, 1, 1, 1)
    gx, gy = forward_differences(parts[0])
    correction = reintegrate(weight * gx, weight * gy)
    if index is None:
        return f - correction
    return f.index_add(0, index, -correction)
