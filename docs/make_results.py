"""Write docs/results.json, the numbers README quotes, from the ``illuminv eval-*`` commands' own outputs.

    python docs/make_results.py                    # runs the evaluations (a few minutes, one thread), then writes
    python docs/make_results.py --runs runs/readme # the same, keeping the commands' output folders there
    python docs/make_results.py --no-run           # only rebuilds docs/results.json from those folders

Each *entry* of the file is one evaluation command: its arguments, the metrics.json it wrote (held-out splits of
the real data in ``../shared/data``) reduced to one value per representation and column, and the versions that
computed it. ``tests/test_readme.py`` fails when a number in README's results table is not the one this file
holds. To add a table, add an entry to :data:`ENTRIES` (an id, the command, and which columns of its
``metrics.json`` rows to keep); entries are independent, so one can be rerun alone with ``--only ID``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
REPRESENTATIONS = ["raw", "clahe", "ciconv_w", "fused", "keypoint"]

ENTRIES: list[dict] = [
    {
        "id": "gardens_point_retrieval",
        "what": "Gardens Point Walking day_right (reference) -> night_right (query), held-out queries 100-199, "
        "320 px: Recall@1 of the most similar reference, per whole-image descriptor",
        "args": ["eval-vpr", "--dataset", "gardens_point", "--root", "{data}/gardens_point", "--reference",
                 "day_right", "--query", "night_right", "--queries", "100:200", "--width", "320",
                 "--descriptors", "thumbnail", "hog", "--representations", *REPRESENTATIONS],
        "key": ["representation", "descriptor"],
        "columns": ["R@1", "R@5"],
    },
    {
        "id": "tilde_matching",
        "what": "TILDE webcams, each night frame against 4 held-out daytime frames of its camera (--day-offset 0), "
        "640 px: SIFT matches (Lowe ratio 0.8) whose two points agree within 3 px",
        "args": ["eval-match", "--dataset", "tilde", "--root", "{data}/webcam_tilde", "--width", "640",
                 "--representations", *REPRESENTATIONS],
        "key": ["representation"],
        "columns": ["pairs", "good", "good_fraction", "median_good"],
    },
]  # fmt: skip
"""The evaluations README quotes; ``{data}`` is ``--data``."""


def _run(entry: dict, data: Path, out: Path) -> None:
    command = [sys.executable, "-m", "illuminv_torch", *(a.format(data=data) for a in entry["args"]), "--out", str(out)]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    print("$", " ".join(command[2:]), flush=True)
    subprocess.run(command, check=True, env=env)


def _entry(entry: dict, out: Path) -> dict:
    """The entry's record from the ``metrics.json`` its command wrote into ``out``."""
    metrics = json.loads((out / "metrics.json").read_text())
    values: dict[str, dict] = {}
    for row in metrics["results"]:
        *outer, inner = (str(row[k]) for k in entry["key"])
        node = values
        for k in outer:
            node = node.setdefault(k, {})
        node[inner] = {c: row[c] for c in entry["columns"]}
    shown = ["illuminv", *entry["args"]]
    return {
        "what": entry["what"],
        "command": " ".join(a.replace("{data}", "../shared/data") for a in shown) + " --out DIR",
        "seconds": metrics.get("seconds"),
        "results": values,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=DATA, help="the shared data folder (default ../shared/data)")
    parser.add_argument("--runs", type=Path, default=ROOT / "runs" / "readme", help="the commands' output folders")
    parser.add_argument("--no-run", action="store_true", help="reuse the output folders already in --runs")
    parser.add_argument("--only", nargs="+", help="rerun only these entry ids (the others are kept from the file)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results.json")
    args = parser.parse_args()
    import torch

    previous = json.loads(args.out.read_text())["entries"] if args.out.is_file() else {}
    entries = {}
    for entry in ENTRIES:
        if args.only and entry["id"] not in args.only:
            if entry["id"] in previous:
                entries[entry["id"]] = previous[entry["id"]]
            continue
        folder = args.runs / entry["id"]
        if not args.no_run:
            _run(entry, args.data, folder)
        entries[entry["id"]] = _entry(entry, folder)
        git = ["git", "rev-parse", "--short", "HEAD"]
        commit = subprocess.run(git, check=False, capture_output=True, text=True, cwd=ROOT)
        entries[entry["id"]]["versions"] = {
            "commit": commit.stdout.strip(),
            "torch": torch.__version__,
            "python": platform.python_version(),
        }
    args.out.write_text(json.dumps({"command": "python docs/make_results.py", "entries": entries}, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
