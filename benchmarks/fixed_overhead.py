#!/usr/bin/env python
"""The layer's fixed cost per call, which does not shrink with the image (the speed table's batch-1 goals).

    python benchmarks/fixed_overhead.py                 # eager, 2 threads
    python benchmarks/fixed_overhead.py --compile       # also both layers under torch.compile(layer, dynamic=False)

For the default layer and the tracked layer (``tracking="streams"``, one frame of a stream after a first call),
the fastest of ``--calls`` calls on a 16 x 16, a 64 x 96 and a 480 x 640 frame (batch 1, value checks off),
the number of ATen operators one eager call dispatches (a ``TorchDispatchMode`` counter), and the speed table's
batch-1 goals in milliseconds: the goal times OpenCV CLAHE on one 480 x 640 frame (``stages.py``'s ``clahe``, on
as many OpenCV threads as torch's), measured in the same run; the floor ``x * 1.0001`` of that frame for scale.
A 16 x 16 or 64 x 96 call does next to no arithmetic: the faster of the two is what the Python code and the
operator dispatch cost per call, a floor under any frame size for this implementation. Where it is above
a goal's budget, no kernel work on the pixels can reach that goal.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import cv2
import torch
from torch.utils._python_dispatch import TorchDispatchMode

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parent)]

import stages
from run import CLAHE_GOALS, make_input

import illuminv_torch as il

SIZES = ((16, 16), (64, 96), (480, 640))
#: the speed table's batch-1 goals of the layer, x OpenCV CLAHE on one 480 x 640 frame: (case, layer, goal)
GOALS = tuple(
    (case, "tracked" if stage == "layer_tracking" else "default", goal)
    for case, stage, size, goal in CLAHE_GOALS
    if size == (480, 640, 1) and stage in ("layer", "layer_tracking")
)


class _CountOps(TorchDispatchMode):
    """Counts the ATen operators dispatched inside the context."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):  # type: ignore[no-untyped-def]
        self.count += 1
        return func(*args, **(kwargs or {}))


def fastest_ms(fn, x: torch.Tensor, calls: int) -> float:  # type: ignore[no-untyped-def]
    """The fastest of ``calls`` calls (after two warm-up calls), milliseconds."""
    with torch.no_grad():
        fn(x)
        fn(x)
        best = float("inf")
        for _ in range(calls):
            t0 = time.perf_counter()
            fn(x)
            best = min(best, time.perf_counter() - t0)
    return best * 1e3


def operator_count(fn, x: torch.Tensor) -> int:  # type: ignore[no-untyped-def]
    with torch.no_grad():
        fn(x)
        counter = _CountOps()
        with counter:
            fn(x)
    return counter.count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--calls", type=int, default=40)
    parser.add_argument("--compile", action="store_true", help="also time torch.compile(layer, dynamic=False)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    il.set_checks(False)
    layers = {"default": il.IlluminationInvariant(), "tracked": il.IlluminationInvariant(tracking="streams")}
    frame = make_input(1, 480, 640, torch.float32)
    floor = fastest_ms(lambda z: z * 1.0001, frame, max(400, 10 * args.calls))  # its minimum needs many calls
    clahe_call = stages.STAGES["clahe"][0](frame)
    clahe = fastest_ms(lambda _: clahe_call(), frame, max(100, 2 * args.calls))
    print(
        f"{platform.processor() or platform.machine()}, {args.threads} threads, torch {torch.__version__}, "
        f"OpenCV {cv2.__version__}, batch 1, fastest of {args.calls} calls; OpenCV CLAHE on a 480×640 frame: "
        f"{clahe:.3f} ms; floor x * 1.0001 of it: {floor:.3f} ms\n"
    )
    columns = [f"{h}×{w} ms" for h, w in SIZES]
    lines = [
        "| layer | " + " | ".join(columns) + " | ATen ops per call (480×640) |",
        "|---" * (len(SIZES) + 2) + "|",
    ]
    small: dict[str, float] = {}
    for name, layer in layers.items():
        variants = [(name, layer)]
        if args.compile:
            variants.append((f"{name}, torch.compile", torch.compile(layer, dynamic=False)))
        for label, fn in variants:
            times = [fastest_ms(fn, make_input(1, h, w, torch.float32), args.calls) for h, w in SIZES]
            small.setdefault(name, min(times[:2]))
            ops = operator_count(fn, frame) if fn is layer else "–"
            lines.append(f"| {label} | " + " | ".join(f"{t:.2f}" for t in times) + f" | {ops} |")
    lines += [
        "",
        "| goal | budget (goal × CLAHE) | eager layer, fastest small frame | fixed cost / budget |",
        "|---|---:|---:|---:|",
    ]
    for goal, name, factor in GOALS:
        budget = factor * clahe
        lines.append(
            f"| {goal} ≤ {factor:g} × CLAHE | {budget:.2f} ms | {small[name]:.2f} ms | "
            f"{small[name] / budget:.2f} |"
        )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
