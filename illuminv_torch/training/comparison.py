r"""The whole front-end comparison in one command: off the shelf and fine-tuned, side by side on two cores.

Two worker processes, one thread each:

1. the off-the-shelf table (:mod:`illuminv_torch.training.offshelf`, held-out split) of RGB, CLAHE, CIConv-W and
   the default layer before frozen EfficientNet-Lite0, -Lite1 and -Lite2, then the fine-tuned runs of the last
   seed;
2. the fine-tuned runs (:mod:`illuminv_torch.training.train`, ``configs/train_finetune.yaml``) of the other
   seeds.

The fine-tuned rows of both are merged into one mean ± std table (:func:`~illuminv_torch.training.train.
seed_summary`) and one paired comparison of every front end against the best other
(:func:`~illuminv_torch.training.train.paired_comparison`), written with the off-the-shelf rows to
``OUT/comparison.json``. Each front end's cost per image (its forward pass alone, one thread, after the workers)
is measured too, and ``--tables FILE`` writes the two summary tables README shows.

Run: ``python -m illuminv_torch.training.comparison --root ../shared/data --out runs/comparison``
(``--miniature``: a few frames and 2 training steps, the CI version).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from ..config import load_config, setup_entries, training_options
from ..evaluation import markdown_table
from ..frontend import Frontend
from .train import build_frontend, paired_comparison, seed_list, seed_summary

__all__ = ["COMPARED_FRONTENDS", "MINIATURE_TRAINING", "main"]

#: The front ends of the off-the-shelf part: the three of the field and the default layer.
COMPARED_FRONTENDS: tuple[str, ...] = ("rgb", "clahe", "ciconv_w", "default")
_D = "TILDE d'"
_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "train_finetune.yaml"
#: ``--miniature``: the off-the-shelf command's arguments (4 frames per traverse, season and camera, small images).
_MINIATURE_OFFSHELF = ["--width", "96", "--nordland-width", "64", "--limit", "4"]
#: ``--miniature``: the training overrides (2 steps, 32 x 48 crops, two TILDE cameras of one tile, two places per
#: source and batch, 4 frames, every 120th Nordland frame).
MINIATURE_TRAINING: list[str] = [
    "training.size=[32, 48]", "training.pad=4", "training.train_frames=[0, 4]", "training.eval_frames=[100, 104]",
    "training.tilde_tiles=[1, 1]", "training.tilde_cameras=[chamonix, courbevoie]", "training.nordland_step=120",
    "training.steps=2", "training.places_per_batch={gardens_point: 2, tilde: 2}", "training.embedding_dim=8",
    "training.angle_frames=2",
]  # fmt: skip


def _train_command(root: Path, seeds: Sequence[int], output: Path, miniature: bool, config: Path) -> list[str]:
    sets = [f"training.data_root={root}", f"training.output={output}"] + (MINIATURE_TRAINING if miniature else [])
    command = [sys.executable, "-m", "illuminv_torch.training.train", "--config", str(config)]
    command += ["--seeds", ",".join(map(str, seeds))]
    for item in sets:
        command += ["--set", item]
    return command


def _offshelf_command(root: Path, out: Path, miniature: bool) -> list[str]:
    command = [sys.executable, "-m", "illuminv_torch.training.offshelf", "--root", str(root), "--out", str(out)]
    return command + ["--frontends", *COMPARED_FRONTENDS] + (_MINIATURE_OFFSHELF if miniature else [])


def frontend_cost(
    frontends: dict[str, Frontend], size: tuple[int, int] = (180, 320), batch: int = 8
) -> dict[str, float]:
    """Milliseconds per image of each front end's forward pass (no gradient, one thread, float32), the median
    of 5 calls after one warm-up, on a batch of random RGB images of ``size`` (Gardens Point at 320 px)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    images = torch.rand(batch, 3, *size, generator=torch.Generator().manual_seed(0))
    out = {}
    try:
        for kind, frontend in frontends.items():
            frontend.eval()
            times = []
            with torch.no_grad():
                for _ in range(6):
                    start = time.perf_counter()
                    frontend(images)
                    times.append(time.perf_counter() - start)
            out[kind] = 1000.0 * sorted(times[1:])[2] / batch
    finally:
        torch.set_num_threads(previous)
    return out


