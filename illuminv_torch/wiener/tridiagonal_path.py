r"""The Wiener solve of eq. 7 as banded (tridiagonal) solves along one image axis.

Eq. 7: :math:`(\lambda I + D^\top D)\,\mu = \lambda f` with :math:`D` the :math:`(n-1)\times n` forward
difference. :math:`D^\top D` is the Neumann second difference, so the matrix has off-diagonals :math:`-1` and
diagonal :math:`[\lambda+1, \lambda+2, \dots, \lambda+2, \lambda+1]` (for :math:`n = 1`, :math:`D` is empty and
the matrix is :math:`\lambda`). Eq. 5-6 print :math:`+\partial^2/\partial x^2`; the discretisation of eq. 7 is
:math:`\lambda I - \partial^2/\partial x^2`, a sign typo in eq. 5-6 — eq. 7 is the one implemented.

For a Python-float :math:`\lambda` the matrix is the same for every row of every image, so its factorisation is
computed once per ``(n, lambda, dtype, device)`` in float64 and cached, and :math:`\lambda` is folded into the
first sweep; the backward is the same operator again (the matrix is symmetric). A tensor :math:`\lambda`
(one per batch element, possibly learnable) goes through the general :func:`solve_tridiagonal`, whose adjoint
also gives :math:`\partial \mu / \partial \lambda`.
"""

from __future__ import annotations

import functools

import torch

from ..linalg.tridiagonal import Factorization, solve_tridiagonal, substitute

__all__ = ["wiener_diagonal", "solve_axis_tridiagonal"]


def wiener_diagonal(n: int, lam: float | torch.Tensor) -> list[float] | torch.Tensor:
    """Main diagonal of :math:`\\lambda I + D^\\top D` (Neumann ends), as floats or broadcast against ``lam``."""
    if isinstance(lam, torch.Tensor):
        dtd = torch.full((n,), 2.0, dtype=lam.dtype, device=lam.device)
        dtd[0] = dtd[-1] = 1.0
        if n == 1:
            dtd[0] = 0.0
        return lam[..., None] + dtd
    if n == 1:
        return [lam]
    return [lam + 1.0] + [lam + 2.0] * (n - 2) + [lam + 1.0]


@functools.lru_cache(maxsize=64)
def _cached_factorization(n: int, lam: float, dtype: torch.dtype, device: torch.device) -> Factorization:
    diag = wiener_diagonal(n, lam)
    pivots = [diag[0]]
    for i in range(n - 1):
        pivots.append(diag[i + 1] - 1.0 / pivots[i])  # b_i - a_i c_{i-1} / m_{i-1} with a = c = -1
    inv = [1.0 / m for m in pivots]
    # With a_i = c_i = -1: q_i = -a_i / m_i = 1 / m_i and -c_i / m_i = 1 / m_i (see factorize()).
    q_list = [0.0] + inv[1:]
    negcp_list = inv[:-1] + [0.0]
    scale = torch.tensor([lam * v for v in inv], dtype=torch.float64).to(dtype=dtype, device=device)
    zeros = torch.zeros(n, dtype=dtype, device=device)
    return Factorization(scale, zeros, zeros, q_list, negcp_list)


class _ConstantSymmetricSolve(torch.autograd.Function):
    """``mu = lam * A^{-1} rhs`` for the cached constant matrix; symmetric, so backward is the same solve."""

    @staticmethod
    def forward(ctx, rhs, fact):  # type: ignore[override]
        ctx.fact = fact
        return substitute(fact, rhs)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        return _ConstantSymmetricSolve.apply(grad, ctx.fact), None


def solve_axis_tridiagonal(f: torch.Tensor, lam: float | torch.Tensor, dim: int) -> torch.Tensor:
    r"""Solve eq. 7 along ``dim`` (``-1``: rows, giving :math:`\mu_x`; ``-2``: columns, :math:`\mu_y`).

    Args:
        f: log image, shape :math:`(B, 1, H, W)`.
        lam: :math:`\lambda > 0`, a float or a tensor of shape :math:`(B,)` (per image).
        dim: ``-1`` or ``-2``.

    Returns:
        :math:`\mu`, shape :math:`(B, 1, H, W)` (a strided view; values are exact up to rounding).
    """
    x = f if dim == -1 else f.transpose(-1, -2)
    n = x.shape[-1]
    if isinstance(lam, torch.Tensor):
        lam_b = lam.reshape(-1, 1, 1).to(x.dtype)  # (B, 1, 1) against (B, 1, rows)
        diag = wiener_diagonal(n, lam_b)  # (B, 1, 1, n)
        band = torch.full((n - 1,), -1.0, dtype=x.dtype, device=x.device)
        mu = solve_tridiagonal(band, diag, band, lam_b[..., None] * x)
    else:
        mu = _ConstantSymmetricSolve.apply(x, _cached_factorization(n, float(lam), x.dtype, x.device))
    return mu if dim == -1 else mu.transpose(-1, -2)
