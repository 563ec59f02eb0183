"""The fast paths of the chromaticity and fusion stages against their references, in one process.

Each row times a public function (or its part) with the fast path and with the reference it replaces, on the
same input, interleaved, and reports the minimum over ``--repeats`` rounds and the gain
``1 - fast / reference`` of the function's time. The references are written here as the equations read (the
tests check that each fast path equals them: ``tests/test_fusion.py``, ``tests/test_chromaticity.py``,
``tests/test_shadow_edges.py``). Issue #17 keeps a fast path only where it buys >= 15 %.

Usage (the numbers in docs/performance.md, "Fusion and chromaticity"):

    OMP_NUM_THREADS=2 python benchmarks/fusion_paths.py --repeats 25
    OMP_NUM_THREADS=1 python benchmarks/fusion_paths.py --repeats 15 --clock cpu

``--clock cpu`` times the calling thread's CPU time (``time.thread_time``, one thread): on a loaded shared
machine it counts the work done, not the time spent waiting for a core.
"""

from __future__ import annotations

import argparse
import importlib
import math
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F
from illuminv_torch._image_logs import image_logs

from illuminv_torch._checks import checks_disabled
from illuminv_torch._color import channel_mix, to_grey
from illuminv_torch.chromaticity import log_chromaticity, projection_weights, shadow_free
from illuminv_torch.fusion import fuse, gaussian_blur, shadow_edge_weight, standardize
from illuminv_torch.fusion._resample import BilinearUp, grey_area_down, small_size
from illuminv_torch.wiener import log_image

mask_mod = importlib.import_module("illuminv_torch.fusion.mask")
edges_mod = importlib.import_module("illuminv_torch.fusion.shadow_edges")


def _interleaved(
    pairs: dict[str, Callable[[], object]], repeats: int, clock: Callable[[], float]
) -> dict[str, float]:
    best = {k: math.inf for k in pairs}
    for i in range(repeats):
        for name, fn in list(pairs.items())[:: 1 if i % 2 else -1]:  # alternate which side goes first
            t0 = clock()
            fn()
            best[name] = min(best[name], clock() - t0)
    return best


def _grad(fn: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, g: torch.Tensor) -> Callable[[], object]:
    def run() -> object:
        xg = x.detach().requires_grad_()
        return torch.autograd.grad((fn(xg) * g).sum(), xg)

    return run


