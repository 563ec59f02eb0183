r"""Eq. 7 along one image axis: :math:`(\lambda I + D^\top D)\,\mu = \lambda f` for every row or every column.

The reference, :func:`solve_axis_reference`, solves the matrix of :mod:`~illuminv_torch.wiener.operator` with
:func:`~illuminv_torch.linalg.solve_tridiagonal`; :func:`solve_axis_tridiagonal` uses the blocked fast path
(:mod:`~illuminv_torch.wiener._blocked`) where it applies.
"""

from __future__ import annotations

import torch

from ..linalg import solve_tridiagonal
from ._blocked import solve_blocked
from .operator import wiener_diagonal

__all__ = ["solve_axis_reference", "solve_axis_tridiagonal"]


def solve_axis_reference(f: torch.Tensor, lam: float | torch.Tensor, dim: int) -> torch.Tensor:
    r""":math:`\mu` of eq. 7, :math:`(\lambda I + D^\top D)\,\mu = \lambda f`, along ``dim`` (``-1``: rows, ``-2``:
    columns; a strided view) of ``f`` ``(B, 1, H, W)``; ``lam`` a float or a :math:`()`, :math:`(1,)`, :math:`(B,)`
    tensor."""
    x = f if dim == -1 else f.transpose(-1, -2)
    n = x.shape[-1]
    lam_b = torch.as_tensor(lam, dtype=x.dtype, device=x.device).reshape(-1, 1, 1)  # against (B, 1, rows)
    band = torch.full((n - 1,), -1.0, dtype=x.dtype, device=x.device)
    mu = solve_tridiagonal(band, wiener_diagonal(n, lam_b), band, lam_b[..., None] * x)
    return mu if dim == -1 else mu.transpose(-1, -2)


def solve_axis_tridiagonal(f: torch.Tensor, lam: float | torch.Tensor, dim: int) -> torch.Tensor:
    r"""Eq. 7 along ``dim``: :func:`solve_axis_reference` (same arguments), by the blocked fast path where it applies.

    Example:
        >>> f = torch.rand(2, 1, 8, 48, dtype=torch.float64)
        >>> torch.allclose(solve_axis_tridiagonal(f, 0.5, -1), solve_axis_reference(f, 0.5, -1))
        True
    """
    mu = solve_blocked(f, lam, dim)
    return solve_axis_reference(f, lam, dim) if mu is None else mu
