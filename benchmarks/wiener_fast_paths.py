#!/usr/bin/env python
"""What each fast path of the Wiener stage buys over its reference, on the same input, in one process.

    OMP_NUM_THREADS=2 python benchmarks/wiener_fast_paths.py [--repeats 9] [--only blocked sweep ...]
    python benchmarks/wiener_fast_paths.py --threads 1 --clock cpu    # the work done, robust to a loaded machine

Each case runs a workload (the cases of ``benchmarks/run.py``: batch 8, 480x640 float32, value checks off) with
the fast path and with the fast path switched off (its reference called instead, by patching the dispatch),
alternating which goes first; printed: the fastest call of each and the median of the paired savings, as a
share of the reference's time (the number to read on a shared machine). The table in docs/performance.md,
Wiener stage, comes from this command.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from run import make_input

import illuminv_torch as il
import illuminv_torch.layer as layer_module
import illuminv_torch.wiener._blocked as blocked
import illuminv_torch.wiener.tridiagonal_path as tridiagonal
from illuminv_torch import _color
from illuminv_torch.wiener import decompose


@contextlib.contextmanager
def patched(*changes):
    """Temporarily set ``(module, name, value)`` attributes."""
    old = [(m, n, getattr(m, n)) for m, n, _ in changes]
    for m, n, v in changes:
        setattr(m, n, v)
    try:
        yield
    finally:
        for m, n, v in old:
            setattr(m, n, v)


def _none(*args, **kwargs):
    return None


def _broadcast_mix(x, weights, offset=0.0):
    return (x * weights.reshape(-1, x.shape[1], 1, 1)).sum(1, keepdim=True) + offset


def _front_end_reference(x, weights, eps, chroma_eps):
    grey = _color.to_grey(x)
    log_rho = x.clamp_min(chroma_eps)
    log_rho = log_rho.log() if torch.is_grad_enabled() and log_rho.requires_grad else log_rho.log_()
    return grey, decompose.log_image(x, eps), _color.channel_mix(log_rho, weights.to(x.dtype))


def forward(fn, x):
    def run():
        with torch.no_grad():
            fn(x)

    return run


def forward_backward(fn, x, leaves=()):
    xg = x.clone().requires_grad_(True)

    def run():
        out = fn(xg)
        torch.autograd.grad(out, [xg, *leaves], torch.ones_like(out), allow_unused=True)

    return run


def cases():
    x = make_input(8, 480, 640, torch.float32)
    odd = make_input(8, 479, 641, torch.float32)  # prime lengths: no blocked form
    learn = il.IlluminationInvariant(learnable=["cutoff"])
    reference_solve = (
        (tridiagonal, "solve_blocked", _none),
        (tridiagonal, "solve_sweep", tridiagonal.solve_axis_reference),
    )
    return {
        "blocked": [
            ("blocked operator (_blocked.py) vs the cached sweep: layer default forward",
             forward(il.IlluminationInvariant(), x),
             ((tridiagonal, "solve_blocked", _none), (decompose, "blocked_reflectance", _none))),
        ],
        "nu": [
            ("nu-only blocked map (blocked_reflectance) vs decompose_log: WienerReflectance forward",
             forward(lambda t: il.WienerReflectance(lam=0.002)(t), x), ((decompose, "blocked_reflectance", _none),)),
            ("nu-only blocked map vs decompose_log: layer output='nu' forward",
             forward(il.IlluminationInvariant(output="nu"), x), ((decompose, "blocked_reflectance", _none),)),
        ],
        "lambda": [
            ("_BlockedLambdaSolve vs solve_tridiagonal: layer learnable=['cutoff'] fwd+bwd",
             forward_backward(learn, x, list(learn.parameters())),
             ((tridiagonal, "solve_blocked", lambda f, lam, dim: None if isinstance(lam, torch.Tensor)
               else blocked.solve_blocked(f, lam, dim)),)),
        ],
        "sweep": [
            ("cached sweep (_sweep.py) vs solve_tridiagonal: WienerReflectance fwd+bwd, 479x641",
             forward_backward(lambda t: il.WienerReflectance(lam=0.002)(t), odd), reference_solve),
        ],
        "front": [
            ("fused front end (_image_logs.py) vs to_grey + log_image + shadow-free: layer default fwd+bwd",
             forward_backward(il.IlluminationInvariant(), x), ((layer_module, "image_logs", _front_end_reference),)),
            ("fused front end vs its references: layer default forward",
             forward(il.IlluminationInvariant(), x), ((layer_module, "image_logs", _front_end_reference),)),
        ],
        "mix": [
            ("channel_mix GEMM vs broadcast sum: log_image forward",
             forward(lambda t: il.log_image(t), x), ((_color, "channel_mix", _broadcast_mix),)),
        ],
    }


def measure(fn, changes, repeats, clock=time.perf_counter):
    def timed(reference):
        with patched(*changes) if reference else contextlib.nullcontext():
            t0 = clock()
            fn()
            return clock() - t0

    timed(False), timed(True)
    fast, ref, saved = [], [], []
    for i in range(repeats):
        pair = (timed(True), timed(False)) if i % 2 else tuple(reversed((timed(False), timed(True))))
        ref.append(pair[0]), fast.append(pair[1]), saved.append((pair[0] - pair[1]) / pair[0])
    return min(ref), min(fast), sorted(saved)[len(saved) // 2]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--only", nargs="+", choices=("blocked", "nu", "lambda", "sweep", "front", "mix"))
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="cpu: the calling thread's CPU time (with --threads 1, the work done)")
    args = p.parse_args(argv)
    clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    torch.set_num_threads(args.threads)
    il.set_checks(False)
    print(f"# torch {torch.__version__}, {args.threads} threads, {args.clock} clock, {args.repeats} paired calls per case\n")
    print("| fast path: workload | reference ms (fastest) | fast ms (fastest) | saved (median of pairs) |")
    print("|---|---:|---:|---:|")
    for key, rows in cases().items():
        if args.only and key not in args.only:
            continue
        for label, fn, changes in rows:
            ref, fast, saved = measure(fn, changes, args.repeats, clock)
            print(f"| {label} | {ref * 1e3:.1f} | {fast * 1e3:.1f} | {saved:.0%} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
