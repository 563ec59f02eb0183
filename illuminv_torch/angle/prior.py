r"""A prior on the invariant angle: the angle colour science gives to sRGB images.

The direction ``e`` of eq. 12 depends on the camera's sensors only. An sRGB image has been white-balanced (a
diagonal gain: it shifts the log-chromaticity, not the direction) and colour-corrected to the sRGB primaries,
so its effective sensors are close to the sRGB colour-matching functions (CIE 1931 2-deg observer through the
XYZ -> linear-sRGB matrix of IEC 61966-2-1), and its invariant angle is nearly a constant of the standard,
:data:`SRGB_PRIOR_ANGLE`: the direction that best removes the shadow steps of reflectance spectra under
daylight and skylight seen through those sensors (``tests/bench.py:srgb_invariant_angle``). The prior is a
smooth, 180-periodic penalty in nats added to the entropy curve,

.. math:: \mathrm{prior}(\theta) = s \sin^2(\theta - \theta_p)

so every search minimises ``H(theta) + prior(theta)`` and stays differentiable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

__all__ = ["DEFAULT_PRIOR", "DEFAULT_PRIOR_STRENGTH", "SRGB_PRIOR_ANGLE", "AnglePrior"]

SRGB_PRIOR_ANGLE = 119.3
"""Degrees: the invariant band-ratio angle of sRGB images (module docstring)."""
DEFAULT_PRIOR_STRENGTH = 16.0
"""Nats: the penalty at 90 deg from the prior angle."""


@dataclass(frozen=True)
class AnglePrior:
    """The penalty ``strength * sin^2(theta - angle)`` in nats, added to the entropy curve before its minimum.

    Attributes:
        angle: the band-ratio angle in degrees, stored in ``[0, 180)`` (default :data:`SRGB_PRIOR_ANGLE`);
            converted for ``"geometric_mean"`` chromaticity (:func:`prior_for_chromaticity`).
        strength: the penalty at 90 deg from ``angle`` in nats, ``>= 0`` (default :data:`DEFAULT_PRIOR_STRENGTH`);
            0 gives the plain entropy search.

    Example:
        >>> AnglePrior(120.0, 2.0).penalty(torch.tensor([120.0, 165.0, 210.0]))
        tensor([0.0000, 1.0000, 2.0000])
    """

    angle: float = SRGB_PRIOR_ANGLE
    strength: float = DEFAULT_PRIOR_STRENGTH

    def __post_init__(self) -> None:
        for name in ("angle", "strength"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"AnglePrior.{name} must be a finite number, got {value!r}")
        if self.strength < 0:
            raise ValueError(f"AnglePrior.strength must be >= 0 nats, got {self.strength!r}")
        object.__setattr__(self, "angle", float(self.angle) % 180.0)
        object.__setattr__(self, "strength", float(self.strength))

    def penalty(self, angles: torch.Tensor, chromaticity: str = "band_ratio") -> torch.Tensor:
        r"""The penalty :math:`s \sin^2(\theta - \theta_p)` in nats at ``angles``, differentiable w.r.t. them.

        Args:
            angles: candidate angles in degrees, any shape.
            chromaticity: the convention of ``angles``, ``"band_ratio"`` (default) or ``"geometric_mean"``.

        Returns:
            The penalty in the dtype of ``angles``.
        """
        angle = self.angle if chromaticity == "band_ratio" else prior_for_chromaticity(self, chromaticity).angle
        return self.strength * torch.sin(torch.deg2rad(angles - angle)).square()


DEFAULT_PRIOR = AnglePrior()
"""The prior of the library's defaults, for sRGB images; pass ``prior=None`` for linear or raw-sensor input."""


def prior_for_chromaticity(prior: AnglePrior | None, chromaticity: str) -> AnglePrior | None:
    """The prior in the angle convention of ``chromaticity``.

    The band-ratio projection ``cos theta chi_1 + sin theta chi_2`` is the functional ``M^T d(theta)`` of
    ``log rho``, ``M = [[1, 0, -1], [0, 1, -1]]``; in the ``"geometric_mean"`` coordinates ``chi = U log rho``
    (:data:`~illuminv_torch.chromaticity.GEOMETRIC_MEAN_BASIS`) it has the direction ``U M^T d(theta)``, whose
    angle is returned.

    Example:
        >>> round(prior_for_chromaticity(AnglePrior(119.3), "geometric_mean").angle, 1)
        154.0
    """
    if prior is None or chromaticity == "band_ratio":
        return prior
    from ..chromaticity.log_chromaticity import GEOMETRIC_MEAN_BASIS

    t = math.radians(prior.angle)
    w = (math.cos(t), math.sin(t), -math.cos(t) - math.sin(t))  # M^T d, a functional of log rho
    u = GEOMETRIC_MEAN_BASIS.tolist()
    x, y = (sum(a * b for a, b in zip(row, w)) for row in u)
    return AnglePrior(math.degrees(math.atan2(y, x)), prior.strength)
