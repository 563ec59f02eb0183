"""Make README's picture: a day and a night frame of one place and their Wiener reflectance nu.

    python docs/make_readme_figure.py            # writes docs/images/day_night_nu.png from the shipped sample

Uses only the sample shipped in the package (Gardens Point Walking, Image050 day_right / night_right).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch

import illuminv_torch as il

SAMPLE = Path(il.__file__).parent / "sample_data" / "gardens_point"


def _load(path: Path) -> torch.Tensor:
    rgb = cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255


def _to_uint8(x: torch.Tensor) -> np.ndarray:
    """Robust min-max to 0-255 (1st-99th percentile) of a (1, 1, H, W) tensor."""
    a = x[0, 0].numpy()
    lo, hi = np.percentile(a, [1, 99])
    return np.clip((a - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frame", default="Image150.jpg")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "images" / "day_night_nu.png")
    args = parser.parse_args()
    day, night = _load(SAMPLE / "day_right" / args.frame), _load(SAMPLE / "night_right" / args.frame)
    h, w = night.shape[-2:]
    day = torch.nn.functional.interpolate(day, size=(h, w), mode="area")
    rows = []
    for name, img in (("day", day), ("night", night)):
        nu = il.wiener_decompose(img).nu
        rgb = cv2.cvtColor((img[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
        nu_bgr = cv2.cvtColor(_to_uint8(nu), cv2.COLOR_GRAY2BGR)
        for tile, label in ((rgb, f"{name}: input"), (nu_bgr, f"{name}: nu (lambda=0.5)")):
            cv2.putText(tile, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 255), 2, cv2.LINE_AA)
        rows.append(np.concatenate([rgb, nu_bgr], axis=1))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), np.concatenate(rows, axis=0))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