def summary_tables(
    offshelf: dict, summary: Sequence[dict], paired: Sequence[dict], cost: dict[str, float], rows: Sequence[dict]
) -> str:
    """The two tables README shows: off the shelf (GP pairs R@1 and TILDE d' per backbone, cost per image) and
    fine-tuned (the mean ± std of :func:`~illuminv_torch.training.train.seed_summary`, the ratio to the best
    other with its interval from :func:`~illuminv_torch.training.train.paired_comparison`, cost per image)."""
    backbones = list(dict.fromkeys(str(r["backbone"]) for r in offshelf["rows"]))
    head = ["front end", *(f"{b[-5:].capitalize()} {m}" for b in backbones for m in ("GP R@1", "TILDE d'"))]
    lines = ["| " + " | ".join([*head, "ms per image"]) + " |", "|" + "---|" * (len(head) + 1)]
    for kind in dict.fromkeys(str(r["frontend"]) for r in offshelf["rows"]):
        cells = [kind]
        for b in backbones:
            row = next(r for r in offshelf["rows"] if r["backbone"] == b and r["frontend"] == kind)
            d = row[_D]
            cells += [f"{row['GP pairs R@1']:.3f}", "" if d is None else f"{d:.2f}"]
        lines.append("| " + " | ".join([*cells, f"{cost[kind]:.1f}" if kind in cost else ""]) + " |")
    frontends = {str(r["setup"]): str(r["frontend"]) for r in rows}
    by_setup = {str(s["setup"]): s for s in summary}
    lines += [
        "",
        "| front end (fine-tuned) | GP R@1 | × best other [95 % interval] | NL R@1 | TILDE d' | ms per image |",
        "|---|---|---|---|---|---|",
    ]
    for p in paired:
        s, kind = by_setup[str(p["setup"])], frontends[str(p["setup"])]
        ratio = f"{p['ratio']:.2f} × {frontends[str(p['best other'])]} {p['95% interval']}"
        ms = f"{cost[kind]:.1f}" if kind in cost else ""
        lines.append(f"| {kind} | {s['GP pairs R@1']} | {ratio} | {s['NL R@1']} | {s[_D]} | {ms} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: run both parts, print the merged tables, write ``OUT/comparison.json``."""
    parser = argparse.ArgumentParser(
        prog="python -m illuminv_torch.training.comparison",
        description="Front ends off the shelf (EfficientNet-Lite0/1/2) and fine-tuned end to end (Lite0, "
        "3 seeds), side by side on two cores",
    )
    parser.add_argument("--root", type=Path, default=Path("../shared/data"), help="the shared data folder")
    parser.add_argument("--out", type=Path, default=Path("runs/comparison"), help="output folder")
    parser.add_argument("--config", type=Path, default=_CONFIG, help="the fine-tuning configuration")
    parser.add_argument(
        "--seeds", type=seed_list, default=[0, 1, 2], help="fine-tuning seeds, comma-separated (0,1,2)"
    )
    parser.add_argument("--miniature", action="store_true", help="a few frames and 2 steps (the CI version)")
    parser.add_argument("--tables", type=Path, help="also write README's two summary tables to this file")
    args = parser.parse_args(argv)
    seeds = args.seeds
    args.out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    start = time.monotonic()
    first, second = args.out / "finetune_a.json", args.out / "finetune_b.json"
    logs = [open(args.out / f"worker_{k}.log", "w") for k in (1, 2)]  # noqa: SIM115 (closed below)
    try:
        worker_1 = (
            f"{shlex.join(_offshelf_command(args.root, args.out, args.miniature))} > "
            f"{args.out / 'offshelf.txt'} && "
            f"{shlex.join(_train_command(args.root, seeds[-1:], first, args.miniature, args.config))}"
        )
        procs = [subprocess.Popen(worker_1, shell=True, env=env, stdout=logs[0], stderr=subprocess.STDOUT)]
        if len(seeds) > 1:
            command = _train_command(args.root, seeds[:-1], second, args.miniature, args.config)
            procs.append(subprocess.Popen(command, env=env, stdout=logs[1], stderr=subprocess.STDOUT))
        codes = [p.wait() for p in procs]
    finally:
        for log in logs:
            log.close()
    if any(codes):
        print(f"a worker failed (exit codes {codes}); see {args.out}/worker_*.log", file=sys.stderr)
        return 1
    rows = [r for path in (second, first) if path.exists() for r in json.loads(path.read_text())["rows"]]
    order = list(dict.fromkeys(r["setup"] for r in rows))
    rows.sort(key=lambda r: (r["seed"], order.index(r["setup"])))
    tolerance = json.loads(first.read_text())["options"]["tolerance"]
    summary, paired = seed_summary(rows, tolerance), paired_comparison(rows)
    seconds = round(time.monotonic() - start, 1)
    offshelf = json.loads((args.out / "offshelf.json").read_text())
    config = load_config(args.config)
    options, setups = training_options(config), {s["frontend"]: s for s in setup_entries(config)}
    frontends = {k: Frontend(k) for k in COMPARED_FRONTENDS}
    cost = frontend_cost(frontends | {k: build_frontend(s, options, None) for k, s in setups.items()})
    tables = summary_tables(offshelf, summary, paired, cost, rows)
    print((args.out / "offshelf.txt").read_text())
    print(f"Fine-tuned end to end, mean ± std over seeds {', '.join(map(str, seeds))}:")
    print(markdown_table(summary, ["setup", "seeds", "GP pairs R@1", "R@1", "NL R@1", "TILDE d'", "learned"]))
    print("GP pairs R@1 of each front end against the best other (mean over seeds), 95 % paired bootstrap:")
    print(markdown_table(paired, ["setup", "R@1", "best other", "other R@1", "ratio", "95% interval"]))
    print(f"whole comparison: {seconds:.0f} s wall on 2 worker processes of one thread\n")
    print(tables)
    if args.tables:
        args.tables.write_text(tables)
    payload = {"seconds": seconds, "cost_ms_per_image": cost, "offshelf": offshelf,
               "finetune": {"rows": rows, "summary": summary, "paired": paired}}  # fmt: skip
    (args.out / "comparison.json").write_text(json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
