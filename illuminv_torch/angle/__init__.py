"""Angle stage: entropy of the projected log-chromaticity, the invariant-angle search, and its tracking.

Angles are in degrees; ``theta`` is the projection direction of eq. 13 that removes illumination
(:mod:`illuminv_torch.chromaticity.projection`). Settings: :class:`Histogram` and :class:`AngleSearch`.
"""

from .histogram import METHODS, ChromaHistogram, chroma_histogram, entropy_curve, entropy_from_histogram
from .prior import DEFAULT_PRIOR, DEFAULT_PRIOR_STRENGTH, SRGB_PRIOR_ANGLE, AnglePrior
from .search import (
    CONFIDENCE_EXCLUSION,
    CONFIDENCE_SCALE,
    TRUSTED_CONFIDENCE,
    AngleEstimate,
    full_sweep_size,
    invariant_angle,
)
from .settings import (
    DEFAULT_BINS,
    DEFAULT_CHROMA_POOL,
    DEFAULT_COARSE_STEP,
    DEFAULT_ESTIMATOR,
    DEFAULT_FALLBACK_ANGLE,
    DEFAULT_FINE_BINS,
    DEFAULT_MAX_PIXELS,
    DEFAULT_REFINE,
    DEFAULT_SPAN,
    DEFAULT_STEP,
    DEFAULT_TEMPERATURE,
    DEFAULT_WINDOW,
    ESTIMATORS,
    AngleSearch,
    Histogram,
)
from .stage import InvariantAngle
from .tracking import TRACKING_MODES, AngleTracker, CameraAngle, estimate_camera_angle

__all__ = [
    "CONFIDENCE_EXCLUSION", "CONFIDENCE_SCALE", "DEFAULT_BINS", "DEFAULT_CHROMA_POOL", "DEFAULT_COARSE_STEP",
    "DEFAULT_ESTIMATOR", "DEFAULT_FALLBACK_ANGLE", "DEFAULT_FINE_BINS", "DEFAULT_MAX_PIXELS", "DEFAULT_PRIOR",
    "DEFAULT_PRIOR_STRENGTH", "DEFAULT_REFINE", "DEFAULT_SPAN", "DEFAULT_STEP", "DEFAULT_TEMPERATURE",
    "DEFAULT_WINDOW", "ESTIMATORS", "METHODS", "SRGB_PRIOR_ANGLE", "TRACKING_MODES", "TRUSTED_CONFIDENCE",
    "AngleEstimate", "AnglePrior", "AngleSearch", "AngleTracker", "CameraAngle", "ChromaHistogram", "Histogram",
    "InvariantAngle", "chroma_histogram", "entropy_curve", "entropy_from_histogram", "estimate_camera_angle",
    "full_sweep_size", "invariant_angle",
]  # fmt: skip
