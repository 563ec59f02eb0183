"""Settings of the angle stage, each field documented and checked once here: :class:`Histogram` (how the entropy
is estimated) and :class:`AngleSearch` (how the angle is searched), shared by every entry point and the layer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._checks import check_eps, check_thresholds
from ..chromaticity.log_chromaticity import DEFAULT_DARK, DEFAULT_EPS, DEFAULT_SATURATED
from .prior import DEFAULT_PRIOR, AnglePrior

__all__ = [
    "DEFAULT_BINS", "DEFAULT_CHROMA_POOL", "DEFAULT_COARSE_STEP", "DEFAULT_ESTIMATOR", "DEFAULT_FALLBACK_ANGLE",
    "DEFAULT_FINE_BINS", "DEFAULT_MAX_PIXELS", "DEFAULT_REFINE", "DEFAULT_SPAN", "DEFAULT_STEP",
    "DEFAULT_TEMPERATURE", "DEFAULT_WINDOW", "ESTIMATORS", "AngleSearch", "Histogram",
]  # fmt: skip

ESTIMATORS = ("fixed", "finlayson")
"""The entropy estimators (see :mod:`illuminv_torch.angle.histogram`)."""
# the defaults of the fields below (documented on the classes)
DEFAULT_ESTIMATOR = "fixed"
DEFAULT_BINS = 128
DEFAULT_SPAN = 2.0
DEFAULT_FINE_BINS = 512
DEFAULT_MAX_PIXELS = 16384
DEFAULT_CHROMA_POOL = 2
DEFAULT_STEP = 0.5
DEFAULT_COARSE_STEP = 2.0
DEFAULT_REFINE = 3.5
DEFAULT_WINDOW = 3.0
DEFAULT_TEMPERATURE = 0.01
DEFAULT_FALLBACK_ANGLE = 120.0


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class Histogram:
    """How the angle stage samples chromaticity points, bins them and estimates the entropy of their projection.

    Attributes:
        bins: cells per axis of the 2-D soft histogram, an int ``>= 4`` (default 128).
        span: half-width of the histogram in total standard deviations of the masked chromaticity, ``> 0``
            (default 2).
        fine_bins: 1-D bins across the histogram's width of the per-pixel entropy (the fine stage of a search,
            ``entropy_curve(method="pixels")``), an int ``>= 4`` (default 512).
        max_pixels: images with more pixels are subsampled on a regular grid
            (:func:`~illuminv_torch.angle.histogram.subsample_step`), an int ``>= 1`` or ``None`` for every
            pixel (default 16384).
        chroma_pool: 2 (default): the search, the tracker and the calibration use the mean colours of 2 x 2
            blocks, the chroma resolution of JPEG's 4:2:0 subsampling (finer chroma does not exist in such a
            file, only its noise and block artefacts); 1: single pixels, the search of the paper. The entropy
            curve and histogram functions always use single pixels.
        estimator: ``"fixed"`` (default; differential entropy with one bin width per image) or ``"finlayson"``
            (Finlayson et al. 2009: 90 % trimming, Scott's-rule bins), see :mod:`illuminv_torch.angle.histogram`.
        eps: floor before the logarithm, ``> 0`` (see :func:`~illuminv_torch.chromaticity.log_chromaticity`).
        dark: chromaticity-mask dark threshold (see :func:`~illuminv_torch.chromaticity.chromaticity_mask`).
        saturated: chromaticity-mask saturation threshold, ``0 <= dark < saturated <= 1``.

    Raises:
        ValueError: a field out of its range (the message names the field).

    Example:
        >>> Histogram(bins=64).bins
        64
    """

    bins: int = DEFAULT_BINS
    span: float = DEFAULT_SPAN
    fine_bins: int = DEFAULT_FINE_BINS
    max_pixels: int | None = DEFAULT_MAX_PIXELS
    chroma_pool: int = DEFAULT_CHROMA_POOL
    estimator: str = DEFAULT_ESTIMATOR
    eps: float = DEFAULT_EPS
    dark: float = DEFAULT_DARK
    saturated: float = DEFAULT_SATURATED

    def __post_init__(self) -> None:
        if not _is_int(self.bins) or self.bins < 4:
            raise ValueError(f"bins must be an int >= 4, got {self.bins!r}")
        if not self.span > 0.0:
            raise ValueError(f"span must be > 0, got {self.span}")
        if not _is_int(self.fine_bins) or self.fine_bins < 4:
            raise ValueError(f"fine_bins must be an int >= 4, got {self.fine_bins!r}")
        if self.max_pixels is not None and (not _is_int(self.max_pixels) or self.max_pixels < 1):
            raise ValueError(f"max_pixels must be None or an int >= 1, got {self.max_pixels!r}")
        if not _is_int(self.chroma_pool) or self.chroma_pool not in (1, 2):
            raise ValueError(
                f"chroma_pool must be 1 (every pixel) or 2 (2 x 2 blocks, 4:2:0 chroma), got {self.chroma_pool!r}"
            )
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        check_eps(self.eps)
        check_thresholds(self.dark, self.saturated)


@dataclass(frozen=True)
class AngleSearch:
    """How the invariant angle is searched on the entropy curve (Sec. III-B, :mod:`illuminv_torch.angle.search`).

    Attributes:
        step: resolution of the fine sweep and of windowed searches in degrees, refined further by a parabola
            (default 0.5), at most ``refine`` and ``window``.
        coarse_step: spacing of the coarse sweep of ``[0, 180)`` in degrees, at most 90 (default 2).
        refine: half-width of the fine sweep around the coarse curve's parabolic minimum in degrees (default 3.5).
        window: half-width of a windowed search around a ``center`` and of the tracker's window in degrees
            (default 3); the tracker's full sweeps refine over ``+- window`` too.
        soft: return the differentiable soft argmin of the (fine) curve, the ``softmax(-H / temperature)``-
            weighted circular mean of the angles, instead of the hard minimum (default ``False``).
        temperature: soft-argmin temperature in nats of entropy, ``> 0`` (default 0.01): small against the rise
            of the curve over the fine window, so the weight sits on the few angles next to the minimum while
            the result stays a smooth function of the image.
        prior: an :class:`~illuminv_torch.angle.AnglePrior` whose penalty is added to every curve the search
            minimises (default :data:`~illuminv_torch.angle.DEFAULT_PRIOR`, the angle of sRGB images), or
            ``None`` for the plain entropy search of the paper (linear or raw-sensor input).
        fallback_angle: angle in degrees of achromatic images, where no direction is better than another (and of
            a camera without a chromatic frame); default 120, close to the closed-form angle of typical
            narrow-band cameras (122.4 deg for peaks 610/540/450 nm, band ratios).

    Raises:
        ValueError: a field out of its range (the message names the field).
        TypeError: ``prior`` is neither an :class:`~illuminv_torch.angle.AnglePrior` nor ``None``.

    Example:
        >>> AngleSearch(prior=None).window
        3.0
    """

    step: float = DEFAULT_STEP
    coarse_step: float = DEFAULT_COARSE_STEP
    refine: float = DEFAULT_REFINE
    window: float = DEFAULT_WINDOW
    soft: bool = False
    temperature: float = DEFAULT_TEMPERATURE
    prior: AnglePrior | None = DEFAULT_PRIOR
    fallback_angle: float = DEFAULT_FALLBACK_ANGLE

    def __post_init__(self) -> None:
        for name in ("step", "coarse_step", "window", "refine", "temperature"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (
                isinstance(value, (int, float)) and math.isfinite(value) and value > 0
            ):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.coarse_step > 90.0:
            raise ValueError(f"coarse_step must be <= 90 degrees, got {self.coarse_step}")
        if self.step > self.refine:
            raise ValueError(f"step ({self.step}) must not exceed refine ({self.refine})")
        if self.step > self.window:
            raise ValueError(f"step ({self.step}) must not exceed window ({self.window})")
        if self.prior is not None and not isinstance(self.prior, AnglePrior):
            raise TypeError(f"prior must be an AnglePrior or None, got {type(self.prior).__name__}")
        value = self.fallback_angle
        if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ValueError(f"fallback_angle must be a finite number of degrees, got {value!r}")
        object.__setattr__(self, "soft", bool(self.soft))
