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
  (two-means on the smoothed log intensity inside each eroded material);
* ``regions``: nothing known. Starting from ``search``'s angle, twice: ``I'`` of the 2 x 2 block means, smoothed
  (sigma 2 blocks); regions = connected components of the pixels whose ``I'`` gradient (Sobel) is below its 60th
  percentile, eroded once, at least 20 blocks; in each, lit and shadowed blocks by two-means on the log
  intensity (sigma 1), kept if the two means differ by at least 0.25; the angle is the smallest eigenvector of
  the regions' summed unit-step scatter, as in :func:`bench.true_angle_from_steps`; ``n`` is the median number of
  regions used (the scenes have six materials).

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
(0: the regions as they are).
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


def block_logs(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(chi (h, w, 2), f (h, w))`` of the 2 x 2 block means of an ``(H, W, 3)`` image: band-ratio
    chromaticity ``(log R - log B, log G - log B)`` and mean channel log, logs floored at half an 8-bit level."""
    h, w = image.shape[0] // 2 * 2, image.shape[1] // 2 * 2
    blocks = image[:h, :w].reshape(h // 2, 2, w // 2, 2, 3).mean((1, 3))
    logs = np.log(np.clip(blocks, 0.5 / 255.0, None))
    return logs[..., :2] - logs[..., 2:], logs.mean(-1)


def _smooth(chi: np.ndarray, sigma: float) -> np.ndarray:
    return np.stack([ndimage.gaussian_filter(chi[..., k], sigma) for k in range(2)], -1)


def unit_step(chi: np.ndarray, f: np.ndarray, region: np.ndarray, min_gap: float) -> np.ndarray | None:
    """The unit shadow step of one region: two-means on ``f`` splits it into lit and shadowed blocks; ``None``
    where a side is empty or the two means of ``f`` differ by less than ``min_gap`` (no shadow in it)."""
    values = f[region]
    threshold = 0.5 * (values.min() + values.max())
    for _ in range(10):
        high, low = values[values >= threshold], values[values < threshold]
        if high.size == 0 or low.size == 0:
            return None
        threshold = 0.5 * (high.mean() + low.mean())
    lit, dark = region & (f >= threshold), region & (f < threshold)
    if lit.sum() < 4 or dark.sum() < 4 or f[lit].mean() - f[dark].mean() < min_gap:
        return None
    step = chi[dark].mean(0) - chi[lit].mean(0)
    return step / max(float(np.linalg.norm(step)), 1e-9)


def angle_from_regions(chi: np.ndarray, f: np.ndarray, regions: list[np.ndarray], min_gap: float = 0.25):
    """``(angle or None, regions used)``: the smallest eigenvector of the regions' unit-step scatter."""
    steps = [u for u in (unit_step(chi, f, r, min_gap) for r in regions) if u is not None]
    if not steps:
        return None, 0
    units = np.array(steps)
    return _smallest_direction(units.T @ units), len(steps)


def known_materials(image: np.ndarray, labels: np.ndarray) -> float:
    """The bench's material labels, lit and shadowed blocks found by :func:`unit_step`."""
    chi, f = block_logs(image)
    labels = labels[::2, ::2][: f.shape[0], : f.shape[1]]
    regions = [ndimage.binary_erosion(labels == m, iterations=2) for m in np.unique(labels)]
    angle, _ = angle_from_regions(_smooth(chi, 1.0), ndimage.gaussian_filter(f, 1.0), regions)
    return math.nan if angle is None else angle


def self_labelled(image: np.ndarray, start: float, rounds: int = 2) -> tuple[float, int]:
    """The ``regions`` estimator of the module docstring, from the angle ``start``."""
    chi, f = block_logs(image)
    chi_s, f_s, chi_seg = _smooth(chi, 1.0), ndimage.gaussian_filter(f, 1.0), _smooth(chi, 2.0)
    angle, used = start, 0
    for _ in range(rounds):
        t = math.radians(angle)
        ip = chi_seg[..., 0] * math.cos(t) + chi_seg[..., 1] * math.sin(t)
        grad = np.hypot(ndimage.sobel(ip, 0), ndimage.sobel(ip, 1))
        components, n = ndimage.label(grad < np.quantile(grad, 0.6))
        regions = [ndimage.binary_erosion(components == c) for c in range(1, n + 1)]
        found, used = angle_from_regions(chi_s, f_s, [r for r in regions if r.sum() >= 20])
        if found is None:
            return start, 0
        angle = found
    return angle, used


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


def calibration_table(
    cameras: int, size: tuple[int, int], families: list[str], jpegs: list[int], first: int, weights: list[float]
) -> str:
    """The ``--calibration`` table (module docstring)."""
    lines = [
        "| sensors | JPEG | entropy (default) | regions=True | camera oracle | steps |"
        + "".join(f" prior {w:g} |" for w in weights),
        "|---|---|---|---|---|---|" + "---|" * len(weights),
    ]
    for family in families:
        for quality in jpegs:
            errors: dict[object, list[float]] = {
                "entropy": [],
                "regions": [],
                "oracle": [],
                **{w: [] for w in weights},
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
                }
                for key, angle in angles.items():
                    errors[key].append(float(angle_error(angle, truth)))
            cells = " | ".join(_cell(errors[k], 1.0, 2) for k in ("entropy", "regions", "oracle"))
            extra = "".join(f" {_cell(errors[w], 1.0, 2)} |" for w in weights)
            lines.append(f"| {family} | {quality or 'none (8-bit)'} | {cells} | {np.median(steps):.0f} |{extra}")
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
            + " -->"
        )
        print(
            calibration_table(
                args.calibration, tuple(args.size), args.families, args.jpeg, first, args.prior_weights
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
                regions, n = self_labelled(image, search)
                used.append(n)
                oracle = true_angle_from_steps(image, scene.labels, scene.lit, scene.shadow)
                angles = {"search": search, "oracle": oracle, "known": known_materials(image, scene.labels)}
                for key, angle in {**angles, "regions": regions}.items():
                    errors[key].append(float(angle_error(angle, scene.angle)))
            cells = " | ".join(_cell(errors[k]) for k in ("search", "oracle", "known", "regions"))
            print(f"| {family} | {quality or 'none (8-bit)'} | {cells} | {np.median(used):.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
