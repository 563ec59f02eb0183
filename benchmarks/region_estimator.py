"""Issue 11, tried and not adopted: an angle estimator that labels its own lit and shadowed pixels.

    PYTHONPATH=. python benchmarks/region_estimator.py --scenes 20 --size 240 320

The bench's ``label oracle`` (``benchmarks/shadow_free_bench.py``) reaches 75-100 % within 2 deg on some raw rows
at 240 x 320, where the entropy search stays at 5-37 %: it knows which pixels are one material lit and shadowed,
and weighs every material's unit shadow step once, as the truth does. This script asks how much of that an
estimator gets that finds the labels itself, on the **tuning seeds** (scenes 0 to ``--scenes``, the images as
delivered). Columns, share within 2 deg of the truth / median error (deg):

* ``search``: :func:`~illuminv_torch.angle.invariant_angle` with its defaults (the sRGB prior);
* ``label oracle``: the truth's formula on the delivered image with the bench's labels (what the noise allows);
* ``known materials``: the bench's material labels, but lit and shadowed pixels found by the estimator below
  (its step 3 inside each material, eroded twice);
* ``regions``: nothing known: :func:`~illuminv_torch.angle.regions.region_angle` on the one image, from
  ``search``'s angle (its module docstring has the method: regions of nearly constant ``I'``, lit and shadowed
  blocks by two-means on the log intensity, the smallest eigenvector of the regions' unit-step scatter, two
  rounds); ``search``'s angle where it finds fewer than 3 steps; ``n`` is the median number of steps (the
  scenes have six materials).

Measured outcome and why it was not adopted per image: docs/shadow_free.md, "What limits the rows".

    PYTHONPATH=. python benchmarks/region_estimator.py --calibration 12 --size 64 96             # tuning cameras
    PYTHONPATH=. python benchmarks/region_estimator.py --calibration 12 --size 64 96 --held-out  # held out

``--calibration N`` instead measures the camera calibration of 10 frames (:func:`bench.camera_scenes`, cameras 0
to N-1, or 10000 on with ``--held-out``), every row: the share of cameras within 1 deg of the camera's pooled
truth / median error (deg) of :func:`~illuminv_torch.angle.estimate_camera_angle` with ``regions=False`` (the
entropy of the frames, the sRGB prior), with ``regions=True`` (refined by
:mod:`illuminv_torch.angle.regions`, the library version of the ``regions`` estimator above pooled over the
frames), and of the camera label oracle (:func:`bench.pooled_angle` on the delivered frames); ``steps``: the
median number of region steps. ``--prior-weights W...`` adds the variant tried and not kept: the sRGB prior as
``W`` pseudo-steps per frame, orthogonal to :data:`~illuminv_torch.angle.SRGB_PRIOR_ANGLE`, in the regions' fit
(0: the regions as they are). ``--variants NAME...`` adds the two variants of session 12, tried against a rule
written before they were run and not kept (``regions=True`` with one piece of
:mod:`illuminv_torch.angle.regions` replaced): ``outer``, only the outer half of each side of a region's
two-means split (the lit blocks above the median of the lit side, the shadowed ones below that of the shadowed
side: away from the penumbrae); ``robust``, the direction fitted by iteratively reweighted least squares
(Cauchy weights ``1 / (1 + (r / sin 3 deg)^2)`` of each unit step's residual ``r = |u . d|``, 10 iterations from
the least-squares fit) instead of least squares.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[1] / "tests")]

from bench import (
    SENSOR_FAMILIES,
    _smallest_direction,
    angle_error,
    camera_scenes,
    make_bench_scene,
    pooled_angle,
    true_angle_from_steps,
)

from illuminv_torch.angle import SRGB_PRIOR_ANGLE, estimate_camera_angle, invariant_angle
from illuminv_torch.angle import regions as library

HELD_OUT = 10_000
#: the library's pieces that ``--variants`` replaces (kept here, since the variants call them)
_LIBRARY_UNIT_STEP, _LIBRARY_STEPS_ANGLE = library._unit_step, library.steps_angle


def known_materials(scene) -> float:  # type: ignore[no-untyped-def]
    """The bench's material labels (each eroded twice), lit and shadowed blocks found as the library finds them
    (:mod:`illuminv_torch.angle.regions`, step 3); ``nan`` where fewer than ``MIN_REGION_STEPS`` steps."""
    chi, f = (a[0] for a in library._block_logs(scene.image, "band_ratio"))
    labels = scene.labels[::2, ::2][: f.shape[0], : f.shape[1]]
    chi_s = np.stack([library._blur(c, library.STEP_SIGMA) for c in chi])
    f_s = library._blur(f, library.STEP_SIGMA)
    regions = [ndimage.binary_erosion(labels == m, iterations=2) for m in np.unique(labels)]
    steps = [u for u in (library._unit_step(chi_s, f_s, r) for r in regions) if u is not None]
    return library.steps_angle(steps)[0] if len(steps) >= library.MIN_REGION_STEPS else math.nan


def _cell(errors: list[float], within: float = 2.0, digits: int = 1) -> str:
    e = np.array(errors)
    return f"{np.mean(e <= within):.2f} / {np.nanmedian(e):.{digits}f}"


def prior_steps_angle(frames: torch.Tensor, start: float, weight: float) -> float:
    """:func:`~illuminv_torch.angle.regions.region_angle` with ``weight`` pseudo-steps per frame orthogonal to
    the sRGB prior's angle added to every round's scatter (``start`` where too few steps are found)."""
    chi, f = library._block_logs(frames, "band_ratio")
    q = math.radians(SRGB_PRIOR_ANGLE + 90.0)
    pseudo = weight * chi.shape[0] * np.outer([math.cos(q), math.sin(q)], [math.cos(q), math.sin(q)])
    angle = start
    for _ in range(library.ROUNDS):
        steps = [u for t in range(chi.shape[0]) for u in library.frame_steps(chi[t], f[t], angle)]
        if len(steps) < library.MIN_REGION_STEPS:
            return start
        units = np.stack(steps)
        angle = _smallest_direction(units.T @ units + pseudo)
    return angle


def outer_unit_step(chi: np.ndarray, f: np.ndarray, region: np.ndarray) -> np.ndarray | None:
    """``library._unit_step`` on the outer half of each side of the two-means split (``outer``, module doc)."""
    if _LIBRARY_UNIT_STEP(chi, f, region) is None:  # the library's split and its checks
        return None
    threshold = library._two_means_split(f[region])
    lit, dark = region & (f >= threshold), region & (f < threshold)
    lit, dark = lit & (f >= np.median(f[lit])), dark & (f <= np.median(f[dark]))
    step = chi[:, dark].mean(axis=1) - chi[:, lit].mean(axis=1)
    norm = float(np.linalg.norm(step))
    return step / norm if norm > 0.0 else None


def robust_steps_angle(steps: list[np.ndarray]) -> tuple[float, float]:
    """``library.steps_angle`` fitted by iteratively reweighted least squares (``robust``, module doc): each
    round the library's fit of the steps scaled by the square roots of their weights."""
    units = np.stack(steps)
    scale, weights = math.sin(math.radians(3.0)), np.ones(len(units))
    for _ in range(10):
        angle, consistency = _LIBRARY_STEPS_ANGLE(list(units * np.sqrt(weights)[:, None]))
        t = math.radians(angle)
        weights = 1.0 / (1.0 + (np.abs(units @ np.array([math.cos(t), math.sin(t)])) / scale) ** 2)
    return angle, consistency


