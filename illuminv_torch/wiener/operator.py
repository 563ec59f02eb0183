r"""The matrix of eq. 7, :math:`\lambda I + D^\top D`, along one image axis of length :math:`n`.

:math:`D` is the :math:`(n-1) \times n` forward difference, so the diagonal is
:math:`[\lambda+1, \lambda+2, \dots, \lambda+2, \lambda+1]` and the off-diagonals :math:`-1` (:math:`n = 1`:
:math:`\lambda`). Eq. 5-6 print :math:`+\partial^2/\partial x^2`; eq. 7 discretises :math:`\lambda I -
\partial^2/\partial x^2`, a sign typo in eq. 5-6 — eq. 7 is the one implemented.
"""

from __future__ import annotations

import torch

__all__ = ["wiener_diagonal", "wiener_matrix"]


def wiener_diagonal(n: int, lam: float | torch.Tensor) -> list[float] | torch.Tensor:
    r"""Main diagonal of :math:`\lambda I + D^\top D`: ``n`` floats, or a ``lam.shape + (n,)`` tensor."""
    if isinstance(lam, torch.Tensor):
        dtd = torch.full((n,), 2.0, dtype=lam.dtype, device=lam.device)
        dtd[0] = dtd[-1] = 1.0
        if n == 1:
            dtd[0] = 0.0
        return lam[..., None] + dtd
    if n == 1:
        return [lam]
    return [lam + 1.0] + [lam + 2.0] * (n - 2) + [lam + 1.0]


def wiener_matrix(n: int, lam: float) -> torch.Tensor:
    r"""The dense :math:`n \times n` matrix :math:`\lambda I + D^\top D` in float64.

    Example:
        >>> wiener_matrix(3, 0.5)
        tensor([[ 1.5000, -1.0000,  0.0000],
                [-1.0000,  2.5000, -1.0000],
                [ 0.0000, -1.0000,  1.5000]], dtype=torch.float64)
    """
    a = torch.diag(torch.tensor(wiener_diagonal(n, lam), dtype=torch.float64))
    if n > 1:
        band = torch.ones(n - 1, dtype=torch.float64)
        a -= torch.diag(band, 1) + torch.diag(band, -1)
    return a
