r"""Gradient-domain shadow removal from the log image (Finlayson, Hordley, Lu & Drew, PAMI 2006).

An edge of the log intensity :math:`f` that is absent from the shadow-free invariant :math:`I'` (eq. 13) is an
illumination edge: a shadow boundary changes the brightness but, at the invariant angle, not :math:`I'`. The
classic method (Finlayson et al., "On the removal of shadows from images", PAMI 28(1), 2006, Sec. 5) zeroes
the gradients of the log image at such edges and reintegrates (a Poisson equation). Here, per pixel,

.. math::
    s = \mathrm{dilate}\Big(\underbrace{\sigma_{\mathrm{logistic}}\big(4 (|\nabla f_\sigma| / \overline{|\nabla
    f_\sigma|} - a)\big)}_{\text{a strong edge of } f} \cdot \underbrace{\big[1 - |\nabla I'_\sigma| /
    (\rho\, |\nabla f_\sigma|)\big]_0^1}_{\text{absent from } I'}\Big),
    \qquad \tilde f = f - R\big(t\, s\, \nabla f\big),

with :math:`f_\sigma, I'_\sigma` Gaussian-smoothed copies (:math:`\sigma` a fraction of the shorter side),
:math:`R` the least-squares reintegration of :func:`~illuminv_torch.fusion.poisson.reintegrate` (DCT
Poisson solve, zero mean, so :math:`\tilde f` keeps the mean of :math:`f`), ``dilate`` a max filter of radius
:math:`\lceil 4\sigma/3 \rceil` (penumbrae are wider than the detected ridge) and :math:`t \in [0, 1]` the
per-image trust in :math:`I'`. The layer's :math:`\nu` is then the Wiener reflectance of :math:`\tilde f`.

Where this deviates from Finlayson et al. and why:

* Soft, differentiable weights instead of thresholded Canny edge maps and a binary morphological closing, so
  the layer stays differentiable (the max filter has a subgradient).
* The strength test is relative to the image's mean gradient (:math:`a`, scale-free in contrast and
  resolution), but the "absent from :math:`I'`" test compares the two gradients in their common unit (both are
  natural-log ratios) with :math:`\rho`, not each map to its own mean: an :math:`I'` that is mostly chromatic
  noise (a dark or nearly grey image) then has strong gradients everywhere and removes nothing, rather than
  having its noise normalised down to look like "no edge".
* The trust :math:`t` gates it per image: an achromatic image or an untrusted angle (:math:`t = 0`) gives
  :math:`\tilde f = f` exactly, and so does a wrong angle in practice (its :math:`I'` keeps the shadow edges).

The constants were chosen on 6 of the 8 labelled shadow photos of ``tests/data/shadow_pairs.json`` (all but
``27.png`` and ``88.png``, the demo's) and checked on the tuning splits of the place-recognition and matching
tables (``docs/results.md``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .._checks import check_image
from .mask import _blur_small
from .poisson import _reintegrate, forward_differences

__all__ = [
    "DEFAULT_EDGE_RATIO",
    "DEFAULT_EDGE_SIGMA",
    "DEFAULT_EDGE_THRESHOLD",
    "remove_shadow_edges",
    "shadow_edge_weight",
]

#: :math:`\sigma` of the smoothing before the gradients, as a fraction of the shorter image side (1.5 px at 256 px).
DEFAULT_EDGE_SIGMA: float = 0.006
#: :math:`a`: an edge of :math:`f` counts as strong above this multiple of the image's mean gradient magnitude.
DEFAULT_EDGE_THRESHOLD: float = 2.5
#: :math:`\rho`: an edge is absent from :math:`I'` in proportion to how far :math:`|\nabla I'|` falls below
#: :math:`\rho |\nabla f|`.
DEFAULT_EDGE_RATIO: float = 1.0

_GRADIENT_FLOOR = 1e-4  # log units per pixel: the mean gradient of a (nearly) flat image


def _magnitude(u: torch.Tensor, sigma_px: float) -> torch.Tensor:
    gx, gy = forward_differences(_blur_small(u, sigma_px, 1))
    return torch.sqrt(gx.square() + gy.square() + _GRADIENT_FLOOR**2)


def _edge_weight(f: torch.Tensor, shadow_free: torch.Tensor, sigma: float, threshold: float, ratio: float) -> torch.Tensor:
    """:func:`shadow_edge_weight` without the checks."""
    sigma_px = sigma * min(f.shape[-2:])
    grad_f, grad_sf = _magnitude(f, sigma_px), _magnitude(shadow_free, sigma_px)
    strong = torch.sigmoid(4.0 * (grad_f / grad_f.mean(dim=(-2, -1), keepdim=True) - threshold))
    absent = torch.clamp(1.0 - grad_sf / (ratio * grad_f), 0.0, 1.0)
    radius = max(1, math.ceil(4.0 * sigma_px / 3.0))
    return F.max_pool2d(strong * absent, 2 * radius + 1, stride=1, padding=radius)


def _check_inputs(
    f: torch.Tensor, shadow_free: torch.Tensor, sigma: float, threshold: float, ratio: float
) -> tuple[torch.Tensor, torch.Tensor]:
    f = check_image(f, "f", channels=(1,), min_size=(2, 2), value_range=None)
    shadow_free = check_image(shadow_free, "shadow_free", channels=(1,), value_range=None)
    if f.shape != shadow_free.shape:
        raise ValueError(f"f and shadow_free must have the same shape, got {tuple(f.shape)} and {tuple(shadow_free.shape)}")
    for name, value in (("sigma", sigma), ("threshold", threshold), ("ratio", ratio)):
        if not (isinstance(value, (int, float)) and 0 < value < float("inf")):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return f, shadow_free


def shadow_edge_weight(
    f: torch.Tensor,
    shadow_free: torch.Tensor,
    sigma: float = DEFAULT_EDGE_SIGMA,
    threshold: float = DEFAULT_EDGE_THRESHOLD,
    ratio: float = DEFAULT_EDGE_RATIO,
) -> torch.Tensor:
    r"""The shadow-edge weight :math:`s \in [0, 1]`: strong edges of :math:`f` that :math:`I'` lacks (module doc).

    Args:
        f: log grey image, :math:`(B, 1, H, W)`, at least 2 x 2.
        shadow_free: the shadow-free invariant :math:`I'` of the same image, :math:`(B, 1, H, W)`.
        sigma: smoothing :math:`\sigma` as a fraction of the shorter side (default :data:`DEFAULT_EDGE_SIGMA`).
        threshold: :math:`a` (default :data:`DEFAULT_EDGE_THRESHOLD`).
        ratio: :math:`\rho` (default :data:`DEFAULT_EDGE_RATIO`).

    Returns:
        :math:`s`, :math:`(B, 1, H, W)`, 1 on shadow edges, 0 on material edges and flat regions.

    Example:
        >>> f, sf = torch.randn(1, 1, 16, 16), torch.randn(1, 1, 16, 16)
        >>> shadow_edge_weight(f, sf).shape
        torch.Size([1, 1, 16, 16])
    """
    f, shadow_free = _check_inputs(f, shadow_free, sigma, threshold, ratio)
    return _edge_weight(f, shadow_free, sigma, threshold, ratio)


def remove_shadow_edges(
    f: torch.Tensor,
    shadow_free: torch.Tensor,
    trust: torch.Tensor | None = None,
    sigma: float = DEFAULT_EDGE_SIGMA,
    threshold: float = DEFAULT_EDGE_THRESHOLD,
    ratio: float = DEFAULT_EDGE_RATIO,
) -> torch.Tensor:
    r""":math:`\tilde f = f - R(t\, s\, \nabla f)`: the log image with its shadow edges reintegrated away.

    Args:
        f: log grey image, :math:`(B, 1, H, W)`, at least 2 x 2.
        shadow_free: :math:`I'` of the same image, :math:`(B, 1, H, W)`.
        trust: per-image :math:`t \in [0, 1]`, :math:`(B,)`; ``None``: 1 for every image. 0 returns :math:`f`.
        sigma: smoothing :math:`\sigma` as a fraction of the shorter side.
        threshold: :math:`a`, see :func:`shadow_edge_weight`.
        ratio: :math:`\rho`, see :func:`shadow_edge_weight`.

    Returns:
        :math:`\tilde f`, :math:`(B, 1, H, W)`, with the mean of :math:`f` per image.

    Example:
        >>> f, sf = torch.randn(2, 1, 16, 16), torch.randn(2, 1, 16, 16)
        >>> torch.equal(remove_shadow_edges(f, sf, torch.zeros(2)), f)
        True
    """
    f, shadow_free = _check_inputs(f, shadow_free, sigma, threshold, ratio)
    if trust is not None:
        if not isinstance(trust, torch.Tensor) or trust.shape != (f.shape[0],):
            raise ValueError(f"trust must be a ({f.shape[0]},) tensor, got {getattr(trust, 'shape', trust)!r}")
        if not bool(((trust >= 0) & (trust <= 1)).all()):
            raise ValueError("trust must lie in [0, 1]")
    return _remove_shadow_edges(f, shadow_free, trust, sigma, threshold, ratio)


def _remove_shadow_edges(
    f: torch.Tensor,
    shadow_free: torch.Tensor,
    trust: torch.Tensor | None,
    sigma: float = DEFAULT_EDGE_SIGMA,
    threshold: float = DEFAULT_EDGE_THRESHOLD,
    ratio: float = DEFAULT_EDGE_RATIO,
) -> torch.Tensor:
    """:func:`remove_shadow_edges` without the checks. Speed: images with :math:`t = 0` are skipped (returned
    as they are), so a night or grey batch costs nothing; only the trusted images are solved."""
    if min(f.shape[-2:]) < 2:
        return f
    if trust is None:
        index = None
    else:
        index = torch.nonzero(trust > 0).flatten()
        if index.numel() == 0:
            return f
        if index.numel() == f.shape[0]:
            index = None
    fs, sfs = (f, shadow_free) if index is None else (f[index], shadow_free[index])
    weight = _edge_weight(fs, sfs, sigma, threshold, ratio)
    if trust is not None:
        weight = weight * (trust if index is None else trust[index]).to(f.dtype).view(-1, 1, 1, 1)
    gx, gy = forward_differences(fs)
    correction = _reintegrate(weight * gx, weight * gy)
    if index is None:
        return f - correction
    return f.index_add(0, index, -correction)
