"""Chromaticity stage: log-chromaticity (eq. 11-12), its validity mask, and the invariant projection (eq. 13)."""

from .log_chromaticity import (
    CHROMATICITY_KINDS,
    DEFAULT_ACHROMATIC_TOL,
    DEFAULT_DARK,
    DEFAULT_EPS,
    DEFAULT_MIN_CHROMATIC_FRACTION,
    DEFAULT_SATURATED,
    GEOMETRIC_MEAN_BASIS,
    chromatic_pixels,
    chromaticity_mask,
    is_achromatic,
    log_chromaticity,
    mask_and_achromatic,
)
from .projection import (
    projection_weights,
    shadow_free,
)
from .stage import ShadowFree

__all__ = [
    "CHROMATICITY_KINDS",
    "DEFAULT_ACHROMATIC_TOL",
    "DEFAULT_DARK",
    "DEFAULT_EPS",
    "DEFAULT_MIN_CHROMATIC_FRACTION",
    "DEFAULT_SATURATED",
    "GEOMETRIC_MEAN_BASIS",
    "ShadowFree",
    "chromatic_pixels",
    "chromaticity_mask",
    "is_achromatic",
    "log_chromaticity",
    "mask_and_achromatic",
    "projection_weights",
    "shadow_free",
]
