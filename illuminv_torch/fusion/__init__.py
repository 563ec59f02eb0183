"""Stage 3: the brightness mask and fusion (eq. 14), the trust fusion and the shadow compensation."""

from .fuse import fuse, standardize
from .mask import brightness_mask, gaussian_blur, gaussian_blur_large
from .settings import FusionSettings
from .shadow_field import ShadowField, compensate_shadows, shadow_field
from .stage import Fusion
from .trust import DEFAULT_SHADOW_FREE_WEIGHT, trust_fuse

__all__ = [
    "DEFAULT_SHADOW_FREE_WEIGHT",
    "Fusion",
    "FusionSettings",
    "ShadowField",
    "brightness_mask",
    "compensate_shadows",
    "fuse",
    "gaussian_blur",
    "gaussian_blur_large",
    "shadow_field",
    "standardize",
    "trust_fuse",
]
