r"""Reintegration of a gradient field: the least-squares (Poisson) solve by the discrete cosine transform.

Given forward differences :math:`(g_x, g_y)` of an image (the last column of :math:`g_x` and the last row of
:math:`g_y` are unused: Neumann boundaries), the image :math:`u` whose forward differences are closest in the
least-squares sense solves the normal equations

.. math::
    (D_x^\top D_x + D_y^\top D_y)\, u = D_x^\top g_x + D_y^\top g_y,

a Poisson equation with reflecting boundaries. The 1-D Neumann Laplacian :math:`D^\top D` of :math:`n` samples
is diagonalised by the orthonormal DCT-II :math:`C_n`, with eigenvalues :math:`4 \sin^2(\pi k / 2n)`, so
:math:`u = C_H^\top \big[(C_H\, r\, C_W^\top) / (\lambda^H_k + \lambda^W_l)\big] C_W` (Simchony, Chellappa &
Shao, PAMI 1990), with :math:`r` the right-hand side. The constant mode (:math:`k = l = 0`) is undetermined;
it is set to 0, i.e. :math:`u` has zero mean. Every step is a matrix product, so the solve is differentiable,
exactly linear, and batched.

Cost: four GEMMs with cached :math:`(n, n)` DCT matrices, :math:`O(HW(H + W))` per image; see
docs/performance.md, Fusion and chromaticity.
"""

from __future__ import annotations

import math

import torch

from .._cache import tensor_cache
from .._checks import check_image, check_same_shape

__all__ = ["forward_differences", "reintegrate"]


@tensor_cache(maxsize=16)
def _dct_matrix(n: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    r"""The orthonormal DCT-II matrix :math:`C_{ki} = s_k \cos(\pi (i + 1/2) k / n)` (``scipy.fft.dct(norm="ortho")``)."""
    k = torch.arange(n, dtype=torch.float64)[:, None]
    i = torch.arange(n, dtype=torch.float64)[None]
    c = torch.cos(math.pi * (i + 0.5) * k / n) * math.sqrt(2.0 / n)
    c[0] /= math.sqrt(2.0)
    return c.to(dtype=dtype, device=device)


@tensor_cache(maxsize=16)
def _inverse_eigenvalues(h: int, w: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``1 / (lambda_k + lambda_l)`` of the 2-D Neumann Laplacian, with 0 for the constant mode."""
    lh = 4.0 * torch.sin(math.pi * torch.arange(h, dtype=torch.float64) / (2 * h)) ** 2
    lw = 4.0 * torch.sin(math.pi * torch.arange(w, dtype=torch.float64) / (2 * w)) ** 2
    total = lh[:, None] + lw[None]
    total[0, 0] = 1.0
    inv = 1.0 / total
    inv[0, 0] = 0.0
    return inv.to(dtype=dtype, device=device)


def forward_differences(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(g_x, g_y)``: forward differences along the width and the height, 0 in the last column / row."""
    zero_col = u.new_zeros(*u.shape[:-1], 1)
    zero_row = u.new_zeros(*u.shape[:-2], 1, u.shape[-1])
    gx = torch.cat([u[..., :, 1:] - u[..., :, :-1], zero_col], dim=-1)
    gy = torch.cat([u[..., 1:, :] - u[..., :-1, :], zero_row], dim=-2)
    return gx, gy


def reintegrate(grad_x: torch.Tensor, grad_y: torch.Tensor) -> torch.Tensor:
    r"""The zero-mean image whose forward differences best fit ``(grad_x, grad_y)`` (least squares, Neumann).

    Args:
        grad_x: :math:`g_x`, target of :math:`u_{i, j+1} - u_{i, j}`; its last column is ignored.
        grad_y: :math:`g_y`, target of :math:`u_{i+1, j} - u_{i, j}`; its last row is ignored.

    Returns:
        :math:`u` with zero mean per image; for the differences of an image :math:`f`
        (:func:`forward_differences`) it is :math:`f - \bar f` up to rounding.

    Shape:
        - grad_x, grad_y: :math:`(B, 1, H, W)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> f = torch.rand(2, 1, 6, 7, dtype=torch.float64)
        >>> u = reintegrate(*forward_differences(f))
        >>> torch.allclose(u, f - f.mean(dim=(-2, -1), keepdim=True))
        True
    """
    grad_x = check_image(grad_x, "grad_x", channels=(1,), value_range=None)
    grad_y = check_image(grad_y, "grad_y", channels=(1,), value_range=None)
    check_same_shape("grad_x and grad_y", grad_x, grad_y)
    h, w = grad_x.shape[-2:]
    gx = torch.cat([grad_x[..., :, :-1], grad_x.new_zeros(*grad_x.shape[:-1], 1)], dim=-1)
    gy = torch.cat([grad_y[..., :-1, :], grad_y.new_zeros(*grad_y.shape[:-2], 1, w)], dim=-2)
    # r = D_x^T g_x + D_y^T g_y, with (D^T g)_j = g_{j-1} - g_j (g_{-1} = g_{n-1} = 0)
    rhs = torch.cat([-gx[..., :, :1], gx[..., :, :-1] - gx[..., :, 1:]], dim=-1)
    rhs = rhs + torch.cat([-gy[..., :1, :], gy[..., :-1, :] - gy[..., 1:, :]], dim=-2)
    c_h = _dct_matrix(h, grad_x.dtype, grad_x.device)
    c_w = _dct_matrix(w, grad_x.dtype, grad_x.device)
    spectrum = torch.matmul(torch.matmul(c_h, rhs), c_w.t())
    spectrum = spectrum * _inverse_eigenvalues(h, w, grad_x.dtype, grad_x.device)
    return torch.matmul(torch.matmul(c_h.t(), spectrum), c_w)
