"""Input contract shared by every public entry point.

* an image is a 4-D tensor ``(B, C, H, W)``, ``C`` 3 (RGB) or 1 (grey) where allowed; ``B = 0`` is valid;
* float32 and float64 are computed as given, float16 and bfloat16 in float32 and cast back; integer and bool
  tensors are refused with a hint (``image.float() / 255``);
* values must be finite and in ``[0, 1]`` up to :data:`VALUE_TOLERANCE` (resampling overshoot, clamped in a
  copy); 0-255 input gets a hint to divide by 255. The value checks read the data (a host sync on CUDA): they
  are off while ``torch.compile`` traces, globally with :func:`set_checks` and, in the calling thread, inside
  :func:`checks_disabled`; with them off nothing is clamped.

A rejected call leaves no partial output.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Iterator, Sequence

import torch

__all__ = [
    "VALUE_TOLERANCE",
    "check_image",
    "checks_disabled",
    "checks_enabled",
    "compute_dtype",
    "set_checks",
]

VALUE_TOLERANCE: float = 0.5
"""How far outside ``[0, 1]`` an image may reach and still be accepted (then clamped to ``[0, 1]``)."""

_VALUE_CHECKS = True
_LOCAL = threading.local()  # per-thread depth of checks_disabled() blocks

_LOW_PRECISION = (torch.float16, torch.bfloat16)


def set_checks(enabled: bool) -> None:
    """Switch the value checks (range and finiteness) on or off for the whole process; shape and dtype always run.

    Args:
        enabled: ``True`` (the default) reads every input once; ``False`` skips that read (no host sync).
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
    """Context manager that disables the value checks inside its block, in the calling thread only."""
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
        ValueError: wrong ndim, channel count (a channels-last tensor gets a ``permute`` hint, an RGBA one an
            ``image[:, :3]`` hint), too small, non-finite values (counted, the first one located), or values
            outside ``value_range`` by more than :data:`VALUE_TOLERANCE` (0-255 values get a "divide by 255"
            hint).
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
        if c == 4 and 3 in channels and not last:
            hint = f"; a 4th channel is usually alpha (RGBA): drop it with {name}[:, :3]"
        raise ValueError(f"{name} must have {allowed} channels, got {c} (shape {tuple(image.shape)}){hint}")
    if h < min_size[0] or w < min_size[1]:
        raise ValueError(f"{name} must be at least {min_size[0]}x{min_size[1]} pixels (H x W), got {h}x{w}")
    if not image.dtype.is_floating_point:
        raise TypeError(
            f"{name} must be a floating-point tensor with values in [0, 1], got dtype {image.dtype}; "
            "convert 8-bit images with image.float() / 255"
        )
    if b > 0 and checks_enabled():
        # One reduction pass reads the data once for both checks (min and max propagate NaN, and an Inf is the min
        # or the max); see docs/performance.md, Core and applications.
        low, high = (float(v) for v in torch.stack(torch.aminmax(image)).tolist())
        if not (math.isfinite(low) and math.isfinite(high)):
            bad = ~torch.isfinite(image)
            first = tuple(int(i) for i in bad.nonzero()[0].tolist())
            raise ValueError(
                f"{name} contains non-finite values (NaN or Inf): {int(bad.sum())} of {image.numel()}, the first at "
                f"(b, c, y, x) = {first}"
            )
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


def check_per_image(value: float | torch.Tensor, name: str, batch: int, like: torch.Tensor) -> torch.Tensor:
    """A float, 0-d, (1,) or (B,) value as a (B,) tensor of ``like``'s dtype and device."""
    if isinstance(value, torch.Tensor):
        if value.ndim > 1 or (value.ndim == 1 and value.shape[0] not in (1, batch)):
            raise ValueError(
                f"{name} must be a float or a tensor of shape (B,) = ({batch},), got {tuple(value.shape)}"
            )
        if not value.dtype.is_floating_point:
            value = value.to(like.dtype)
        check_finite(value, name)
        return value.to(device=like.device, dtype=like.dtype).reshape(-1).expand(batch)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a float or a torch.Tensor, got {type(value).__name__}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return torch.full((batch,), float(value), dtype=like.dtype, device=like.device)


def check_angles(angles: torch.Tensor | float, batch: int, like: torch.Tensor) -> torch.Tensor:
    """Candidate angles (degrees; a number is ``(1,)``) as an ``(A,)`` or ``(B, A)`` tensor like ``like``."""
    a = angles if isinstance(angles, torch.Tensor) else torch.tensor(angles)
    if not a.dtype.is_floating_point:
        a = a.to(like.dtype)
    a = a.to(device=like.device, dtype=like.dtype)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim > 2 or (a.ndim == 2 and a.shape[0] != batch) or a.shape[-1] == 0:
        raise ValueError(
            f"angles must have shape (A,) or (B, A) with B = {batch} and A >= 1, got {tuple(a.shape)}"
        )
    if checks_enabled():
        check_finite(a, "angles")
    return a


