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
from pathlib import Path
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    import numpy as np

    from .transform.inputs import FrameSequence, ImageInput

__all__ = [
    "VALUE_TOLERANCE",
    "check_collisions",
    "check_image",
    "check_representation_batch",
    "check_representations",
    "check_similarity",
    "check_u8",
    "checks_disabled",
    "checks_enabled",
    "compute_dtype",
    "set_checks",
]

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


# --- applications ---
# The validators of the evaluation, the transform job and the command line. They import what they need when they
# run, so that this module (part of the core) stays light.


def check_representation_batch(batch: torch.Tensor) -> torch.Tensor:
    """Check the input of an evaluation representation and return it as ``float32``.

    Args:
        batch: :math:`(B, 3, H, W)` RGB or :math:`(B, 1, H, W)` grey (the values are not read).

    Returns:
        ``batch.float()``.

    Raises:
        ValueError: not 4-D, or neither 1 nor 3 channels.
    """
    if batch.ndim != 4 or batch.shape[1] not in (1, 3):
        raise ValueError(f"a representation takes a (B, 3, H, W) or (B, 1, H, W) batch, got {tuple(batch.shape)}")
    return batch.float()


def check_similarity(similarity: torch.Tensor, positives: torch.Tensor) -> None:
    """Check a query-by-reference similarity matrix and its boolean ground truth (place-recognition metrics).

    Raises:
        ValueError: the two are not 2-D or not of the same shape.
    """
    if similarity.ndim != 2 or similarity.shape != positives.shape:
        raise ValueError(
            f"similarity {tuple(similarity.shape)} and positives {tuple(positives.shape)} "
            "must be the same 2-D shape"
        )


def check_u8(image: np.ndarray, name: str) -> None:
    """Check an 8-bit grey image for OpenCV's keypoint detectors.

    Args:
        image: the image.
        name: the argument's name, used in the message.

    Raises:
        ValueError: not a 2-D ``uint8`` NumPy array.
    """
    import numpy as np

    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D uint8 array (convert with to_uint8), got {getattr(image, 'dtype', type(image))}"
        )


def check_collisions(images: Sequence[ImageInput], sequences: Sequence[FrameSequence]) -> None:
    """Refuse two inputs of a transform job that would write one file (frames are ``<index>.png`` inside their
    sequence's folder).

    Raises:
        DatasetError: two images, two sequences, or a sequence's folder and an image named like a frame would
            write the same output.
    """
    from .data.errors import DatasetError
    from .transform.inputs import frame_name

    owners: dict[Path, Path] = {}
    for item in images:
        if item.output in owners:
            raise DatasetError(
                f"two inputs would write the same output {item.output}: {owners[item.output]} and {item.path}"
            )
        owners[item.output] = item.path
    folders: dict[Path, Path] = {}
    for seq in sequences:
        if seq.output in folders:
            raise DatasetError(
                f"two inputs would write the same output {seq.output / frame_name(0)}: "
                f"{folders[seq.output]} and {seq.source}"
            )
        folders[seq.output] = seq.source
    for item in images:
        if item.output.parent in folders and item.output.name[:-4].isdigit():
            raise DatasetError(
                f"two inputs would write the same output folder {item.output.parent}: the frames of "
                f"{folders[item.output.parent]} and the image {item.path}"
            )


def check_representations(specs: Sequence[str]) -> None:
    """Run every representation spec of a command on a tiny image, so that an unknown or unusable one fails
    before any work (the command line's ``-r`` / ``--representations``).

    Args:
        specs: representation specs (``"fused"``, ``"nu:lam=4"``), or matching specs ``"detect+describe"``.

    Raises:
        CommandError: a spec is unknown, malformed or unusable (the message names it and why); the command line
            reports it as a usage error.
    """
    from .cli import CommandError
    from .evaluation import represent, split_matching_spec

    ramp = torch.linspace(0.1, 0.9, 24 * 32).view(1, 1, 24, 32)
    probe = torch.cat([ramp, ramp.flip(-1), ramp.flip(-2)], dim=1)
    for spec in specs:
        for part in dict.fromkeys(split_matching_spec(spec)):
            try:
                represent(part, probe)
            except (ValueError, TypeError, ImportError, AttributeError) as exc:
                raise CommandError(f"representation {part!r} is not usable: {exc}") from exc
# --- angle ---


