"""Speed of benchmark stages against another checkout, alternating call by call (ratios only).

    python benchmarks/compare_checkout.py --base PATH/TO/OTHER/CHECKOUT [--stages angle_search tracking layer]
                                          [--batch 8] [--size 480 640]

Two long-lived subprocesses, one with ``PYTHONPATH=<base>`` and one with ``PYTHONPATH=<this checkout>``, each
build the stages named (the stage definitions of THIS checkout's ``benchmarks/stages.py``, which call the public
API only, so both sides time the same calls, also stages the other checkout's benchmarks lack; on
``run.make_input(batch, H, W)``, value checks off, no autograd, ``--threads`` threads, default 2); the parent asks them in turn for one timed call each (alternating which
goes first), so both see the same load on a shared machine. Printed per stage: the fastest call of each side
and the median of the paired ratios (this / base), the number to read; absolute times on a shared machine
mean little.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import sys, time, torch
bench, b, h, w, threads = sys.argv[1], *map(int, sys.argv[2:6])
clock = time.thread_time if sys.argv[6] == "cpu" else time.perf_counter
sys.path.insert(0, bench)
torch.set_num_threads(threads)
from illuminv_torch._checks import checks_disabled
from run import make_input
from stages import STAGES
x = make_input(b, h, w, torch.float32)
calls = {name: STAGES[name][0](x) for name in sys.argv[7:]}
with checks_disabled(), torch.no_grad():
    for call in calls.values():
        call()
        call()
    print("ready", flush=True)
    for line in sys.stdin:
        call = calls[line.strip()]
        t0 = clock()
        call()
        print(1000.0 * (clock() - t0), flush=True)
"""


def _start(path: str, stages: list[str], shape: list[int], clock: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=path, OMP_NUM_THREADS=str(shape[-1]))
    bench = str(Path(__file__).resolve().parent)
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, bench, *map(str, shape), clock, *stages], env=env, cwd=path, stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def _call(proc: subprocess.Popen, stage: str) -> float:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(stage + "\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", required=True, help="the other checkout (a folder with illuminv_torch/ and benchmarks/)")
    p.add_argument("--stages", nargs="+", default=["angle_search", "tracking", "layer"], help="stages.py names")
    p.add_argument("--calls", type=int, default=12, help="timed calls per stage and side (default 12)")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--size", type=int, nargs=2, default=[480, 640], metavar=("H", "W"))
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="wall: elapsed time; cpu: the calling thread's CPU time (time.thread_time; with --threads 1 "
                        "the work done, unaffected by waiting for the CPU on a loaded machine)")
    args = p.parse_args(argv)
    here = str(Path(__file__).resolve().parents[1])
    shape = [args.batch, *args.size, args.threads]
    base, this = _start(args.base, args.stages, shape, args.clock), _start(here, args.stages, shape, args.clock)
    try:
        for stage in args.stages:
            tb, tt = [], []
            for i in range(args.calls):
                first, second = (base, this) if i % 2 == 0 else (this, base)
                a, b = _call(first, stage), _call(second, stage)
                tb.append(a if first is base else b)
                tt.append(b if first is base else a)
            ratio = statistics.median(t / b for t, b in zip(tt, tb))
            print(f"{stage} {tuple(shape[:3])}, {args.threads} thread(s), {args.clock} clock: base {min(tb):.2f} ms, this {min(tt):.2f} ms (fastest of {args.calls}); "
                  f"median paired ratio (this / base) {ratio:.2f}")  # fmt: skip
    finally:
        for proc in (base, this):
            assert proc.stdin is not None
            proc.stdin.close()
            proc.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
