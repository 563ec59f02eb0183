"""Stage 3: brightness mask and fusion (Section III-B, eq. 14), the default trust-weighted fusion, and the optional
gradient-domain shadow removal (Finlayson et al. 2006) with its Poisson reintegration, and the shadow compensation
from the illuminant coordinate of the log-chromaticity (the default)."""

from .fuse import fuse, standardize
from .mask import brightness_mask, gaussian_blur, gaussian_blur_large
from .poisson import forward_differences, reintegrate
from .settings import FusionSettings
from .shadow_edges import remove_shadow_edges, shadow_edge_weight
from .shadow_field import ShadowField, compensate_shadows, shadow_field
from .trust import DEFAULT_SHADOW_FREE_WEIGHT, trust_fuse

__all__ = [
    "DEFAULT_SHADOW_FREE_WEIGHT",
    "FusionSettings",
    "ShadowField",
    "brightness_mask",
    "compensate_shadows",
    "forward_differences",
    "fuse",
    "gaussian_blur",
    "gaussian_blur_large",
    "reintegrate",
    "remove_shadow_edges",
    "shadow_edge_weight",
    "shadow_field",
    "standardize",
    "trust_fuse",
]
