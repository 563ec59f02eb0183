"""A prior on the invariant angle: what colour science says the angle of an sRGB image is (issue 11).

The invariant direction ``e`` of eq. 12 depends on the camera's sensors only. An image that went through a
camera's JPEG engine (or any colour-managed sRGB image) has been white-balanced (a diagonal gain: it shifts the
log-chromaticity by a constant and leaves the direction alone) and colour-corrected to the sRGB primaries, so
its effective sensors are close to the sRGB colour-matching functions whatever the camera was: the CIE 1931
2-deg observer through the XYZ -> linear-sRGB matrix of IEC 61966-2-1. The invariant angle of such images is
then nearly a constant of the standard, :data:`SRGB_PRIOR_ANGLE`.

Derivation of :data:`SRGB_PRIOR_ANGLE` (recomputed from colour-science data, independently of the entropy
search, by ``tests/test_angle_prior.py`` through ``tests/bench.py:srgb_invariant_angle``): sensors = the sRGB
colour-matching functions; reflectances = the 18 chromatic ColorChecker patches (BabelColor average) and 200
random smooth spectra of the bench; sun = CIE daylight 4500-6500 K or Planckian 5000-6500 K, sky = CIE daylight
or Planckian 9000-20000 K; lit = sun + sky, shadow = sky alone at 25-60 % of the lit luminance; white balance
of the lit light to D65; five exposure levels; the sRGB curve. For every material the shadow step ``delta`` of
the band-ratio chromaticity between its shadowed and lit colour is formed, and the angle is the direction that
removes all steps best: the smallest eigenvector of ``sum delta delta^T / |delta|^2`` (the truth of the bench),
119.3 deg. Variants of the recipe (no white balance, ColorChecker only, daylight only, other exposures) stay
within 118.8-120.7 deg; the true angles of the bench's scenes with a colour-correction matrix (``tests/bench.py``,
``"+ccm"``) centre at 117-119 deg, those of the raw sensor families at 115-117 deg (``docs/shadow_free.md``).

What a scene-independent prior cannot do: the angle that removes a given scene's shadow scatters around that
centre by several degrees (median 4-6 deg on the bench's scenes, 11-17 deg at the 90th percentile), because
broadband sensors and the sRGB curve make the materials' shadow steps non-parallel. The prior pulls the
entropy search away from the far, wrong minima (the textures of grass) and leaves the near ones to the data.

The prior is a penalty in nats added to the entropy curve, ``strength * sin^2(theta - angle)``: 0 at the prior
angle, ``strength`` at 90 deg from it, smooth and 180-periodic, so the hard and soft argmin, the tracker and the
calibration all minimise ``H(theta) + penalty(theta)`` and stay differentiable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

__all__ = ["DEFAULT_PRIOR", "DEFAULT_PRIOR_STRENGTH", "SRGB_PRIOR_ANGLE", "AnglePrior"]

SRGB_PRIOR_ANGLE = 119.3
"""Degrees: the invariant band-ratio angle of sRGB images, derived from colour science (module docstring)."""
DEFAULT_PRIOR_STRENGTH = 16.0
"""Nats at 90 deg from the prior angle (``16 sin^2(theta - angle)``: 0.12 nats at 5 deg, 0.48 at 10 deg, so the
search stays within about 10-15 deg of the sRGB angle unless the entropy insists). Chosen on the bench's tuning
seeds (scenes 0-39, cameras 0-7: ``python benchmarks/shadow_free_bench.py --tune-prior 0 0.5 1 2 4 8 1000``, then
``8 12 16 32``) as the strength with the largest share of images within 2 deg over the ``+ccm`` rows (0.12 without
a prior, 0.22 at 8, 0.24 at 12, 0.25 at 16, 0.23 at 32, 0.19 at 1000); the raw rows peaked at 16 too (0.16 ->
0.28). Held-out numbers: ``docs/shadow_free.md``."""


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
