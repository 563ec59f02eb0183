r"""A prior on the invariant angle: the angle colour science gives to sRGB images.

The invariant direction ``e`` of eq. 12 depends on the camera's sensors only. An sRGB image (a camera's JPEG
engine, any colour-managed image) has been white-balanced (a diagonal gain, which shifts the log-chromaticity and
leaves the direction alone) and colour-corrected to the sRGB primaries, so its effective sensors are close to the
sRGB colour-matching functions (the CIE 1931 2-deg observer through the XYZ -> linear-sRGB matrix of
IEC 61966-2-1), and its invariant angle is nearly a constant of the standard, :data:`SRGB_PRIOR_ANGLE`: the
direction that best removes the shadow steps of reflectance spectra under daylight and skylight seen through
those sensors (derived in ``tests/bench.py:srgb_invariant_angle``, checked by ``tests/test_angle_prior.py``).

The prior is a penalty in nats added to the entropy curve, smooth and 180-periodic:

.. math:: \mathrm{prior}(\theta) = s \sin^2(\theta - \theta_p)

so the hard and soft argmin, the tracker and the calibration all minimise ``H(theta) + prior(theta)`` and stay
differentiable. It pulls the search away from far, wrong minima and leaves the near ones to the data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

__all__ = ["DEFAULT_PRIOR", "DEFAULT_PRIOR_STRENGTH", "SRGB_PRIOR_ANGLE", "AnglePrior"]

SRGB_PRIOR_ANGLE = 119.3
"""Degrees: the invariant band-ratio angle of sRGB images, derived from colour science (module docstring)."""
DEFAULT_PRIOR_STRENGTH = 16.0
"""Nats at 90 deg from the prior angle (``16 sin^2(theta - angle)``: 0.12 nats at 5 deg, 0.48 at 10 deg);
chosen on the tuning seeds of the synthetic bench (``docs/shadow_free.md``)."""


@dataclass(frozen=True)
class AnglePrior:
    """A prior on the invariant angle: the penalty ``strength * sin^2(theta - angle)`` (nats) added to the
    entropy curve before its minimum is taken.

    Attributes:
        angle: the prior's band-ratio angle in degrees (stored reduced to ``[0, 180)``); default
            :data:`SRGB_PRIOR_ANGLE`. A search on ``chromaticity="geometric_mean"`` chromaticity converts it to that
            convention (:func:`prior_for_chromaticity`).
        strength: the penalty at 90 deg from ``angle`` in nats, ``>= 0``; default :data:`DEFAULT_PRIOR_STRENGTH`.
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
            chromaticity: the convention of ``angles`` (:func:`prior_for_chromaticity`); default ``"band_ratio"``.

        Returns:
            The penalty in the dtype of ``angles``.
        """
        angle = self.angle if chromaticity == "band_ratio" else prior_for_chromaticity(self, chromaticity).angle
        return self.strength * torch.sin(torch.deg2rad(angles - angle)).square()


DEFAULT_PRIOR = AnglePrior()
"""The prior of the library's defaults (sRGB images): :data:`SRGB_PRIOR_ANGLE`, :data:`DEFAULT_PRIOR_STRENGTH`.
Pass ``prior=None`` for linear or raw-sensor input, whose angle is the sensor's own."""


def prior_for_chromaticity(prior: AnglePrior | None, chromaticity: str) -> AnglePrior | None:
    """The prior in the angle convention of the log-chromaticity ``chromaticity``.

    :attr:`AnglePrior.angle` is a band-ratio angle (``chi = (log R/B, log G/B)``, the library's default). The
    projection ``cos theta chi_1 + sin theta chi_2`` is the linear functional ``M^T d(theta)`` of ``log rho``
    with ``M = [[1, 0, -1], [0, 1, -1]]``; the same functional in the ``"geometric_mean"`` coordinates
    ``chi = U log rho`` (:data:`~illuminv_torch.chromaticity.GEOMETRIC_MEAN_BASIS`) has the direction
    ``U M^T d(theta)``, whose angle is returned (e.g. 119.3 -> 154.0 deg).
    """
    if prior is None or chromaticity == "band_ratio":
        return prior
    from ..chromaticity.log_chromaticity import GEOMETRIC_MEAN_BASIS

    t = math.radians(prior.angle)
    w = (math.cos(t), math.sin(t), -math.cos(t) - math.sin(t))  # M^T d, a functional of log rho
    u = GEOMETRIC_MEAN_BASIS.tolist()
    x, y = (sum(a * b for a, b in zip(row, w)) for row in u)
    return AnglePrior(math.degrees(math.atan2(y, x)), prior.strength)
