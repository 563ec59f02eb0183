"""What limits the invariant angle on the realistic bench (issue 11): how well its truth is defined, and how
close the entropy criterion comes without any noise as the bench's realistic ingredients are taken out.

    PYTHONPATH=. python benchmarks/shadow_free_limits.py --scenes 30 --out docs/shadow_free_limits.md

Both tables use the noise-free images of the held-out scenes (``tests/bench.py``, seeds from 10000 on: the
``clean`` image, float, before noise, quantisation and JPEG), so nothing in them is noise.

**The truth** (:func:`bench.true_angle_from_steps`) is the direction that removes the materials' unit shadow
steps best in the least-squares sense. Where the materials' steps are not parallel no angle removes them all, and
other reasonable definitions give other angles:

* ``per-material spread``: median over the scenes of the median distance between each material's own invariant
  angle (the direction orthogonal to its step ``delta_m``) and the truth;
* ``unweighted``: median distance of the least-squares direction of the steps as they are (``sum delta delta^T``,
  larger steps weigh more) from the truth, and the share of scenes where it is more than 2 deg away;
* ``minimax``: the same for the angle that minimises the largest unit step (0.05 deg grid).

**The entropy criterion without noise**: share within 2 deg of the truth (and median error, deg) of
:func:`~illuminv_torch.angle.invariant_angle` on the noise-free image, with ``prior=None`` (the criterion itself)
except in the first column (the default, sRGB prior). Each column takes ingredients out of every scene
(:class:`bench.Ablation`; the truth is recomputed on the scene as changed): ``linear`` no sRGB curve; ``no
shading``; ``no chroma texture`` (achromatic texture only); ``no texture`` (neither texture); ``hard shadows``
(penumbrae 1 % of the height instead of 20 %); ``all out`` (linear, no shading, no texture, hard shadows).

``--cameras N`` instead prints **the camera's truth** for ``N`` held-out cameras of each family (camera seeds from
10000 on, 20 frames each, ``tests/bench.py``'s :func:`bench.camera_scenes`), the limit of the calibration
target (within 1 deg from 10 frames):

* ``truth split``: the distance between the camera's truth from its frames 0-9 and from its frames 10-19
  (:func:`bench.pooled_angle` on the noise-free images): how far the "camera angle" moves with the scenes it is
  measured on (median; share of cameras above 1 deg);
* ``oracle, logs`` / ``oracle, linear``: the share of cameras within 1 deg (and the median error) of two ideal
  calibrations that know every pixel's material and whether it is lit or shadowed, on the 10 delivered frames
  (noise, 8 bits, JPEG): the bench's camera label oracle (mean of each region's channel logs), and the same with
  each region's mean taken on the linear values (the sRGB curve undone, averaged, re-encoded) before the log, so
  that the noise's curvature bias through the log leaves it.

``--step-floor N`` instead prints **the shadow step any angle leaves** on ``N`` held-out scenes per row (family
and JPEG quality, the delivered images): the 90th percentile over the row's materials of ``|I' shadow step| /
|log-intensity step|`` (:func:`bench.shadow_steps`) at the true angle (the bench's ``step p90 @truth``) and at
each scene's own best angle, the one on a 0.25 deg grid that minimises the largest step of that scene's
materials (an estimator that knew the ideal angle of every image could not leave much less).

``--tried`` instead prints two ideas measured on the tuning seeds and not adopted (the delivered images, 64 x 96,
every row): a flat-bottomed prior (:class:`FlatPrior`: no penalty within ``width`` deg of the sRGB angle; share
within 2 deg, means over the ``+ccm`` and the raw rows, scenes 0-39) and a split-half doubt (the larger of the
left/right and top/bottom halves' angle disagreements; its AUC for an error above 3 deg, against that of
``1 - confidence``, scenes 0-29).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[1] / "tests")]

from bench import (
    JPEG_QUALITIES,
    SENSOR_FAMILIES,
    Ablation,
    _smallest_direction,
    angle_error,
    camera_scenes,
    lit_and_shadowed,
    make_bench_scene,
    material_steps,
    pooled_angle,
    srgb_encode,
)
from kornia.color import rgb_to_linear_rgb

from illuminv_torch.angle import AnglePrior, AngleSearch, invariant_angle

HELD_OUT = 10_000

#: (column, ablation, AngleSearch keyword arguments: ``{}`` the default prior, ``prior=None`` the entropy alone)
VARIANTS: tuple[tuple[str, Ablation, dict], ...] = (
    ("bench, default prior", Ablation(), {}),
    ("bench", Ablation(), {"prior": None}),
    ("linear", Ablation(srgb=False), {"prior": None}),
    ("no shading", Ablation(shading=False), {"prior": None}),
    ("no chroma texture", Ablation(chroma_texture=False), {"prior": None}),
    ("hard shadows", Ablation(penumbra=0.01), {"prior": None}),
)
#: columns with ``texture=0`` (no albedo and no chromatic texture)
TEXTURELESS: tuple[tuple[str, Ablation], ...] = (
    ("no texture", Ablation()),
    ("all out", Ablation(srgb=False, shading=False, penumbra=0.01)),
)


@dataclass(frozen=True)
class FlatPrior(AnglePrior):
    """The sRGB prior with a flat bottom: ``strength * max(0, sin^2(d) - sin^2(width)) / cos^2(width)``."""

    width: float = 0.0

    def penalty(self, angles: torch.Tensor) -> torch.Tensor:
        floor = math.sin(math.radians(self.width)) ** 2
        excess = torch.sin(torch.deg2rad(angles - self.angle)).square() - floor
        return self.strength * excess.clamp(min=0.0) / (1.0 - floor)


def _auc(score: np.ndarray, positive: np.ndarray) -> float:
    """Probability that a positive scores above a negative (ties count half)."""
    pos, neg = score[positive], score[~positive]
    return float(np.mean(pos[:, None] > neg[None]) + 0.5 * np.mean(pos[:, None] == neg[None]))


def tried() -> str:
    """The two tables of ``--tried`` (module docstring)."""
    widths = (0.0, 2.0, 4.0, 6.0, 8.0)
    shares: dict[bool, list[np.ndarray]] = {True: [], False: []}
    errors, doubts, confidence = [], [], []
    for family in SENSOR_FAMILIES:
        for jpeg in JPEG_QUALITIES:
            within = np.zeros(len(widths))
            for seed in range(40):
                scene = make_bench_scene(seed, family, jpeg)
                x, truth = scene.image, scene.angle
                for j, width in enumerate(widths):
                    found = float(invariant_angle(x, search=AngleSearch(prior=FlatPrior(width=width))).angle[0])
                    within[j] += float(angle_error(found, truth)) < 2.0
                if seed < 30:
                    est = invariant_angle(x)
                    errors.append(float(angle_error(float(est.angle[0]), truth)))
                    confidence.append(float(est.confidence[0]))
                    h, w = x.shape[-2:]
                    halves = [(x[..., : w // 2], x[..., w // 2 :]), (x[..., : h // 2, :], x[..., h // 2 :, :])]
                    doubts.append(
                        max(
                            float(
                                angle_error(float(invariant_angle(a).angle[0]), float(invariant_angle(b).angle[0]))
                            )
                            for a, b in halves
                        )
                    )
            shares[family.endswith("+ccm")].append(within / 40)
    lines = [
        "| flat-bottomed prior, width (deg) | " + " | ".join(f"{w:g}" for w in widths) + " |",
        "|---" * (len(widths) + 1) + "|",
    ]
    for ccm, label in ((True, "+ccm rows, within 2 deg"), (False, "raw rows, within 2 deg")):
        lines.append(f"| {label} | " + " | ".join(f"{v:.3f}" for v in np.mean(shares[ccm], axis=0)) + " |")
    e, d, c = np.asarray(errors), np.asarray(doubts), np.asarray(confidence)
    keep = d < 2.0
    lines += [
        "",
        (
            f"Split-half doubt, {len(e)} images: AUC for an error > 3 deg {_auc(d, e > 3.0):.2f} (1 - confidence: "
            f"{_auc(1.0 - c, e > 3.0):.2f}); halves within 2 deg of each other: {keep.mean():.2f} of the images, "
            f"{np.mean(e[keep] < 2.0):.2f} of them within 2 deg of the truth (all images: {np.mean(e < 2.0):.2f})."
        ),
    ]
    return "\n".join(lines)


def truth_definitions(steps: np.ndarray, truth: float) -> tuple[float, float, float]:
    """``(per-material spread, |unweighted - truth|, |minimax - truth|)`` in degrees for one scene's ``(M, 2)``
    shadow steps (module docstring)."""
    own = (np.degrees(np.arctan2(steps[:, 1], steps[:, 0])) + 90.0) % 180.0
    unweighted = _smallest_direction(steps.T @ steps)
    theta = np.radians(np.arange(0.0, 180.0, 0.05))
    unit = steps / np.linalg.norm(steps, axis=1, keepdims=True)
    worst = np.abs(unit @ np.stack([np.cos(theta), np.sin(theta)])).max(0)
    minimax = float(np.degrees(theta[int(np.argmin(worst))]))
    return (
        float(np.median(angle_error(own, truth))),
        float(angle_error(unweighted, truth)),
        float(angle_error(minimax, truth)),
    )


def _linear_mean_scatter(scene) -> np.ndarray:
    """The unit-step scatter of :func:`bench.true_angle_from_steps` on ``scene``'s delivered image, each region's
    mean taken on the linear values and re-encoded before the log (``oracle, linear`` of the module docstring)."""
    linear = rgb_to_linear_rgb(scene.image.double())[0].permute(1, 2, 0).numpy()
    units = []
    for a, b in lit_and_shadowed(scene.labels, scene.lit, scene.shadow):
        lit, dark = (np.log(np.clip(srgb_encode(linear[r].mean(0)), 1e-6, None)) for r in (a, b))
        step = np.array([dark[0] - dark[2] - lit[0] + lit[2], dark[1] - dark[2] - lit[1] + lit[2]])
        units.append(step / max(float(np.linalg.norm(step)), 1e-6))
    u = np.array(units).reshape(-1, 2)
    return u.T @ u


def camera_truth(cameras: int, size: tuple[int, int]) -> str:
    """The ``--cameras`` table (module docstring)."""
    rows = [
        (
            "| sensors | JPEG | cameras | truth split: median, > 1 deg | oracle, logs: within 1 deg, median "
            "| oracle, linear: within 1 deg, median |"
        ),
        "|---|---|---|---|---|---|",
    ]
    for family in SENSOR_FAMILIES:
        split = []
        for k in range(cameras):
            shots = camera_scenes(HELD_OUT + k, family, 20, None, *size)
            split.append(float(angle_error(pooled_angle(shots[:10]), pooled_angle(shots[10:]))))
        for jpeg in JPEG_QUALITIES:
            logs, linear = [], []
            for k in range(cameras):
                shots = camera_scenes(HELD_OUT + k, family, 10, jpeg, *size)
                truth = pooled_angle(shots)
                logs.append(float(angle_error(pooled_angle(shots, delivered=True), truth)))
                pooled = _smallest_direction(sum(_linear_mean_scatter(s) for s in shots))
                linear.append(float(angle_error(pooled, truth)))
            first = f"{np.median(split):.2f}, {np.mean(np.asarray(split) > 1.0):.2f}" if jpeg is None else "(same)"
            cells = [f"{np.mean(np.asarray(e) < 1.0):.2f}, {np.median(e):.2f}" for e in (logs, linear)]
            jpeg_name = "none (8-bit)" if jpeg is None else f"q{jpeg} 4:2:0"
            rows.append(f"| {family} | {jpeg_name} | {cameras} | {first} | {cells[0]} | {cells[1]} |")
            print(rows[-1], flush=True)
    h, w = size
    command = f"<!-- python benchmarks/shadow_free_limits.py --cameras {cameras} --size {h} {w} -->"
    return "\n".join([command, "", *rows])


def _step_curves(scene, theta: np.ndarray) -> np.ndarray:
    """``(M, A)``: :func:`bench.shadow_steps` of ``scene``'s delivered image at every angle of ``theta`` (radians),
    in closed form (the I' step is linear in ``(cos theta, sin theta)``)."""
    logs = np.log(np.clip(scene.image[0].permute(1, 2, 0).numpy().astype(np.float64), 1e-3, None))
    chi = np.stack([logs[..., 0] - logs[..., 2], logs[..., 1] - logs[..., 2]], -1)
    f = logs.mean(-1)
    rows = []
    for a, b in lit_and_shadowed(scene.labels, scene.lit, scene.shadow):
        d = chi[b].mean(0) - chi[a].mean(0)
        rows.append(
            np.abs(d[0] * np.cos(theta) + d[1] * np.sin(theta)) / max(abs(f[b].mean() - f[a].mean()), 1e-6)
        )
    return np.array(rows).reshape(-1, theta.size)


def step_floor(scenes: int, size: tuple[int, int]) -> str:
    """The ``--step-floor`` table (module docstring)."""
    theta = np.radians(np.arange(0.0, 180.0, 0.25))
    rows = ["| sensors | JPEG | scenes | step p90 @truth | step p90 @best angle |", "|---|---|---|---|---|"]
    for family in SENSOR_FAMILIES:
        for jpeg in JPEG_QUALITIES:
            at_truth, at_best = [], []
            for seed in range(HELD_OUT, HELD_OUT + scenes):
                scene = make_bench_scene(seed, family, jpeg, *size)
                curves = _step_curves(scene, theta)
                truth = int(np.argmin(angle_error(np.degrees(theta), scene.angle)))
                at_truth += list(curves[:, truth])
                at_best += list(curves[:, int(np.argmin(curves.max(0)))])
            jpeg_name = "none (8-bit)" if jpeg is None else f"q{jpeg} 4:2:0"
            p90 = [np.percentile(v, 90) for v in (at_truth, at_best)]
            rows.append(f"| {family} | {jpeg_name} | {scenes} | {p90[0]:.2f} | {p90[1]:.2f} |")
            print(rows[-1], flush=True)
    command = f"<!-- python benchmarks/shadow_free_limits.py --step-floor {scenes} --size {size[0]} {size[1]} -->"
    return "\n".join([command, "", *rows])


def _clean(scene) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(scene.clean.transpose(2, 0, 1))[None].astype(np.float32))


