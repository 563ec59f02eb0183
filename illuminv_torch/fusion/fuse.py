r"""Fusion of the reflectance and the shadow-free invariant, eq. 14."""

from __future__ import annotations

import math

import torch

from .._checks import check_fusion_inputs, check_weights

__all__ = ["fuse", "standardize"]

_STD_FLOOR = 1e-2


def standardize(x: torch.Tensor, weight: float | torch.Tensor = 1.0) -> torch.Tensor:
    r"""Per-image standardisation :math:`\hat x = w\,(x - \bar x) / \sqrt{\mathrm{var}(x) + 0.01^2}`.

    Args:
        x: input, :math:`(B, C, H, W)`.
        weight: :math:`w`, a float or a 0-d tensor (may require grad).

    Returns:
        The standardised tensor, same shape as ``x``.

    Example:
        >>> y = standardize(torch.randn(2, 1, 8, 8) * 3 + 5)
        >>> torch.allclose(y.mean(dim=(1, 2, 3)), torch.zeros(2), atol=1e-6)
        True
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
    *,
    out: torch.Tensor | None = None,
) -> torch.Tensor:
    r"""Fuse :math:`\nu` and :math:`I'` with the brightness mask :math:`M` (eq. 14): :math:`I'' = a (1 - M) + b M`.

    :math:`a = w_\nu \hat\nu`, :math:`b = w_{I'} \hat I'`, :math:`\hat x` = :func:`standardize` (the paper is silent
    on the scales of :math:`\nu` and :math:`I'`).

    Args:
        nu: reflectance :math:`\nu`, :math:`(B, 1, H, W)`.
        shadow_free: shadow-free invariant :math:`I'`, :math:`(B, 1, H, W)`.
        mask: :math:`M` in :math:`[0, 1]`, :math:`(B, 1, H, W)`.
        weights: :math:`(w_\nu, w_{I'})`, floats or a ``(2,)`` tensor.
        normalize: standardise :math:`\nu` and :math:`I'` per image; ``False``: :math:`\hat x = x` (literal eq. 14).
        achromatic: optional ``(B,)`` bool; where true the output is :math:`a` alone.
        out: optional :math:`(B, 1, H, W)` tensor that receives :math:`I''` (no autograd graph only).

    Returns:
        :math:`I''`, :math:`(B, 1, H, W)`.

    Example:
        >>> nu, sf, m = torch.randn(2, 1, 8, 8), torch.randn(2, 1, 8, 8), torch.rand(2, 1, 8, 8)
        >>> fuse(nu, sf, m).shape
        torch.Size([2, 1, 8, 8])
    """
    nu, shadow_free, mask = check_fusion_inputs(nu, shadow_free, mask)
    weights = check_weights(weights)
    w_nu, w_sf = weights.to(nu.dtype).unbind() if isinstance(weights, torch.Tensor) else map(float, weights)
    if normalize:
        a, b = standardize(nu, w_nu), standardize(shadow_free, w_sf)
    else:
        a, b = nu * w_nu, shadow_free * w_sf
    if achromatic is not None:
        mask = mask * (~achromatic.to(torch.bool)).to(mask.dtype).view(-1, 1, 1, 1)  # weight 0: a alone
    if torch.is_grad_enabled() and any(t.requires_grad for t in (a, b, mask)):
        return torch.lerp(a, b, mask)
    if out is not None:
        return torch.lerp(a, b, mask, out=out)
    return a.lerp_(b, mask)  # no graph: a is our own buffer, reuse it (no new allocation)
