"""Compiled kernels of the angle search (:mod:`illuminv_torch.angle.histogram`), one pass each per image.

The chromaticity points (subsample, 2 x 2 pooling, mask, achromatic flag), the bilinear cell masses of the 2-D
histogram and the fine window's per-pixel 1-D histograms. Element-wise steps run in the input's dtype in the
torch code's order (the logarithm, the window's cosines and the entropies are torch's own calls), and the scatters
add in the torch code's order and dtype: in float32 the outputs are bitwise those of the torch functions.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch

from ..angle.settings import Histogram
from ..chromaticity.log_chromaticity import (
    DEFAULT_ACHROMATIC_TOL,
    DEFAULT_MIN_CHROMATIC_FRACTION,
    GEOMETRIC_MEAN_BASIS,
)
from ._threads import split

__all__ = ["cell_mass", "chroma_points", "window_histograms"]

_WHOLE = 64  # the split cost of one work item (an image, or a block of its angles): one thread each
_WINDOW_BLOCK = 8  # angles per work item of the fine window


def _consts(dtype: torch.dtype, *values: float) -> np.ndarray:
    """Python numbers as an array of ``dtype``: the kernels compare and scale in the input's dtype, as torch does."""
    return np.array(values, dtype=np.float32 if dtype == torch.float32 else np.float64)


@numba.njit(cache=True, nogil=True, inline="always")
def _inside(p, dark, saturated):  # pragma: no cover - compiled
    # chromaticity_mask's test of one value (False for NaN), without a branch
    return (p >= dark) & (p <= saturated)


@numba.njit(cache=True, nogil=True, inline="always")
def _sample(x, b, c, r0, c0, pool, dark, saturated):  # pragma: no cover - compiled
    # (the sample's channel, whether its pixels pass the mask): one pixel, or the sum of a 2 x 2 block in order
    if pool == 1:
        return x[b, c, r0, c0], True
    p00, p01, p10, p11 = x[b, c, r0, c0], x[b, c, r0, c0 + 1], x[b, c, r0 + 1, c0], x[b, c, r0 + 1, c0 + 1]
    ok = _inside(p00, dark, saturated) & _inside(p01, dark, saturated)
    ok = ok & _inside(p10, dark, saturated) & _inside(p11, dark, saturated)
    return ((p00 + p01) + p10) + p11, ok


# mirrors histogram.chroma_points (sampling, 2 x 2 pooling) and chromatic_pixels (one min/max pass)
@numba.njit(cache=True, nogil=True)
def _points_kernel(start, stop, x, s, pool, k, clamped, kept, chromatic):  # pragma: no cover - compiled
    dark, saturated, tol, eps, quarter = k[0], k[1], k[2], k[3], k[4]
    hp, wp = clamped.shape[2], clamped.shape[3]
    zero = quarter - quarter
    for row in range(start, stop):
        b, i = row // hp, row % hp
        n = 0
        for j in range(wp):
            v0, ok0 = _sample(x, b, 0, i * s, j * s, pool, dark, saturated)
            v1, ok1 = _sample(x, b, 1, i * s, j * s, pool, dark, saturated)
            v2, ok2 = _sample(x, b, 2, i * s, j * s, pool, dark, saturated)
            if pool != 1:  # a block with a rejected pixel is set to 0
                keep = ok0 & ok1 & ok2
                v0, v1, v2 = (v0 * quarter, v1 * quarter, v2 * quarter) if keep else (zero, zero, zero)
            ok = _inside(v0, dark, saturated) & _inside(v1, dark, saturated) & _inside(v2, dark, saturated)
            kept[b, i * wp + j] = ok
            if ok and max(v0, max(v1, v2)) - min(v0, min(v1, v2)) > tol:
                n += 1
            # clamp_min (whatever a NaN gives, its sample is masked)
            clamped[b, 0, i, j] = max(eps, v0)
            clamped[b, 1, i, j] = max(eps, v1)
            clamped[b, 2, i, j] = max(eps, v2)
        chromatic[row] = n


