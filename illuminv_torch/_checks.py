"""Input contract shared by every public entry point.

One place decides what an image is, so that every function and module rejects bad input with the same words:

* an image is a 4-D tensor ``(B, C, H, W)``; ``C`` is 3 (RGB) or 1 (grey) where the stage allows grey;
* ``float32`` and ``float64`` are computed as given; ``float16`` and ``bfloat16`` are computed in ``float32`` and
  the result is cast back to the input dtype; integer and bool tensors are rejected with a message that says
  how to convert them (``image.float() / 255``);
* values must lie in ``[0, 1]`` and be finite. These two value checks read the data (a host sync on CUDA), so
  they can be switched off globally with :func:`set_checks` or locally with :func:`checks_disabled`, as kornia
  does; they are skipped automatically while ``torch.compile`` traces. :func:`checks_disabled` acts on the
  calling thread only, so a pipeline can skip the checks in one thread while another keeps them.

Nothing is written before the checks pass, so a rejected call leaves no partial output behind.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Iterator, Sequence

import torch

__all__ = ["check_image", "checks_disabled", "checks_enabled", "compute_dtype", "set_checks"]

_VALUE_CHECKS = True
_LOCAL = threading.local()  # per-thread depth of checks_disabled() blocks

_LOW_PRECISION = (torch.float16, torch.bfloat16)


def set_checks(enabled: bool) -> None:
    """Switch the value checks (range and finiteness) on or off for the whole process.

    Shape and dtype checks always run; they cost nothing and never sync.

    Args:
        enabled: ``True`` (the default state) reads every input once to reject NaN/Inf and values outside
            ``[0, 1]``; ``False`` skips that read, for CUDA hot paths where a host sync matters.
    """
    global _VALUE_CHECKS
    _VALUE_CHECKS = bool(enabled)


def checks_enabled() -> bool:
    """Return whether value checks run (they never run while ``torch.compile`` traces)."""
    if torch.compiler.is_compiling() or getattr(_LOCAL, "disabled", 0) > 0:
        return False
    return _VALUE_CHECKS


@contextlib.contextmanager
def checks_disabled() -> Iterator[None]:
    """Context manager that disables the value checks inside its block, in the calling thread only.

    The layer uses it after checking its input once, so that the stages it calls do not read the data again.
    """
    _LOCAL.disabled = getattr(_LOCAL, "disabled", 0) + 1
    try:
        yield
    finally:
        _LOCAL.disabled -= 1


def compute_dtype(dtype: torch.dtype) -> torch.dtype:
    """The dtype a computation runs in for an input of ``dtype`` (half precisions are computed in float32)."""
    return torch.float32 if dtype in _LOW_PRECISION else dtype


def check_finite(tensor: torch.Tensor, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` when ``tensor`` holds NaN or Inf (skipped when checks are off)."""
    if checks_enabled() and tensor.numel() > 0 and not bool(torch.isfinite(tensor).all()):
        raise _non_finite(name)


def _non_finite(name: str) -> ValueError:
    return ValueError(f"{name} contains non-finite values (NaN or Inf)")


def check_image(
    image: object,
    name: str = "image",
    channels: Sequence[int] = (3,),
    min_size: tuple[int, int] = (1, 1),
    value_range: tuple[float, float] | None = (0.0, 1.0),
) -> torch.Tensor:
    """Validate an image batch and return it unchanged.

    Args:
        image: the object to check.
        name: the argument's name, used in every message.
        channels: the channel counts the caller accepts.
        min_size: the smallest ``(H, W)`` the caller accepts.
        value_range: the closed interval the values must lie in, or ``None`` to accept any finite value.

    Returns:
        ``image``, for chaining.

    Raises:
        TypeError: not a tensor, or an integer/bool/complex dtype.
        ValueError: wrong ndim, channel count, empty batch, too small, non-finite or out-of-range values.
    """
    if not isinstance(image, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(image).__name__}")
    if image.ndim != 4:
        raise ValueError(
            f"{name} must have shape (B, C, H, W), got {tuple(image.shape)} ({image.ndim}-D); "
            "add a batch dimension with image.unsqueeze(0)"
        )
    b, c, h, w = image.shape
    if c not in channels:
        allowed = " or ".join(str(k) for k in channels)
        raise ValueError(f"{name} must have {allowed} channels, got {c} (shape {tuple(image.shape)})")
    if b == 0:
        raise ValueError(f"{name} is an empty batch (B = 0)")
    if h < min_size[0] or w < min_size[1]:
        raise ValueError(f"{name} must be at least {min_size[0]}x{min_size[1]} pixels (H x W), got {h}x{w}")
    if not image.dtype.is_floating_point:
        raise TypeError(
            f"{name} must be a floating-point tensor with values in [0, 1], got dtype {image.dtype}; "
            "convert 8-bit images with image.float() / 255"
        )
    if checks_enabled():
        # Speed: one reduction pass reads the data once for both checks (min and max propagate NaN, and an Inf
        # is the min or the max), instead of isfinite + all + two comparisons + any (~14x slower on the CPU).
        low, high = (float(v) for v in torch.stack(torch.aminmax(image)).tolist())
        if not (math.isfinite(low) and math.isfinite(high)):
            raise _non_finite(name)
        if value_range is not None:
            lo, hi = value_range
            if low < lo or high > hi:
                raise ValueError(
                    f"{name} has values outside [{lo:g}, {hi:g}] (min {low:.4g}, "
                    f"max {high:.4g}); scale it to [0, 1] or clamp it first"
                )
    return image
