r"""Bilinear upsampling (``F.interpolate(mode="bilinear", align_corners=False)``) as matrix products
:math:`U_H\, X\, U_W^\top`, with the adjoint :math:`U_H^\top G\, U_W` as its backward."""

from __future__ import annotations

import math

import torch

from .._cache import tensor_cache

__all__ = ["BilinearUp", "interpolation_matrix", "small_size", "two_sided_product"]


def small_size(h: int, w: int, s: int) -> tuple[int, int]:
    """The size of an ``(h, w)`` image area-averaged by the factor ``s`` (partial windows at the far borders)."""
    return math.ceil(h / s), math.ceil(w / s)


@tensor_cache(maxsize=32)
def interpolation_matrix(n_in: int, n_out: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``(n_out, n_in)`` 1-D linear interpolation matrix, source ``max((i + 0.5) n_in / n_out - 0.5, 0)``."""
    scale = n_in / n_out
    m = torch.zeros(n_out, n_in, dtype=torch.float64)
    for i in range(n_out):
        src = max((i + 0.5) * scale - 0.5, 0.0)
        i0 = int(src)
        i1 = i0 + (1 if i0 < n_in - 1 else 0)
        frac = src - i0
        m[i, i0] += 1.0 - frac
        m[i, i1] += frac
    return m.to(dtype=dtype, device=device)


class BilinearUp(torch.autograd.Function):
    """``F.interpolate(small, size, mode="bilinear", align_corners=False)`` as two GEMMs (clamped to ``[0, 1]``
    in place with ``clamp``; the derivative is that of the interpolation alone)."""

    @staticmethod
    def forward(ctx, small, size, clamp=True):  # type: ignore[override]
        (h, w), (big_h, big_w) = small.shape[-2:], size
        ctx.small_size = (h, w)
        u_h = interpolation_matrix(h, big_h, small.dtype, small.device)  # (H, h)
        u_w = interpolation_matrix(w, big_w, small.dtype, small.device)  # (W, w)
        out = two_sided_product(u_h, small, u_w.t())
        return out.clamp_(0.0, 1.0) if clamp else out

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        (h, w), (big_h, big_w) = ctx.small_size, grad.shape[-2:]
        u_h = interpolation_matrix(h, big_h, grad.dtype, grad.device)  # (H, h)
        u_w = interpolation_matrix(w, big_w, grad.dtype, grad.device)  # (W, w)
        return two_sided_product(u_h.t(), grad, u_w), None, None


def two_sided_product(left: torch.Tensor, x: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
    """``left @ x @ right`` for a ``(..., h, w)`` batch ``x``: one GEMM of all rows, one batched GEMM."""
    (h, w), out_h = x.shape[-2:], left.shape[0]
    rows = torch.mm(x.reshape(-1, w), right).view(-1, h, right.shape[1])
    return torch.bmm(left.expand(rows.shape[0], out_h, h), rows).view(*x.shape[:-2], out_h, right.shape[1])
