#!/usr/bin/env python
"""torch.profiler breakdown of the layer, stage by stage and operator by operator, for the cases of run.py.

    python benchmarks/profile_stages.py --case b1               # batch 1, 480x640, full sweep
    python benchmarks/profile_stages.py --case b32-224 --rows 20 # batch 32, 224x224
    python benchmarks/profile_stages.py --case learnable --backward
    python benchmarks/profile_stages.py --case learnable --cpu --threads 1   # CPU time per stage (loaded machine)
    python benchmarks/profile_stages.py --case b8 --limits --threads 1     # each stage against its lower bound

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
import math
import sys
import time
from pathlib import Path

import cv2
import torch
from torch.profiler import ProfilerActivity, profile, record_function

sys.path.insert(0, str(Path(__file__).resolve().parent))

import stages
from run import CLAHE_GOALS, make_input

CASES = {
    "b8": (8, 480, 640, {}, False),
    "b1": (1, 480, 640, {}, False),
    "b1-tracked": (1, 480, 640, {"tracking": "streams"}, True),
    "b32-224": (32, 224, 224, {}, False),
    "learnable": (8, 480, 640, {"learnable": True}, False),
}

#: the layer's stages: region name -> (stage module class path, method)
STAGE_METHODS = {
    "invariant_angle": ("illuminv_torch.angle.stage:InvariantAngle", "forward"),
    "image_logs": ("illuminv_torch.chromaticity.stage:ShadowFree", "forward"),
    "compensate_shadows": ("illuminv_torch.fusion.stage:Fusion", "compensate"),
    "reflectance_log": ("illuminv_torch.wiener.stage:Reflectance", "forward"),
    "brightness_mask": ("illuminv_torch.fusion.stage:Fusion", "mask"),
    "trust_fuse": ("illuminv_torch.fusion.stage:Fusion", "forward"),
}

#: ``--limits``: the fewest full-size single-plane passes (reads + writes) each stage of the default layer needs,
#: and its full-size logarithms per pixel (docs/performance.md, "Stage profile and traffic limits"):
#: the logs read the 3 channels and write the grey image, f and I' (log(grey + eps) and 3 channel logs); the
#: shadow compensation reads f, the image and I' and writes f~; the Wiener solve reads f and writes nu; the mask
#: reads the grey image (its blur runs on a reduced image); the trust fusion reads nu and I' twice (their
#: statistics first) and writes I''. The angle search's traffic follows its sampled rows (``_angle_limits``).
STAGE_LIMITS = {
    "image_logs": (6, 4),
    "compensate_shadows": (6, 0),
    "reflectance_log": (2, 0),
    "brightness_mask": (1, 0),
    "trust_fuse": (5, 0),
}


#: per-stage thread CPU seconds of the current call (``--cpu``)
CPU_SECONDS: dict[str, float] = {}


def _wrap_stages() -> None:
    import importlib

    def wrap(name, fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            t0 = time.thread_time()
            with record_function(f"stage:{name}"):
                out = fn(*args, **kwargs)
            CPU_SECONDS[name] = CPU_SECONDS.get(name, 0.0) + time.thread_time() - t0
            return out

        return inner

    for name, (path, method) in STAGE_METHODS.items():
        module, cls_name = path.split(":")
        cls = getattr(importlib.import_module(module), cls_name)
        setattr(cls, method, wrap(name, getattr(cls, method)))
    from illuminv_torch.angle.tracking import AngleTracker

    AngleTracker.__call__ = wrap("tracker", AngleTracker.__call__)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--case", choices=sorted(CASES), default="b1")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--calls", type=int, default=5, help="profiled calls (after two warm-up calls)")
    p.add_argument("--rows", type=int, default=25, help="operator rows to print")
    p.add_argument("--backward", action="store_true", help="profile forward + backward instead of no-grad forward")
    p.add_argument("--cpu", action="store_true",
                   help="instead of the profiler: thread CPU time per stage (with --threads 1, the work done)")
    p.add_argument("--limits", action="store_true",
                   help="--cpu, and each stage beside its traffic and compute lower bounds measured in the same run")
    args = p.parse_args(argv)
    import illuminv_torch as il

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    il.set_checks(False)
    _wrap_stages()
    b, h, w, kwargs, tracked = CASES[args.case]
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
    if args.cpu or args.limits:  # thread CPU time per stage, the fastest of --calls calls (robust on a loaded machine)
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
        if args.limits:
            _print_limits(best, x, layer, tracked, args.calls)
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


def _fastest(fn, calls: int) -> float:
    """The least thread CPU seconds of ``calls`` calls of ``fn`` (after one warm-up call)."""
    fn()
    best = math.inf
    for _ in range(calls):
        t0 = time.thread_time()
        fn()
        best = min(best, time.thread_time() - t0)
    return best


def _angle_limits(x: torch.Tensor, layer, plane: float, flop_rate: float, tracked: bool) -> tuple[float, float]:
    """``(traffic, compute)`` lower bounds of the angle search (``tracked``: of a tracked frame), in seconds.

    Traffic: the rows its subsample reads (3 channels, ``pool`` rows of every ``s``-th). Compute: its two products
    at the measured GEMM rate, the coarse sweep's sparse Radon operator (``180 / coarse_step`` angles, 2 entries
    per histogram cell, a multiply and an add each) and the fine window's projections (3 multiply-adds per sample
    and angle); a tracked frame has the tracking window only (``2 window / step + 1`` angles). Everything else it
    does (histograms, entropies, sorting) is not counted.
    """
    from illuminv_torch.angle.histogram import subsample_step
    from illuminv_torch.angle.search import full_sweep_size

    b, _, h, w = x.shape
    hist, search = layer.angle.histogram, layer.angle.search
    s = subsample_step(h * w, hist.max_pixels)
    pool = hist.chroma_pool
    traffic = 3 * min(1.0, pool / s) * plane
    samples = (h // s) * (w // s) if s > 1 else (h // pool) * (w // pool)
    if tracked:
        coarse, fine = 0, round(2 * search.window / search.step) + 1
    else:
        coarse = round(180 / search.coarse_step)
        fine = full_sweep_size(search) - coarse
    flops = b * (coarse * hist.bins**2 * 2 * 2 + fine * samples * 6)
    return traffic, flops / flop_rate


def _print_limits(best: dict[str, float], x: torch.Tensor, layer, tracked: bool, calls: int) -> None:
    """Each stage's thread CPU time beside its lower bounds (``STAGE_LIMITS``, ``_angle_limits``), all measured in
    this run on this machine: a full-size single-plane pass (the floor over 6: it reads and writes 3 planes), one
    ``torch.log`` per pixel (a full-size plane, out of place into a preallocated buffer) and the GEMM rate (a
    1024 x 1024 float32 ``torch.mm``)."""
    b, _, h, w = x.shape
    floor = best["floor x*1.0001"]
    plane = floor / 6
    src = x[:, :1].contiguous()
    buf = torch.empty_like(src)
    log_pixel = _fastest(lambda: torch.log(src, out=buf), calls)
    m = torch.rand(1024, 1024)
    flop_rate = 2 * 1024**3 / _fastest(lambda: torch.mm(m, m), calls)
    print(f"\n# lower bounds: one plane pass {plane * 1e3:.3f} ms (floor / 6), one log per pixel "
          f"{log_pixel * 1e3:.3f} ms ({log_pixel / plane:.1f} plane passes), GEMM {flop_rate / 1e9:.1f} GFLOP/s; "
          f"torch {torch.__version__}, {torch.get_num_threads()} thread(s)\n")
    print("| stage | CPU ms | traffic bound ms (passes) | compute bound ms | bound ms | CPU / bound |")
    print("|---|---:|---:|---:|---:|---:|")
    rows = {name: (passes * plane, logs * log_pixel, f"{passes:g}") for name, (passes, logs) in STAGE_LIMITS.items()}
    for name in ("invariant_angle", "tracker"):
        if name in best:
            traffic, compute = _angle_limits(x, layer, plane, flop_rate, tracked=name == "tracker")
            rows[name] = (traffic, compute, f"{traffic / plane:.2g}")
    total_bound = staged = 0.0
    for name, (traffic, compute, passes) in rows.items():
        if name not in best:
            continue
        bound = max(traffic, compute)
        total_bound += bound
        staged += best[name]
        print(f"| {name} | {best[name] * 1e3:.2f} | {traffic * 1e3:.2f} ({passes}) | {compute * 1e3:.2f} | "
              f"{bound * 1e3:.2f} | {best[name] / bound:.1f} |")
    rest = best["layer"] - staged
    print(f"| everything else | {rest * 1e3:.2f} | 0 | 0 | 0 | – |")
    print(f"| **layer** | {best['layer'] * 1e3:.2f} | | | {total_bound * 1e3:.2f} | {best['layer'] / total_bound:.1f} |")
    clahe = _fastest(stages.STAGES["clahe"][0](x), calls)  # OpenCV CLAHE on the same batch, thread CPU time
    goal = next((g for _, stage, size, g in CLAHE_GOALS
                 if size == (h, w, b) and stage == ("layer_tracking" if tracked else "layer")), None)
    print(f"\nlayer {best['layer'] / floor:.1f}x floor, {best['layer'] / clahe:.2f}x OpenCV CLAHE on the same batch "
          f"({clahe * 1e3:.2f} ms); sum of the stages' bounds {total_bound / floor:.1f}x floor, "
          f"{total_bound / clahe:.2f}x CLAHE" + (f"; goal {goal:g}x CLAHE" if goal is not None else ""))


if __name__ == "__main__":
    sys.exit(main())
