"""Input contract shared by every public entry point.

One place decides what an image is, so that every function and module rejects bad input with the same words:

* an image is a 4-D tensor ``(B, C, H, W)``; ``C`` is 3 (RGB) or 1 (grey) where the stage allows grey;
* ``float32`` and ``float64`` are computed as given; ``float16`` and ``bfloat16`` are computed in ``float32`` and
  the result is cast back to the input dtype; integer and bool tensors are rejected with a message that says
  how to convert them (``image.float() / 255``);
* values must be finite and lie in ``[0, 1]`` up to :data:`VALUE_TOLERANCE`: resampling and augmentation of a
  ``[0, 1]`` image overshoot a little (float32 rounding gives 1.0000001, bicubic and Lanczos resizes ring past
  0 and 1 at edges), so values within the tolerance are accepted and clamped to ``[0, 1]`` (a copy; the
  caller's tensor is not modified), while input on another scale (0-255) is refused with a hint to divide by
  255. These value checks read the data (a host sync on CUDA), so they can be switched off globally with
  :func:`set_checks` or locally with :func:`checks_disabled`, as kornia does; they are skipped automatically
  while ``torch.compile`` traces. With the checks off nothing is clamped: the input is used as given.
  :func:`checks_disabled` acts on the calling thread only, so a pipeline can skip the checks in one thread
  while another keeps them;
* an empty batch (``B = 0``) is valid: every entry point returns an empty batch of the right shape;
* the messages name the fix: a channels-last tensor gets ``image.permute(0, 3, 1, 2)``, a NumPy array gets
  ``torch.from_numpy``, 8-bit values get ``image / 255``.

Nothing is written before the checks pass, so a rejected call leaves no partial output behind.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Iterator, Sequence

import torch

__all__ = ["VALUE_TOLERANCE", "check_image", "checks_disabled", "checks_enabled", "compute_dtype", "set_checks"]

VALUE_TOLERANCE: float = 0.5
"""How far outside ``[0, 1]`` an image may reach and still be accepted (then clamped to ``[0, 1]``).

Measured by ``python benchmarks/resample_overshoot.py`` on 33 real photos (Gardens Point, TILDE webcams,
shadow images): bicubic resizes (torch, OpenCV) overshoot by up to 0.23 at saturated edges, Lanczos-4 (OpenCV)
by up to 0.36, antialiased bicubic downscaling by up to 0.08 (medians 0.03-0.09 per image); area resizing by
float32 rounding only (1.0000001). 0.5 covers the largest measured overshoot with margin and stays far below
the maximum of any 0-255 image that is not black (it exceeds 1.5 unless its brightest pixel is 0 or 1), so
such input is still refused.
"""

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
        ``image``, or a copy clamped to ``value_range`` when its values reach past it by at most
        :data:`VALUE_TOLERANCE` (callers must use the returned tensor).

    Raises:
        TypeError: not a tensor (a NumPy array gets a ``torch.from_numpy`` hint), or an integer/bool/complex dtype.
        ValueError: wrong ndim, channel count (a channels-last tensor gets a ``permute`` hint), too small,
            non-finite values, or values outside ``value_range`` by more than :data:`VALUE_TOLERANCE` (0-255
            values get a "divide by 255" hint).
    """
    if not isinstance(image, torch.Tensor):
        if type(image).__module__ == "numpy":
            raise TypeError(
                f"{name} must be a torch.Tensor, got a NumPy array; convert it with torch.from_numpy(array) "
                "(an H x W x 3 uint8 photo: torch.from_numpy(array).permute(2, 0, 1)[None].float() / 255)"
            )
        raise TypeError(f"{name} must be a torch.Tensor, got {type(image).__name__}")
    if image.ndim != 4:
        hint = (
            "an H x W x C image becomes (1, C, H, W) with image.permute(2, 0, 1).unsqueeze(0)"
            if image.ndim == 3 and image.shape[-1] in channels and image.shape[0] not in channels
            else "add a batch dimension with image.unsqueeze(0)"
        )
        raise ValueError(f"{name} must have shape (B, C, H, W), got {tuple(image.shape)} ({image.ndim}-D); {hint}")
    b, c, h, w = image.shape
    if c not in channels:
        allowed = " or ".join(str(k) for k in channels)
        last = image.shape[-1] in channels
        hint = "; it looks channels-last (B, H, W, C): use image.permute(0, 3, 1, 2)" if last else ""
        raise ValueError(f"{name} must have {allowed} channels, got {c} (shape {tuple(image.shape)}){hint}")
    if h < min_size[0] or w < min_size[1]:
        raise ValueError(f"{name} must be at least {min_size[0]}x{min_size[1]} pixels (H x W), got {h}x{w}")
    if not image.dtype.is_floating_point:
        raise TypeError(
            f"{name} must be a floating-point tensor with values in [0, 1], got dtype {image.dtype}; "
            "convert 8-bit images with image.float() / 255"
        )
    if b > 0 and checks_enabled():
        # Speed: one reduction pass reads the data once for both checks (min and max propagate NaN, and an Inf
        # is the min or the max), instead of isfinite + all + two comparisons + any (~14x slower on the CPU).
        low, high = (float(v) for v in torch.stack(torch.aminmax(image)).tolist())
        if not (math.isfinite(low) and math.isfinite(high)):
            raise _non_finite(name)
        if value_range is not None:
            lo, hi = value_range
            if low < lo - VALUE_TOLERANCE or high > hi + VALUE_TOLERANCE:
                eight_bit = low >= lo - VALUE_TOLERANCE and high <= 255.0 + VALUE_TOLERANCE
                hint = "scale it to [0, 1]"
                if eight_bit:
                    hint = "they look like 8-bit values: divide by 255 (image / 255)"
                raise ValueError(
                    f"{name} has values outside [{lo:g}, {hi:g}] (min {low:.4g}, max {high:.4g}) by more than "
                    f"the resampling tolerance {VALUE_TOLERANCE:g}; {hint}"
                )
            if low < lo or high > hi:
                return image.clamp(lo, hi)
    return image


