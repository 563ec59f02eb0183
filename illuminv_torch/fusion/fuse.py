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

from .._checks import check_fusion_inputs, check_weights

__all__ = ["fuse", "standardize"]

_STD_FLOOR = 1e-2


def standardize(x: torch.Tensor, weight: float | torch.Tensor = 1.0) -> torch.Tensor:
    r"""``weight`` times the per-image standardised ``x``: zero mean, unit standard deviation, std floor 0.01.

    :math:`\hat x = w\,(x - \bar x) / \sqrt{\mathrm{var}(x) + 0.01^2}` over each image, with the population
    variance computed from the centred copy (two passes: no :math:`E[x^2] - E[x]^2` cancellation for the large
    offset of :math:`I'`). Without an autograd graph the centred copy is scaled in place (no second buffer).

    Args:
        x: input, :math:`(B, C, H, W)`.
        weight: a float or a 0-d tensor multiplying the result (a fusion weight, may require grad).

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
    r"""Fuse :math:`\nu` and :math:`I'` with the brightness mask :math:`M` (eq. 14).

    :math:`I'' = a (1 - M) + b M` with :math:`a = w_\nu \hat\nu`, :math:`b = w_{I'} \hat I'`, evaluated as
    ``torch.lerp(a, b, M)`` (the same formula in one pass).

    Args:
        nu: reflectance :math:`\nu`, shape :math:`(B, 1, H, W)`.
        shadow_free: shadow-free invariant :math:`I'`, shape :math:`(B, 1, H, W)`.
        mask: :math:`M` in :math:`[0, 1]`, shape :math:`(B, 1, H, W)`.
        weights: :math:`(w_\nu, w_{I'})` multiplying the two terms, a pair of floats or a ``(2,)`` tensor.
        normalize: standardise :math:`\nu` and :math:`I'` per image before mixing (default, see module doc);
            ``False`` mixes them as given (the paper's literal eq. 14).
        achromatic: optional ``(B,)`` bool; where true the output is the (standardised) :math:`w_\nu \nu`.
        out: optional :math:`(B, 1, H, W)` tensor that receives :math:`I''` (no autograd graph only; the layer
            writes each chunk into its output this way).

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
