r"""The layer's angle stage: the invariant angle :math:`\theta` of each image, fixed, searched or tracked."""

from __future__ import annotations

from typing import Literal

import torch
from torch import nn

from .._checks import check_chromaticity, check_fixed_angle
from .histogram import achromatic_images
from .search import TRUSTED_CONFIDENCE, invariant_angle
from .settings import AngleSearch, Histogram
from .tracking import AngleTracker

__all__ = ["InvariantAngle", "Tracking"]

Tracking = Literal["off", "streams", "sequence"]


class InvariantAngle(nn.Module):
    r"""The angle :math:`\theta` that minimises the entropy of :math:`I' = \chi' \cdot (\cos\theta, \sin\theta)`.

    Fixed (``fixed_angle``, a calibrated camera), searched per image (``tracking="off"``,
    :func:`~illuminv_torch.angle.invariant_angle`) or tracked across calls (``tracking="streams"`` or
    ``"sequence"``, :class:`~illuminv_torch.angle.AngleTracker`); ``chromaticity``, ``search`` and ``histogram``
    as there. An image is *untrusted* (the layer uses no :math:`I'` for it) when it is achromatic or its angle's
    confidence is below :data:`~illuminv_torch.angle.TRUSTED_CONFIDENCE`.

    Returns:
        ``(angle, entropy, untrusted)``: :math:`(B,)` degrees, the curve searched last :math:`(B, A)` (``A = 0``
        for a fixed angle or grey input) and :math:`(B,)` bool.

    Example:
        >>> angle, entropy, untrusted = InvariantAngle(fixed_angle=120.0)(torch.rand(2, 3, 16, 16))
        >>> angle.tolist()
        [120.0, 120.0]
    """

    def __init__(
        self,
        fixed_angle: float | None = None,
        tracking: Tracking = "off",
        chromaticity: str = "band_ratio",
        search: AngleSearch = AngleSearch(),
        histogram: Histogram = Histogram(),
    ) -> None:
        super().__init__()
        if tracking not in ("off", "streams", "sequence"):
            raise ValueError(f"tracking must be 'off', 'streams' or 'sequence', got {tracking!r}")
        check_chromaticity(chromaticity)
        if not isinstance(search, AngleSearch):
            raise TypeError(f"search must be an AngleSearch, got {type(search).__name__}")
        if not isinstance(histogram, Histogram):
            raise TypeError(f"histogram must be a Histogram, got {type(histogram).__name__}")
        self.fixed_angle = None if fixed_angle is None else check_fixed_angle(fixed_angle)
        self.tracking, self.chromaticity, self.search, self.histogram = tracking, chromaticity, search, histogram
        tracks = tracking != "off" and fixed_angle is None
        self.tracker = AngleTracker(tracking, chromaticity=chromaticity, search=search, histogram=histogram) if tracks else None

    def reset(self) -> None:
        """Forget the tracked angles: the next call runs a full sweep for every stream."""
        if self.tracker is not None:
            self.tracker.reset()

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        b = x.shape[0]
        if x.shape[1] == 1:
            return x.new_zeros(b), x.new_zeros(b, 0), torch.ones(b, dtype=torch.bool, device=x.device)
        if self.fixed_angle is not None:
            angle = torch.full((b,), self.fixed_angle, dtype=x.dtype, device=x.device)
            return angle, x.new_zeros(b, 0), achromatic_images(x, self.histogram)
        if self.tracker is not None:
            found = self.tracker(x)
        else:
            found = invariant_angle(x, None, None, self.chromaticity, self.search, self.histogram)
        return found.angle, found.entropy, found.achromatic | (found.confidence < TRUSTED_CONFIDENCE)