#: ``--variants``: the attribute of :mod:`illuminv_torch.angle.regions` each replaces, and its replacement
VARIANTS = {"outer": ("_unit_step", outer_unit_step), "robust": ("steps_angle", robust_steps_angle)}


def variant_angle(frames: torch.Tensor, variant: str) -> float:
    """``estimate_camera_angle(frames, regions=True)`` with the piece of ``variant`` replaced."""
    name, replacement = VARIANTS[variant]
    original = getattr(library, name)
    setattr(library, name, replacement)
    try:
        return float(estimate_camera_angle(frames, regions=True).angle)
    finally:
        setattr(library, name, original)


def calibration_table(
    cameras: int,
    size: tuple[int, int],
    families: list[str],
    jpegs: list[int],
    first: int,
    weights: list[float],
    variants: list[str],
) -> str:
    """The ``--calibration`` table (module docstring)."""
    lines = [
        "| sensors | JPEG | entropy (default) | regions=True | camera oracle | steps |"
        + "".join(f" prior {w:g} |" for w in weights)
        + "".join(f" {v} |" for v in variants),
        "|---|---|---|---|---|---|" + "---|" * (len(weights) + len(variants)),
    ]
    means: dict[object, dict[bool, list[float]]] = {}
    for family in families:
        for quality in jpegs:
            errors: dict[object, list[float]] = {
                "entropy": [],
                "regions": [],
                "oracle": [],
                **{w: [] for w in weights},
                **{v: [] for v in variants},
            }
            steps = []
            for k in range(first, first + cameras):
                shots = camera_scenes(k, family, 10, quality or None, *size)
                frames, truth = torch.cat([s.image for s in shots]), pooled_angle(shots)
                found = estimate_camera_angle(frames, regions=True)
                steps.append(found.steps)
                entropy = float(estimate_camera_angle(frames).angle)
                angles = {
                    "entropy": entropy,
                    "regions": float(found.angle),
                    "oracle": pooled_angle(shots, delivered=True),
                    **{w: prior_steps_angle(frames, entropy, w) for w in weights},
                    **{v: variant_angle(frames, v) for v in variants},
                }
                for key, angle in angles.items():
                    errors[key].append(float(angle_error(angle, truth)))
            cells = " | ".join(_cell(errors[k], 1.0, 2) for k in ("entropy", "regions", "oracle"))
            extra = "".join(f" {_cell(errors[k], 1.0, 2)} |" for k in [*weights, *variants])
            lines.append(f"| {family} | {quality or 'none (8-bit)'} | {cells} | {np.median(steps):.0f} |{extra}")
            for key, e in errors.items():
                means.setdefault(key, {True: [], False: []})[family.endswith("+ccm")].append(
                    np.mean(np.array(e) < 1.0)
                )
    summary = []
    for key, m in means.items():
        if m[False] and m[True]:
            name = key if isinstance(key, str) else f"prior {key:g}"
            summary.append(f"{name} raw {np.mean(m[False]):.3f}, +ccm {np.mean(m[True]):.3f}")
    lines += ["", "Mean share within 1 deg over the rows: " + "; ".join(summary)]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=20, help="tuning scenes per row (seeds 0 to N-1)")
    parser.add_argument("--size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    parser.add_argument("--families", nargs="+", default=list(SENSOR_FAMILIES), choices=SENSOR_FAMILIES)
    parser.add_argument("--jpeg", type=int, nargs="+", default=[0, 75], help="0: lossless 8-bit")
    parser.add_argument("--calibration", type=int, metavar="N", help="the calibration table of N cameras per row")
    parser.add_argument("--held-out", action="store_true", help="with --calibration: the held-out cameras")
    parser.add_argument(
        "--prior-weights", type=float, nargs="*", default=[], help="with --calibration (docstring)"
    )
    parser.add_argument("--variants", nargs="*", default=[], choices=sorted(VARIANTS), help="with --calibration")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.calibration:
        first = HELD_OUT if args.held_out else 0
        print(
            f"<!-- python benchmarks/region_estimator.py --calibration {args.calibration} --size {args.size[0]} "
            f"{args.size[1]} --jpeg {' '.join(map(str, args.jpeg))}{' --held-out' if args.held_out else ''}"
            + "".join(
                f" --prior-weights {' '.join(f'{w:g}' for w in args.prior_weights)}"
                for _ in args.prior_weights[:1]
            )
            + "".join(f" --variants {' '.join(args.variants)}" for _ in args.variants[:1])
            + " -->"
        )
        print(
            calibration_table(
                args.calibration,
                tuple(args.size),
                args.families,
                args.jpeg,
                first,
                args.prior_weights,
                args.variants,
            )
        )
        return 0
    print(
        f"<!-- python benchmarks/region_estimator.py --scenes {args.scenes} --size {args.size[0]} {args.size[1]} -->"
    )
    print("| sensors | JPEG | search | label oracle | known materials | regions | n |")
    print("|---|---|---|---|---|---|---|")
    for family in args.families:
        for quality in args.jpeg:
            errors: dict[str, list[float]] = {k: [] for k in ("search", "oracle", "known", "regions")}
            used = []
            for seed in range(args.scenes):
                scene = make_bench_scene(seed, family, quality or None, *args.size)
                image = scene.image[0].permute(1, 2, 0).numpy().astype(np.float64)
                search = float(invariant_angle(scene.image).angle[0])
                found = library.region_angle(scene.image, search)
                regions = search if found.angle is None else found.angle
                used.append(found.steps)
                oracle = true_angle_from_steps(image, scene.labels, scene.lit, scene.shadow)
                angles = {"search": search, "oracle": oracle, "known": known_materials(scene)}
                for key, angle in {**angles, "regions": regions}.items():
                    errors[key].append(float(angle_error(angle, scene.angle)))
            cells = " | ".join(_cell(errors[k]) for k in ("search", "oracle", "known", "regions"))
            print(f"| {family} | {quality or 'none (8-bit)'} | {cells} | {np.median(used):.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
