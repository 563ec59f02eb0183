"""The settings of the Wiener stage (Section III-A), one frozen object shared by the layer and its configuration."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .._checks import check_eps, check_positive, check_solver
from .cutoff import DEFAULT_CUTOFF

__all__ = ["Solver", "WienerSettings"]

Solver = Literal["auto", "tridiagonal", "spectral"]

@dataclass(frozen=True)
class WienerSettings:
    r"""How the layer computes :math:`f` (eq. 2) and :math:`\nu` (eq. 4-7).

    Args:
        lam: :math:`\lambda` of eq. 7 in pixels (paper: 0.5); ``None`` (default) derives it from ``cutoff`` and
            the image width (:func:`~illuminv_torch.wiener.lambda_for_cutoff`).
        cutoff: Wiener cut-off in cycles per image width (default
            :data:`~illuminv_torch.wiener.cutoff.DEFAULT_CUTOFF`); used when ``lam`` is ``None``.
        gamma, eps, linearize, solver: as in :func:`~illuminv_torch.wiener.wiener_decompose`.

    Raises:
        ValueError: ``lam`` (when given), ``cutoff``, ``gamma`` or ``eps`` not a finite number > 0; an unknown
            ``solver``, or ``"tridiagonal"`` with :math:`\gamma \ne 2`.
        TypeError: ``linearize`` not a bool.

    Example:
        >>> WienerSettings(lam=0.5).lam
        0.5
    """

    lam: float | None = None
    cutoff: float = DEFAULT_CUTOFF
    gamma: float = 2.0
    eps: float = 1.0 / 255.0
    linearize: bool = False
    solver: Solver = "auto"

    def __post_init__(self) -> None:
        if self.lam is None:
            check_positive(self.cutoff, "cutoff")
        else:
            check_positive(self.lam, "lam")
        check_positive(self.gamma, "gamma")
        check_eps(self.eps)
        if not isinstance(self.linearize, bool):
            raise TypeError(f"linearize must be True or False, got {self.linearize!r}")
        check_solver(self.solver, self.gamma)
