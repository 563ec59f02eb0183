r"""Compiled CPU kernels of the fusion stage: the trust fusion, the brightness mask and the subtraction of the
shadow field.

Each function takes and returns torch tensors and computes what its torch counterpart in
:mod:`illuminv_torch.fusion` computes (that code is the reference): the full-size passes run in numba kernels, the
reductions whose order the result depends on (the means and norm of the trust fusion) and the small-grid work (the
mask's blur weights, the first product of the bilinear upsampling, the shadow statistics) in the reference's torch
code. The second product of the upsampling is computed in the order of the GEMM it replaces; the mask's area
average and blur, whose rounding is continuous in the result, accumulate in float64.
"""

from __future__ import annotations

import functools

import numba
import numpy as np
import torch

from .._color import to_grey
from ..fusion._resample import interpolation_matrix, small_size
from ..fusion.fuse import standardize
from ._threads import split

__all__ = ["brightness_mask", "subtract_field", "trust_fuse"]

_jit = numba.njit(cache=True, nogil=True)


# --------------------------------------------------------------------------------------------- trust fusion


@_jit
def _mix_images(start, stop, nu, sf, mask, w_nu, coef, mean_sf, rows, out):  # pragma: no cover (compiled)
    # mirrors torch.addcmul(nu * w_nu, mask * coef, shadow_free - mean) in fusion.trust.trust_fuse, for the
    # images [start, stop) of rows rows each
    for r in range(start * rows, stop * rows):
        b = r // rows
        c, m = coef[b], mean_sf[b]
        for i in range(out.shape[1]):
            out[r, i] = nu[r, i] * w_nu + (mask[r, i] * c) * (sf[r, i] - m)


def trust_fuse(
    nu: torch.Tensor,
    shadow_free: torch.Tensor,
    mask: torch.Tensor,
    w_nu: float | torch.Tensor,
    coef: float | torch.Tensor,
) -> torch.Tensor:
    r""":func:`~illuminv_torch.fusion.trust_fuse` of checked contiguous inputs of one dtype, with the weight
    ``w_nu`` of :math:`\nu` and the per-image ``coef`` :math:`t\,w_{I'}` (a number or :math:`(B,)`): the mixed
    field in one pass, then the reference's :func:`~illuminv_torch.fusion.standardize` of it.

    Example:
        >>> nu, sf, m = torch.randn(2, 1, 8, 8), torch.randn(2, 1, 8, 8), torch.rand(2, 1, 8, 8)
        >>> trust_fuse(nu, sf, m, 1.0, 0.25).shape
        torch.Size([2, 1, 8, 8])
    """
    b, _, h, w = nu.shape
    dtype = nu.dtype
    coef = torch.as_tensor(coef, dtype=dtype).expand(b).contiguous()
    mixed = torch.empty(b, 1, h, w, dtype=dtype)
    if mixed.numel():
        mean_sf = shadow_free.mean(dim=(-3, -2, -1))
        planes = (t.view(b * h, w).numpy() for t in (nu, shadow_free, mask))
        real = mixed.numpy().dtype.type
        target = mixed.view(b * h, w).numpy()
        split(_mix_images, b, *planes, real(float(w_nu)), coef.numpy(), mean_sf.numpy(), h, target, cost=h)
    return standardize(mixed)


# ------------------------------------------------------------------------------------------------- resampling


