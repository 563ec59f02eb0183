r"""Fast path of eq. 7 for a float :math:`\lambda` and a length without a blocked form: the cached Thomas sweep.

The matrix :math:`A = \lambda I + D^\top D` (:mod:`~illuminv_torch.wiener.operator`) is the same for every row of
every image, so its factorisation is computed once per ``(n, lambda, dtype, device)`` in float64 and cached, and
:math:`\lambda` is folded into the first sweep; each sweep step is one ``add_`` with a Python-float multiplier.
Since :math:`A` is symmetric the backward is the same solve. Equals the reference
:func:`~illuminv_torch.wiener.tridiagonal_path.solve_axis_reference` up to rounding. Fast path; see
docs/performance.md, Wiener stage.
"""

from __future__ import annotations

import torch

from .._cache import tensor_cache
from ..linalg.tridiagonal import Factorization, substitute
from .operator import wiener_diagonal

__all__ = ["solve_sweep"]


@tensor_cache(maxsize=64)
def _cached_factorization(n: int, lam: float, dtype: torch.dtype, device: torch.device) -> Factorization:
    diag = wiener_diagonal(n, lam)
    pivots = [diag[0]]
    for i in range(n - 1):
        pivots.append(diag[i + 1] - 1.0 / pivots[i])  # b_i - a_i c_{i-1} / m_{i-1} with a = c = -1
    inv = [1.0 / m for m in pivots]
    # With a_i = c_i = -1: q_i = -a_i / m_i = 1 / m_i and -c_i / m_i = 1 / m_i (see linalg.factorize).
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


def solve_sweep(f: torch.Tensor, lam: float, dim: int) -> torch.Tensor:
    """Eq. 7 along ``dim`` (-1 or -2) of ``f`` ``(B, 1, H, W)`` for a float ``lam`` (a strided view of the result)."""
    x = f if dim == -1 else f.transpose(-1, -2)
    mu = _ConstantSymmetricSolve.apply(x, _cached_factorization(x.shape[-1], float(lam), x.dtype, x.device))
    return mu if dim == -1 else mu.transpose(-1, -2)
