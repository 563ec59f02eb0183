"""The shadow-free invariant on the realistic image bench: one row per sensor family and JPEG quality.

    PYTHONPATH=. python benchmarks/shadow_free_bench.py --scenes 30 --out docs/shadow_free_bench.md
    PYTHONPATH=. python benchmarks/shadow_free_bench.py --tune-prior 0 0.02 0.05 0.1 0.2 0.5

``--tune-prior``: the choice of :data:`~illuminv_torch.angle.DEFAULT_PRIOR_STRENGTH` on the tuning seeds
(scenes 0 to ``--scenes``, cameras 0 to ``--cameras``): per row and prior strength (nats; 0 = no prior), the
share of scenes within 2 deg and of cameras within 1 deg, and the means over the ``+ccm`` rows (what sRGB
JPEGs are) and over the raw rows. The held-out table never enters the choice.

Scenes come from ``tests/bench.py`` (seeded; held-out seeds from 10000 on, the estimator settings were chosen
on seeds below 1000), the last row from the old easy scenes of ``tests/synthetic.py`` (Dirac sensors, Wien
light, 0.5 % texture, 1/8-level noise; truth in closed form). Columns:

* ``within 2`` / ``median``: share of images whose :func:`~illuminv_torch.angle.invariant_angle` (defaults: the
  sRGB angle prior, 2 x 2 chroma blocks) is within 2 deg of the truth, and the median error; ``no prior``: the
  share within 2 deg with ``prior=None`` (the plain entropy search), and its median error; ``old search``: the
  share for the per-pixel plain search of the paper (``chroma_pool=1, prior=None``);
* ``step p90``: the I' shadow step over the log-intensity step at the found angle, 90th percentile of all
  materials of the row; ``step p90 @truth``: the same at the true angle (what any angle allows on the image);
* ``noise-free``: share within 2 deg on the noise-free sRGB image (what the entropy criterion allows without
  noise, quantisation and JPEG);
* ``label oracle``: share within 2 deg of the angle that an ideal estimator that knows the lit and shadowed
  pixels of every material gets from the delivered image (the truth's formula on the noisy image: what the
  noise allows);
* ``trusted``: share with ``confidence >= TRUSTED_CONFIDENCE``, and ``within 2 if trusted`` among them;
* ``truth scatter``: median distance of the scenes' true angles from their circular mean (what any
  scene-independent angle faces); ``constant 119.3``: share of the scenes whose truth is within 2 deg of
  :data:`~illuminv_torch.angle.SRGB_PRIOR_ANGLE` (the per-image share of a search that returned the prior's angle);
* ``camera 1 deg``: share of cameras whose :func:`~illuminv_torch.angle.estimate_camera_angle` from 10 frames is
  within 1 deg of the camera's pooled truth (``--cameras`` cameras per row), with the default prior; ``camera
  no prior``: the same with ``prior=None``; ``camera oracle``: the same for an ideal calibration that knows the
  lit and shadowed pixels of every material in the 10 frames (the pooled truth's formula on the delivered images,
  :func:`bench.pooled_angle`: what the noise allows any calibration).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[1] / "tests")]

from bench import (
    JPEG_QUALITIES,
    SENSOR_FAMILIES,
    angle_error,
    camera_frames,
    camera_scenes,
    make_bench_scene,
    pooled_angle,
    shadow_steps,
    true_angle_from_steps,
)
from synthetic import make_scene

from illuminv_torch.angle import (
    SRGB_PRIOR_ANGLE,
    TRUSTED_CONFIDENCE,
    AnglePrior,
    AngleSearch,
    Histogram,
    estimate_camera_angle,
    invariant_angle,
)

HELD_OUT = 10_000
PLAIN = AngleSearch(prior=None)  # the plain entropy search of the paper


def _hwc(image: torch.Tensor) -> np.ndarray:
    return image[0].permute(1, 2, 0).numpy().astype(np.float64)


class _Measured:
    """Per-image errors, confidences and per-material shadow steps of one row."""

    def __init__(self) -> None:
        self.err: list[float] = []
        self.plain: list[float] = []
        self.old: list[float] = []
        self.conf: list[float] = []
        self.steps: list[float] = []
        self.truth_steps: list[float] = []

    def add(
        self, image: torch.Tensor, truth: float, labels: np.ndarray, lit: np.ndarray, shadow: np.ndarray
    ) -> None:
        found = invariant_angle(image)
        angle = float(found.angle[0])
        self.err.append(float(angle_error(angle, truth)))
        self.conf.append(float(found.confidence[0]))
        self.plain.append(float(angle_error(float(invariant_angle(image, search=PLAIN).angle[0]), truth)))
        old = invariant_angle(image, search=PLAIN, histogram=Histogram(chroma_pool=1)).angle[0]
        self.old.append(float(angle_error(float(old), truth)))
        img = _hwc(image)
        self.steps += list(shadow_steps(img, angle, labels, lit, shadow))
        self.truth_steps += list(shadow_steps(img, truth, labels, lit, shadow))

    def columns(self) -> dict[str, object]:
        e, c = np.array(self.err), np.array(self.conf) >= TRUSTED_CONFIDENCE
        return {
            "within 2": np.mean(e < 2.0),
            "median": np.median(e),
            "no prior": np.mean(np.array(self.plain) < 2.0),
            "median no prior": np.median(self.plain),
            "old search": np.mean(np.array(self.old) < 2.0),
            "step p90": np.percentile(self.steps, 90),
            "step p90 @truth": np.percentile(self.truth_steps, 90),
        }, {"trusted": np.mean(c), "within 2 if trusted": np.mean(e[c] < 2.0) if c.any() else float("nan")}


def bench_row(
    family: str, jpeg: int | None, scenes: int, cameras: int, size: tuple[int, int]
) -> dict[str, object]:
    """The measured columns of one row (see the module docstring)."""
    m, clean_err, oracle, truths = _Measured(), [], [], []
    for seed in range(HELD_OUT, HELD_OUT + scenes):
        sc = make_bench_scene(seed, family, jpeg, *size)
        truths.append(sc.angle)
        m.add(sc.image, sc.angle, sc.labels, sc.lit, sc.shadow)
        clean = torch.from_numpy(sc.clean.transpose(2, 0, 1)[None].astype(np.float32))
        clean_err.append(float(angle_error(float(invariant_angle(clean).angle[0]), sc.angle)))
        img = _hwc(sc.image)
        oracle.append(float(angle_error(true_angle_from_steps(img, sc.labels, sc.lit, sc.shadow), sc.angle)))
    cam, cam_plain, cam_oracle = [], [], []
    for k in range(cameras):
        shots = camera_scenes(HELD_OUT + k, family, 10, jpeg, *size)
        frames, truth = torch.cat([s.image for s in shots]), pooled_angle(shots)
        cam.append(float(angle_error(float(estimate_camera_angle(frames).angle), truth)))
        cam_plain.append(float(angle_error(float(estimate_camera_angle(frames, search=PLAIN).angle), truth)))
        cam_oracle.append(float(angle_error(pooled_angle(shots, delivered=True), truth)))
    first, trust = m.columns()
    truths_ = np.array(truths)
    centre = float(np.degrees(np.angle(np.exp(2j * np.radians(truths_)).mean())) / 2.0 % 180.0)
    return {
        "sensors": family,
        "JPEG": "none (8-bit)" if jpeg is None else f"q{jpeg} 4:2:0",
        "scenes": scenes,
        **first,
        "noise-free": np.mean(np.array(clean_err) < 2.0),
        "label oracle": np.mean(np.array(oracle) < 2.0),
        "truth scatter": np.median(angle_error(truths_, centre)),
        "constant 119.3": np.mean(angle_error(truths_, SRGB_PRIOR_ANGLE) < 2.0),
        **trust,
        "camera 1 deg": np.mean(np.array(cam) < 1.0) if cam else float("nan"),
        "camera no prior": np.mean(np.array(cam_plain) < 1.0) if cam else float("nan"),
        "camera oracle": np.mean(np.array(cam_oracle) < 1.0) if cam else float("nan"),
    }


def easy_row(scenes: int) -> dict[str, object]:
    """The old easy scenes of tests/synthetic.py, closed-form truth."""
    m = _Measured()
    for seed in range(HELD_OUT, HELD_OUT + scenes):
        sc = make_scene(seed)
        m.add(sc.image, sc.angle, sc.labels, sc.lit, sc.shadow)
    first, trust = m.columns()
    nan = float("nan")
    return {
        "sensors": "easy (tests/synthetic)",
        "JPEG": "none (float)",
        "scenes": scenes,
        **first,
        "noise-free": nan,
        "label oracle": nan,
        "truth scatter": nan,
        "constant 119.3": nan,
        **trust,
        "camera 1 deg": nan,
        "camera no prior": nan,
        "camera oracle": nan,
    }


def tune_prior(strengths: list[float], scenes: int, cameras: int, size: tuple[int, int]) -> str:
    """Markdown table of the tuning run (module docstring): per row and strength, the share within 2 deg and the
    median error (deg) per image, and the share of cameras within 1 deg; then the means over the ``+ccm`` and the
    raw rows, with the I' shadow step (p90 of the materials) at the found angles."""
    priors = [AnglePrior(strength=s) if s > 0 else None for s in strengths]
    n = len(priors)
    cols = [f"{s:g}" for s in strengths]
    metrics = ("w2", "median", "step p90", "cam1")
    lines = [
        "| sensors | JPEG | " + " | ".join(f"{m} @{c}" for m in ("w2", "median", "cam1") for c in cols) + " |",
        "|" + "---|" * (2 + 3 * n),
    ]
    means: dict[bool, list[dict[str, np.ndarray]]] = {True: [], False: []}
    for family in SENSOR_FAMILIES:
        for jpeg in JPEG_QUALITIES:
            err, steps = np.zeros((scenes, n)), [[] for _ in priors]
            for seed in range(scenes):
                sc = make_bench_scene(seed, family, jpeg, *size)
                for j, p in enumerate(priors):
                    angle = float(invariant_angle(sc.image, search=AngleSearch(prior=p)).angle[0])
                    err[seed, j] = float(angle_error(angle, sc.angle))
                    steps[j] += list(shadow_steps(_hwc(sc.image), angle, sc.labels, sc.lit, sc.shadow))
            cam = np.zeros((max(cameras, 1), n))
            for k in range(cameras):
                frames, truth = camera_frames(k, family, 10, jpeg, *size)
                found = [float(estimate_camera_angle(frames, search=AngleSearch(prior=p)).angle) for p in priors]
                cam[k] = [float(angle_error(a, truth)) for a in found]
            row = {
                "w2": np.mean(err < 2.0, axis=0),
                "median": np.median(err, axis=0),
                "step p90": np.array([np.percentile(st, 90) for st in steps]),
                "cam1": np.mean(cam[:cameras] < 1.0, axis=0) if cameras else np.full(n, np.nan),
            }
            means[family.endswith("+ccm")].append(row)
            name = "none (8-bit)" if jpeg is None else f"q{jpeg} 4:2:0"
            cells = [_cell(v) for m in ("w2", "median", "cam1") for v in row[m]]
            lines.append(f"| {family} | {name} | " + " | ".join(cells) + " |")
    header = "| mean over | " + " | ".join(f"{m} @{c}" for m in metrics for c in cols) + " |"
    lines += ["", header, "|" + "---|" * (1 + 4 * n)]
    for ccm, label in ((True, "the +ccm rows"), (False, "the raw rows")):
        if means[ccm]:
            cells = [_cell(v) for m in metrics for v in np.mean([r[m] for r in means[ccm]], axis=0)]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(v: object) -> str:
    if isinstance(v, (float, np.floating)):
        return "-" if np.isnan(v) else f"{v:.2f}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenes", type=int, default=30, help="held-out scenes per row (default 30)")
    p.add_argument("--cameras", type=int, default=8, help="cameras per row for the calibration column (default 8)")
    p.add_argument("--size", type=int, nargs=2, default=(64, 96), metavar=("H", "W"))
    p.add_argument("--out", type=Path, help="also write the Markdown table here")
    p.add_argument("--tune-prior", type=float, nargs="+", metavar="NATS", help="tuning run of the prior strength")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    if args.tune_prior:
        print(tune_prior(args.tune_prior, args.scenes, args.cameras, tuple(args.size)))
        return 0
    rows = [
        bench_row(f, q, args.scenes, args.cameras, tuple(args.size))
        for f in SENSOR_FAMILIES
        for q in JPEG_QUALITIES
    ]
    rows.append(easy_row(args.scenes))
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(r[c]) for c in cols) + " |" for r in rows]
    table = "\n".join(lines)
    print(table)
    if args.out is not None:
        args.out.write_text(
            f"<!-- python benchmarks/shadow_free_bench.py --scenes {args.scenes} --cameras {args.cameras} "
            f"--size {args.size[0]} {args.size[1]} -->\n{table}\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
