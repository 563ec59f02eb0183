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
``OUT/comparison.json``.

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

from ..evaluation import markdown_table
from .train import paired_comparison, seed_summary

__all__ = ["COMPARED_FRONTENDS", "MINIATURE_TRAINING", "main"]

#: The front ends of the off-the-shelf part: the three of the field and the default layer.
COMPARED_FRONTENDS: tuple[str, ...] = ("rgb", "clahe", "ciconv_w", "default")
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
    parser.add_argument("--seeds", default="0,1,2", help="fine-tuning seeds, comma-separated (0,1,2)")
    parser.add_argument("--miniature", action="store_true", help="a few frames and 2 steps (the CI version)")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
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
    print((args.out / "offshelf.txt").read_text())
    print(f"Fine-tuned end to end, mean ± std over seeds {args.seeds}:")
    print(markdown_table(summary, ["setup", "seeds", "GP pairs R@1", "R@1", "NL R@1", "TILDE d'", "learned"]))
    print("GP pairs R@1 of each front end against the best other (mean over seeds), 95 % paired bootstrap:")
    print(markdown_table(paired, ["setup", "R@1", "best other", "other R@1", "ratio", "95% interval"]))
    print(f"whole comparison: {seconds:.0f} s wall on 2 worker processes of one thread")
    offshelf = json.loads((args.out / "offshelf.json").read_text())
    payload = {"seconds": seconds, "offshelf": offshelf, "finetune": {"rows": rows, "summary": summary,
                                                                     "paired": paired}}  # fmt: skip
    (args.out / "comparison.json").write_text(json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
