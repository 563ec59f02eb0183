#!/usr/bin/env python
"""Where to put the fine window of a full angle sweep, and how wide: each rule against the former one.

    PYTHONPATH=. python benchmarks/refine_window.py                    # docs/performance.md, "Angle search"
    PYTHONPATH=. python benchmarks/refine_window.py --widths 2 2.5 3 3.5 4 --bench-seeds 30
    PYTHONPATH=. python benchmarks/refine_window.py --no-prior        # the plain entropy search (prior=None)

A full sweep (:func:`~illuminv_torch.angle.search.full_search`) runs the coarse sweep on the 2-D histogram and
then the per-pixel entropy every 0.5 deg over a window. The former rule: +- 4 deg (17 angles) around the coarse
curve's grid minimum. The rule compared with it: +- ``width`` deg around the coarse curve's parabolic minimum
(:func:`~illuminv_torch.angle.search.refine_center`), snapped to the 0.5 deg lattice; and, for reference, +-
``width`` around the grid minimum. Every rule is evaluated on the same per-pixel curve (computed once per image
over +- 6.5 deg around the grid minimum with the library's own ``pixel_entropy`` and prior), then the same
argmin and parabola as :func:`~illuminv_torch.angle.search.hard_argmin`. Per rule: on how many images the
angle differs from the former rule's (by more than 0.01 and 0.5 deg, and the largest difference), and the share
of the bench's scenes within 2 deg of their truth (``tests/bench.py``, tuning seeds ``0 .. --bench-seeds``, all
sensor families and JPEG settings).

Images: the 8 real shadow photos of DC-ShadowNet, every Gardens Point day frame (400, 960 x 540) and every
webcam frame of ``webcam_tilde`` in ``../shared/data`` (what is there), and the bench scenes (64 x 96).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from bench import JPEG_QUALITIES, SENSOR_FAMILIES, angle_error, make_bench_scene

from illuminv_torch.angle import AngleSearch, Histogram
from illuminv_torch.angle.histogram import chroma_points, histogram_from_points, pixel_entropy
from illuminv_torch.angle.prior import penalised, prior_for_chromaticity
from illuminv_torch.angle.search import coarse_sweep, hard_argmin, refine_center
from illuminv_torch.data import read_image

STEP = 0.5
SPAN = 13  # the per-pixel curve is computed over +- SPAN steps around the coarse grid minimum


def _images(data: Path) -> dict[str, torch.Tensor]:
    found: dict[str, torch.Tensor] = {}
    photos = data / "dcshadownet_sfchroma/0_Shadow-Free_Chromaticity_matlab/input"
    patterns = [(photos, "*.png"), (photos, "*.jpg"), (data / "gardens_point", "**/day_*/*.jpg"),
                (data / "webcam_tilde", "**/*.png")]  # fmt: skip
    for folder, pattern in patterns:
        for path in sorted(folder.glob(pattern)):
            found[str(path.relative_to(data))] = read_image(path)[None]
    return found


def _curves(image: torch.Tensor, search: AngleSearch) -> tuple[float, float, np.ndarray]:
    """``(grid minimum, parabolic centre, per-pixel curve on grid minimum + k STEP, |k| <= SPAN)``."""
    histogram = Histogram()
    prior = prior_for_chromaticity(search.prior, "band_ratio")
    points = chroma_points(image, "band_ratio", histogram, histogram.chroma_pool)
    hist = histogram_from_points(points, histogram)
    coarse, curve = coarse_sweep(hist, search.coarse_step, histogram.estimator)
    curve = penalised(curve, coarse, prior)
    start = float(coarse[curve.argmin()])
    grid = (start + torch.arange(-SPAN, SPAN + 1, dtype=torch.float32) * STEP).view(1, -1)
    fine = penalised(pixel_entropy(points, hist, grid, histogram.fine_bins), grid, prior)
    return start, float(refine_center(curve, coarse)), fine[0].numpy()


def _rule(start: float, center: float, fine: np.ndarray, width: float) -> float:
    """The angle of the window +- ``width`` around ``center`` (snapped) on the precomputed curve."""
    n = round(width / STEP)
    shift = round(((round(center / STEP) * STEP - start + 90.0) % 180.0 - 90.0) / STEP)  # on the half-circle
    lo = SPAN + shift - n
    window = torch.from_numpy(fine[lo : lo + 2 * n + 1]).view(1, -1)
    grid = (start + (torch.arange(lo, lo + 2 * n + 1) - SPAN) * STEP).view(1, -1).to(window.dtype)
    return float(hard_argmin(window, grid, STEP)[0])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--widths", type=float, nargs="+", default=[2.0, 2.5, 3.0, 3.5])
    p.add_argument("--bench-seeds", type=int, default=30)
    p.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    p.add_argument("--no-prior", action="store_true", help="the plain entropy search (AngleSearch(prior=None))")
    args = p.parse_args(argv)
    search = AngleSearch(prior=None) if args.no_prior else AngleSearch()
    torch.set_num_threads(1)
    rows: list[tuple[str, float, float, np.ndarray, float]] = []
    with torch.no_grad():
        for name, image in _images(args.data).items():
            rows.append((name, *_curves(image, search), float("nan")))
        for family in SENSOR_FAMILIES:
            for jpeg in JPEG_QUALITIES:
                for seed in range(args.bench_seeds):
                    scene = make_bench_scene(seed, family, jpeg)
                    rows.append((f"bench/{family}/{jpeg}/{seed}", *_curves(scene.image, search), float(scene.angle)))
    former = np.array([_rule(s, s, f, 4.0) for _, s, _, f, _ in rows])
    bench = np.array([not np.isnan(t) for *_, t in rows])
    truth = np.array([t for *_, t in rows])
    n_real = int((~bench).sum())
    print(f"{'prior=None; ' if args.no_prior else ''}{len(rows)} images ({n_real} photos and frames, "
          f"{int(bench.sum())} bench scenes); former rule: "
          f"+- 4 deg around the coarse grid minimum (17 angles); bench within 2 deg with it: "
          f"{(angle_error(former[bench], truth[bench]) <= 2).mean():.4f}\n")  # fmt: skip
    print("| fine window | angles | differs > 0.01 deg | differs > 0.5 deg | largest difference | bench within 2 deg |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, centred in (("coarse parabola", True), ("coarse grid minimum", False)):
        for width in args.widths:
            found = np.array([_rule(s, c if centred else s, f, width) for _, s, c, f, _ in rows])
            diff = angle_error(found, former)
            within = (angle_error(found[bench], truth[bench]) <= 2).mean()
            print(f"| +- {width:g} deg around the {label} | {2 * round(width / STEP) + 1} | "
                  f"{int((diff > 0.01).sum())} | {int((diff > 0.5).sum())} | {diff.max():.2f} deg | {within:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
