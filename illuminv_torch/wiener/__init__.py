"""Stage 1: Wiener reflectance (Section III-A, eq. 2-7)."""

from .cutoff import DEFAULT_CUTOFF, lambda_for_cutoff, wiener_cutoff
from .decompose import (
    WienerReflectance,
    WienerResult,
    decompose_log,
    log_image,
    reflectance_log,
    wiener_decompose,
)
from .settings import WienerSettings
from .stage import Reflectance

__all__ = [
    "DEFAULT_CUTOFF",
    "Reflectance",
    "WienerReflectance",
    "WienerResult",
    "WienerSettings",
    "decompose_log",
    "lambda_for_cutoff",
    "log_image",
    "reflectance_log",
    "wiener_cutoff",
    "wiener_decompose",
]
