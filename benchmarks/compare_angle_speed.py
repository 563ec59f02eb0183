"""Cost of the full angle search against another checkout, alternating, in one run (ratios only).

    python benchmarks/compare_angle_speed.py --base /work/main --rounds 7

Each round runs one subprocess with ``PYTHONPATH=<base>`` and one with ``PYTHONPATH=<this checkout>``
(alternating which goes first); each times ``invariant_angle(x)`` (defaults, value checks off) on an
(8, 3, 480, 640) batch with 2 threads, median of 15 calls after 3 warm-ups, and prints milliseconds per image.
Absolute times on a shared machine are meaningless; the printed ratio (median over the rounds of this / base)
is the number to read.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import time, torch
torch.set_num_threads(2)
import illuminv_torch as il
from illuminv_torch._checks import checks_disabled
g = torch.Generator().manual_seed(0)
x = torch.rand(8, 3, 480, 640, generator=g) * 0.6 + 0.2
x = x * torch.linspace(0.5, 1.0, 640).view(1, 1, 1, 640)
with checks_disabled():
    for _ in range(3):
        il.invariant_angle(x)
    times = []
    for _ in range(15):
        t0 = time.perf_counter()
        il.invariant_angle(x)
        times.append(time.perf_counter() - t0)
times.sort()
print(1000.0 * times[len(times) // 2] / 8)
"""


def _time(path: str) -> float:
    env = dict(os.environ, PYTHONPATH=path, OMP_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", default="/work/main", help="checkout to compare with (default /work/main)")
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args(argv)
    here = str(Path(__file__).resolve().parents[1])
    ratios = []
    for r in range(args.rounds):
        order = (args.base, here) if r % 2 == 0 else (here, args.base)
        t = {path: _time(path) for path in order}
        ratios.append(t[here] / t[args.base])
        print(f"round {r}: base {t[args.base]:.2f} ms/image, this {t[here]:.2f} ms/image, ratio {ratios[-1]:.2f}")
    print(f"median ratio (this / base) over {args.rounds} rounds: {statistics.median(ratios):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
