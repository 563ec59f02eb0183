r"""Trust-weighted fusion of :math:`\nu` and :math:`I'` in log units (the layer's default, not the paper's)."""

from __future__ import annotations

import torch

from .. import compiled
from .._checks import check_fusion_inputs, check_trust, check_weights
from .fuse import standardize

__all__ = ["DEFAULT_SHADOW_FREE_WEIGHT", "trust_fuse"]

#: :math:`w_{I'}` of the default fusion, chosen on the tuning splits with the default angle search
#: (``docs/results.md``, "The fusion and the shadow band").
DEFAULT_SHADOW_FREE_WEIGHT: float = 0.25


def trust_fuse(
    nu: torch.Tensor,
    shadow_free: torch.Tensor,
    mask: torch.Tensor,
    trust: torch.Tensor | None = None,
    weights: tuple[float, float] | torch.Tensor = (1.0, DEFAULT_SHADOW_FREE_WEIGHT),
    *,
    out: torch.Tensor | None = None,
) -> torch.Tensor:
    r"""Fuse :math:`\nu` and :math:`I'` in log units, :math:`I'` weighted by its trust and the brightness:

    .. math:: I'' = \mathrm{std}\!\left(w_\nu\,\nu + w_{I'}\, t\, M \odot (I' - \overline{I'})\right)

    with :math:`\overline{I'}` the image mean and :math:`\mathrm{std}` the :func:`~illuminv_torch.fusion.standardize`
    of the sum (both terms are natural-log ratios, so only the sum is standardised).

    Args:
        nu: reflectance :math:`\nu`, :math:`(B, 1, H, W)`.
        shadow_free: shadow-free invariant :math:`I'`, :math:`(B, 1, H, W)`.
        mask: brightness mask :math:`M` in :math:`[0, 1]`, :math:`(B, 1, H, W)`.
        trust: per-image trust :math:`t` in :math:`[0, 1]`, :math:`(B,)`; ``None``: :math:`t = 1`.
        weights: :math:`(w_\nu, w_{I'})`, floats or a ``(2,)`` tensor.
        out: optional :math:`(B, 1, H, W)` tensor that receives :math:`I''` (no autograd graph only).

    Returns:
        :math:`I''`, :math:`(B, 1, H, W)`.

    Example:
        >>> nu, sf, m = torch.randn(2, 1, 8, 8), torch.randn(2, 1, 8, 8), torch.rand(2, 1, 8, 8)
        >>> trust_fuse(nu, sf, m, torch.tensor([1.0, 0.0])).shape
        torch.Size([2, 1, 8, 8])
    """
    nu, shadow_free, mask = check_fusion_inputs(nu, shadow_free, mask)
    weights = check_weights(weights)
    if trust is not None:
        check_trust(trust, nu.shape[0])
    w_nu, w_sf = weights.to(nu.dtype).unbind() if isinstance(weights, torch.Tensor) else map(float, weights)
    coef = w_sf if trust is None else trust.to(nu.dtype) * w_sf  # per image: t w_I'
    planes = (nu, shadow_free, mask)
    tensors = [t for t in (coef, w_nu) if isinstance(t, torch.Tensor)]
    # contiguous planes of one dtype: the layout of the fused field whose mean and norm the kernel leaves to torch
    one_layout = len({t.dtype for t in planes}) == 1 and all(t.is_contiguous() for t in planes)
    if one_layout and compiled.usable(*planes, *tensors):
        from ..compiled import fusion as compiled_fusion  # lazy: numba is imported only when used

        fused = compiled_fusion.trust_fuse(nu, shadow_free, mask, w_nu, coef)
    else:
        gain = mask * coef if trust is None else mask * coef.view(-1, 1, 1, 1)
        detail = shadow_free - shadow_free.mean(dim=(-3, -2, -1), keepdim=True)
        fused = standardize(torch.addcmul(nu * w_nu, gain, detail))
    if out is not None and not fused.requires_grad:
        return out.copy_(fused)
    return fused
