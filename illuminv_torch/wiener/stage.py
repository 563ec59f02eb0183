r"""The layer's first stage: the Wiener reflectance :math:`\nu` of a log image (Sec. III-A, eq. 2-7)."""

from __future__ import annotations

import torch

from .._learnable import LEARNABLE_REFLECTANCE, LearnableValues
from .cutoff import lambda_for_cutoff
from .decompose import decompose_log, reflectance_log
from .settings import WienerSettings

__all__ = ["Reflectance"]


class Reflectance(LearnableValues):
    r""":math:`\nu = (f - \mu_x) + (f - \mu_y)` of a log image :math:`f`, with :math:`\mu` the solution of eq. 7,

    .. math::
        (\lambda I + D^\top D)\,\mu = \lambda f

    along every row (:math:`\mu_x`) and every column (:math:`\mu_y`), or of eq. 4 for :math:`\gamma \ne 2`.
    :math:`\lambda` is ``settings.lam`` in pixels or, with ``lam=None``, follows from the cut-off in cycles per
    image width (:func:`~illuminv_torch.wiener.lambda_for_cutoff`), so that one setting serves every resolution.

    Args:
        settings: the :class:`~illuminv_torch.wiener.WienerSettings` (``lam`` or ``cutoff``, ``gamma``,
            ``solver``; ``eps`` and ``linearize`` belong to :math:`f`, computed before this stage).
        learnable: the names of :data:`LEARNABLE_REFLECTANCE` to learn (``"cutoff"`` with ``lam=None``,
            ``"lam"`` with ``lam`` in pixels); a learnable :math:`\gamma` takes the spectral path (eq. 4).

    Shape:
        - Input: :math:`f`, :math:`(B, 1, H, W)`.
        - Output: :math:`\nu`, :math:`(B, 1, H, W)`.

    Example:
        >>> stage = Reflectance(WienerSettings(lam=0.5))
        >>> stage(torch.zeros(1, 1, 8, 8)).abs().max().item()
        0.0
    """

    def __init__(
        self, settings: WienerSettings = WienerSettings(), learnable: tuple[str, ...] = ()  # noqa: B008 (frozen)
    ) -> None:
        values = {
            "lam": None if settings.lam is None else float(settings.lam),
            "cutoff": float(settings.cutoff),
            "gamma": float(settings.gamma),
        }
        super().__init__(values, LEARNABLE_REFLECTANCE, learnable)
        self.settings = settings

    def lam_gamma(self, width: int, dtype: torch.dtype) -> tuple[float | torch.Tensor, float | torch.Tensor]:
        """``(lambda, gamma)`` for an image ``width`` pixels wide (learnable ones as 0-d tensors of ``dtype``)."""
        gamma, lam = self.value("gamma"), self.value("lam")
        if isinstance(gamma, torch.Tensor):
            gamma = gamma.to(dtype).reshape(())
        if lam is None:
            cutoff = self.value("cutoff")
            if isinstance(cutoff, torch.Tensor):
                cutoff = cutoff.to(dtype).reshape(())
            lam = lambda_for_cutoff(cutoff, width, gamma)
        if isinstance(lam, torch.Tensor):
            lam = lam.to(dtype).reshape(())
        return lam, gamma

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        lam, gamma = self.lam_gamma(f.shape[-1], f.dtype)
        return reflectance_log(f, lam, gamma, self.settings.solver)

    def decompose(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        r"""``(mu_x, mu_y, nu)`` of :math:`f`, the illuminances as well as :math:`\nu`."""
        lam, gamma = self.lam_gamma(f.shape[-1], f.dtype)
        return decompose_log(f, lam, gamma, self.settings.solver)