# --- wiener ---


def check_positive(value: object, name: str) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite Python number > 0.

    The rule of the Wiener stage's scalars (``lam``, ``cutoff``, ``gamma``, ``eps``): the log needs
    :math:`\\epsilon > 0` so that black pixels stay finite, and eq. 4 needs :math:`\\lambda, \\gamma > 0`.
    """
    if not isinstance(value, (int, float)) or not (0 < value < float("inf")):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def check_wiener_parameter(value: float | torch.Tensor, name: str, batch: int) -> None:
    """Check ``lam`` or ``gamma`` of a Wiener function: a finite number > 0, or a 0-d, ``(1,)`` or ``(B,)``
    floating tensor of such values (the values are read only ``if checks_enabled()``: a host sync on CUDA)."""
    if not isinstance(value, torch.Tensor):
        check_positive(value, name)
        return
    if value.ndim > 1 or (value.ndim == 1 and value.shape[0] not in (1, batch)):
        raise ValueError(f"{name} must be a float, a 0-d tensor or a ({batch},) tensor, got {tuple(value.shape)}")
    if not value.dtype.is_floating_point:
        raise TypeError(f"{name} must be a floating-point tensor, got {value.dtype}")
    if checks_enabled() and bool((~torch.isfinite(value) | (value <= 0)).any()):
        raise ValueError(f"{name} must be finite and > 0, got {value.detach().cpu().tolist()}")


def check_solver(solver: object, gamma: float | torch.Tensor) -> None:
    """Check the Wiener ``solver`` name, and that ``"tridiagonal"`` (eq. 7) is asked for with :math:`\\gamma = 2`."""
    if solver not in ("auto", "tridiagonal", "spectral"):
        raise ValueError(f"solver must be 'auto', 'tridiagonal' or 'spectral', got {solver!r}")
    if solver == "tridiagonal" and (isinstance(gamma, torch.Tensor) or float(gamma) != 2.0):
        raise ValueError(
            "solver='tridiagonal' solves eq. 7, which is gamma = 2; use solver='spectral' for gamma != 2"
        )
