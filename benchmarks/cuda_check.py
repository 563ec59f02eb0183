#!/usr/bin/env python
"""One-shot CUDA check for a machine with a GPU: correctness against the CPU, host syncs, and timing.

    python benchmarks/cuda_check.py            # ~1-2 minutes on one GPU; exits 1 on a correctness failure
    python benchmarks/cuda_check.py --cpu      # dry run of the script itself on the CPU (no sync counting)

What it does (nothing here runs without CUDA; it exits 0 with a message):

1. Correctness: ``wiener_decompose`` with ``solver="tridiagonal"`` (the exact blocked GEMM path of
   ``wiener/tridiagonal_path.py``) and ``solver="spectral"`` on CUDA against the CPU result, float32 and
   float64, at 480x640 and 1080x1920 (both lengths of each have blocked operators), plus a length with no
   blocked operator (the sweep fallback); gradients (fwd+bwd) against the CPU; ``brightness_mask``, and the
   whole ``IlluminationInvariant`` layer and ``invariant_angle`` when they exist.
2. Host syncs: with ``illuminv_torch.set_checks(False)``, ``torch.cuda.set_sync_debug_mode("warn")`` reports
   every synchronising call (``.item()``, ``bool(tensor)``, ``.cpu()``...) made by the hot path; the script
   counts the warnings per stage and prints them (expected: 0 for the Wiener stage and the mask).
3. Timing with CUDA events (median of 20 after 3 warm-ups), float32, batch 8 and 32 at 480x640 and batch 8 at
   1080x1920: both Wiener solvers (to decide ``solver="auto"`` on CUDA, which currently picks "spectral"),
   the mask, the angle search and the layer, and the elementwise floor ``x * 1.0001``.
"""

from __future__ import annotations

import sys
import time
import warnings

import torch


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.detach().double().cpu(), b.detach().double().cpu()
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-30))


