r"""Fast paths of the brightness mask's resampling (:mod:`illuminv_torch.fusion.mask`), each equal to the
reference it replaces up to rounding (tested in ``tests/test_fusion.py``). See docs/performance.md, Fusion and
chromaticity.

* :func:`grey_area_down` — ``to_grey(F.interpolate(x, mode="area"))``: the area average first, as a GEMV of the
  RGB image (both maps are linear), then the grey of the small image;
* :class:`BilinearUp` — ``F.interpolate(mode="bilinear", align_corners=False)`` as two GEMMs with the
  interpolation matrices, forward and backward (instead of PyTorch's CPU scatter loop backward).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .._cache import tensor_cache
from .._color import to_grey

__all__ = ["BilinearUp", "grey_area_down", "interpolation_matrix", "small_size"]


def small_size(h: int, w: int, s: int) -> tuple[int, int]:
    """The size of an ``(h, w)`` image area-averaged by the factor ``s`` (partial windows at the far borders)."""
    return math.ceil(h / s), math.ceil(w / s)


def grey_area_down(x: torch.Tensor, s: int) -> torch.Tensor:
    """``to_grey(F.interpolate(x, size=small_size(h, w, s), mode="area"))`` of an RGB or grey batch.

    When ``s`` divides H and W the area average is separable: the first (full-size) stage is a GEMV of the
    ``(B*C*H*W/s, s)`` view with ``1/s`` weights (one read of the input), then the grey conversion and the
    second stage run on the ``s``-times smaller tensor. Same windows and weights; only the summation order
    differs.
    """
    b, c, h, w = x.shape
    if h % s or w % s or not x.is_contiguous():
        return to_grey(F.interpolate(x, size=small_size(h, w, s), mode="area"))
    weights = torch.full((s, 1), 1.0 / s, dtype=x.dtype, device=x.device)
    rows = to_grey(torch.mm(x.view(-1, s), weights).view(b, c, h, w // s))  # (B, 1, H, w)
    return rows.view(b, 1, h // s, s, w // s).mean(dim=-2)


@tensor_cache(maxsize=32)
def interpolation_matrix(n_in: int, n_out: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``(n_out, n_in)`` matrix of 1-D linear interpolation, exactly as ``F.interpolate(mode="bilinear",
    align_corners=False)`` computes it for an output size (source ``(i + 0.5) n_in / n_out - 0.5``, clamped at 0,
    upper neighbour clamped at ``n_in - 1``)."""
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
    """``F.interpolate(small, size, mode="bilinear", align_corners=False)`` as two GEMMs; with ``clamp``, clamped
    to ``[0, 1]`` in place.

    Both directions are matrix products with the 1-D interpolation matrices (exactly PyTorch's weights, see
    :func:`interpolation_matrix`): forward ``U_h small U_w^T`` (equal to ``F.interpolate`` up to rounding),
    backward the adjoint ``U_h^T g U_w``, written with matmuls of the incoming gradient so that it is
    differentiable (double backward) and multi-threaded; PyTorch's own CPU backward of ``upsample_bilinear2d``
    is a single scatter loop. Bilinear interpolation is a convex combination, so the output of a mask in
    ``[0, 1]`` is in ``[0, 1]`` in exact arithmetic; the in-place clamp only removes a rounding excess (at most
    one ulp) and the derivative is that of the interpolation alone.
    """

    @staticmethod
    def forward(ctx, small, size, clamp=True):  # type: ignore[override]
        (h, w), (big_h, big_w) = small.shape[-2:], size
        ctx.small_size = (h, w)
        u_h = interpolation_matrix(h, big_h, small.dtype, small.device)  # (H, h)
        u_w = interpolation_matrix(w, big_w, small.dtype, small.device)  # (W, w)
        out = torch.matmul(u_h, torch.matmul(small, u_w.t()))
        return out.clamp_(0.0, 1.0) if clamp else out

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        (h, w), (big_h, big_w) = ctx.small_size, grad.shape[-2:]
        u_h = interpolation_matrix(h, big_h, grad.dtype, grad.device)  # (H, h)
        u_w = interpolation_matrix(w, big_w, grad.dtype, grad.device)  # (W, w)
        return torch.matmul(u_h.t(), torch.matmul(grad, u_w)), None, None
