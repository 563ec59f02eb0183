#!/usr/bin/env python
"""How far resampling pushes a [0, 1] photo outside [0, 1]: the measurement behind ``VALUE_TOLERANCE``.

    python benchmarks/resample_overshoot.py [--root ../shared/data]      # ~15 s on one core

For real photos (every 30th Gardens Point frame of the three traverses, every 40th TILDE webcam frame, the
first 10 DC-ShadowNet shadow inputs), read as float32 RGB in [0, 1], it resizes with torch (bicubic, with and
without antialiasing) and OpenCV (``INTER_CUBIC``, ``INTER_LANCZOS4``, ``INTER_AREA``) up by 2, down by 2 and
to 320 px wide, and prints, per method, the median and largest overshoot ``max(max - 1, -min, 0)`` over the
images. :data:`illuminv_torch._checks.VALUE_TOLERANCE` must exceed the largest printed value.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from illuminv_torch._checks import VALUE_TOLERANCE


def _photos(root: Path) -> list[Path]:
    gp = sorted((root / "gardens_point").rglob("Image*.*"))[::30]
    tilde = sorted((root / "webcam_tilde").rglob("*.png"))[::40]
    shadow = sorted((root / "dcshadownet_sfchroma").glob("*/input/*.*"))[:10]
    return [p for p in gp + tilde + shadow if p.suffix.lower() in (".jpg", ".jpeg", ".png")]


def _resizes(img: np.ndarray) -> dict[str, np.ndarray | torch.Tensor]:
    h, w = img.shape[:2]
    t = torch.from_numpy(img).permute(2, 0, 1)[None]
    size320 = (round(h * 320 / w), 320)
    return {
        "torch bicubic x2": F.interpolate(t, scale_factor=2, mode="bicubic"),
        "torch bicubic /2": F.interpolate(t, scale_factor=0.5, mode="bicubic"),
        "torch bicubic /2 antialias": F.interpolate(t, scale_factor=0.5, mode="bicubic", antialias=True),
        "torch bicubic 320 px antialias": F.interpolate(t, size=size320, mode="bicubic", antialias=True),
        "cv2 cubic x2": cv2.resize(img, (2 * w, 2 * h), interpolation=cv2.INTER_CUBIC),
        "cv2 cubic /2": cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_CUBIC),
        "cv2 lanczos4 x2": cv2.resize(img, (2 * w, 2 * h), interpolation=cv2.INTER_LANCZOS4),
        "cv2 lanczos4 /2": cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_LANCZOS4),
        "cv2 area 0.37": cv2.resize(img, (int(w * 0.37), int(h * 0.37)), interpolation=cv2.INTER_AREA),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path("../shared/data"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    photos = _photos(args.root)
    overshoot: dict[str, list[float]] = {}
    for path in photos:
        img = np.ascontiguousarray(cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1], dtype=np.float32) / 255.0
        for name, out in _resizes(img).items():
            x = torch.as_tensor(out)
            overshoot.setdefault(name, []).append(max(float(x.max()) - 1.0, -float(x.min()), 0.0))
    print(f"{len(photos)} photos under {args.root}; overshoot outside [0, 1] per method:")
    for name, values in overshoot.items():
        v = np.array(values)
        print(f"  {name:32s} median {np.median(v):.4f}  max {v.max():.4f}  share > 0: {np.mean(v > 0):.2f}")
    largest = max(max(v) for v in overshoot.values())
    verdict = "covers" if largest < VALUE_TOLERANCE else "MISSES"
    print(f"largest {largest:.4f}; VALUE_TOLERANCE = {VALUE_TOLERANCE} ({verdict} it)")


if __name__ == "__main__":
    main()
