"""Baselines implemented from their papers, as functions and ``nn.Module`` s (also evaluation representations).

* :mod:`~illuminv_torch.baselines.clahe` — CLAHE (OpenCV, and kornia's differentiable one);
* :mod:`~illuminv_torch.baselines.retinex` — multi-scale retinex (Jobson et al. 1997);
* :mod:`~illuminv_torch.baselines.ciconv` — CIConv's W invariant (Lengyel et al. 2021), learnable scale.

Maddern et al. (2014) is :func:`illuminv_torch.maddern_invariant` (a chromaticity stage).
"""

from .ciconv import CIConvW, ciconv_w
from .clahe import CLAHE, clahe_kornia, clahe_opencv
from .retinex import MultiScaleRetinex, multiscale_retinex

__all__ = [
    "CLAHE",
    "CIConvW",
    "MultiScaleRetinex",
    "ciconv_w",
    "clahe_kornia",
    "clahe_opencv",
    "multiscale_retinex",
]
