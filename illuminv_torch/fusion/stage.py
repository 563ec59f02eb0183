r"""The layer's fusion stage: the brightness mask :math:`M`, the fusion of :math:`\nu` and :math:`I'` (eq. 14 or
the trust fusion) and, before the Wiener stage, the optional shadow compensation of :math:`f`."""

from __future__ import annotations

import torch

from .._learnable import LEARNABLE_FUSION, LearnableValues
from .fuse import fuse
from .mask import brightness_mask
from .settings import FusionSettings
from .shadow_field import compensate_shadows
from .trust import trust_fuse

__all__ = ["Fusion"]


class Fusion(LearnableValues):
    r""":math:`I''` from :math:`\nu`, :math:`I'` and the brightness mask :math:`M = G_\sigma * g` (eq. 14).

    With ``settings.normalize="output"`` (default) the trust fusion
    (:func:`~illuminv_torch.fusion.trust_fuse`),

    .. math::
        I'' = \mathrm{std}\bigl(w_\nu \nu + w_{I'}\, t\, M\, (I' - \overline{I'})\bigr),

    with :math:`t` the per-image trust in :math:`I'`; with ``normalize=True`` eq. 14 on standardised terms,
    :math:`I'' = \hat\nu (1 - M) + \hat I' M` (:func:`~illuminv_torch.fusion.fuse`, the paper preset). The
    mask :math:`\sigma` is a fraction of the shorter image side. Before the Wiener stage, :meth:`compensate`
    lifts the plateaus of cast shadows from :math:`f` where the image shows shadow evidence :math:`g`
    (:func:`~illuminv_torch.fusion.compensate_shadows`; ``settings.shadow_compensation``, on by default with the
    trust fusion) and the trust becomes :math:`t g`: without shadow evidence no :math:`I'` is mixed in, so the
    learnable ``mask_sigma`` and ``fusion_weights`` learn from images with shadow evidence only.

    Args:
        settings: the :class:`~illuminv_torch.fusion.FusionSettings`.
        chromaticity: the log-chromaticity of the shadow compensation.
        eps: the offset of :math:`f` (the Wiener settings' ``eps``).
        learnable: the names of :data:`LEARNABLE_FUSION` to learn.

    Shape:
        - nu, shadow_free, mask: :math:`(B, 1, H, W)`; trust: :math:`(B,)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> stage = Fusion()
        >>> nu, sf = torch.randn(2, 1, 16, 16), torch.randn(2, 1, 16, 16)
        >>> mask = stage.mask(torch.rand(2, 1, 16, 16))
        >>> stage(nu, sf, mask, torch.ones(2)).shape
        torch.Size([2, 1, 16, 16])
    """

    def __init__(
        self,
        settings: FusionSettings = FusionSettings(),  # noqa: B008 (frozen settings)
        chromaticity: str = "band_ratio",
        eps: float = 1.0 / 255.0,
        learnable: tuple[str, ...] = (),
    ) -> None:
        values = {"mask_sigma": settings.mask_sigma, "fusion_weights": settings.resolved_weights}
        super().__init__(values, LEARNABLE_FUSION, learnable)
        self.settings, self.chromaticity, self.eps = settings, chromaticity, eps

    def compensate(
        self, f: torch.Tensor, x: torch.Tensor, angle: torch.Tensor, trust: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        r"""``(f, trust)``: :math:`\tilde f` with the cast shadows lifted and the trust :math:`t g`, or both as
        given (compensation off, grey input, or images under 2 px a side)."""
        weight = self.settings.resolved_shadow_compensation
        if weight == 0 or x.shape[1] != 3 or min(x.shape[-2:]) < 2:
            return f, trust
        f, trust = compensate_shadows(f, x, angle, trust * weight, self.chromaticity, self.eps)
        return f, trust / weight

    def mask(self, grey: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        """:math:`M` of the grey (or RGB) image, 0 for the images where ``keep`` is false."""
        sigma = self.value("mask_sigma")
        return brightness_mask(grey, sigma.reshape(()) if isinstance(sigma, torch.Tensor) else sigma, keep=keep)

    def forward(
        self,
        nu: torch.Tensor,
        shadow_free: torch.Tensor,
        mask: torch.Tensor,
        trust: torch.Tensor,
        untrusted: torch.Tensor | None = None,
    ) -> torch.Tensor:
        weights = self.value("fusion_weights")
        if self.settings.trust:
            return trust_fuse(nu, shadow_free, mask, trust, weights)
        return fuse(nu, shadow_free, mask, weights, self.settings.normalize, untrusted)
