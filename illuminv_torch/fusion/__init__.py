"""Stage 3: brightness mask and fusion (Section III-B, eq. 14), the default trust-weighted fusion, and the shadow
compensation from the illuminant coordinate of the log-chromaticity."""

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