def _cell(errors: list[float]) -> str:
    e = np.asarray(errors)
    return f"{np.mean(e < 2.0):.2f} / {np.median(e):.1f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=30, help="held-out scenes per family")
    parser.add_argument("--size", type=int, nargs=2, default=(64, 96), metavar=("H", "W"))
    parser.add_argument("--out", type=Path, help="also write the tables (markdown) here")
    parser.add_argument("--tried", action="store_true", help="the two ideas tried and not adopted (module doc)")
    parser.add_argument("--cameras", type=int, help="the camera's truth for this many cameras (module doc)")
    parser.add_argument("--step-floor", type=int, help="the step any angle leaves, this many scenes (module doc)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.tried:
        print(tried())
        return 0
    if args.cameras is not None or args.step_floor is not None:
        if args.cameras is not None:
            text = camera_truth(args.cameras, tuple(args.size)) + "\n"
        else:
            text = step_floor(args.step_floor, tuple(args.size)) + "\n"
        print(text)
        if args.out is not None:
            args.out.write_text(text)
        return 0
    h, w = args.size
    seeds = range(HELD_OUT, HELD_OUT + args.scenes)
    truth_rows = [
        "| sensors | scenes | per-material spread | unweighted: median, > 2 deg | minimax: median, > 2 deg |",
        "|---|---|---|---|---|",
    ]
    names = [v[0] for v in VARIANTS] + [v[0] for v in TEXTURELESS]
    crit_rows = ["| sensors | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for family in SENSOR_FAMILIES:
        spread, unweighted, minimax = [], [], []
        errors: dict[str, list[float]] = {name: [] for name in names}
        for seed in seeds:
            base = make_bench_scene(seed, family, None, h, w)
            s, u, m = truth_definitions(material_steps(base.clean, base.labels, base.lit, base.shadow), base.angle)
            spread.append(s)
            unweighted.append(u)
            minimax.append(m)
            for name, ablation, kwargs in VARIANTS:
                scene = (
                    base
                    if ablation == Ablation()
                    else make_bench_scene(seed, family, None, h, w, ablation=ablation)
                )
                found = float(invariant_angle(_clean(scene), search=AngleSearch(**kwargs)).angle[0])
                errors[name].append(float(angle_error(found, scene.angle)))
            for name, ablation in TEXTURELESS:
                scene = make_bench_scene(seed, family, None, h, w, texture=0.0, ablation=ablation)
                found = float(invariant_angle(_clean(scene), search=AngleSearch(prior=None)).angle[0])
                errors[name].append(float(angle_error(found, scene.angle)))
        u, m = np.asarray(unweighted), np.asarray(minimax)
        truth_rows.append(
            f"| {family} | {len(spread)} | {np.median(spread):.2f} | {np.median(u):.2f}, {np.mean(u > 2):.2f} "
            f"| {np.median(m):.2f}, {np.mean(m > 2):.2f} |"
        )
        crit_rows.append(f"| {family} | " + " | ".join(_cell(errors[name]) for name in names) + " |")
        print(crit_rows[-1], flush=True)
    command = f"<!-- python benchmarks/shadow_free_limits.py --scenes {args.scenes} --size {h} {w} -->"
    criterion = "The entropy criterion without noise (share within 2 deg / median error, deg):"
    text = "\n".join([command, "", "The truth:", "", *truth_rows, "", criterion, "", *crit_rows]) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
