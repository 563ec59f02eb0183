r"""Compiled Wiener reflectance: :math:`\nu = (f - \mu_x) + (f - \mu_y)` by exact tridiagonal solves of eq. 7.

:math:`\mu = \lambda A^{-1} f` along every row and every column, :math:`A = \lambda I + D^\top D`
(:mod:`~illuminv_torch.wiener.operator`), by the LU (Thomas) recurrences of :math:`A` with its reciprocal pivots
:math:`r_i = 1 / d_i`, :math:`d_0 = A_{00}`, :math:`d_i = A_{ii} - 1 / d_{i-1}` (built once per length and
:math:`\lambda` in float64):

.. math::
    z_i = f_i + r_{i-1} z_{i-1}, \qquad x_i = r_i (z_i + x_{i+1}), \qquad \mu = \lambda x.

One image at a time (the images split over the threads), two passes over it: the column forward sweep writes
:math:`z` (the inner loop runs across the contiguous columns); then, from the bottom up, eight rows at a time, the
row solves (eight independent recurrences interleaved) and the column back sweep, which writes
:math:`\nu = 2 f - \lambda (x_x + x_y)` directly. The arithmetic is float64 for float32 images too: the result is
the exact one rounded to the output dtype.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
import torch

from ..wiener.operator import wiener_diagonal
from ._threads import split

__all__ = ["reciprocal_pivots", "reflectance"]

_BAND = 8  # rows whose recurrences are interleaved (written out in _row_band)


@functools.lru_cache(maxsize=64)
def reciprocal_pivots(n: int, lam: float) -> np.ndarray:
    r"""The reciprocal pivots :math:`r_i = 1 / d_i` of the LU factorisation of :math:`\lambda I + D^\top D`.

    Args:
        n: the length of the axis.
        lam: :math:`\lambda > 0`.

    Returns:
        float64 array of ``n`` values (read-only, cached per ``(n, lam)``).

    Example:
        >>> reciprocal_pivots(2, 0.5).tolist()  # d = [1.5, 1.5 - 1 / 1.5]
        [0.6666666666666666, 1.2]
    """
    diagonal = wiener_diagonal(n, lam)
    r = np.empty(n)
    pivot = diagonal[0]
    r[0] = 1.0 / pivot
    for i in range(1, n):
        pivot = diagonal[i] - 1.0 / pivot
        r[i] = 1.0 / pivot
    r.flags.writeable = False
    return r


# Mirrors solve_axis_reference(f, lam, dim=-1) for eight rows at once: buf[k] = mu / lam of row i0 + k.
@numba.njit(cache=True, nogil=True)
def _row_band(fb, i0, buf, r):  # pragma: no cover (compiled)
    w = fb.shape[1]
    f0, f1, f2, f3 = fb[i0], fb[i0 + 1], fb[i0 + 2], fb[i0 + 3]
    f4, f5, f6, f7 = fb[i0 + 4], fb[i0 + 5], fb[i0 + 6], fb[i0 + 7]
    b0, b1, b2, b3, b4, b5, b6, b7 = buf[0], buf[1], buf[2], buf[3], buf[4], buf[5], buf[6], buf[7]
    z0 = z1 = z2 = z3 = z4 = z5 = z6 = z7 = 0.0
    rp = 0.0
    for j in range(w):
        z0 = f0[j] + rp * z0
        z1 = f1[j] + rp * z1
        z2 = f2[j] + rp * z2
        z3 = f3[j] + rp * z3
        z4 = f4[j] + rp * z4
        z5 = f5[j] + rp * z5
        z6 = f6[j] + rp * z6
        z7 = f7[j] + rp * z7
        b0[j], b1[j], b2[j], b3[j], b4[j], b5[j], b6[j], b7[j] = z0, z1, z2, z3, z4, z5, z6, z7
        rp = r[j]
    x0 = x1 = x2 = x3 = x4 = x5 = x6 = x7 = 0.0
    for j in range(w - 1, -1, -1):
        rj = r[j]
        x0 = rj * (b0[j] + x0)
        x1 = rj * (b1[j] + x1)
        x2 = rj * (b2[j] + x2)
        x3 = rj * (b3[j] + x3)
        x4 = rj * (b4[j] + x4)
        x5 = rj * (b5[j] + x5)
        x6 = rj * (b6[j] + x6)
        x7 = rj * (b7[j] + x7)
        b0[j], b1[j], b2[j], b3[j], b4[j], b5[j], b6[j], b7[j] = x0, x1, x2, x3, x4, x5, x6, x7


# Mirrors solve_axis_reference(f, lam, dim=-1) for one row: buf = mu / lam of the row fr.
@numba.njit(cache=True, nogil=True)
def _row_single(fr, buf, r):  # pragma: no cover (compiled)
    w = fr.shape[0]
    z = 0.0
    rp = 0.0
    for j in range(w):
        z = fr[j] + rp * z
        buf[j] = z
        rp = r[j]
    x = 0.0
    for j in range(w - 1, -1, -1):
        x = r[j] * (buf[j] + x)
        buf[j] = x


# Mirrors solve_axis_reference(f, lam, dim=-2), first half: z of eq. 7 down every column of fb (H, W).
@numba.njit(cache=True, nogil=True)
def _column_forward(fb, z, r):  # pragma: no cover (compiled)
    f0, z0 = fb[0], z[0]
    for j in range(fb.shape[1]):
        z0[j] = f0[j]
    for i in range(1, fb.shape[0]):
        rp, zi, zp, fi = r[i - 1], z[i], z[i - 1], fb[i]
        for j in range(fb.shape[1]):
            zi[j] = fi[j] + rp * zp[j]


# Mirrors decompose_log's nu = lerp(mu_x + mu_y, f, 2) for row i: x <- mu_y / lam of row i (x holding row i + 1's,
# zero below the last) and oi = 2 f - lam (xr + x), xr = mu_x / lam of row i.
@numba.njit(cache=True, nogil=True)
def _column_back_row(fi, zi, x, xr, oi, ri, lam):  # pragma: no cover (compiled)
    for j in range(fi.shape[0]):
        xj = ri * (zi[j] + x[j])
        x[j] = xj
        oi[j] = (fi[j] + fi[j]) - lam * (xr[j] + xj)


# Mirrors reflectance_log(f, lam) for the images [start, stop) of f (N, H, W), one image at a time: the column
# forward sweep over the whole image, then bottom up, per band of rows, the row solves and the column back sweep.
@numba.njit(cache=True, nogil=True)
def _images(start, stop, f, out, rx, ry, lam):  # pragma: no cover (compiled)
    h, w = f.shape[1], f.shape[2]
    bands = h // _BAND
    z = np.empty((h, w))
    x = np.empty(w)
    buf = np.empty((_BAND, w))
    for b in range(start, stop):
        fb, ob = f[b], out[b]
        _column_forward(fb, z, ry)
        x[:] = 0.0
        # the H % 8 single rows at the bottom first, then the bands of eight
        for t in range(bands + h % _BAND - 1, -1, -1):
            if t < bands:
                i0, m = t * _BAND, _BAND
                _row_band(fb, i0, buf, rx)
            else:
                i0, m = bands * _BAND + t - bands, 1
                _row_single(fb[i0], buf[0], rx)
            for k in range(m - 1, -1, -1):
                _column_back_row(fb[i0 + k], z[i0 + k], x, buf[k], ob[i0 + k], ry[i0 + k], lam)


def reflectance(f: torch.Tensor, lam: float) -> torch.Tensor:
    r""":math:`\nu = (f - \mu_x) + (f - \mu_y)` of eq. 7 (:math:`\gamma = 2`) by the compiled kernel.

    Args:
        f: log image, float32 or float64 CPU tensor without grad, shape :math:`(B, C, H, W)` (or any
            :math:`(..., H, W)`).
        lam: :math:`\lambda > 0`, shared by the batch.

    Returns:
        :math:`\nu`, a new contiguous tensor of the shape and dtype of ``f``.

    Raises:
        ValueError: ``lam`` not a finite number > 0, or ``f`` with fewer than two dimensions.

    Shape:
        - Input: :math:`(B, C, H, W)`.
        - Output: :math:`(B, C, H, W)`.

    Example:
        >>> f = torch.rand(1, 1, 5, 7, dtype=torch.float64)
        >>> nu = reflectance(f, 0.5)
        >>> float((nu - reflectance(f + 3.0, 0.5)).abs().max()) < 1e-12  # unit DC gain: a constant cancels
        True
    """
    lam = float(lam)
    if not (math.isfinite(lam) and lam > 0.0):
        raise ValueError(f"lam must be a finite number > 0, got {lam}")
    if f.dim() < 2:
        raise ValueError(f"f must have shape (..., H, W), got {tuple(f.shape)}")
    h, w = f.shape[-2:]
    out = torch.empty(f.shape, dtype=f.dtype)
    n = f.numel() // max(h * w, 1)
    if n == 0 or h == 0 or w == 0:
        return out
    fa = f.detach().contiguous().reshape(n, h, w).numpy()
    oa = out.view(n, h, w).numpy()
    split(_images, n, fa, oa, reciprocal_pivots(w, lam), reciprocal_pivots(h, lam), lam, cost=h)
    return out
