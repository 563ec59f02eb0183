r"""Fusion of the reflectance and the shadow-free invariant, eq. 14.

.. math::
    I''(x, y) = \nu(x, y)\,(1 - M(x, y)) + I'(x, y)\,M(x, y).

The paper is silent on the scales of :math:`\nu` (a log reflectance, zero mean by construction, spread about
0.1-1) and :math:`I'` (a projected log-chromaticity with an arbitrary offset set by the surfaces and the
camera). Mixed as they are, the offset of :math:`I'` would dominate wherever :math:`M` is large and the fused
image would mostly show the mask. So each is standardised per image first (zero mean, unit standard deviation
over the image, :math:`\sigma` floored at 0.01 so that a flat image gives about 0 with gradients bounded by 100
— a smaller floor lets the gradient of a nearly flat image reach 1e6, past float16's range), which makes
the two terms commensurate and the result independent of the arbitrary offset of :math:`I'`. Optional weights
:math:`w_\nu, w_{I'}` scale the two terms (learnable in :class:`~illuminv_torch.IlluminationInvariant`).

Achromatic images (no chromaticity, e.g. R = G = B night frames) have no :math:`I'` to fuse: for them the
output is the standardised :math:`\nu` alone, never a mix with a meaningless zero :math:`I'`.
"""

from __future__ import annotations

import math

import torch

from .._checks import check_image

__all__ = ["fuse", "standardize"]

_STD_FLOOR = 1e-2


def standardize(x: torch.Tensor) -> torch.Tensor:
    """Per-image zero mean and unit standard deviation of a :math:`(B, 1, H, W)` tensor (std floor 0.01)."""
    return _standardized(x, 1.0)


def _standardized(x: torch.Tensor, weight: float | torch.Tensor) -> torch.Tensor:
    """``weight * standardize(x)`` in three passes: the mean, the centred copy, its norm; then one scaling.

    Speed: ``torch.var_mean`` runs a serial Welford reduction on the CPU (~8 ms for (8, 1, 480, 640), against
    ~0.2 ms for a sum or a norm); the two-pass form keeps its accuracy (no ``E[x^2] - E[x]^2`` cancellation for
    the offset of :math:`I'`) and reuses the centred copy as the output buffer when there is no graph.
    """
    n = math.prod(x.shape[1:])
    centred = x - x.mean(dim=(-3, -2, -1), keepdim=True)
    var = torch.linalg.vector_norm(centred, dim=(-3, -2, -1), keepdim=True).square() / n
    scale = torch.rsqrt(var + _STD_FLOOR**2) * weight
    if torch.is_grad_enabled() and (centred.requires_grad or scale.requires_grad):
        return centred * scale
    return centred.mul_(scale)


def fuse(
    nu: torch.Tensor,
    shadow_free: torch.Tensor,
    mask: torch.Tensor,
    weights: tuple[float, float] | torch.Tensor = (1.0, 1.0),
    normalize: bool = True,
    achromatic: torch.Tensor | None = None,
) -> torch.Tensor:
    r"""Fuse :math:`\nu` and :math:`I'` with the brightness mask :math:`M` (eq. 14).

    Args:
        nu: reflectance :math:`\nu`, shape :math:`(B, 1, H, W)`.
        shadow_free: shadow-free invariant :math:`I'`, shape :math:`(B, 1, H, W)`.
        mask: :math:`M` in :math:`[0, 1]`, shape :math:`(B, 1, H, W)`.
        weights: :math:`(w_\nu, w_{I'})` multiplying the two terms, a pair of floats or a ``(2,)`` tensor.
        normalize: standardise :math:`\nu` and :math:`I'` per image before mixing (default, see module doc);
            ``False`` mixes them as given (the paper's literal eq. 14).
        achromatic: optional ``(B,)`` bool; where true the output is the (standardised) :math:`w_\nu \nu`.

    Returns:
        :math:`I''`, shape :math:`(B, 1, H, W)`.

    Shape:
        - nu, shadow_free, mask: :math:`(B, 1, H, W)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> nu, sf, m = torch.randn(2, 1, 8, 8), torch.randn(2, 1, 8, 8), torch.rand(2, 1, 8, 8)
        >>> fuse(nu, sf, m).shape
        torch.Size([2, 1, 8, 8])
    """
    nu, shadow_free, mask, weights = _check_fusion_inputs(nu, shadow_free, mask, weights)
    return _fuse(nu, shadow_free, mask, weights, normalize, achromatic)


def _check_fusion_inputs(
    nu: torch.Tensor,
    shadow_free: torch.Tensor,
    mask: torch.Tensor,
    weights: tuple[float, float] | torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, tuple[float, float] | torch.Tensor]:
    """The checks of :func:`fuse` and :func:`~illuminv_torch.fusion.trust_fuse`; returns the checked inputs (the
    mask clamped within the resampling tolerance) and the weights (a tensor or a tuple, so an iterable is read
    once)."""
    nu = check_image(nu, "nu", channels=(1,), value_range=None)
    shadow_free = check_image(shadow_free, "shadow_free", channels=(1,), value_range=None)
    mask = check_image(mask, "mask", channels=(1,))
    if not (nu.shape == shadow_free.shape == mask.shape):
        raise ValueError(
            f"nu, shadow_free and mask must have the same shape, got {tuple(nu.shape)}, "
            f"{tuple(shadow_free.shape)}, {tuple(mask.shape)}"
        )
    if not isinstance(weights, torch.Tensor):
        weights = tuple(weights)
    shape = tuple(weights.shape) if isinstance(weights, torch.Tensor) else (len(weights),)
    if shape != (2,):
        raise ValueError(f"weights must be two numbers (w_nu, w_shadow_free), got shape {shape}")
    return nu, shadow_free, mask, weights


def _fuse(
    nu: torch.Tensor,
    shadow_free: torch.Tensor,
    mask: torch.Tensor,
    weights: tuple[float, float] | torch.Tensor,
    normalize: bool,
    achromatic: torch.Tensor | None = None,
    out: torch.Tensor | None = None,
) -> torch.Tensor:
    """:func:`fuse` without the checks; ``out`` (no autograd graph only): write :math:`I''` there."""
    if isinstance(weights, torch.Tensor):
        w_nu, w_sf = weights.to(nu.dtype).unbind()
    else:
        w_nu, w_sf = (float(v) for v in weights)  # floats: no tensor, no host-device copy
    # Speed: I'' = lerp(a, b, M) with a = w_nu nu_hat, b = w_sf I'_hat: 2 x 3 passes and one lerp with the mask
    # as weight, instead of ~16 passes.
    if normalize:
        a, b = _standardized(nu, w_nu), _standardized(shadow_free, w_sf)
    else:
        a, b = nu * w_nu, shadow_free * w_sf
    if achromatic is not None:
        mask = mask * (~achromatic.to(torch.bool)).to(mask.dtype).view(-1, 1, 1, 1)  # weight 0: a alone
    if torch.is_grad_enabled() and any(t.requires_grad for t in (a, b, mask)):
        return torch.lerp(a, b, mask)
    if out is not None:
        return torch.lerp(a, b, mask, out=out)
    return a.lerp_(b, mask)  # no graph: a is our own buffer, reuse it (no new allocation)
