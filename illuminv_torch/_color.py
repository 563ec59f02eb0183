"""The grey conversion every stage uses (:func:`to_grey`) and the per-image channel combination (:func:`channel_mix`)."""

from __future__ import annotations

import torch

from ._cache import tensor_cache

__all__ = ["GREY_WEIGHTS", "channel_mix", "grey_weights", "to_grey"]

#: Rec. 601 luma weights (those of ``kornia.color.rgb_to_grayscale``).
GREY_WEIGHTS = (0.299, 0.587, 0.114)


@tensor_cache(maxsize=16)
def grey_weights(dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """:data:`GREY_WEIGHTS` as a ``(3,)`` tensor, cached (no host-to-device copy per call)."""
    return torch.tensor(GREY_WEIGHTS, dtype=dtype, device=device)


def to_grey(x: torch.Tensor) -> torch.Tensor:
    """``(B, 3, H, W)`` RGB -> ``(B, 1, H, W)`` grey with :data:`GREY_WEIGHTS`; a 1-channel input is returned as is.

    Example:
        >>> to_grey(torch.ones(1, 3, 2, 2)).shape
        torch.Size([1, 1, 2, 2])
    """
    if x.shape[1] == 1:
        return x
    return channel_mix(x, grey_weights(x.dtype, x.device))


def channel_mix(x: torch.Tensor, weights: torch.Tensor, offset: float = 0.0) -> torch.Tensor:
    """``offset + sum_c weights[b, c] * x[b, c]``: ``(B, C, H, W)`` -> ``(B, 1, H, W)``; ``weights`` ``(C,)`` or
    ``(B, C)`` in ``x``'s dtype and device, may require grad."""
    # contiguous: the same sums in the same order whatever the layout (bit-identical to the fused front end)
    return _ChannelMix.apply(x.contiguous(), weights, offset)


class _ChannelMix(torch.autograd.Function):
    """``offset + w_b @ x_b.view(C, H*W)`` as one batched GEMM; backward ``g * w`` and ``g @ x^T`` (differentiable)."""

    @staticmethod
    def forward(ctx, x, weights, offset):  # type: ignore[override]
        b, c, h, w = x.shape
        wb = weights.reshape(-1, 1, c).expand(b, 1, c)
        ctx.shared = weights.ndim == 1
        ctx.save_for_backward(x if weights.requires_grad else None, weights)
        out = torch.bmm(wb, x.view(b, c, h * w))
        if offset != 0.0:
            out.add_(offset)
        return out.view(b, 1, h, w)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        x, weights = ctx.saved_tensors
        b, c = grad.shape[0], weights.shape[-1]
        grad_x = grad * weights.reshape(-1, c, 1, 1) if ctx.needs_input_grad[0] else None
        grad_w = None
        if ctx.needs_input_grad[1]:
            g = grad.reshape(b, 1, -1)
            grad_w = torch.bmm(g, x.reshape(b, c, -1).transpose(1, 2)).reshape(b, c)
            if ctx.shared:
                grad_w = grad_w.sum(dim=0)
        return grad_x, grad_w, None