def check_angles(angles: torch.Tensor | float, batch: int, like: torch.Tensor) -> torch.Tensor:
    """Candidate angles (degrees) as an ``(A,)`` or ``(B, A)`` tensor on ``like``'s device, in its dtype.

    Args:
        angles: a number, or an ``(A,)`` / ``(B, A)`` tensor with ``A >= 1``.
        batch: ``B``, the batch size a per-image grid must have.
        like: a tensor of the wanted device and dtype.

    Returns:
        The angles as a tensor (``(1,)`` for a number).

    Raises:
        ValueError: another shape, or NaN/Inf angles (the latter only while the value checks run).
    """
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
    """A fixed (calibrated) invariant angle in degrees, reduced to ``[0, 180)``.

    Raises:
        ValueError: not a finite number (bools are refused too).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"fixed_angle must be a finite number of degrees or None, got {value!r}")
    return float(value) % 180.0
# --- fusion ---
# Validators of the chromaticity, fusion, output and baselines stages (one per rule). Those that read tensor
# values (a host sync on CUDA) run only while checks_enabled().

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


def check_same_shape(names: str, *tensors: torch.Tensor) -> None:
    """Raise ``ValueError`` unless every tensor has the shape of the first (``names``: e.g. ``"f, g and h"``)."""
    if any(t.shape != tensors[0].shape for t in tensors[1:]):
        shapes = ", ".join(str(tuple(t.shape)) for t in tensors)
        raise ValueError(f"{names} must have the same shape, got {shapes}")


def check_weights(weights: object) -> tuple[float, float] | torch.Tensor:
    """The fusion weights ``(w_nu, w_shadow_free)`` as a ``(2,)`` tensor or a tuple (an iterable is read once)."""
    if not isinstance(weights, torch.Tensor):
        weights = tuple(weights)  # type: ignore[call-overload]
    shape = tuple(weights.shape) if isinstance(weights, torch.Tensor) else (len(weights),)
    if shape != (2,):
        raise ValueError(f"weights must be two numbers (w_nu, w_shadow_free), got shape {shape}")
    return weights  # type: ignore[return-value]


def check_fusion_inputs(
    nu: torch.Tensor, shadow_free: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The image checks of the fusions (eq. 14 and the trust fusion); returns the inputs (the mask clamped
    within the resampling tolerance, see :func:`check_image`)."""
    nu = check_image(nu, "nu", channels=(1,), value_range=None)
    shadow_free = check_image(shadow_free, "shadow_free", channels=(1,), value_range=None)
    mask = check_image(mask, "mask", channels=(1,))
    check_same_shape("nu, shadow_free and mask", nu, shadow_free, mask)
    return nu, shadow_free, mask


def check_trust(trust: object, batch: int) -> None:
    """Raise ``ValueError`` unless ``trust`` is a ``(batch,)`` tensor with values in ``[0, 1]`` (the values are
    read only while :func:`checks_enabled`)."""
    if not isinstance(trust, torch.Tensor) or trust.shape != (batch,):
        raise ValueError(f"trust must be a ({batch},) tensor, got {getattr(trust, 'shape', trust)!r}")
    if checks_enabled() and not bool(((trust >= 0) & (trust <= 1)).all()):
        raise ValueError("trust must lie in [0, 1]")


def check_sigma(sigma: float | torch.Tensor) -> float | torch.Tensor:
    """A blur's ``sigma``, a finite number > 0 or a one-element tensor (returned 0-d; its value is read only
    while :func:`checks_enabled`)."""
    if isinstance(sigma, torch.Tensor):
        if sigma.numel() != 1:
            raise ValueError(f"sigma must be a float or a one-element tensor, got shape {tuple(sigma.shape)}")
        if checks_enabled() and not bool(torch.isfinite(sigma).all() & (sigma > 0).all()):
            raise ValueError(f"sigma must be finite and > 0, got {float(sigma):g}")
        return sigma.reshape(())
    check_positive(sigma, "sigma")
    return sigma


def check_shadow_edge_inputs(
    f: torch.Tensor, shadow_free: torch.Tensor, light: torch.Tensor, values: dict[str, float]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The checks of the shadow-edge functions (:mod:`illuminv_torch.fusion.shadow_edges`): three
    ``(B, 1, H, W)`` maps of one shape (``f`` at least 2 x 2) and each of ``values`` finite and > 0."""
    f = check_image(f, "f", channels=(1,), min_size=(2, 2), value_range=None)
    shadow_free = check_image(shadow_free, "shadow_free", channels=(1,), value_range=None)
    light = check_image(light, "light", channels=(1,), value_range=None)
    check_same_shape("f, shadow_free and light", f, shadow_free, light)
    for name, value in values.items():
        check_positive(value, name)
    return f, shadow_free, light


def check_shadow_field_args(angle: object, batch: int, sigma: float, bins: int, eps: float) -> None:
    """The checks of :func:`~illuminv_torch.fusion.shadow_field`: ``angle`` a ``(batch,)`` tensor, ``sigma`` and
    ``eps`` finite and > 0, ``bins`` an integer >= 2."""
    if not isinstance(angle, torch.Tensor) or angle.shape != (batch,):
        raise ValueError(f"angle must be a ({batch},) tensor of degrees, got {getattr(angle, 'shape', angle)!r}")
    check_positive(sigma, "sigma")
    check_eps(eps)
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 2:
        raise ValueError(f"bins must be an integer >= 2, got {bins!r}")


# --- wiener ---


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