# mirrors histogram.chroma_points' torch.where(kept, chi, 0) of the band ratios chi = log rho_{1,2} - log rho_3
@numba.njit(cache=True, nogil=True)
def _chi_kernel(start, stop, log_rho, kept, chi, weight):  # pragma: no cover - compiled
    n = kept.shape[1]
    for b in range(start, stop):
        for i in range(n):
            if kept[b, i]:
                chi[b, 0, i] = log_rho[b, 0, i] - log_rho[b, 2, i]
                chi[b, 1, i] = log_rho[b, 1, i] - log_rho[b, 2, i]
                weight[b, 0, i] = 1.0
            else:
                chi[b, 0, i] = 0.0
                chi[b, 1, i] = 0.0
                weight[b, 0, i] = 0.0


def chroma_points(
    image: torch.Tensor, chromaticity: str, histogram: Histogram, s: int, pool: int = 1
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(chi, weight, achromatic)`` of :func:`~illuminv_torch.angle.histogram.chroma_points` for a float32/float64
    CPU batch and its subsampling step ``s``, one pass per image."""
    b, h, w = image.shape[0], image.shape[-2], image.shape[-1]
    if pool == 1 or min(h, w) < 2:
        pool, hp, wp = 1, -(-h // s), -(-w // s)
    else:
        s = 2 if s == 1 else s
        pool, hp, wp = 2, (h - 2) // s + 1, (w - 2) // s + 1
    n = hp * wp
    k = _consts(image.dtype, histogram.dark, histogram.saturated, DEFAULT_ACHROMATIC_TOL, histogram.eps, 0.25)
    clamped = torch.empty(b, 3, hp, wp, dtype=image.dtype)
    kept = torch.empty(b, n, dtype=torch.bool)
    chromatic = np.empty(b * hp, dtype=np.int64)
    x = image.detach().numpy()
    split(_points_kernel, b * hp, x, s, pool, k, clamped.numpy(), kept.numpy(), chromatic, cost=2)
    log_rho = clamped.log_()  # torch's logarithm, as log_chromaticity's
    # mask_and_achromatic: the float32 mean of the chromatic flags
    counts = torch.from_numpy(chromatic.reshape(b, hp).sum(axis=1)).to(torch.float32)
    achromatic = counts / float(n) < DEFAULT_MIN_CHROMATIC_FRACTION
    if (
        chromaticity != "band_ratio"
    ):  # torch's product and layout, as log_chromaticity's (the frame's sums follow it)
        chi = torch.einsum("kc,bchw->bkhw", GEOMETRIC_MEAN_BASIS.to(dtype=image.dtype), log_rho)
        kept = kept.view(b, 1, n)
        return torch.where(kept, chi.flatten(2), 0.0), kept.to(image.dtype), achromatic
    chi = torch.empty(b, 2, n, dtype=image.dtype)
    weight = torch.empty(b, 1, n, dtype=image.dtype)
    split(
        _chi_kernel,
        b,
        log_rho.view(b, 3, n).numpy(),
        kept.numpy(),
        chi.numpy(),
        weight.numpy(),
        cost=max(1, n // 256),
    )
    return chi, weight, achromatic


# mirrors histogram._scatter_votes: the bilinear votes, then scatter_add_'s order: corner by corner, points in order
@numba.njit(cache=True, nogil=True)
def _mass_kernel(start, stop, dev, w, half_width, k, bins, cells):  # pragma: no cover - compiled
    one, two, binsf, mid, lo = k[0], k[1], k[2], k[3], k[4]
    n, pad = dev.shape[2], bins + 3
    base = np.empty(n, dtype=np.int64)
    votes = np.empty((4, n), dtype=cells.dtype)
    for b in range(start, stop):
        scale = (one / (two * half_width[b])) * binsf  # bins / (2 w) is reciprocal(2 w) * bins in torch
        for i in range(n):
            u0 = min(max(dev[b, 0, i] * scale + mid, lo), binsf)
            u1 = min(max(dev[b, 1, i] * scale + mid, lo), binsf)
            f0, f1 = np.floor(u0), np.floor(u1)
            base[i] = int(f0) * pad + int(f1) + pad + 1
            fx, fy = u0 - f0, u1 - f1
            wi = w[b, 0, i]
            wx1 = fx * wi
            wx0 = wi - wx1
            votes[0, i] = wx0 - wx0 * fy
            votes[1, i] = wx0 * fy
            votes[2, i] = wx1 - wx1 * fy
            votes[3, i] = wx1 * fy
        for corner, offset in enumerate((0, 1, pad, pad + 1)):
            for i in range(n):
                cells[b, base[i] + offset] += votes[corner, i]


def cell_mass(dev: torch.Tensor, w: torch.Tensor, half_width: torch.Tensor, bins: int) -> torch.Tensor:
    """``histogram._scatter_votes`` of float32/float64 CPU points: ``(B, bins, bins)`` bilinear votes."""
    b, pad = dev.shape[0], bins + 3
    k = _consts(dev.dtype, 1.0, 2.0, bins, (bins - 1) / 2.0, -1.0)
    cells = torch.zeros(b, pad * pad, dtype=dev.dtype)
    split(_mass_kernel, b, dev.detach().contiguous().numpy(), w.detach().contiguous().numpy(),
          half_width.detach().reshape(b).contiguous().numpy(), k, bins, cells.numpy(), cost=_WHOLE)  # fmt: skip
    return cells.view(b, pad, pad)[:, 1 : bins + 1, 1 : bins + 1]


# mirrors histogram.pixel_entropy's 1-D histograms: q = half + (cos, sin) . dev as bmm rounds it, the scatters
@numba.njit(cache=True, nogil=True)
def _window_kernel(start, stop, chi, w, center, half_width, cos, sin, k, blocks, out):  # pragma: no cover
    one, two, binsf, halff = k[0], k[1], k[2], k[3]
    n, a_all, nbins = chi.shape[2], cos.shape[1], out.shape[2]
    real = chi.dtype.type
    d0 = np.empty(n, dtype=chi.dtype)
    d1 = np.empty(n, dtype=chi.dtype)
    for item in range(start, stop):
        b, first = item // blocks, (item % blocks) * _WINDOW_BLOCK
        size = min(a_all, first + _WINDOW_BLOCK) - first
        rb = b if cos.shape[0] > 1 else 0
        cs, sn = cos[rb, first : first + size].copy(), sin[rb, first : first + size].copy()
        hw = half_width[b]
        scale = (one / (two * hw)) * binsf
        used = 0
        for i in range(n):  # the points inside the square, in bin units (the others add zeros)
            e0 = chi[b, 0, i] - center[b, 0]
            e1 = chi[b, 1, i] - center[b, 1]
            if abs(e0) <= hw and abs(e1) <= hw and w[b, 0, i] > 0:
                d0[used] = e0 * scale
                d1[used] = e1 * scale
                used += 1
        upper = np.zeros((size, nbins), dtype=chi.dtype)
        count = np.zeros((size, nbins), dtype=np.int32)
        for i in range(used):
            e0, e1 = d0[i], np.float64(d1[i])
            for a in range(size):
                # bmm's rounding: c d0 rounded, s d1 added in one rounding, then the constant
                q = real(np.float64(cs[a] * e0) + np.float64(sn[a]) * e1) + halff
                i0 = int(q)
                upper[a, i0] += q - real(i0)
                count[a, i0] += 1
        for a in range(size):
            up, ct = upper[a], count[a]
            out[b, first + a, 0] = (real(ct[0]) - up[0]) + up[nbins - 1]
            for t in range(1, nbins):
                out[b, first + a, t] = (real(ct[t]) - up[t]) + up[t - 1]


def window_histograms(
    chi: torch.Tensor, weight: torch.Tensor, center: torch.Tensor, half_width: torch.Tensor, grid: torch.Tensor, bins: int
) -> torch.Tensor:
    """The ``(B, A, 2 half + 2)`` 1-D histograms whose entropies are ``histogram.pixel_entropy``, of the points
    ``(chi, weight)`` and the histogram frame ``(center, half_width)``."""
    chi, dtype = chi.detach().contiguous(), chi.dtype
    b, a = chi.shape[0], grid.shape[-1]
    half = math.ceil(bins / math.sqrt(2.0)) + 1
    theta = torch.nan_to_num(torch.deg2rad(grid.detach()), nan=0.0, posinf=0.0, neginf=0.0).reshape(-1, a)
    cos, sin = torch.cos(theta), torch.sin(theta)
    k = _consts(dtype, 1.0, 2.0, bins, half)
    blocks = -(-a // _WINDOW_BLOCK)
    out = torch.empty(b, a, 2 * half + 2, dtype=dtype)
    split(_window_kernel, b * blocks, chi.numpy(), weight.detach().contiguous().numpy(),
          center.detach().contiguous().numpy(), half_width.detach().contiguous().numpy(), cos.numpy(),
          sin.numpy(), k, blocks, out.numpy(), cost=_WHOLE)  # fmt: skip
    return out
