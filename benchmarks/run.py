#!/usr/bin/env python
"""Benchmark suite for illuminv_torch (never part of the test suite, never gating CI).

One command::

    python benchmarks/run.py --quick      # the acceptance configuration (+ the scaling points it needs), ~5 min
    python benchmarks/run.py              # the full grid: 3 sizes x 3 batches x 1-2 threads x float32/64, < 15 min

Times forward (under ``torch.no_grad``, i.e. inference) and forward + backward (a fixed random cotangent
back-propagated with ``torch.autograd.grad`` to the input and the stage's other leaves) of every stage in
:mod:`stages` (Wiener solve, chromaticity, angle search, tracking, fusion, the whole layer, its 8-bit output),
of OpenCV CLAHE on the 8-bit grey of each image (what users run instead of the layer) and of the elementwise
floor ``x * 1.0001`` on the same input; a NumPy/SciPy/OpenCV implementation of the same method
(:mod:`baseline_numpy`, one image at a time) is timed on the first image of each size/dtype. The inputs are real
frames (Gardens Point ``day_right``, resized: :func:`make_input`). Every figure is reported as a ratio to the
floor (same configuration) and as a speed-up over the NumPy baseline per image; the speed table's goals are
ratios to CLAHE per image in the same configuration and rounds (:data:`CLAHE_GOALS`), and a cold start: a fresh
process's import + construction + first call, with an empty and with a warm numba cache (:func:`cold_start`).

Timing: one warm-up call, then repeated calls until ``--repeats`` runs and ``--min-time`` seconds are done (or
``--max-time`` seconds have passed); the **minimum** is reported (the machine is shared; min-of-N is the
least noisy statistic of a CPU-bound kernel), the median is in the JSON. The whole plan, baseline included,
runs ``--rounds`` times in alternation (3 with ``--quick``) and each entry keeps its minimum over the rounds:
on a shared virtual machine whose speed changes by 2-3x for tens of seconds at a time, a ratio then compares
times taken in the same periods rather than a quiet one against a busy one.

Peak memory: ``tracemalloc`` does not see torch's allocations, and the process-lifetime ``ru_maxrss`` cannot be
reset, so memory is measured in a separate worker process started with ``MALLOC_MMAP_THRESHOLD_=65536`` (every
allocation of 64 KiB or more, i.e. every tensor that matters, is its own ``mmap`` and is returned to the OS on
free, so RSS follows the live tensor bytes) and, per measurement, after a warm-up call, ``malloc_trim(0)`` and
writing ``5`` to ``/proc/self/clear_refs`` (which resets the peak RSS ``VmHWM`` to the current RSS): the peak
extra memory is ``VmHWM`` after the call minus ``VmRSS`` before it, with the input already allocated, so the
outputs count as extra. It is reported in MB and as a multiple of the input tensor's bytes.

``--quick`` also times ``torch.compile(IlluminationInvariant())`` (default settings) on the acceptance
configuration: its compilation (the first call's wall time) is printed apart from its steady-state forward, which
is printed beside the eager layer's from the same rounds (``--no-compile`` leaves it out).

Results: a markdown report on stdout and a JSON file in ``benchmarks/results/`` (git-ignored).
"""

from __future__ import annotations

import argparse
import ctypes
import datetime as _dt
import functools
import gc
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import baseline_numpy
import stages as stage_defs

SIZES = [(240, 320), (480, 640), (1080, 1920)]
BATCHES = [1, 8, 32]
THREADS = [1, 2]
DTYPES = {"float32": torch.float32, "float64": torch.float64}
ACCEPT = {"h": 480, "w": 640, "b": 8, "threads": 2, "dtype": "float32"}
#: the real frames the timed inputs are made of: the Gardens Point ``day_right`` traverse at full size (960 x 540)
#: in the shared data folder beside the checkout, else the package's sample of it (320 x 180)
FRAME_DIRS = (
    REPO.parent / "shared" / "data" / "gardens_point" / "PR_bench" / "GardensPointWalking" / "day_right",
    REPO / "illuminv_torch" / "sample_data" / "gardens_point" / "day_right",
)
#: the speed table's goals against OpenCV CLAHE (stage ``clahe`` of the same configuration, same rounds):
#: (case, stage, (h, w, batch), the stage's largest time per image over CLAHE's per image)
CLAHE_GOALS = (
    ("default layer, batch 8, 480×640", "layer", (480, 640, 8), 1.5),
    ("default layer, batch 1, 480×640", "layer", (480, 640, 1), 2.5),
    ("tracked layer (`tracking=\"streams\"`, a tracked frame), batch 1, 480×640", "layer_tracking", (480, 640, 1),
     1.5),
    ("default layer, batch 32, 224×224", "layer", (224, 224, 32), 1.5),
    ("`il.to_uint8(layer output)`, batch 1, 480×640", "to_uint8", (480, 640, 1), 0.5),
)
#: the cold-start goal: a fresh process's import + construction + first call (480 x 640, batch 1), in seconds;
#: measured this many times (each an empty-cache process, then a warm-cache one), spread over the rounds
COLD_START_GOAL_S = 0.5
COLD_START_PAIRS = 3


# --------------------------------------------------------------------------------------------- helpers
def _compiled_on() -> bool:
    """Whether the layer runs the compiled kernels in this process (``illuminv_torch.compiled``)."""
    from illuminv_torch import compiled

    return compiled.available()


def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import scipy

    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        numba_version = "not installed"
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "opencv": cv2.__version__,
        "numba": numba_version,
        "compiled": _compiled_on(),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "unset"),
        "platform": platform.platform(),
        "torch_parallel": torch.__config__.parallel_info().splitlines()[:4],
        "date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "load_avg_1min_start": os.getloadavg()[0],
    }


@functools.cache
def _frame(path: str) -> np.ndarray:
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"cannot read the benchmark frame {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def frame_dir() -> Path:
    """The folder of the frames :func:`make_input` resizes (the first of :data:`FRAME_DIRS` that exists)."""
    return next(d for d in FRAME_DIRS if (d / "Image100.jpg").is_file())


