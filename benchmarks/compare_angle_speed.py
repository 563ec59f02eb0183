"""Cost of the full angle search against another checkout, alternating call by call (ratios only).

    python benchmarks/compare_angle_speed.py --base /work/main --calls 60

Two long-lived subprocesses, one with ``PYTHONPATH=<base>`` and one with ``PYTHONPATH=<this checkout>``, each
time ``invariant_angle(x)`` (defaults, value checks off) on the same (8, 3, 480, 640) batch with 2 threads; the
parent asks them in turn for one timed call each (alternating which goes first), so both see the same load on
a shared machine. Printed: the median milliseconds per image of each and the median of the paired ratios
(this / base), the number to read; absolute times on a shared machine are meaningless.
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
torch.set_num_threads(2)
import illuminv_torch as il
from illuminv_torch._checks import checks_disabled
g = torch.Generator().manual_seed(0)
x = torch.rand(8, 3, 480, 640, generator=g) * 0.6 + 0.2
x = x * torch.linspace(0.5, 1.0, 640).view(1, 1, 1, 640)
with checks_disabled():
    for _ in range(3):
        il.invariant_angle(x)
    print("ready", flush=True)
    for _ in sys.stdin:
        t0 = time.perf_counter()
        il.invariant_angle(x)
        print(1000.0 * (time.perf_counter() - t0) / 8, flush=True)
"""


def _start(path: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=path, OMP_NUM_THREADS="2")
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def _call(proc: subprocess.Popen) -> float:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write("go\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", default="/work/main", help="checkout to compare with (default /work/main)")
    p.add_argument("--calls", type=int, default=60, help="timed calls per side (default 60)")
    args = p.parse_args(argv)
    here = str(Path(__file__).resolve().parents[1])
    base, this = _start(args.base), _start(here)
    tb, tt = [], []
    try:
        for i in range(args.calls):
            if i % 2 == 0:
                tb.append(_call(base))
                tt.append(_call(this))
            else:
                tt.append(_call(this))
                tb.append(_call(base))
    finally:
        for proc in (base, this):
            assert proc.stdin is not None
            proc.stdin.close()
            proc.wait()
    ratio = statistics.median(t / b for t, b in zip(tt, tb))
    print(
        f"base {statistics.median(tb):.2f} ms/image, this {statistics.median(tt):.2f} ms/image (medians of {args.calls})"
    )
    print(f"median paired ratio (this / base): {ratio:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
