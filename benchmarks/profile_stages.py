#!/usr/bin/env python
"""torch.profiler breakdown of the layer, stage by stage and operator by operator, for the cases of run.py.

    python benchmarks/profile_stages.py --case b1               # batch 1, 480x640, full sweep
    python benchmarks/profile_stages.py --case b32-224 --rows 20 # batch 32, 224x224
    python benchmarks/profile_stages.py --case learnable --backward
    python benchmarks/profile_stages.py --case learnable --cpu --threads 1   # CPU time per stage (loaded machine)

Cases: ``b8`` (8, 480x640), ``b1`` (1, 480x640), ``b1-tracked`` (one tracked frame), ``b32-224`` (32, 224x224),
``learnable`` (``IlluminationInvariant(learnable=True)`` on (8, 480x640)). The layer's stage functions (angle
search, the per-pixel logs, the Wiener solve, the brightness mask, the fusion) are wrapped in
``torch.profiler.record_function`` regions named ``stage:<name>``, so the first table gives each stage's share of
the call and the second the operators inside; the elementwise floor ``x * 1.0001`` on the same input is
profiled in the same run for scale. Value checks off, 2 threads unless ``--threads``.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile, record_function

sys.path.insert(0, str(Path(__file__).resolve().parent))

from run import make_input

CASES = {
    "b8": (8, 480, 640, {}, False),
    "b1": (1, 480, 640, {}, False),
    "b1-tracked": (1, 480, 640, {"tracking": "streams"}, True),
    "b32-224": (32, 224, 224, {}, False),
    "learnable": (8, 480, 640, {"learnable": True}, False),
}

#: attributes of illuminv_torch.layer that are the layer's stages
STAGE_FUNCTIONS = ("invariant_angle", "image_logs", "projection_weights", "decompose_log", "reflectance_log",
                   "brightness_mask", "trust_fuse", "fuse")


#: per-stage thread CPU seconds of the current call (``--cpu``)
CPU_SECONDS: dict[str, float] = {}


def _wrap_stages() -> None:
    import illuminv_torch.layer as layer_mod

    def wrap(name, fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            t0 = time.thread_time()
            with record_function(f"stage:{name}"):
                out = fn(*args, **kwargs)
            CPU_SECONDS[name] = CPU_SECONDS.get(name, 0.0) + time.thread_time() - t0
            return out

        return inner

    for name in STAGE_FUNCTIONS:
        setattr(layer_mod, name, wrap(name, getattr(layer_mod, name)))
    tracker_call = layer_mod.AngleTracker.__call__
    layer_mod.AngleTracker.__call__ = wrap("tracker", tracker_call)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--case", choices=sorted(CASES), default="b1")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--calls", type=int, default=5, help="profiled calls (after two warm-up calls)")
    p.add_argument("--rows", type=int, default=25, help="operator rows to print")
    p.add_argument("--backward", action="store_true", help="profile forward + backward instead of no-grad forward")
    p.add_argument("--cpu", action="store_true",
                   help="instead of the profiler: thread CPU time per stage (with --threads 1, the work done)")
    args = p.parse_args(argv)
    import illuminv_torch as il

    torch.set_num_threads(args.threads)
    il.set_checks(False)
    _wrap_stages()
    b, h, w, kwargs, _tracked = CASES[args.case]
    x = make_input(b, h, w, torch.float32)
    layer = il.IlluminationInvariant(**kwargs)
    if args.backward:
        xg = x.clone().requires_grad_(True)
        leaves = [xg] + list(layer.parameters())

        def call():
            with record_function("layer"):
                out = layer(xg)
            with record_function("backward"):
                torch.autograd.grad(out, leaves, torch.ones_like(out), allow_unused=True)
    else:
        def call():
            with torch.no_grad(), record_function("layer"):
                layer(x)

    def floor():
        with torch.no_grad(), record_function("floor x*1.0001"):
            x * 1.0001

    for _ in range(2):
        call()
        floor()
    if args.cpu:  # thread CPU time per stage, the fastest of --calls calls (robust on a loaded machine)
        best: dict[str, float] = {}
        for _ in range(args.calls):
            CPU_SECONDS.clear()
            t0 = time.thread_time()
            call()
            CPU_SECONDS["layer"] = time.thread_time() - t0
            t0 = time.thread_time()
            floor()
            CPU_SECONDS["floor x*1.0001"] = time.thread_time() - t0
            if not best or CPU_SECONDS["layer"] < best["layer"]:
                best = dict(CPU_SECONDS)
        print(f"# thread CPU time per stage: case {args.case} {tuple(x.shape)}"
              f"{' ' + str(kwargs) if kwargs else ''}, {args.threads} thread(s), fastest of {args.calls} calls\n")
        print("| region | CPU ms | share of the layer |")
        print("|---|---:|---:|")
        for name, sec in sorted(best.items(), key=lambda kv: -kv[1]):
            print(f"| {name} | {sec * 1e3:.2f} | {sec / best['layer']:.0%} |")
        return 0
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(args.calls):
            call()
            floor()
    events = prof.key_averages()
    print(f"# profile: case {args.case} {tuple(x.shape)}{' ' + str(kwargs) if kwargs else ''}, "
          f"{'fwd+bwd' if args.backward else 'no-grad forward'}, {args.threads} threads, torch {torch.__version__}, "
          f"{args.calls} calls; times per call\n")
    regions = [e for e in events if e.key.startswith(("stage:", "layer", "backward", "floor"))]
    print("| region | ms per call (total incl. children) | calls per layer call |")
    print("|---|---:|---:|")
    for e in sorted(regions, key=lambda e: -e.cpu_time_total):
        print(f"| {e.key} | {e.cpu_time_total / 1e3 / args.calls:.3f} | {e.count / args.calls:g} |")
    floor_ms = next(e.cpu_time_total for e in regions if e.key.startswith("floor")) / 1e3 / args.calls
    moved = 2 * x.numel() * x.element_size()
    print(f"\nfloor: {moved / 2**20:.1f} MiB read + written in {floor_ms:.3f} ms = "
          f"{moved / floor_ms / 1e6:.1f} GB/s, the bandwidth a stage's bytes moved are divided by for its limit\n")
    ops = [e for e in events if not e.key.startswith(("stage:", "layer", "backward", "floor"))]
    print("| operator | self ms per call | calls per call |")
    print("|---|---:|---:|")
    for e in sorted(ops, key=lambda e: -e.self_cpu_time_total)[: args.rows]:
        print(f"| {e.key} | {e.self_cpu_time_total / 1e3 / args.calls:.3f} | {e.count / args.calls:g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