def make_input(b: int, h: int, w: int, dtype: torch.dtype) -> torch.Tensor:
    """A batch of real frames: Gardens Point ``day_right`` frames ``Image100``, ``Image101``, ... (one per batch
    element, cycling after 100), each resized to ``(h, w)`` with OpenCV (``INTER_AREA`` when shrinking,
    ``INTER_LINEAR`` when enlarging), as RGB in [0, 1]."""
    folder = frame_dir()
    images = []
    for i in range(b):
        rgb = _frame(str(folder / f"Image{100 + i % 100:03d}.jpg"))
        shrink = h * w <= rgb.shape[0] * rgb.shape[1]
        images.append(cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR))
    x = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).to(dtype) / 255.0
    return x.contiguous()


def time_call(fn, repeats: int, min_time: float, max_time: float, warmup: bool = True) -> list[float]:
    """Wall-clock seconds of repeated calls (after one warm-up call).

    A call whose warm-up alone takes more than ``2 * max_time`` is timed once more and not repeated (the full
    grid's largest configurations); everything else runs ``repeats`` times and at least ``min_time`` seconds.
    """
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    if first > 2 * max_time:
        if not warmup:  # nothing to warm up (the NumPy baseline): the first call is the measurement
            return [first]
        t0 = time.perf_counter()
        fn()
        return [time.perf_counter() - t0]
    times: list[float] = []
    start = time.perf_counter()
    while True:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        spent = time.perf_counter() - start
        if (len(times) >= repeats and spent >= min_time) or spent >= max_time:
            return times


def summary(times: list[float]) -> dict:
    return {"min_ms": min(times) * 1e3, "median_ms": statistics.median(times) * 1e3, "n": len(times)}


def fwd_callable(maker, x):
    fn = maker(x)

    def run():
        with torch.no_grad():
            return fn()

    return run


class NotDifferentiable(Exception):
    """A stage whose output does not depend differentiably on the input (tracking: an angle); no fwd+bwd time."""


def fb_callable(maker, x):
    """forward + backward of a fixed cotangent to the input (and the stage's extra leaves), no accumulation."""
    xg = x.detach().clone().requires_grad_(True)
    fn = maker(xg)
    leaves = [xg] + list(getattr(fn, "leaves", []))
    out = fn()
    if not out.requires_grad:
        raise NotDifferentiable("output does not depend differentiably on the input")
    cot = torch.randn(out.shape, generator=torch.Generator().manual_seed(2), dtype=out.dtype).to(out.device)

    def run():
        out = fn()
        return torch.autograd.grad(out, leaves, cot, allow_unused=True)

    return run


# --------------------------------------------------------------------------------------------- memory
_LIBC = None


def _libc():
    global _LIBC
    if _LIBC is None:
        _LIBC = ctypes.CDLL("libc.so.6")
    return _LIBC