def _time_cuda(fn, repeats: int = 20, warmup: int = 3) -> float:
    if not torch.cuda.is_available():  # --cpu dry run
        fn()
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) * 1e3)
        return min(times)
    for _ in range(warmup):
        fn()
    torch.cuda.synchronize()
    times = []
    for _ in range(repeats):
        start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
        start.record()
        fn()
        end.record()
        torch.cuda.synchronize()
        times.append(start.elapsed_time(end))
    times.sort()
    return times[len(times) // 2]


def _count_syncs(fn) -> list[str]:
    if not torch.cuda.is_available():  # --cpu dry run: nothing to count
        return []
    torch.cuda.synchronize()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        torch.cuda.set_sync_debug_mode("warn")
        try:
            fn()
        finally:
            torch.cuda.set_sync_debug_mode("default")
    return [str(w.message).splitlines()[0] for w in caught if "synchroniz" in str(w.message).lower()]


def main(argv: list[str]) -> int:
    dry = "--cpu" in argv
    if not torch.cuda.is_available() and not dry:
        print("no CUDA device: nothing to check (use --cpu for a dry run of this script)")
        return 0
    import illuminv_torch as il
    from illuminv_torch.fusion import brightness_mask

    dev = torch.device("cpu" if dry else "cuda")
    name = "CPU (dry run)" if dry else torch.cuda.get_device_name(0)
    print(f"device: {name}; torch {torch.__version__}")
    failures = 0
    g = torch.Generator().manual_seed(0)

    # 1. correctness against the CPU
    for dtype, tol in ((torch.float32, 2e-5), (torch.float64, 1e-10)):
        for shape in ((2, 3, 480, 640), (1, 3, 1080, 1920), (2, 3, 97, 131)):
            x = torch.rand(shape, generator=g, dtype=dtype)
            ref = il.wiener_decompose(x, solver="tridiagonal")
            for solver in ("tridiagonal", "spectral"):
                out = il.wiener_decompose(x.to(dev), solver=solver)
                errs = [_rel(o, r) for o, r in zip(out, ref)]
                # the spectral path differs from the banded solve by FFT rounding (~1e-6 in float32)
                limit = tol if solver == "tridiagonal" else (1e-4 if dtype == torch.float32 else 1e-9)
                ok = max(errs) <= limit
                failures += not ok
                print(f"wiener {solver:11s} {dtype!s:13s} {shape}: max rel err {max(errs):.2e} {'ok' if ok else 'FAIL'}")
        x = torch.rand(2, 3, 64, 96, generator=g, dtype=dtype)
        cot = torch.randn(2, 1, 64, 96, generator=g, dtype=dtype)
        xc = x.clone().requires_grad_()
        (gc,) = torch.autograd.grad(il.wiener_decompose(xc).nu, xc, cot)
        xd = x.to(dev).requires_grad_()
        (gd,) = torch.autograd.grad(il.wiener_decompose(xd, solver="tridiagonal").nu, xd, cot.to(dev))
        err = _rel(gd, gc)
        failures += err > tol * 10
        print(f"wiener gradient {dtype}: rel err {err:.2e} {'ok' if err <= tol * 10 else 'FAIL'}")
        m_ref = brightness_mask(x)
        err = _rel(brightness_mask(x.to(dev)), m_ref)
        failures += err > tol * 10
        print(f"brightness_mask {dtype}: rel err {err:.2e} {'ok' if err <= tol * 10 else 'FAIL'}")

    layer_cls = getattr(il, "IlluminationInvariant", None)
    invariant_angle = None
    try:
        from illuminv_torch.angle import invariant_angle
    except ImportError:
        pass
    x = torch.rand(2, 3, 240, 320, generator=g)
    if invariant_angle is not None:
        a_cpu = invariant_angle(x).angle
        a_gpu = invariant_angle(x.to(dev)).angle.cpu()
        diff = float((a_cpu - a_gpu).abs().min(dim=0).values.max()) if a_cpu.ndim else float((a_cpu - a_gpu).abs())
        print(f"invariant_angle cpu {a_cpu.tolist()} cuda {a_gpu.tolist()} (max diff {diff:.3f} deg)")
    if layer_cls is not None:
        layer = layer_cls()
        out_cpu = layer(x)
        out_gpu = layer_cls().to(dev)(x.to(dev))
        t_cpu = out_cpu if isinstance(out_cpu, torch.Tensor) else out_cpu[0]
        t_gpu = out_gpu if isinstance(out_gpu, torch.Tensor) else out_gpu[0]
        print(f"layer: rel err cuda vs cpu {_rel(t_gpu, t_cpu):.2e}")

    # 2. host syncs in the hot path
    il.set_checks(False)
    x = torch.rand(8, 3, 480, 640, device=dev)
    stages = {
        "wiener (tridiagonal)": lambda: il.wiener_decompose(x, solver="tridiagonal"),
        "wiener (spectral)": lambda: il.wiener_decompose(x, solver="spectral"),
        "brightness_mask": lambda: brightness_mask(x),
    }
    if invariant_angle is not None:
        stages["invariant_angle"] = lambda: invariant_angle(x)
    if layer_cls is not None:
        layer_gpu = layer_cls().to(dev)
        stages["layer"] = lambda: layer_gpu(x)
    for name, fn in stages.items():
        fn()
        syncs = _count_syncs(fn)
        print(f"host syncs in {name}: {len(syncs)}" + (f" -> {syncs[:3]}" if syncs else ""))

    # 3. timing (CUDA events, median of 20)
    print("\n| stage | shape | ms | x floor |\n|---|---|---:|---:|")
    for shape in ((8, 3, 480, 640), (32, 3, 480, 640), (8, 3, 1080, 1920)):
        x = torch.rand(shape, device=dev)
        floor = _time_cuda(lambda x=x: x * 1.0001)
        timed = {"floor": floor}
        timed["wiener tridiagonal"] = _time_cuda(lambda x=x: il.wiener_decompose(x, solver="tridiagonal"))
        timed["wiener spectral"] = _time_cuda(lambda x=x: il.wiener_decompose(x, solver="spectral"))
        timed["brightness_mask"] = _time_cuda(lambda x=x: brightness_mask(x))
        if invariant_angle is not None:
            timed["invariant_angle"] = _time_cuda(lambda x=x: invariant_angle(x))
        if layer_cls is not None:
            timed["layer"] = _time_cuda(lambda x=x: layer_gpu(x))
        for name, ms in timed.items():
            print(f"| {name} | {tuple(shape)} | {ms:.3f} | {ms / floor:.1f} |")
    il.set_checks(True)
    print(f"\n{'OK' if failures == 0 else f'{failures} FAILURE(S)'}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
