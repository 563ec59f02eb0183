"""illuminv_torch: a differentiable, batched PyTorch layer for illumination-invariant images.

Implements Shakeri & Zhang, *Illumination Invariant Representation of Natural Images for Visual Place
Recognition* (IROS 2016), stage by stage:

* :mod:`illuminv_torch.wiener` — Wiener reflectance :math:`\\nu` (Section III-A, eq. 2-7), on top of
  :mod:`illuminv_torch.linalg` (batched tridiagonal solves);
* :mod:`illuminv_torch.chromaticity` — log-chromaticity and the shadow-free projection (eq. 11-13);
* :mod:`illuminv_torch.angle` — the entropy-minimising angle search and its tracking (Section III-B);
* :mod:`illuminv_torch.fusion` — the brightness mask and eq. 14;
* :class:`IlluminationInvariant` — the whole layer;
* :func:`keypoint_image` — the 8-bit keypoint image of an RGB batch for SIFT / ORB, and :func:`to_uint8` — the
  8-bit output of any single-channel output (:mod:`illuminv_torch.output`);
* :mod:`illuminv_torch.baselines` — CLAHE, multi-scale retinex and CIConv's W, from their papers;
* :class:`Frontend` and :class:`FrontendTransform` — every front end (RGB, CLAHE, CIConv-W, the layer) as the
  input of a pretrained backbone, and as a data-pipeline transform (:mod:`illuminv_torch.frontend`).

The public names are imported on first use (PEP 562 module ``__getattr__``), so that ``import illuminv_torch``
and the ``illuminv --help`` command line do not pay for importing torch until a name is needed. The core (the
names above, the layer's stages, a configuration given as a mapping) imports torch and kornia only, and numba
with the first compiled kernel (:mod:`~illuminv_torch.compiled`; numba brings SciPy and PyYAML). OpenCV,
Matplotlib and PyYAML are imported when an application is used (:mod:`~illuminv_torch.evaluation`,
:mod:`~illuminv_torch.data`, :mod:`~illuminv_torch.training`, :mod:`~illuminv_torch.transform`, the command
line), a YAML file or preset is read with :func:`load_config`, or the OpenCV CLAHE is called
(:func:`~illuminv_torch.baselines.clahe_opencv`, ``Frontend("clahe")``); SciPy otherwise only by the tests. ``tests/test_package.py``
checks it.

Where each equation of the paper lives (one reference each; a fast path beside it is a private module, tested
equal to its reference). The layer is four stage modules, called in this order by
``IlluminationInvariant.forward`` (``layer.py``):

* Sec. III-B, the entropy-minimising angle: :class:`~illuminv_torch.angle.InvariantAngle` (``angle/stage.py``),
  with the search :func:`invariant_angle` (``angle/search.py``), its histograms and entropies
  (``angle/histogram.py``), the sRGB prior (``angle/prior.py``) and tracking (``angle/tracking.py``);
* eq. 11-13, the log-chromaticity :math:`\\chi'` and the shadow-free :math:`I'`:
  :class:`~illuminv_torch.chromaticity.ShadowFree` (``chromaticity/stage.py``), with :func:`log_chromaticity`
  (``chromaticity/log_chromaticity.py``) and :func:`shadow_free` (``chromaticity/projection.py``); its fast path
  reads grey, :math:`f` and :math:`I'` in one pass (``chromaticity/_image_logs.py``);
* eq. 2-7, the Wiener reflectance: :class:`~illuminv_torch.wiener.Reflectance` (``wiener/stage.py``), with
  :math:`f` (eq. 2, :func:`illuminv_torch.wiener.log_image`, ``wiener/decompose.py``), the discretised energy of
  eq. 3-6 (eq. 5-6 print a sign typo; eq. 7 is the one) in ``wiener/operator.py``, eq. 7
  :math:`(\\lambda I + D^\\top D)\\mu = \\lambda f` along rows and columns in ``wiener/tridiagonal_path.py``
  (``solve_axis_reference``, through :func:`illuminv_torch.solve_tridiagonal`; fast path ``wiener/_blocked.py``),
  eq. 4's gain :math:`\\lambda / (\\lambda + \\omega^\\gamma)` for any :math:`\\gamma` in
  ``wiener/spectral_path.py``, and :math:`\\nu = (f - \\mu_x) + (f - \\mu_y)` in
  :func:`illuminv_torch.wiener.decompose_log`;
* eq. 14 and the trust fusion: :class:`~illuminv_torch.fusion.Fusion` (``fusion/stage.py``), with the mask
  :math:`M` (``fusion/mask.py``), eq. 14 (:func:`fuse`, ``fusion/fuse.py``), the trust fusion
  (``fusion/trust.py``) and the shadow compensation (``fusion/shadow_field.py``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # static analysers and IDEs see the eager imports; at run time __getattr__ resolves them
    from ._checks import checks_disabled, checks_enabled, set_checks
    from .angle import (
        AngleEstimate,
        AnglePrior,
        AngleSearch,
        AngleTracker,
        Histogram,
        entropy_curve,
        estimate_camera_angle,
        invariant_angle,
    )
    from .baselines import invariant_angle_from_wavelengths, maddern_alpha, maddern_invariant
    from .chromaticity import chromaticity_mask, is_achromatic, log_chromaticity, shadow_free
    from .config import ConfigError, available_presets, load_config
    from .frontend import Frontend, FrontendTransform
    from .fusion import FusionSettings, brightness_mask, fuse
    from .layer import IlluminationInvariant, InvariantResult, layer_from_config
    from .linalg import solve_tridiagonal
    from .output import keypoint_image, to_uint8
    from .wiener import (
        WienerReflectance,
        WienerResult,
        WienerSettings,
        log_image,
        wiener_decompose,
    )

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    "AngleEstimate": "angle",
    "AnglePrior": "angle",
    "AngleSearch": "angle",
    "AngleTracker": "angle",
    "ConfigError": "config",
    "Frontend": "frontend",
    "FrontendTransform": "frontend",
    "FusionSettings": "fusion",
    "Histogram": "angle",
    "IlluminationInvariant": "layer",
    "InvariantResult": "layer",
    "WienerReflectance": "wiener",
    "WienerResult": "wiener",
    "WienerSettings": "wiener",
    "available_presets": "config",
    "brightness_mask": "fusion",
    "checks_disabled": "_checks",
    "checks_enabled": "_checks",
    "chromaticity_mask": "chromaticity",
    "entropy_curve": "angle",
    "estimate_camera_angle": "angle",
    "fuse": "fusion",
    "invariant_angle": "angle",
    "invariant_angle_from_wavelengths": "baselines",
    "is_achromatic": "chromaticity",
    "keypoint_image": "output",
    "layer_from_config": "layer",
    "load_config": "config",
    "log_image": "wiener",
    "log_chromaticity": "chromaticity",
    "maddern_alpha": "baselines",
    "maddern_invariant": "baselines",
    "set_checks": "_checks",
    "shadow_free": "chromaticity",
    "solve_tridiagonal": "linalg",
    "to_uint8": "output",
    "wiener_decompose": "wiener",
}
"""Each public name and the subpackage (relative to ``illuminv_torch``) that defines it."""

_SUBPACKAGES: tuple[str, ...] = (
    "angle", "baselines", "chromaticity", "config", "data", "evaluation", "frontend", "fusion", "layer", "linalg",
    "output", "training", "transform", "wiener",
)  # fmt: skip

__all__ = [
    "AngleEstimate",
    "AnglePrior",
    "AngleSearch",
    "AngleTracker",
    "ConfigError",
    "Frontend",
    "FrontendTransform",
    "FusionSettings",
    "Histogram",
    "IlluminationInvariant",
    "InvariantResult",
    "WienerReflectance",
    "WienerResult",
    "WienerSettings",
    "available_presets",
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
    "keypoint_image",
    "layer_from_config",
    "load_config",
    "log_chromaticity",
    "log_image",
    "maddern_alpha",
    "maddern_invariant",
    "set_checks",
    "shadow_free",
    "solve_tridiagonal",
    "to_uint8",
    "wiener_decompose",
]


def __getattr__(name: str) -> Any:
    """Import a public name (or a subpackage) on first access and cache it in the module."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_SUBPACKAGES))