def _status_kb(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise KeyError(field)


def peak_extra_bytes(fn) -> int:
    gc.collect()
    _libc().malloc_trim(0)
    Path("/proc/self/clear_refs").write_text("5")  # reset VmHWM to the current RSS
    base = _status_kb("VmRSS")
    out = fn()
    peak = _status_kb("VmHWM")
    del out
    return (peak - base) * 1024


def memory_worker(spec: dict) -> dict:
    """Runs in a child process with MALLOC_MMAP_THRESHOLD_ set; returns {key: {stage: {fwd, fb}}}."""
    import illuminv_torch as il

    il.set_checks(spec["checks"])
    torch.set_num_threads(spec["threads"])
    results: dict = {}
    for cfg in spec["configs"]:
        x = make_input(cfg["b"], cfg["h"], cfg["w"], DTYPES[cfg["dtype"]])
        res = results.setdefault(cfg["key"], {})
        for name in cfg["stages"]:
            if name in stage_defs.FORWARD_ONLY:  # the compiled layer: its memory is not what is measured here
                continue
            maker = stage_defs.STAGES[name][0]
            entry = res.setdefault(name, {})
            try:
                run = fwd_callable(maker, x)
                run()  # warm-up: caches, lazy imports
                entry["fwd"] = peak_extra_bytes(run)
            except Exception as err:  # noqa: BLE001 - report, keep going
                entry["fwd_error"] = f"{type(err).__name__}: {err}"
            if cfg.get("fb") and name not in stage_defs.FORWARD_ONLY:
                try:
                    run = fb_callable(maker, x)
                    run()
                    entry["fb"] = peak_extra_bytes(run)
                except Exception as err:  # noqa: BLE001
                    entry["fb_error"] = f"{type(err).__name__}: {err}"
            gc.collect()
        del x
    return results


def measure_memory(configs: list[dict], checks: bool, threads: int) -> dict:
    env = dict(os.environ, MALLOC_MMAP_THRESHOLD_="65536")
    spec = json.dumps({"configs": configs, "checks": checks, "threads": threads})
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--memory-worker", spec],
        env=env, capture_output=True, text=True, check=False,
    )
    if proc.returncode != 0:
        print(f"[memory worker failed: {proc.stderr.strip().splitlines()[-1:]}]", file=sys.stderr)
        return {}
    return json.loads(proc.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------------------------- baseline
def baseline_times(x0: np.ndarray, budget: dict) -> dict:
    """Per-image seconds of the NumPy baseline's stages on one (3, H, W) image."""
    bl = baseline_numpy
    out = {}
    nu = bl.wiener(x0)["nu"]
    heavy = dict(budget, repeats=max(1, budget["repeats"] // 3), warmup=False)
    out["wiener"] = summary(time_call(lambda: bl.wiener(x0), **budget))
    out["chromaticity"] = summary(time_call(lambda: bl.chromaticity(x0), **budget))
    i_prime, _ = bl.invariant(x0)
    out["angle"] = summary(time_call(lambda: bl.invariant(x0), **heavy))
    out["fusion"] = summary(time_call(lambda: bl.fusion(x0, nu, i_prime), **heavy))
    # the whole pipeline is exactly these three calls in sequence (baseline_numpy.pipeline): their sum
    out["layer"] = {k: out["wiener"][k] + out["angle"][k] + out["fusion"][k] for k in ("min_ms", "median_ms")}
    out["layer"]["n"] = 0
    return out


def check_baseline(x: torch.Tensor) -> dict:
    """The baseline computes the same nu (and angle) as the library, on the first image."""
    import illuminv_torch as il

    x0 = x[0].numpy()
    ref = baseline_numpy.wiener(x0.astype(np.float64))
    lib = il.wiener_decompose(x[:1].double())
    lib_same_dtype = il.wiener_decompose(x[:1]).nu[0, 0].numpy()
    out = {
        "nu_max_abs_diff_float64": float(np.abs(lib.nu[0, 0].numpy() - ref["nu"]).max()),
        "nu_max_abs_diff_" + str(x.dtype).replace("torch.", ""): float(
            np.abs(lib_same_dtype - baseline_numpy.wiener(x0)["nu"]).max()
        ),
        "nu_max_abs": float(np.abs(ref["nu"]).max()),
    }
    _, theta = baseline_numpy.invariant(x0.astype(np.float64))
    out["angle_baseline_deg"] = theta
    out["angle_library_deg"] = float(il.invariant_angle(x[:1].double()).angle[0])
    return out


# --------------------------------------------------------------------------------------------- cold start
#: a fresh process's first layer call: the clock starts after ``import torch`` (and after loading the input);
#: argv: input tensor path, the folder holding the ``illuminv_torch`` the parent imports, thread count
COLD_START_CHILD = """
import json, sys, time
import torch
torch.set_num_threads(int(sys.argv[3]))
x = torch.load(sys.argv[1])
sys.path.insert(0, sys.argv[2])
t0 = time.perf_counter()
import illuminv_torch as il
t1 = time.perf_counter()
layer = il.IlluminationInvariant()
with torch.no_grad():
    layer(x)
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "total_s": t2 - t0, "numba_imported": "numba" in sys.modules}))
"""


def cold_start(pairs: int, threads: int) -> dict:
    """``pairs`` times: a fresh process's import + construction + first call of the default layer (480 x 640,
    batch 1, library defaults) with an empty numba cache (a new ``NUMBA_CACHE_DIR``), then a second process
    with that cache as the first left it (on-disk caches warm). Returns ``{"empty": [...], "warm": [...]}``."""
    import illuminv_torch as il

    root = str(Path(il.__file__).resolve().parents[1])
    out: dict = {"empty": [], "warm": []}
    with tempfile.TemporaryDirectory(prefix="illuminv-cold-") as tmp:
        frame = Path(tmp) / "frame.pt"
        torch.save(make_input(1, ACCEPT["h"], ACCEPT["w"], torch.float32), frame)
        for i in range(pairs):
            cache = Path(tmp) / f"numba-cache-{i}"
            cache.mkdir()
            env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
            for label in ("empty", "warm"):
                proc = subprocess.run([sys.executable, "-c", COLD_START_CHILD, str(frame), root, str(threads)],
                                      env=env, capture_output=True, text=True, check=False)
                if proc.returncode != 0:
                    print(f"[cold-start process failed: {proc.stderr.strip().splitlines()[-1:]}]", file=sys.stderr)
                    continue
                out[label].append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return out


def cold_summary(runs: list[dict]) -> dict:
    """Minimum and median of the cold-start runs' total and import seconds."""
    if not runs:
        return {}
    total = [r["total_s"] for r in runs]
    return {"min_s": min(total), "median_s": statistics.median(total), "n": len(total),
            "import_min_s": min(r["import_s"] for r in runs), "numba_imported": any(r["numba_imported"] for r in runs)}


# --------------------------------------------------------------------------------------------- driver
def config_key(c: dict) -> str:
    return f"{c['h']}x{c['w']}-b{c['b']}-t{c['threads']}-{c['dtype']}"


def plan(args) -> list[dict]:
    compiled = (args.quick and not args.no_compile) or args.compile  # --quick: the acceptance configuration only
    all_stages = [s for s in stage_defs.STAGES if s != "layer_compiled" or compiled]
    if args.stages:  # the floor and OpenCV CLAHE, the references, are always timed
        all_stages = [s for s in all_stages if s in args.stages.split(",") or s in ("floor", "clahe")]
    configs = []
    if args.quick:
        a = dict(ACCEPT)
        configs.append(dict(a, stages=all_stages, fb=True, memory=True, role="acceptance"))
        scal = [s for s in ("floor", "wiener", "layer") if s in all_stages]
        for h, w in SIZES:
            if (h, w) != (a["h"], a["w"]):
                configs.append(dict(a, h=h, w=w, stages=scal, fb=False, memory=False, role="scaling"))
        for b in BATCHES:
            if b != a["b"]:  # batch 1, a robot's single frame: the tracked layer, the 8-bit output, CLAHE
                extra = [s for s in ("layer_tracking", "to_uint8", "clahe") if s in all_stages and b == 1]
                configs.append(dict(a, b=b, stages=scal + extra, fb=False, memory=False, role="scaling"))
        small = [s for s in ("floor", "layer", "clahe") if s in all_stages]
        configs.append(dict(a, b=32, h=224, w=224, stages=small, fb=False, memory=False, role="small images"))
    else:
        for dname in DTYPES:
            for h, w in SIZES:
                for b in BATCHES:
                    for t in THREADS:
                        # peak memory does not depend on the thread count: measured once, at 2 threads, float32
                        c = {"h": h, "w": w, "b": b, "threads": t, "dtype": dname, "stages": all_stages,
                             "fb": True, "memory": t == 2 and dname == "float32", "role": "grid"}
                        configs.append(c)
    for c in configs:
        c["key"] = config_key(c)
        bytes_ = c["b"] * 3 * c["h"] * c["w"] * DTYPES[c["dtype"]].itemsize
        c["input_bytes"] = bytes_
        c["skip"] = bytes_ > args.max_input_mb * 2**20
    return configs


def run_timing(configs: list[dict], args) -> dict:
    import illuminv_torch as il

    il.set_checks(args.checks == "on")
    budget = {"repeats": args.repeats, "min_time": args.min_time, "max_time": args.max_time}
    results: dict = {}
    inputs: dict = {}
    for c in configs:
        if c["skip"]:
            results[c["key"]] = {"skipped": f"input {c['input_bytes'] / 2**20:.0f} MB > --max-input-mb"}
            continue
        ikey = (c["b"], c["h"], c["w"], c["dtype"])
        if ikey not in inputs:
            inputs.clear()
            gc.collect()
            inputs[ikey] = make_input(c["b"], c["h"], c["w"], DTYPES[c["dtype"]])
        x = inputs[ikey]
        torch.set_num_threads(c["threads"])
        cv2.setNumThreads(c["threads"])  # OpenCV CLAHE on as many threads as the layer
        res = results.setdefault(c["key"], {})
        t_cfg = time.perf_counter()
        for name in c["stages"]:
            maker = stage_defs.STAGES[name][0]
            entry = res.setdefault(name, {})
            try:
                entry["fwd"] = summary(time_call(fwd_callable(maker, x), **budget))
            except NotDifferentiable as err:
                entry["missing"] = str(err)
                continue
            except Exception as err:  # noqa: BLE001 - a broken stage must not stop the run
                entry["error"] = f"{type(err).__name__}: {err}"
                continue
            if c["fb"] and name != "floor" and name not in stage_defs.FORWARD_ONLY:
                try:
                    entry["fb"] = summary(time_call(fb_callable(maker, x), **budget))
                except NotDifferentiable as err:
                    entry["fb_missing"] = str(err)
                except Exception as err:  # noqa: BLE001
                    entry["fb_error"] = f"{type(err).__name__}: {err}"
        print(f"  [{c['key']}: {time.perf_counter() - t_cfg:.1f} s]", file=sys.stderr, flush=True)
    return results


def run_baselines(configs: list[dict], args) -> dict:
    budget = {"repeats": args.repeats, "min_time": args.min_time, "max_time": args.max_time}
    out = {}
    for c in configs:
        key = f"{c['h']}x{c['w']}-{c['dtype']}"
        if key in out or c["skip"]:
            continue
        x = make_input(1, c["h"], c["w"], DTYPES[c["dtype"]])
        t0 = time.perf_counter()
        out[key] = {"times": baseline_times(x[0].numpy(), budget)}
        if c["dtype"] == "float32" and (c["h"], c["w"]) == (ACCEPT["h"], ACCEPT["w"]):
            out[key]["check"] = check_baseline(x)
        print(f"  [baseline {key}: {time.perf_counter() - t0:.1f} s]", file=sys.stderr, flush=True)
    return out


def merge_rounds(into: dict, new: dict) -> dict:
    """Merge one round's nested results into ``into``: per timed entry the minimum of the minima, the median of
    the medians and the total count (everything else: the first round's value)."""
    for key, value in new.items():
        old = into.get(key)
        if old is None:
            into[key] = value
        elif isinstance(value, dict) and "min_ms" in value and "min_ms" in old:
            into[key] = {
                "min_ms": min(old["min_ms"], value["min_ms"]),
                "median_ms": statistics.median([old["median_ms"], value["median_ms"]]),
                "n": old["n"] + value["n"],
            }
        elif isinstance(value, dict) and isinstance(old, dict):
            merge_rounds(old, value)
    return into


# --------------------------------------------------------------------------------------------- report
def _fmt(v, spec=".2f", none="–"):
    return none if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def build_rows(configs, timing, memory, baselines) -> list[dict]:
    rows = []
    for c in configs:
        res = timing.get(c["key"], {})
        floor = res.get("floor", {}).get("fwd", {}).get("min_ms")
        bl = baselines.get(f"{c['h']}x{c['w']}-{c['dtype']}", {}).get("times", {})
        for name in c["stages"]:
            e = res.get(name, {})
            fwd = e.get("fwd", {}).get("min_ms")
            fb = e.get("fb", {}).get("min_ms")
            bl_name = stage_defs.STAGES[name][1]
            bl_ms = bl.get(bl_name, {}).get("min_ms") if bl_name else None
            mem = memory.get(c["key"], {}).get(name, {})
            rows.append({
                "stage": name, "key": c["key"], "h": c["h"], "w": c["w"], "b": c["b"],
                "threads": c["threads"], "dtype": c["dtype"], "role": c["role"],
                "fwd_ms": fwd, "fwd_ms_per_image": fwd / c["b"] if fwd else None,
                "x_floor": fwd / floor if fwd and floor else None,
                "speedup_vs_numpy": bl_ms / (fwd / c["b"]) if fwd and bl_ms else None,
                "numpy_ms_per_image": bl_ms,
                "fb_ms": fb, "fb_over_fwd": fb / fwd if fb and fwd else None,
                "peak_fwd_mb": mem["fwd"] / 2**20 if "fwd" in mem else None,
                "peak_fwd_x_input": mem["fwd"] / c["input_bytes"] if "fwd" in mem else None,
                "peak_fb_mb": mem["fb"] / 2**20 if "fb" in mem else None,
                "note": e.get("missing") or e.get("error") or res.get("skipped") or e.get("fb_error") or "",
            })
    return rows


def print_table(rows: list[dict]) -> None:
    print("| stage | H×W | B | thr | dtype | fwd ms | ms/img | ×floor | ×faster than NumPy | fwd+bwd ms | fb/fwd "
          "| peak fwd MB | peak/input | note |")
    print("|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['stage']} | {r['h']}×{r['w']} | {r['b']} | {r['threads']} | {r['dtype']} | "
              f"{_fmt(r['fwd_ms'])} | {_fmt(r['fwd_ms_per_image'])} | {_fmt(r['x_floor'], '.1f')} | "
              f"{_fmt(r['speedup_vs_numpy'], '.1f')} | {_fmt(r['fb_ms'])} | {_fmt(r['fb_over_fwd'])} | "
              f"{_fmt(r['peak_fwd_mb'], '.0f')} | {_fmt(r['peak_fwd_x_input'], '.2f')} | {r['note'][:60]} |")


def _fit_exponent(xs, ys) -> float | None:
    pts = [(math.log(a), math.log(b)) for a, b in zip(xs, ys) if a and b]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx if sxx else None


def scaling(rows: list[dict], dtype="float32", threads=2) -> dict:
    out = {}
    for stage in ("floor", "wiener", "layer"):
        by_size = {(r["h"], r["w"]): r["fwd_ms"] for r in rows
                   if r["stage"] == stage and r["b"] == 8 and r["dtype"] == dtype and r["threads"] == threads}
        by_batch = {r["b"]: r["fwd_ms"] for r in rows if r["stage"] == stage and (r["h"], r["w"]) == (480, 640)
                    and r["dtype"] == dtype and r["threads"] == threads}
        sizes = [s for s in SIZES if by_size.get(s)]
        batches = [b for b in BATCHES if by_batch.get(b)]
        out[stage] = {
            "by_size_ms": {f"{h}x{w}": by_size[(h, w)] for h, w in sizes},
            "by_batch_ms": {str(b): by_batch[b] for b in batches},
            "pixel_exponent": _fit_exponent([h * w for h, w in sizes], [by_size[s] for s in sizes]),
            "batch_exponent": _fit_exponent(batches, [by_batch[b] for b in batches]),
            "ratio_1080p_over_480p": (by_size.get((1080, 1920)) or math.nan) / (by_size.get((480, 640)) or math.nan),
            "ratio_b32_over_b8": (by_batch.get(32) or math.nan) / (by_batch.get(8) or math.nan),
        }
    return out


def print_scaling(sc: dict) -> None:
    print("\n### Scaling (2 threads, float32, forward; exponent = least-squares slope of log time)\n")
    print("| stage | 240×320 | 480×640 | 1080×1920 | ns/pixel (480×640) | ns/pixel (1080×1920) | pixel exponent "
          "| 1080p/480p (pixels ×6.75) | B=1 | B=8 | B=32 | batch exponent | B32/B8 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for stage, s in sc.items():
        bs, bb = s["by_size_ms"], s["by_batch_ms"]

        def ns_px(key, px, bs=bs):
            return bs[key] * 1e6 / (8 * px) if key in bs else None

        print(f"| {stage} | {_fmt(bs.get('240x320'))} | {_fmt(bs.get('480x640'))} | {_fmt(bs.get('1080x1920'))} | "
              f"{_fmt(ns_px('480x640', 480 * 640))} | {_fmt(ns_px('1080x1920', 1080 * 1920))} | "
              f"{_fmt(s['pixel_exponent'], '.3f')} | {_fmt(s['ratio_1080p_over_480p'])} | {_fmt(bb.get('1'))} | "
              f"{_fmt(bb.get('8'))} | {_fmt(bb.get('32'))} | {_fmt(s['batch_exponent'], '.3f')} | "
              f"{_fmt(s['ratio_b32_over_b8'])} |")


def _ratio(a, b):
    return a / b if a and b else None


def acceptance(rows: list[dict], sc: dict) -> list[dict]:
    a = {r["stage"]: r for r in rows if r["key"] == config_key(ACCEPT)}

    def get(stage, field):
        return a.get(stage, {}).get(field)

    checks = [
        ("Wiener (ν) ≥ 10× faster than SciPy solve_banded per image", get("wiener", "speedup_vs_numpy"), ">=", 10.0),
        ("Wiener within 10× of the elementwise floor", get("wiener", "x_floor"), "<=", 10.0),
        ("tracking: a tracked angle search ≤ 60 % of the full sweep", _ratio(get("tracking", "fwd_ms"),
                                                                           get("angle_search", "fwd_ms")), "<=", 0.6),
        ("Wiener forward+backward ≤ 3× forward", get("wiener", "fb_over_fwd"), "<=", 3.0),
        ("layer ≤ 5 ms per image forward (full sweep)", get("layer", "fwd_ms_per_image"), "<=", 5.0),
        ("layer ≥ 100× faster than the NumPy baseline per image", get("layer", "speedup_vs_numpy"), ">=", 100.0),
        ("layer forward+backward ≤ 3× forward", get("layer", "fb_over_fwd"), "<=", 3.0),
        ("layer peak extra memory (fwd) ≤ 12× input bytes", get("layer", "peak_fwd_x_input"), "<=", 12.0),
        ("Wiener peak extra memory (fwd) ≤ 12× input bytes", get("wiener", "peak_fwd_x_input"), "<=", 12.0),
        ("Wiener 1080×1920 ≤ 7.5× the 480×640 time", sc.get("wiener", {}).get("ratio_1080p_over_480p"), "<=", 7.5),
        ("layer 1080×1920 ≤ 7.5× the 480×640 time", sc.get("layer", {}).get("ratio_1080p_over_480p"), "<=", 7.5),
        ("Wiener batch 32 ≤ 4.2× batch 8", sc.get("wiener", {}).get("ratio_b32_over_b8"), "<=", 4.2),
        ("layer batch 32 ≤ 4.2× batch 8", sc.get("layer", {}).get("ratio_b32_over_b8"), "<=", 4.2),
    ]
    out = []
    for text, value, op, target in checks:
        ok = None
        if value is not None and math.isfinite(value):
            ok = value >= target if op == ">=" else value <= target
        out.append({"criterion": text, "value": value, "target": f"{op} {target:g}", "pass": ok})
    return out


def reference_ratios(rows: list[dict]) -> list[tuple[str, float | None]]:
    """Figures printed beside the acceptance table that are not criteria themselves."""
    a = {r["stage"]: r for r in rows if r["key"] == config_key(ACCEPT)}
    return [
        ("Wiener with f, μx, μy and ν all returned (wiener_decompose): × faster than SciPy per image",
         a.get("wiener_all", {}).get("speedup_vs_numpy")),
        ("Wiener with all four fields: forward+backward / forward", a.get("wiener_all", {}).get("fb_over_fwd")),
        ("the whole layer with tracking / the whole layer with full sweeps (forward)",
         _ratio(a.get("layer_tracking", {}).get("fwd_ms"), a.get("layer", {}).get("fwd_ms"))),
    ]


def speed_table(rows: list[dict], cold: dict | None = None) -> list[dict]:
    """The cases of the speed table (docs/performance.md, Summary): each a value, its goal and PASS/FAIL.

    The layer's cases are its time per image over OpenCV CLAHE's per image (stage ``clahe``, the same
    configuration, timed in the same rounds); ``× floor`` (the case's time over one elementwise pass
    ``x * 1.0001`` on the same input, same rounds) is beside them for information. ``cold`` is
    :func:`cold_summary` of the empty-cache and the warm-cache cold starts."""
    by = {(r["stage"], r["h"], r["w"], r["b"]): r for r in rows if r["threads"] == 2 and r["dtype"] == "float32"}

    def row(stage, h, w, b):
        return by.get((stage, h, w, b), {})

    out = []

    def add(case, value, unit, op, goal, size=None, per_image=None, clahe=None, x_floor=None, detail=None):
        ok = None
        if value is not None and math.isfinite(value) and goal is not None:
            ok = value >= goal if op == ">=" else value <= goal
        floor = row("floor", *size).get("fwd_ms") if size else None
        out.append({"case": case, "value": value, "unit": unit, "detail": detail, "per_image_ms": per_image,
                    "clahe_ms_per_image": clahe, "floor_ms": floor, "x_floor": x_floor,
                    "target": None if goal is None else f"{op} {goal:g}", "pass": ok})

    for case, stage, size, goal in CLAHE_GOALS:
        r, clahe = row(stage, *size), row("clahe", *size).get("fwd_ms_per_image")
        add(case, _ratio(r.get("fwd_ms_per_image"), clahe), "× CLAHE", "<=", goal, size, r.get("fwd_ms_per_image"),
            clahe, r.get("x_floor"))
    a = {r["stage"]: r for r in rows if r["key"] == config_key(ACCEPT)}
    acc = (ACCEPT["h"], ACCEPT["w"], ACCEPT["b"])

    def get(stage, field):
        return a.get(stage, {}).get(field)

    add("learnable layer (`learnable=True`) / default, forward (batch 8, 480×640)",
        _ratio(get("layer_learnable", "fwd_ms"), get("layer", "fwd_ms")), "ratio", "<=", 1.3, acc,
        get("layer_learnable", "fwd_ms_per_image"), x_floor=get("layer_learnable", "x_floor"))
    add("learnable cut-off alone (`learnable=['cutoff']`) / default, forward (batch 8, 480×640)",
        _ratio(get("layer_learnable_cutoff", "fwd_ms"), get("layer", "fwd_ms")), "ratio", "<=", 1.3, acc,
        get("layer_learnable_cutoff", "fwd_ms_per_image"), x_floor=get("layer_learnable_cutoff", "x_floor"))
    add("forward+backward / no-grad forward, default", get("layer", "fb_over_fwd"), "ratio", "<=", 3.0, acc)
    add("forward+backward / no-grad forward, learnable", get("layer_learnable", "fb_over_fwd"), "ratio", "<=", 3.0,
        acc)
    add("forward+backward / no-grad forward, learnable cut-off alone", get("layer_learnable_cutoff", "fb_over_fwd"),
        "ratio", "<=", 3.0, acc)
    add("× the NumPy/SciPy/OpenCV reference, per image (batch 8, 480×640)", get("layer", "speedup_vs_numpy"),
        "× faster", ">=", 300.0, acc, get("layer", "fwd_ms_per_image"), x_floor=get("layer", "x_floor"))
    add("Wiener stage (`WienerReflectance()`) × SciPy's banded solver, per image (batch 8, 480×640)",
        get("wiener", "speedup_vs_numpy"), "× faster", ">=", 10.0, acc, get("wiener", "fwd_ms_per_image"),
        x_floor=get("wiener", "x_floor"))
    for label, key, goal in (("on-disk caches warm (a second process)", "warm", COLD_START_GOAL_S),
                             ("empty caches (a fresh `NUMBA_CACHE_DIR`)", "empty", None)):
        c = (cold or {}).get(key, {})
        detail = (f"median {c['median_s']:.2f} s, import {c['import_min_s']:.2f} s, {c['n']} runs"
                  + (", numba imported" if c["numba_imported"] else "")) if c else None
        add(f"cold start, {label}: import + construct + first call (480×640, batch 1)", c.get("min_s"), "s", "<=",
            goal, detail=detail)
    add("`torch.compile(IlluminationInvariant())` / eager, forward (batch 8, 480×640)",
        _ratio(get("layer_compiled", "fwd_ms"), get("layer", "fwd_ms")), "ratio", None, None, acc,
        get("layer_compiled", "fwd_ms_per_image"), x_floor=get("layer_compiled", "x_floor"))
    return out


def compile_report(rows: list[dict]) -> list[dict]:
    """``torch.compile(IlluminationInvariant())`` beside eager, per configuration timed: the first compiled call's
    wall time (the compilation, printed apart) and the steady-state forward of both, from the same rounds."""
    by = {(r["stage"], r["key"]): r for r in rows}
    out = []
    for (stage, key), r in by.items():
        if stage != "layer_compiled":
            continue
        eager = by.get(("layer", key), {}).get("fwd_ms")
        shape = (r["b"], 3, r["h"], r["w"])
        seconds = [v for (s, dtype, _), v in stage_defs.COMPILE_SECONDS.items() if s == shape and
                   str(dtype).replace("torch.", "") == r["dtype"]]
        out.append({"key": key, "compile_s": seconds[0] if seconds else None, "compiled_ms": r["fwd_ms"],
                    "eager_ms": eager, "compiled_over_eager": _ratio(r["fwd_ms"], eager)})
    return out


def print_compile_report(report: list[dict]) -> None:
    if not report:
        return
    print("\n### torch.compile(IlluminationInvariant()) beside eager (forward, no_grad, same process and rounds)\n")
    print("| configuration | compilation (first call) s | compiled fwd ms | eager fwd ms | compiled / eager |")
    print("|---|---:|---:|---:|---:|")
    for c in report:
        print(f"| {c['key']} | {_fmt(c['compile_s'], '.1f')} | {_fmt(c['compiled_ms'])} | {_fmt(c['eager_ms'])} | "
              f"{_fmt(c['compiled_over_eager'])} |")


def speed_table_markdown(table: list[dict], info: dict, args) -> str:
    """The speed table as docs/performance.md shows it (its heading line names the command and setting)."""
    lines = [
        (
            f"`python benchmarks/run.py --quick` ({info['cpu']}, {info['logical_cpus']} logical CPUs, "
            f"{args.threads_note}, torch {info['torch']}, OpenCV {info['opencv']}, numba {info['numba']} "
            f"(compiled kernels {'on' if info['compiled'] else 'off'}), OMP_WAIT_POLICY {info['omp_wait_policy']}, float32, "
            f"value checks {args.checks}, min of >= {args.repeats} runs in each of {args.rounds} alternating rounds, "
            f"{info['date_utc']}, 1-min load average {info['load_avg_1min_start']:.1f} at the start and "
            f"{info['load_avg_1min_end']:.1f} at the end; input: {args.input_note}; CLAHE = "
            "`cv2.createCLAHE(2.0, (8, 8)).apply` on the 8-bit grey of each image, on as many OpenCV threads as the "
            "layer's torch threads, in the same rounds; "
            "floor = one elementwise pass `x * 1.0001` over the same input in the same rounds):"
        ),
        "",
        "| case | measured | ms per image | CLAHE ms per image | × floor | floor ms (batch) | goal | result |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for t in table:
        res = "–" if t["target"] is None else ("n/a (not timed)" if t["pass"] is None else
                                                 ("PASS" if t["pass"] else "FAIL"))
        value = "–" if t["value"] is None else f"{t['value']:.2f} {t['unit']}"
        if t["detail"]:
            value += f" ({t['detail']})"
        lines.append(f"| {t['case']} | {value} | {_fmt(t['per_image_ms'])} | {_fmt(t['clahe_ms_per_image'], '.3f')} "
                     f"| {_fmt(t['x_floor'], '.1f')} | {_fmt(t['floor_ms'], '.3f')} | {t['target'] or '–'} | {res} |")
    return "\n".join(lines) + "\n"


def print_speed_table(table: list[dict], info: dict, args) -> None:
    text = speed_table_markdown(table, info, args)
    print("\n### Speed table (docs/performance.md, Summary)\n")
    print(text)
    if args.speed_table:
        Path(args.speed_table).write_text(text)
        print(f"(speed table written to {args.speed_table})")


def print_acceptance(acc: list[dict]) -> None:
    print("\n### Acceptance (480×640, batch 8, 2 threads, float32)\n")
    print("| criterion | measured | target | result |")
    print("|---|---:|---:|---|")
    for a in acc:
        res = "n/a (stage missing)" if a["pass"] is None else ("PASS" if a["pass"] else "FAIL")
        print(f"| {a['criterion']} | {_fmt(a['value'])} | {a['target']} | {res} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="acceptance configuration (+ its scaling points) only")
    p.add_argument("--stages", default="", help="comma-separated subset of: " + ",".join(stage_defs.STAGES))
    p.add_argument("--checks", choices=("on", "off"), default="off",
                   help="illuminv_torch.set_checks during timing (default off: the hot-path setting)")
    p.add_argument("--repeats", type=int, default=None)
    p.add_argument("--min-time", type=float, default=None)
    p.add_argument("--max-time", type=float, default=None)
    p.add_argument("--rounds", type=int, default=None,
                   help="time everything (baseline included) this many times in alternation and keep the minimum "
                        "(default 3 with --quick, 1 otherwise): a ratio then compares times from the same periods "
                        "of a shared machine")
    p.add_argument("--max-input-mb", type=float, default=420.0,
                   help="skip configurations whose input is larger (1080p batch 32 needs ~10 GB for the layer)")
    p.add_argument("--compile", action="store_true",
                   help="also time torch.compile(IlluminationInvariant()) (layer_compiled) in the full grid (one "
                        "compilation per configuration, 15-30 s each); --quick times it without this flag")
    p.add_argument("--no-compile", action="store_true",
                   help="--quick without the layer_compiled stage (its compilation, 15-30 s, is printed apart)")
    p.add_argument("--speed-table", default=None,
                   help="also write the speed table (docs/performance.md, Summary) as markdown to this path")
    p.add_argument("--no-memory", action="store_true")
    p.add_argument("--no-cold-start", action="store_true",
                   help="leave out the cold start (fresh processes' first layer call, empty and warm numba cache)")
    p.add_argument("--no-baseline", action="store_true")
    p.add_argument("--output", default=None, help="JSON path (default benchmarks/results/<utc>-<mode>.json)")
    p.add_argument("--memory-worker", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.memory_worker is not None:
        print(json.dumps(memory_worker(json.loads(args.memory_worker))))
        return 0

    args.rounds = max(1, args.rounds or (3 if args.quick else 1))
    args.repeats = args.repeats or (9 if args.quick else 3)
    args.min_time = args.min_time if args.min_time is not None else (0.5 if args.quick else 0.1)
    args.max_time = args.max_time if args.max_time is not None else (3.0 if args.quick else 0.75)
    t_start = time.perf_counter()
    info = machine_info()
    configs = plan(args)
    print(f"# illuminv_torch benchmark ({'quick' if args.quick else 'full'})\n")
    print(f"- CPU: {info['cpu']} ({info['logical_cpus']} logical CPUs)")
    print(f"- torch {info['torch']}, numpy {info['numpy']}, scipy {info['scipy']}, opencv {info['opencv']}, "
          f"numba {info['numba']}, python {info['python']}")
    print(f"- compiled kernels {'on' if info['compiled'] else 'off'}; OMP_WAIT_POLICY {info['omp_wait_policy']}")
    print(f"- threads timed: {sorted({c['threads'] for c in configs})} (torch and OpenCV alike); value checks "
          f"{args.checks}; min of >= {args.repeats} runs in each of {args.rounds} alternating round(s); "
          f"{info['date_utc']}; 1-min load average {info['load_avg_1min_start']:.1f}")
    folder = frame_dir()
    fh, fw = _frame(str(folder / "Image100.jpg")).shape[:2]
    source = "shared data folder" if folder == FRAME_DIRS[0] else "package sample"
    args.input_note = f"Gardens Point day_right frames Image100, Image101, ... ({source}, {fw}×{fh}) resized"
    print(f"- input: {args.input_note} ({folder})")
    sys.stdout.flush()

    baselines: dict = {}
    timing: dict = {}
    cold_runs: dict = {"empty": [], "warm": []}
    for r in range(args.rounds):
        if args.rounds > 1:
            print(f"  [round {r + 1} of {args.rounds}]", file=sys.stderr, flush=True)
        if not args.no_cold_start:  # COLD_START_PAIRS in all, spread over the rounds
            t0 = time.perf_counter()
            for k, v in cold_start(-(-COLD_START_PAIRS // args.rounds), ACCEPT["threads"]).items():
                cold_runs[k] += v
            print(f"  [cold start: {time.perf_counter() - t0:.1f} s]", file=sys.stderr, flush=True)
        if not args.no_baseline:
            merge_rounds(baselines, run_baselines(configs, args))
        merge_rounds(timing, run_timing(configs, args))
    cold = {k: cold_summary(v) for k, v in cold_runs.items()}
    memory: dict = {}
    if not args.no_memory:
        for threads in sorted({c["threads"] for c in configs if c["memory"]}):
            # fwd+bwd peaks only for the acceptance configuration (the full grid measures forward peaks)
            mem_cfgs = [{"h": c["h"], "w": c["w"], "b": c["b"], "dtype": c["dtype"], "key": c["key"],
                         "stages": c["stages"], "fb": c["fb"] and c["key"] == config_key(ACCEPT)}
                        for c in configs if c["memory"] and not c["skip"] and c["threads"] == threads]
            memory.update(measure_memory(mem_cfgs, args.checks == "on", threads))

    info["load_avg_1min_end"] = os.getloadavg()[0]  # other jobs on the machine: what the minima had to beat
    rows = build_rows(configs, timing, memory, baselines)
    print("\n### Stages (forward = inference under no_grad; times are min of N, ms for the whole batch)\n")
    print_table(rows)
    print("\n### NumPy/SciPy/OpenCV baseline (one image at a time, ms per image)\n")
    print("| size | dtype | wiener | chromaticity | angle (360-angle sweep + I') | fusion | whole pipeline (sum) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for key, bl in baselines.items():
        t = bl["times"]
        size, dtype = key.split("-")
        print(f"| {size} | {dtype} | " + " | ".join(_fmt(t[s]["min_ms"]) for s in
                                                    ("wiener", "chromaticity", "angle", "fusion", "layer")) + " |")
    for key, bl in baselines.items():
        if "check" in bl:
            ch = bl["check"]
            print(f"\nBaseline check ({key}, image 0): max |nu_numpy - nu_library| = "
                  f"{ch['nu_max_abs_diff_float64']:.3g} (float64), {ch.get('nu_max_abs_diff_float32', math.nan):.3g}"
                  f" (float32), max |nu| = {ch['nu_max_abs']:.3g}; angle numpy {ch['angle_baseline_deg']:.1f} deg, "
                  f"library {ch.get('angle_library_deg', math.nan):.1f} deg")
    sc = scaling(rows)
    print_scaling(sc)
    acc = acceptance(rows, sc)
    print_acceptance(acc)
    table = speed_table(rows, cold)
    args.threads_note = f"{sorted({c['threads'] for c in configs})} threads"
    print_speed_table(table, info, args)
    compiled = compile_report(rows)
    print_compile_report(compiled)
    ref = reference_ratios(rows)
    print("\nFor reference (not criteria): " + "; ".join(f"{text}: {_fmt(v)}" for text, v in ref))
    fb_peaks = [f"{r['stage']} {r['peak_fb_mb']:.0f} MB" for r in rows
                if r["key"] == config_key(ACCEPT) and r.get("peak_fb_mb") is not None]
    if fb_peaks:
        print("\nPeak extra memory of forward + backward (acceptance configuration): " + ", ".join(fb_peaks))
    elapsed = time.perf_counter() - t_start
    print(f"\n(total benchmark time {elapsed:.0f} s)")

    out_path = Path(args.output) if args.output else HERE / "results" / (
        _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ") + ("-quick" if args.quick else "-full") + ".json")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps({
        "machine": info, "args": vars(args), "configs": configs, "timing": timing, "memory_bytes": memory,
        "baselines": baselines, "rows": rows, "scaling": sc, "acceptance": acc, "reference": ref,
        "speed_table": table, "compile": compiled, "cold_start": {"runs": cold_runs, "summary": cold},
        "elapsed_s": elapsed,
    }, indent=1, default=str))
    print(f"JSON: {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
