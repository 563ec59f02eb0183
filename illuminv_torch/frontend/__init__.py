"""Front ends in front of place-recognition backbones, and their transform for data pipelines.

* :mod:`~illuminv_torch.frontend.frontend` — :class:`Frontend`, every front end by name (RGB, grey, CLAHE,
  CIConv-W, the paper's, the default and the learnable layer);
* :mod:`~illuminv_torch.frontend.transform` — :class:`FrontendTransform`, the same for
  ``torchvision.transforms.v2``-style pipelines ((C, H, W) or batches, uint8 or float).
"""

from .frontend import (
    FRONTENDS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    LUMA,
    SCALINGS,
    CameraLayer,
    Frontend,
    available_frontends,
    robust_standardize_images,
    standardize_images,
)
from .transform import FrontendTransform

__all__ = [
    "FRONTENDS",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "LUMA",
    "SCALINGS",
    "CameraLayer",
    "Frontend",
    "FrontendTransform",
    "available_frontends",
    "robust_standardize_images",
    "standardize_images",
]
