"""Stage 1: Wiener reflectance (Section III-A, eq. 2-7)."""

from .cutoff import lambda_for_cutoff, wiener_cutoff
from .decompose import WienerReflectance, WienerResult, log_image, wiener_decompose, wiener_reflectance

__all__ = ["WienerReflectance", "WienerResult", "lambda_for_cutoff", "log_image", "wiener_decompose", "wiener_reflectance", "wiener_cutoff"]
