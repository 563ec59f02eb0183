"""Cost of the 8-bit keypoint output against OpenCV CLAHE, per 480 x 640 image on CPU, paired in one run.

Times the 8-bit stage of ``illuminv_torch.keypoint_image``, ``to_uint8(nu)`` with its defaults (nu = the layer's
reflectance at ``KEYPOINT_CUTOFF``, computed once outside the timing), and
``cv2.createCLAHE(2, (8, 8)).apply`` on the 8-bit grey of the same image (the stage ``clahe`` of ``stages.py``),
interleaved so that load from other jobs hits both alike: alternating call by call (each call finds its data
evicted by the other's) and in blocks of 20 calls (warm caches, as in a loop over frames). Reports the median of
each and their ratio, on the wall clock and on the process CPU clock (``time.process_time``, all its threads;
robust to other jobs on a loaded machine). The image is a TILDE frame resized to 480 x 640 when ``--root`` holds
the data, otherwise a synthetic textured scene.

    python benchmarks/uint8_cost.py --root ../shared/data --threads 1
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parent)]

import stages

import illuminv_torch as il
from illuminv_torch.output import KEYPOINT_CUTOFF


def test_image(root: Path) -> tuple[torch.Tensor, str]:
    frame = root / "webcam_tilde" / "data" / "webcam" / "courbevoie" / "20140514_095711.png"
    if frame.is_file():
        bgr = cv2.resize(cv2.imread(str(frame)), (640, 480), interpolation=cv2.INTER_AREA)
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        return torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0, frame.name
    g = torch.Generator().manual_seed(0)
    texture = torch.rand(1, 3, 60, 80, generator=g)
    image = torch.nn.functional.interpolate(texture, size=(480, 640), mode="bilinear", align_corners=False)
    return image * torch.linspace(0.2, 1.0, 640), "synthetic"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=Path("../shared/data"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--calls", type=int, default=400, help="timed calls of each")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    image, source = test_image(args.root)
    with torch.no_grad():
        nu = il.IlluminationInvariant(il.WienerSettings(cutoff=KEYPOINT_CUTOFF), output="nu")(image)
    calls = {"ours": lambda: il.to_uint8(nu), "clahe": stages.STAGES["clahe"][0](image)}
    times: dict[str, list[float]] = {f"{m} {c} {n}": [] for m in ("alternating", "blocks") for c in ("wall", "cpu")
                                     for n in calls}
    for _ in range(20):  # warm-up
        for call in calls.values():
            call()
    block = 20
    for k in range(args.calls):
        for name, call in calls.items():  # alternating: one call of each in turn (each evicts the other's data)
            w, c = time.perf_counter(), time.process_time()
            call()
            times[f"alternating cpu {name}"].append(time.process_time() - c)
            times[f"alternating wall {name}"].append(time.perf_counter() - w)
        if k % block == 0:  # blocks: 20 calls of each in a row, blocks alternating (warm caches, as in a loop)
            for name, call in calls.items():
                for _ in range(block):
                    w, c = time.perf_counter(), time.process_time()
                    call()
                    times[f"blocks cpu {name}"].append(time.process_time() - c)
                    times[f"blocks wall {name}"].append(time.perf_counter() - w)
    med = {k: float(np.median(v)) * 1e3 for k, v in times.items()}
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    print(f"threads: {args.threads} (torch {torch.get_num_threads()}, opencv {cv2.getNumThreads()})")
    print(f"torch {torch.__version__}, opencv {cv2.__version__}, numpy {np.__version__}")
    print(f"image: {source}, {tuple(image.shape)}; {args.calls} interleaved calls, medians")
    for mode in ("alternating", "blocks"):
        for clock in ("wall", "cpu"):
            a, b = med[f"{mode} {clock} ours"], med[f"{mode} {clock} clahe"]
            print(f"{mode:11s} {clock:4s} clock: keypoint 8 bits {a:.3f} ms   cv2 CLAHE {b:.3f} ms   "
                  f"ratio {a / b:.2f} (goal <= 0.5)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
