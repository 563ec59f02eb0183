r"""The layer's per-pixel front end in one pass: grey, :math:`f` (eq. 2) and :math:`I'` (eq. 13).

.. math::
    g = w^\top x, \qquad f = \log(g + \epsilon), \qquad I' = a^\top \log\max(x, \epsilon_\chi),

(:math:`w`: Rec. 601 weights; :math:`a`: :func:`~illuminv_torch.chromaticity.projection.projection_weights`),
equal to :func:`~illuminv_torch._color.to_grey`, :func:`~illuminv_torch.wiener.log_image` and
:func:`~illuminv_torch.chromaticity.shadow_free`. The backward writes the input gradient in place,

.. math::
    \partial L / \partial x_c = [x_c > \epsilon_\chi]\, a_c\, \bar I' / x_c + w_c\, \bigl(\bar g + \bar f / (g + \epsilon)\bigr).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .. import compiled
from .._color import grey_weights, to_grey

__all__ = ["image_logs"]


def image_logs(
    x: torch.Tensor, weights: torch.Tensor, eps: float, chroma_eps: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(grey, f, shadow_free)``, each ``(B, 1, H, W)``, of a checked RGB batch ``x`` in its compute dtype and
    ``(B, 3)`` projection ``weights``; ``eps`` inside the log of ``f``, ``chroma_eps`` the floor of the channels."""
    if compiled.usable(x, weights):
        from ..compiled import logs as compiled_logs

        return compiled_logs.image_logs(x, weights, eps, chroma_eps)
    return _ImageLogs.apply(x.contiguous(), weights.to(x.dtype), float(eps), float(chroma_eps))


class _ImageLogs(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, weights, eps, chroma_eps):  # type: ignore[override]
        b, c, h, w = x.shape
        grey = to_grey(x)
        f = torch.add(grey, eps).log_()
        log_rho = x.clamp_min(chroma_eps).log_()
        sf = torch.bmm(weights.view(b, 1, 3), log_rho.view(b, c, h * w)).view(b, 1, h, w)
        ctx.eps, ctx.chroma_eps = eps, chroma_eps
        # grey is saved as the returned output itself, so that double backward sees its graph
        ctx.save_for_backward(x, grey, weights, log_rho if weights.requires_grad else None)
        return grey, f, sf

    @staticmethod
    def backward(ctx, g_grey, g_f, g_sf):  # type: ignore[override]
        x, grey, weights, log_rho = ctx.saved_tensors
        b, c, h, w = x.shape
        # total gradient of the grey plane: directly (the mask) and through f = log(grey + eps)
        u = None if g_f is None else g_f / (grey + ctx.eps)
        if g_grey is not None:
            u = g_grey if u is None else u + g_grey
        wg = grey_weights(x.dtype, x.device).view(1, 3, 1, 1)
        a = weights.view(b, 3, 1, 1)
        grad_x = grad_w = None
        if ctx.needs_input_grad[0]:
            if torch.is_grad_enabled():  # create_graph=True: differentiable operations
                terms = []
                if g_sf is not None:
                    inside = (x > ctx.chroma_eps).to(x.dtype)
                    terms.append(inside / x.clamp_min(ctx.chroma_eps) * a * g_sf)
                if u is not None:
                    terms.append(u * wg)
                grad_x = sum(terms) if terms else None
            elif g_sf is not None:
                # d log max(x, e) / dx = [x > e] / x: threshold maps x <= e to inf, whose reciprocal is 0
                grad_x = F.threshold(x, ctx.chroma_eps, float("inf")).reciprocal_()
                grad_x.mul_(g_sf).mul_(a)
                if u is not None:
                    grad_x.addcmul_(u, wg)
            elif u is not None:
                grad_x = u * wg
        if ctx.needs_input_grad[1] and g_sf is not None:
            # the saved logs carry no graph; under create_graph they are recomputed differentiably
            logs = (
                log_rho
                if log_rho is not None and not torch.is_grad_enabled()
                else x.clamp_min(ctx.chroma_eps).log()
            )
            grad_w = torch.bmm(g_sf.reshape(b, 1, h * w), logs.view(b, c, h * w).transpose(1, 2)).view(b, c)
        return grad_x, grad_w, None, None