@functools.lru_cache(maxsize=32)
def _taps(n_in: int, n_out: int, dtype: torch.dtype) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The two nonzero columns and weights of each row of :func:`interpolation_matrix` (the second weight 0 where
    the row has one)."""
    m = interpolation_matrix(n_in, n_out, dtype, torch.device("cpu"))
    first = (m != 0).to(torch.uint8).argmax(1)
    second = (first + 1).clamp(max=n_in - 1)
    rows = torch.arange(n_out)
    w0 = m[rows, first]
    w1 = torch.where(second == first, torch.zeros_like(w0), m[rows, second])
    return first.numpy(), second.numpy(), w0.numpy(), w1.numpy()


def _column_product(small: torch.Tensor, big_w: int) -> torch.Tensor:
    """``small @ U_W^T``: the first product of :class:`~illuminv_torch.fusion._resample.BilinearUp`, one GEMM."""
    n, h, w = small.shape
    u_w = interpolation_matrix(w, big_w, small.dtype, small.device)
    return torch.mm(small.reshape(-1, w), u_w.t()).view(n, h, big_w)


@_jit
def _two_taps(a, p, c, q):  # pragma: no cover (compiled)
    # the GEMM's a p + c q, accumulated in turn with a fused multiply-add: fma(c, q, a p) with a p rounded (for
    # float32 data c q is exact in float64, so the sum rounded to float32 is the fma; float64 data: the plain sum)
    return np.float64(c) * np.float64(q) + np.float64(a * p)


@_jit
def _lerp_images(start, stop, rows, first, second, w0, w1, out, clamp):  # pragma: no cover (compiled)
    # mirrors the second product U_H @ rows of fusion._resample.BilinearUp (two taps per output row), clamped
    # to [0, 1] with clamp, for the images [start, stop)
    big_h = out.shape[1]
    for r in range(start * big_h, stop * big_h):
        b, y = r // big_h, r % big_h
        a, c = rows[b, first[y]], rows[b, second[y]]
        p, q = w0[y], w1[y]
        for i in range(out.shape[2]):
            v = _two_taps(a[i], p, c[i], q)
            if clamp:
                v = min(max(v, 0.0), 1.0)
            out[b, y, i] = v


@_jit
def _subtract_lerp_images(start, stop, f, rows, slot, gain, first, second, w0, w1, out):  # pragma: no cover
    # mirrors f.index_add(0, on, -BilinearUp(small[on]) * gain[on]) in fusion.shadow_field._lift_shadows, for
    # the images [start, stop)
    big_h, big_w = out.shape[1], out.shape[2]
    up = np.empty(big_w, out.dtype)
    for r in range(start * big_h, stop * big_h):
        b, y = r // big_h, r % big_h
        k = slot[b]
        if k < 0:
            out[b, y] = f[b, y]
            continue
        a, c = rows[k, first[y]], rows[k, second[y]]
        p, q, g = w0[y], w1[y], gain[b]
        for i in range(big_w):
            up[i] = _two_taps(a[i], p, c[i], q)
        for i in range(big_w):
            out[b, y, i] = f[b, y, i] - up[i] * g


# ----------------------------------------------------------------------------------------------- the mask


@_jit
def _area_planes(start, stop, x, out):  # pragma: no cover (compiled)
    # mirrors F.interpolate(mode="area") (adaptive average pooling) in fusion.mask.brightness_mask, for the
    # planes [start, stop)
    _, h, w = x.shape
    oh, ow = out.shape[1], out.shape[2]
    column = np.empty(w)
    for r in range(start * oh, stop * oh):
        c, i = r // oh, r % oh
        y0, y1 = (i * h) // oh, ((i + 1) * h + oh - 1) // oh
        column[:] = 0.0
        for y in range(y0, y1):
            for k in range(w):
                column[k] += x[c, y, k]
        for j in range(ow):
            x0, x1 = (j * w) // ow, ((j + 1) * w + ow - 1) // ow
            acc = 0.0
            for k in range(x0, x1):
                acc += column[k]
            out[c, i, j] = acc / ((y1 - y0) * (x1 - x0))


@_jit
def _blur_images(start, stop, x, weight, index_h, index_w, keep, out):  # pragma: no cover (compiled)
    # mirrors fusion.mask._blur (rows, then columns, half-sample symmetric borders), then .clamp(0, 1) * keep
    _, h, w = x.shape
    size = weight.shape[0]
    rows = np.empty((h, w), x.dtype)
    for b in range(start, stop):
        for y in range(h):
            for i in range(w):
                acc = 0.0
                for k in range(size):
                    acc += weight[k] * x[b, y, index_w[i + k]]
                rows[y, i] = acc
        for y in range(h):
            for i in range(w):
                acc = 0.0
                for k in range(size):
                    acc += weight[k] * rows[index_h[y + k], i]
                out[b, y, i] = min(max(acc, 0.0), 1.0) * keep[b]


def brightness_mask(
    x: torch.Tensor,
    s: int,
    row: torch.Tensor,
    pad_h: torch.Tensor,
    pad_w: torch.Tensor,
    keep: torch.Tensor | None,
) -> torch.Tensor:
    r""":func:`~illuminv_torch.fusion.brightness_mask` of a checked image ``x`` in its compute dtype: the area
    average by ``s``, the blur by the 1-D kernel ``row`` with the reflect-padding indices ``pad_h``, ``pad_w`` of
    the averaged image, the bilinear upsampling.

    Example:
        >>> row = torch.tensor([0.25, 0.5, 0.25])
        >>> pad = torch.tensor([0, *range(10), 9])  # 10 samples padded by 1 (cba|abcd|dcb)
        >>> brightness_mask(torch.rand(2, 1, 20, 20), 2, row, pad, pad, None).shape
        torch.Size([2, 1, 20, 20])
    """
    b, c, h, w = x.shape
    if s == 1:
        small = to_grey(x)
    else:
        small = torch.empty(b, c, *small_size(h, w, s), dtype=x.dtype)
        if small.numel():
            source = x.contiguous().view(b * c, h, w).numpy()
            split(_area_planes, b * c, source, small.view(b * c, *small.shape[-2:]).numpy(), cost=h)
        small = to_grey(small)
    sh, sw = small.shape[-2:]
    factor = np.ones(b, small.numpy().dtype) if keep is None else keep.to(x.dtype).contiguous().numpy()
    blurred = torch.empty(b, sh, sw, dtype=x.dtype)
    split(
        _blur_images,
        b,
        small.contiguous().view(b, sh, sw).numpy(),
        row.contiguous().view(-1).numpy(),
        pad_h.numpy(),
        pad_w.numpy(),
        factor,
        blurred.numpy(),
        cost=sh,
    )
    if s == 1:
        return blurred.view(b, 1, h, w)
    out = torch.empty(b, 1, h, w, dtype=x.dtype)
    if b:
        rows = _column_product(blurred, w)
        split(_lerp_images, b, rows.numpy(), *_taps(sh, h, x.dtype), out.view(b, h, w).numpy(), True, cost=h)
    return out


# ---------------------------------------------------------------------------------------- the compensation


def subtract_field(f: torch.Tensor, small: torch.Tensor, gain: torch.Tensor, on: torch.Tensor) -> torch.Tensor:
    r""":math:`f - g\,u` of ``fusion.shadow_field._lift_shadows``: the small field :math:`u` of the images ``on``
    (those with :math:`g > 0`, at least one) bilinearly upsampled to the size of :math:`f` and subtracted in one
    pass.

    Example:
        >>> f, u = torch.zeros(2, 1, 8, 8), -torch.ones(2, 1, 2, 2)
        >>> subtract_field(f, u, torch.tensor([0.5, 0.0]), torch.tensor([0])).flatten(1).amax(1).tolist()
        [0.5, 0.0]
    """
    b, _, h, w = f.shape
    sh, sw = small.shape[-2:]
    rows = small[on].view(-1, sh, sw)
    if (sh, sw) != (h, w):
        rows = _column_product(rows, w)
    slot = torch.full((b,), -1, dtype=torch.int64)
    slot[on] = torch.arange(on.numel())
    out = torch.empty(b, 1, h, w, dtype=f.dtype)
    split(
        _subtract_lerp_images,
        b,
        f.contiguous().view(b, h, w).numpy(),
        rows.contiguous().numpy(),
        slot.numpy(),
        gain.contiguous().numpy(),
        *_taps(sh, h, f.dtype),
        out.view(b, h, w).numpy(),
        cost=h,
    )
    return out
