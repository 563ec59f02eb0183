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
    make_bench_scene,
    material_steps,
)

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
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.tried:
        print(tried())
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