def check_fixed_angle(value: object) -> float:
    """A fixed invariant angle in degrees (a finite number, not a bool), reduced to ``[0, 180)``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"fixed_angle must be a finite number of degrees or None, got {value!r}")
    return float(value) % 180.0


CHROMATICITY_KINDS: tuple[str, ...] = ("band_ratio", "geometric_mean")
"""The log-chromaticity spaces (:mod:`illuminv_torch.chromaticity.log_chromaticity`)."""


def check_chromaticity(chromaticity: str) -> None:
    """Raise ``ValueError`` unless ``chromaticity`` is one of :data:`CHROMATICITY_KINDS`."""
    if chromaticity not in CHROMATICITY_KINDS:
        raise ValueError(f"chromaticity must be one of {CHROMATICITY_KINDS}, got {chromaticity!r}")


def check_positive(value: object, name: str) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number > 0 (a Python number: no tensor, no sync)."""
    if not (isinstance(value, (int, float)) and 0 < value < float("inf")):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def check_eps(eps: object) -> None:
    """The one rule for every ``eps`` (a floor or an offset before a logarithm): a finite number > 0."""
    check_positive(eps, "eps")


def check_thresholds(dark: float, saturated: float) -> None:
    """Raise ``ValueError`` unless ``0 <= dark < saturated <= 1`` (the chromaticity mask's thresholds)."""
    if not 0.0 <= dark < saturated <= 1.0:
        raise ValueError(f"need 0 <= dark < saturated <= 1, got dark={dark}, saturated={saturated}")


def check_achromatic_args(tol: float, min_fraction: float) -> None:
    """Raise ``ValueError`` unless ``tol >= 0`` and ``0 < min_fraction <= 1`` (the achromatic test)."""
    if not tol >= 0.0:
        raise ValueError(f"tol must be >= 0, got {tol}")
    if not 0.0 < min_fraction <= 1.0:
        raise ValueError(f"min_fraction must be in (0, 1], got {min_fraction}")


def check_weights(weights: object) -> tuple[float, float] | torch.Tensor:
    """The fusion weights ``(w_nu, w_shadow_free)`` as a ``(2,)`` tensor or a tuple."""
    if not isinstance(weights, torch.Tensor):
        weights = tuple(weights)  # type: ignore[call-overload]
    shape = tuple(weights.shape) if isinstance(weights, torch.Tensor) else (len(weights),)
    if shape != (2,):
        raise ValueError(f"weights must be two numbers (w_nu, w_shadow_free), got shape {shape}")
    return weights  # type: ignore[return-value]


def check_fusion_inputs(
    nu: torch.Tensor, shadow_free: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The image checks of the fusions; returns the inputs (the mask clamped as by :func:`check_image`)."""
    nu = check_image(nu, "nu", channels=(1,), value_range=None)
    shadow_free = check_image(shadow_free, "shadow_free", channels=(1,), value_range=None)
    mask = check_image(mask, "mask", channels=(1,))
    if not nu.shape == shadow_free.shape == mask.shape:
        shapes = ", ".join(str(tuple(t.shape)) for t in (nu, shadow_free, mask))
        raise ValueError(f"nu, shadow_free and mask must have the same shape, got {shapes}")
    return nu, shadow_free, mask


def check_trust(trust: object, batch: int) -> None:
    """Raise ``ValueError`` unless ``trust`` is a ``(batch,)`` tensor with values in ``[0, 1]``."""
    if not isinstance(trust, torch.Tensor) or trust.shape != (batch,):
        raise ValueError(f"trust must be a ({batch},) tensor, got {getattr(trust, 'shape', trust)!r}")
    if checks_enabled() and not bool(((trust >= 0) & (trust <= 1)).all()):
        raise ValueError("trust must lie in [0, 1]")


def check_sigma(sigma: float | torch.Tensor) -> float | torch.Tensor:
    """A blur's ``sigma``: a finite number > 0, or a one-element tensor (returned 0-d)."""
    if isinstance(sigma, torch.Tensor):
        if sigma.numel() != 1:
            raise ValueError(f"sigma must be a float or a one-element tensor, got shape {tuple(sigma.shape)}")
        if checks_enabled() and not bool(torch.isfinite(sigma).all() & (sigma > 0).all()):
            raise ValueError(f"sigma must be finite and > 0, got {float(sigma):g}")
        return sigma.reshape(())
    check_positive(sigma, "sigma")
    return sigma


def check_shadow_field_args(angle: object, batch: int, sigma: float, bins: int, eps: float) -> None:
    """``angle`` a ``(batch,)`` tensor, ``sigma`` and ``eps`` finite and > 0, ``bins`` an integer >= 2."""
    if not isinstance(angle, torch.Tensor) or angle.shape != (batch,):
        raise ValueError(f"angle must be a ({batch},) tensor of degrees, got {getattr(angle, 'shape', angle)!r}")
    check_positive(sigma, "sigma")
    check_eps(eps)
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 2:
        raise ValueError(f"bins must be an integer >= 2, got {bins!r}")


def check_wiener_parameter(value: float | torch.Tensor, name: str, batch: int) -> None:
    """``lam`` or ``gamma``: a finite number > 0, or a 0-d, ``(1,)`` or ``(B,)`` floating tensor of such values."""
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
    """A known Wiener ``solver``; ``"tridiagonal"`` (eq. 7) only with gamma = 2."""
    if solver not in ("auto", "tridiagonal", "spectral"):
        raise ValueError(f"solver must be 'auto', 'tridiagonal' or 'spectral', got {solver!r}")
    if solver == "tridiagonal" and (isinstance(gamma, torch.Tensor) or float(gamma) != 2.0):
        raise ValueError(
            "solver='tridiagonal' solves eq. 7, which is gamma = 2; use solver='spectral' for gamma != 2"
        )
