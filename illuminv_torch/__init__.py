"""illuminv_torch: a differentiable, batched PyTorch layer for illumination-invariant images.

Implements Shakeri & Zhang, *Illumination Invariant Representation of Natural Images for Visual Place
Recognition* (IROS 2016): Wiener reflectance, entropy-minimising shadow-free invariant, and their fusion.
"""

from ._checks import checks_disabled, checks_enabled, set_checks
from .linalg import solve_tridiagonal
from .wiener import WienerReflectance, WienerResult, log_image, wiener_decompose

__version__ = "0.1.0"

__all__ = [
    "WienerReflectance",
    "WienerResult",
    "checks_disabled",
    "checks_enabled",
    "log_image",
    "set_checks",
    "solve_tridiagonal",
    "wiener_decompose",
]
