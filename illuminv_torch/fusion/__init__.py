"""Stage 3: brightness mask and fusion (Section III-B, eq. 14), and the default trust-weighted fusion."""

from .fuse import fuse, standardize
from .mask import brightness_mask
from .trust import DEFAULT_SHADOW_FREE_WEIGHT, trust_fuse

__all__ = ["DEFAULT_SHADOW_FREE_WEIGHT", "brightness_mask", "fuse", "standardize", "trust_fuse"]