def _no_grad(fn: Callable[[], object]) -> Callable[[], object]:
    def run() -> object:
        with torch.no_grad():
            return fn()

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--size", type=int, nargs=2, default=(480, 640))
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    args = parser.parse_args()
    clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    torch.manual_seed(0)
    b, (h, w) = args.batch, args.size
    x = torch.rand(b, 3, h, w) * 0.9 + 0.05
    g1 = torch.randn(b, 1, h, w)
    nu, sf, m = torch.randn(b, 1, h, w), torch.randn(b, 1, h, w) + 3.0, torch.rand(b, 1, h, w)
    angle = torch.full((b,), 120.0)
    sigma_px = 0.1 * min(h, w)
    s = mask_mod.downsample_factor(sigma_px)

    def mask_with(area: bool, gemm_up: bool) -> Callable[[torch.Tensor], torch.Tensor]:
        def run(t: torch.Tensor) -> torch.Tensor:
            small = grey_area_down(t, s) if area else F.interpolate(to_grey(t), small_size(h, w, s), mode="area")
            small = mask_mod._blur_small(small, sigma_px, s).clamp(0.0, 1.0)
            if gemm_up:
                return BilinearUp.apply(small, (h, w), True)
            return F.interpolate(small, size=(h, w), mode="bilinear", align_corners=False).clamp(0.0, 1.0)

        return run

    def eq14(a: torch.Tensor, c: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return standardize(a) * (1 - mask) + standardize(c) * mask

    def standardize_reference(t: torch.Tensor) -> torch.Tensor:
        centred = t - t.mean(dim=(-3, -2, -1), keepdim=True)
        return centred / torch.sqrt(centred.square().mean(dim=(-3, -2, -1), keepdim=True) + 1e-4)

    def shadow_free_reference(t: torch.Tensor) -> torch.Tensor:
        theta = torch.deg2rad(angle)
        return channel_mix(log_chromaticity(t), torch.stack([theta.cos(), theta.sin()], -1))

    def logs_separate(t: torch.Tensor) -> torch.Tensor:
        return to_grey(t) + log_image(t) + shadow_free(t, angle)

    def logs_fused(t: torch.Tensor) -> torch.Tensor:
        grey, f, i_prime = image_logs(t, projection_weights(angle), 1 / 255, 1e-3)
        return grey + f + i_prime

    maps = torch.randn(b, 3, h, w)
    sigma_edges = max(0.01 * min(h, w), 0.5)
    radius = max(1, math.ceil(4.0 * sigma_edges / 3.0))
    weight_map = torch.rand(b, 1, h, w)
    rows = {
        "brightness_mask fwd: RGB area GEMV before grey": (
            _no_grad(lambda: mask_with(False, True)(x)), _no_grad(lambda: mask_with(True, True)(x))),
        "brightness_mask fwd+bwd: RGB area GEMV before grey": (
            _grad(mask_with(False, True), x, g1), _grad(mask_with(True, True), x, g1)),
        "brightness_mask fwd: upsampling as GEMMs": (
            _no_grad(lambda: mask_with(True, False)(x)), _no_grad(lambda: mask_with(True, True)(x))),
        "brightness_mask fwd+bwd: upsampling as GEMMs": (
            _grad(mask_with(True, False), x, g1), _grad(mask_with(True, True), x, g1)),
        "standardize fwd: norm + in-place scaling": (
            _no_grad(lambda: standardize_reference(nu)), _no_grad(lambda: standardize(nu))),
        "fuse fwd: eq. 14 as one lerp": (
            _no_grad(lambda: eq14(nu, sf, m)), _no_grad(lambda: fuse(nu, sf, m))),
        "shadow_free fwd: projection weights on log rho": (
            _no_grad(lambda: shadow_free_reference(x)), _no_grad(lambda: shadow_free(x, angle))),
        "shadow_free fwd+bwd: projection weights on log rho": (
            _grad(shadow_free_reference, x, g1), _grad(lambda t: shadow_free(t, angle), x, g1)),
        "grey + f + I' fwd+bwd: image_logs (one backward)": (
            _grad(logs_separate, x, g1), _grad(logs_fused, x, g1)),
        "shadow_edge_weight fwd: GEMM blur of the 3 maps": (
            _no_grad(lambda: gaussian_blur(maps.reshape(-1, 1, h, w), sigma_edges)),
            _no_grad(lambda: mask_mod.gaussian_blur_gemm(maps, sigma_edges))),
        "shadow_edge_weight fwd: dilation by shifted maxima": (
            _no_grad(lambda: F.max_pool2d(weight_map, 2 * radius + 1, 1, radius)),
            _no_grad(lambda: edges_mod._dilate(weight_map, radius))),
    }  # fmt: skip
    scale = _interleaved({"f": _no_grad(lambda: shadow_edge_weight(nu, sf, m))}, 3, clock)["f"]
    print(
        f"threads {torch.get_num_threads()}, {args.clock} clock, ({b}, 3, {h}, {w}) float32, {args.repeats} rounds"
    )
    print(f"shadow_edge_weight alone, for scale: {scale * 1e3:.0f} ms")
    print("| path | reference ms | fast ms | gain |")
    print("|---|---:|---:|---:|")
    for name, (ref, fast) in rows.items():
        with checks_disabled():  # the value checks of the public functions are not what is timed
            ref(), fast()  # warm-up (caches, allocator)
            t = _interleaved({"ref": ref, "fast": fast}, args.repeats, clock)
        gain = (1 - t["fast"] / t["ref"]) * 100
        print(f"| {name} | {t['ref'] * 1e3:.1f} | {t['fast'] * 1e3:.1f} | {gain:.0f} % |")


if __name__ == "__main__":
    main()
