#!/usr/bin/env python
"""Throughput of ``illuminv transform`` as a dataset job: 1 and 2 decoding workers, and 2 torchrun ranks.

    python benchmarks/transform_throughput.py                  # 2,000 synthetic 640x480 PNGs, -r fused
    python benchmarks/transform_throughput.py --images 200     # a quick look

Each configuration is a fresh ``illuminv transform`` process (``python -m illuminv_torch``) into an empty
output folder; the script prints images/s from the job's own report (``run.images_per_second``: listing,
decoding, the layer and PNG encoding, without the interpreter start) and from the wall time of the whole
command. The inputs are written once into a temporary folder (smooth colour scenes with a shadow edge,
different per image; not part of the timing). Threads: a single process gets ``--threads`` torch threads
(default: all cores); each of the 2 ranks gets half. Not a test; on a shared machine the numbers move
with the load, so compare configurations of one run only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch


def _write_inputs(folder: Path, n: int, h: int, w: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    for i in range(n):
        rng = np.random.default_rng(i)
        waves = [0.45 + 0.3 * np.sin(x / rng.uniform(20, 80) + y / rng.uniform(30, 90) + c) for c in range(3)]
        scene = np.stack(waves, -1) * np.where((x + rng.uniform(-200, 200) > w / 2)[..., None], 0.45, 1.0)
        cv2.imwrite(
            str(folder / f"{i:06d}.png"),
            np.clip(scene * 255 + rng.normal(0, 3, (h, w, 3)), 0, 255).astype(np.uint8),
        )


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(label: str, prefix: list[str], args: list[str], threads: int, n: int) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "CUDA_VISIBLE_DEVICES": ""}
    out = Path(args[args.index("-o") + 1])
    start = time.monotonic()
    done = subprocess.run([*prefix, *args], env=env, capture_output=True, text=True, check=False)
    wall = time.monotonic() - start
    if done.returncode != 0:
        sys.exit(f"{label} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    report = json.loads((out / "transform_report.json").read_text())
    assert report["counts"]["written"] == n, report["counts"]
    print(
        f"| {label:<28} | {threads:>7} | {report['run']['images_per_second']:>8.2f} | {n / wall:>8.2f} | "
        f"{wall:>7.1f} |",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--images", type=int, default=2000)
    parser.add_argument("--size", default="480x640", help="HxW of the inputs (default 480x640)")
    parser.add_argument("-r", "--representation", default="fused")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    opts = parser.parse_args()
    h, w = (int(v) for v in opts.size.split("x"))
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores "
        f"(shared with other jobs: numbers move with the load); python {platform.python_version()}, "
        f"torch {torch.__version__}, opencv {cv2.__version__}"
    )
    print(f"{opts.images} images {w}x{h}, -r {opts.representation}, --batch-size {opts.batch_size}")
    with tempfile.TemporaryDirectory() as tmp:
        inputs = Path(tmp) / "in"
        _write_inputs(inputs, opts.images, h, w)
        common = ["transform", str(inputs), "-r", opts.representation, "--batch-size", str(opts.batch_size)]
        single = [sys.executable, "-m", "illuminv_torch"]
        print("| configuration                | threads | job im/s | wall im/s | wall s |")
        print("|------------------------------|---------|----------|-----------|--------|")
        for workers in (1, 2):
            args = [*common, "-o", str(Path(tmp) / f"w{workers}"), "--workers", str(workers)]
            _run(f"1 process, --workers {workers}", single, args, opts.threads, opts.images)
        torchrun = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2"]
        torchrun += ["--master_addr", "127.0.0.1", "--master_port", str(_free_port()), "-m", "illuminv_torch"]
        args = [*common, "-o", str(Path(tmp) / "ddp"), "--workers", "1"]
        _run("torchrun 2 ranks, --workers 1", torchrun, args, max(1, opts.threads // 2), opts.images)


if __name__ == "__main__":
    main()
