"""illuminv_torch: a differentiable, batched PyTorch layer for illumination-invariant images.

Implements Shakeri & Zhang, *Illumination Invariant Representation of Natural Images for Visual Place
Recognition* (IROS 2016): Wiener reflectance, entropy-minimising shadow-free invariant, and their fusion.
"""

from ._checks import checks_disabled, checks_enabled, set_checks

__version__ = "0.1.0"

__all__ = ["checks_disabled", "checks_enabled", "set_checks"]
