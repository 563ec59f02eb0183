"""``illuminv calibrate FRAMES... -o camera.yaml``: a camera's invariant angle as a layer preset.

The invariant angle is a property of the camera (eq. 12: ``e`` depends on the sensors only), so it can be found
once from several frames of that camera and fixed afterwards
(:func:`~illuminv_torch.angle.estimate_camera_angle`: the minimum of the mean entropy of the chromatic frames
plus the sRGB angle prior, :data:`~illuminv_torch.angle.DEFAULT_PRIOR`). For linear or raw-sensor frames pass
``--no-prior``. The preset written is a YAML layer section that
:meth:`~illuminv_torch.layer.IlluminationInvariant.from_config` loads::

    # illuminv calibrate: 10 frames, 10 chromatic; confidence 0.93
    layer:
      fixed_angle: 118.25

The frame counts and the confidence (:class:`~illuminv_torch.angle.CameraAngle`) are in the comment line; a
preset holds layer keys only. The file is written atomically (temporary file, then ``os.replace``).

Errors (exit code 2, ``illuminv calibrate: error: ...``): no frames, a file that is not an image, frames of
different sizes, and frames that are all achromatic.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from .angle import DEFAULT_PRIOR, AnglePrior, AngleSearch, estimate_camera_angle
from .data import DatasetError, read_image
from .evaluation.outputs import write_text

__all__ = ["calibrate_preset", "run_calibrate"]


def calibrate_preset(frames: torch.Tensor, prior: AnglePrior | None = DEFAULT_PRIOR) -> tuple[str, float, float]:
    """The preset text, angle and confidence for ``frames`` of one camera.

    Args:
        frames: ``(T, 3, H, W)`` RGB frames in ``[0, 1]``.
        prior: the angle prior of the search (default :data:`~illuminv_torch.angle.DEFAULT_PRIOR`, sRGB frames),
            or ``None``.

    Returns:
        ``(yaml_text, angle, confidence)``.

    Raises:
        DatasetError: every frame is achromatic (no angle can be estimated).
    """
    found = estimate_camera_angle(frames, search=AngleSearch(prior=prior))
    if found.frames == 0:
        raise DatasetError(
            f"all {frames.shape[0]} frames are achromatic (grey, black, white or saturated): "
            "no invariant angle can be estimated from them"
        )
    angle, confidence = float(found.angle), float(found.confidence)
    text = (
        f"# illuminv calibrate: {frames.shape[0]} frames, {found.frames} chromatic; confidence {confidence:.2f}\n"
        f"layer:\n  fixed_angle: {angle:.2f}\n"
    )
    return text, angle, confidence


def _read_frames(paths: list[Path]) -> torch.Tensor:
    if not paths:
        raise DatasetError("no frames given: pass the image files of one camera")
    images = [read_image(p) for p in paths]
    sizes = {tuple(im.shape[-2:]) for im in images}
    if len(sizes) > 1:
        listed = ", ".join(f"{h}x{w}" for h, w in sorted(sizes))
        raise DatasetError(f"frames of one camera must have one size, got {listed}")
    return torch.stack(images)


def run_calibrate(args: argparse.Namespace) -> int:
    """The ``calibrate`` subcommand: read the frames, estimate the angle, write the preset atomically."""
    frames = _read_frames([Path(p) for p in args.frames])
    text, angle, confidence = calibrate_preset(frames, None if args.no_prior else DEFAULT_PRIOR)
    write_text(args.out, text)
    print(f"angle {angle:.2f} deg, confidence {confidence:.2f} -> {args.out}")
    return 0
