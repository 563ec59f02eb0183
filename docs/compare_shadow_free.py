"""Cross-check the shadow-free invariant I' on real shadow photos against two other implementations.

    python docs/compare_shadow_free.py --data ../shared/data/dcshadownet_sfchroma --out docs/images

For every input of the DC-ShadowNet folder (Jin et al., ICCV 2021; their MATLAB and Python entropy-minimisation
outputs are shipped beside the inputs) it writes one row: input | MATLAB sfchroma | Python sfchroma | our I'
(grey, robust min-max) | our I' rendered as a chromaticity image (the projection onto the invariant line
re-expanded to RGB, as those tools display it) | our I' with the Finlayson et al. (2009) estimator. It prints
the angles found by both estimators and, for each reference, the
Spearman rank correlation between its luminance and our I' (a coarse agreement number; the references are
colour renderings, so only the ordering is comparable).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch

import illuminv_torch as il

TILE = 200


def _load_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SystemExit(f"cannot read {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _robust_uint8(a: np.ndarray) -> np.ndarray:
    lo, hi = np.percentile(a, [1, 99])
    return np.clip((a - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)


def _chroma_rendering(chi: torch.Tensor, angle: float) -> np.ndarray:
    """Project chi' onto the invariant direction and back onto the line: a 2-D chromaticity with the
    illumination component removed, re-expanded to RGB (R/B, G/B, 1) and normalised, for display."""
    t = torch.deg2rad(torch.tensor(angle, dtype=chi.dtype))
    d = torch.stack([torch.cos(t), torch.sin(t)])
    proj = (chi[0] * d.view(2, 1, 1)).sum(0, keepdim=True) * d.view(2, 1, 1)
    ratios = torch.cat([proj.exp(), torch.ones_like(proj[:1])])
    rgb = ratios / ratios.sum(0, keepdim=True)
    return _robust_uint8(rgb.permute(1, 2, 0).numpy())


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra = np.argsort(np.argsort(a.ravel())).astype(np.float64)
    rb = np.argsort(np.argsort(b.ravel())).astype(np.float64)
    return float(np.corrcoef(ra, rb)[0, 1])


def _tile(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return cv2.resize(img, (TILE, TILE), interpolation=cv2.INTER_AREA)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Path("../shared/data/dcshadownet_sfchroma"))
    parser.add_argument("--out", type=Path, default=Path("docs/images"))
    args = parser.parse_args()
    inputs = sorted((args.data / "0_Shadow-Free_Chromaticity_matlab" / "input").iterdir())
    rows = []
    print(f"{'image':10s} {'angle':>7s} {'finlayson':>9s} {'rho(matlab)':>12s} {'rho(python)':>12s}")
    for path in inputs:
        rgb = _load_rgb(path)
        x = torch.from_numpy(rgb).permute(2, 0, 1)[None].double() / 255
        res = il.IlluminationInvariant(output="all")(x)
        ours = res.shadow_free[0, 0].numpy()
        refs = []
        for sub in ("0_Shadow-Free_Chromaticity_matlab", "0_Shadow-Free_Chromaticity_python"):
            matches = sorted((args.data / sub / "sfchroma").glob(path.stem + ".*"))
            ref = _load_rgb(matches[0]) if matches else np.zeros_like(rgb)
            refs.append(cv2.resize(ref, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_AREA))
        rho = [_spearman(cv2.cvtColor(r, cv2.COLOR_RGB2GRAY).astype(np.float64), ours) for r in refs]
        angle = float(res.angle[0])
        fin = il.IlluminationInvariant(output="all", estimator="finlayson")(x)
        print(f"{path.name:10s} {angle:7.1f} {float(fin.angle[0]):9.1f} {rho[0]:12.2f} {rho[1]:12.2f}")
        chi = res.chroma
        row = [_tile(rgb), _tile(refs[0]), _tile(refs[1]), _tile(_robust_uint8(ours)), _tile(_chroma_rendering(chi, angle))]
        row.append(_tile(_robust_uint8(fin.shadow_free[0, 0].numpy())))
        rows.append(np.concatenate(row, axis=1))
    labels = ["input", "MATLAB sfchroma", "Python sfchroma", "ours: I'", "ours: chroma render", "ours: I' (Finlayson)"]
    header = np.full((28, TILE * len(labels), 3), 255, np.uint8)
    for i, label in enumerate(labels):
        cv2.putText(header, label, (i * TILE + 6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    args.out.mkdir(parents=True, exist_ok=True)
    out = args.out / "shadow_free_comparison.png"
    cv2.imwrite(str(out), cv2.cvtColor(np.concatenate([header, *rows], axis=0), cv2.COLOR_RGB2BGR))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
