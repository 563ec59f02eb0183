"""Baselines implemented from their papers, as functions and ``nn.Module`` s (also evaluation representations).

* :mod:`~illuminv_torch.baselines.clahe` — CLAHE (OpenCV, and kornia's differentiable one);
* :mod:`~illuminv_torch.baselines.retinex` — multi-scale retinex (Jobson et al. 1997);
* :mod:`~illuminv_torch.baselines.ciconv` — CIConv's W invariant (Lengyel et al. 2021), learnable scale;
* :mod:`~illuminv_torch.baselines.maddern` — the fixed-direction invariant of Maddern et al. (2014) and the
  invariant angle of an ideal narrow-band camera.
"""

from .ciconv import CIConvW, ciconv_w
from .clahe import CLAHE, clahe_kornia, clahe_opencv
from .maddern import invariant_angle_from_wavelengths, maddern_alpha, maddern_angle, maddern_invariant
from .retinex import MultiScaleRetinex, multiscale_retinex

__all__ = [
    "CLAHE",
    "CIConvW",
    "MultiScaleRetinex",
    "ciconv_w",
    "clahe_kornia",
    "clahe_opencv",
    "invariant_angle_from_wavelengths",
    "maddern_alpha",
    "maddern_angle",
    "maddern_invariant",
    "multiscale_retinex",
]
