"""Stage 3: brightness mask and fusion (Section III-B, eq. 14)."""

from .fuse import fuse, standardize
from .mask import brightness_mask

__all__ = ["brightness_mask", "fuse", "standardize"]
