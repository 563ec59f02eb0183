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
names above, the layer's stages, a configuration given as a mapping) imports torch and kornia only. OpenCV,
Matplotlib and PyYAML are imported when an application is used (:mod:`~illuminv_torch.evaluation`,
:mod:`~illuminv_torch.data`, :mod:`~illuminv_torch.training`, :mod:`~illuminv_torch.transform`, the command
line), a YAML file or preset is read with :func:`load_config`, or the OpenCV CLAHE is called
(:func:`~illuminv_torch.baselines.clahe_opencv`, ``Frontend("clahe")``); SciPy only by the tests. ``tests/test_package.py``
checks it.

Where each equation of the paper lives (one reference each; the fast paths beside them are private modules,
each tested equal to its reference, see ``docs/performance.md``):

* eq. 2, the log image :math:`f`: :func:`illuminv_torch.wiener.log_image` (``wiener/decompose.py``);
* eq. 3-6, the discretised energy (eq. 5-6 print a sign typo; eq. 7 is the one): ``wiener/operator.py``;
* eq. 7, :math:`(\\lambda I + D^\\top D)\\mu = \\lambda f` along rows and columns:
  ``wiener/tridiagonal_path.py`` (``solve_axis_reference``, through :func:`illuminv_torch.solve_tridiagonal`);
* eq. 4, the gain :math:`\\lambda / (\\lambda + \\omega^\\gamma)` for any :math:`\\gamma`: ``wiener/spectral_path.py``;
* :math:`\\nu = (f - \\mu_x) + (f - \\mu_y)`: :func:`illuminv_torch.wiener.decompose_log` (``wiener/decompose.py``);
* eq. 11-12, the log-chromaticity :math:`\\chi'`: :func:`log_chromaticity` (``chromaticity/log_chromaticity.py``);
* eq. 13, the shadow-free :math:`I'`: :func:`shadow_free` (``chromaticity/projection.py``);
* Sec. III-B, the entropy-minimising angle: :func:`invariant_angle` (``angle/search.py``; the histograms and
  entropies in ``angle/histogram.py``, tracking in ``angle/tracking.py``);
* eq. 14, :math:`I'' = \\nu (1 - M) + I' M`: :func:`fuse` (``fusion/fuse.py``), the mask :math:`M` in
  ``fusion/mask.py``;
* Sec. III-C, the whole pipeline in order: ``IlluminationInvariant._forward`` (``layer.py``).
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
    from .chromaticity import (
        chromaticity_mask,
        invariant_angle_from_wavelengths,
        is_achromatic,
        log_chromaticity,
        maddern_alpha,
        maddern_invariant,
        shadow_free,
    )
    from .config import ConfigError, available_presets, layer_from_config, load_config
    from .frontend import Frontend, FrontendTransform
    from .fusion import FusionSettings, brightness_mask, fuse
    from .layer import IlluminationInvariant, InvariantResult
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
    "invariant_angle_from_wavelengths": "chromaticity",
    "is_achromatic": "chromaticity",
    "keypoint_image": "output",
    "layer_from_config": "config",
    "load_config": "config",
    "log_image": "wiener",
    "log_chromaticity": "chromaticity",
    "maddern_alpha": "chromaticity",
    "maddern_invariant": "chromaticity",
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
