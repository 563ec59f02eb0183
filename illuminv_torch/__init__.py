"""illuminv_torch: a differentiable, batched PyTorch layer for illumination-invariant images.

Implements Shakeri & Zhang, *Illumination Invariant Representation of Natural Images for Visual Place
Recognition* (IROS 2016), stage by stage:

* :mod:`illuminv_torch.wiener` — Wiener reflectance :math:`\\nu` (Section III-A, eq. 2-7), on top of
  :mod:`illuminv_torch.linalg` (batched tridiagonal solves);
* :mod:`illuminv_torch.chromaticity` — log-chromaticity and the shadow-free projection (eq. 11-13);
* :mod:`illuminv_torch.angle` — the entropy-minimising angle search and its tracking (Section III-B);
* :mod:`illuminv_torch.fusion` — the brightness mask and eq. 14;
* :class:`IlluminationInvariant` — the whole layer;
* :func:`to_uint8` — its 8-bit output for keypoint pipelines (:mod:`illuminv_torch.output`);
* :mod:`illuminv_torch.baselines` — CLAHE, multi-scale retinex and CIConv's W, from their papers.
"""

from ._checks import checks_disabled, checks_enabled, set_checks
from .angle import AngleEstimate, AngleTracker, entropy_curve, estimate_camera_angle, invariant_angle
from .chromaticity import (
    chromaticity_mask,
    invariant_angle_from_wavelengths,
    is_achromatic,
    log_chromaticity,
    maddern_alpha,
    maddern_invariant,
    shadow_free,
)
from .config import ConfigError, layer_from_config, load_config
from .fusion import brightness_mask, fuse
from .layer import IlluminationInvariant, InvariantResult
from .linalg import solve_tridiagonal
from .output import to_uint8
from .wiener import WienerReflectance, WienerResult, log_image, wiener_decompose, wiener_reflectance

__version__ = "0.1.0"

__all__ = [
    "AngleEstimate",
    "AngleTracker",
    "ConfigError",
    "IlluminationInvariant",
    "InvariantResult",
    "WienerReflectance",
    "WienerResult",
    "brightness_mask",
    "checks_disabled",
    "checks_enabled",
    "chromaticity_mask",
    "entropy_curve",
    "estimate_camera_angle",
    "fuse",
    "invariant_angle",
    "invariant_angle_from_wavelengths",
    "is_achromatic",
    "layer_from_config",
    "load_config",
    "log_image",
    "log_chromaticity",
    "maddern_alpha",
    "maddern_invariant",
    "set_checks",
    "shadow_free",
    "solve_tridiagonal",
    "to_uint8",
    "wiener_decompose",
    "wiener_reflectance",
]
