"""Stage 1: Wiener reflectance (Section III-A, eq. 2-7)."""

from .decompose import WienerReflectance, WienerResult, log_image, wiener_decompose, wiener_reflectance

__all__ = ["WienerReflectance", "WienerResult", "log_image", "wiener_decompose", "wiener_reflectance"]
