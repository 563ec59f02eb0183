"""Cross-check the shadow-free invariant I' on real shadow photos against two other implementations.

    python docs/compare_shadow_free.py --data ../shared/data/dcshadownet_sfchroma --out docs/images \
        --pairs tests/data/shadow_pairs.json

For every input of the DC-ShadowNet folder (Jin et al., ICCV 2021; their MATLAB and Python entropy-minimisation
outputs are shipped beside the inputs) it writes one row: input | MATLAB sfchroma | Python sfchroma | our I'
(grey, robust min-max) | our I' rendered as a chromaticity image (the projection onto the invariant line
re-expanded to RGB, as those tools display it) | our I' with the Finlayson et al. (2009) estimator. It prints
the angles found by both estimators and, for each reference, the
Spearman rank correlation between its luminance and our I' (a coarse agreement number; the references are
colour renderings, so only the ordering is comparable). ``I'`` is shown at the layer's own angle even where
the layer does not trust that angle (confidence below ``TRUSTED_CONFIDENCE``: the layer itself then uses
``nu`` alone). With ``--pairs`` (the by-eye labels of ``tests/data/shadow_pairs.json``) the lit (green) and
shadowed (red) rectangles are drawn on the input, and for each photo it prints the effect size
``|mean_lit - mean_shadow| / pooled std`` of ``I'`` at the layer's angle, of the log intensity, and the lowest
effect over a sweep of angles (every 2 deg) with its angle.
"""

from __future__ import annotations

import argparse
import json
import sys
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


def _effect(image: np.ndarray, lit: list[int], shadow: list[int]) -> float:
    """``|Δmean| / pooled std`` between two ``[x0, y0, x1, y1]`` rectangles (as in tests/test_real_shadows.py)."""
    a = image[lit[1] : lit[3], lit[0] : lit[2]]
    b = image[shadow[1] : shadow[3], shadow[0] : shadow[2]]
    return float(abs(a.mean() - b.mean()) / np.sqrt(0.5 * (a.var() + b.var())))


def _pair_report(name: str, x: torch.Tensor, angle: float, confidence: float, pair: dict) -> bool:
    """Print the effect sizes of one labelled pair; True when the shadow is gone (effect <= 0.5) in I'."""
    ip = il.shadow_free(x, angle)[0, 0].numpy()
    f = x.clamp_min(1.0 / 255.0).log().mean(dim=1)[0].numpy()
    sweep = [
        _effect(il.shadow_free(x, float(t))[0, 0].numpy(), pair["lit"], pair["shadow"]) for t in range(0, 180, 2)
    ]
    e = _effect(ip, pair["lit"], pair["shadow"])
    print(
        f"  {name:10s} {pair['surface']:20s} angle {angle:6.1f} conf {confidence:.2f}  effect I' {e:5.2f}  "
        f"log-intensity {_effect(f, pair['lit'], pair['shadow']):5.2f}  best {min(sweep):.2f} at {2 * int(np.argmin(sweep))}"
    )
    return e <= 0.5


def _draw_pair(rgb: np.ndarray, pair: dict) -> np.ndarray:
    out = rgb.copy()
    t = max(1, round(max(rgb.shape[:2]) / TILE))
    for key, colour in (("lit", (0, 255, 0)), ("shadow", (255, 0, 0))):
        x0, y0, x1, y1 = pair[key]
        cv2.rectangle(out, (x0, y0), (x1 - 1, y1 - 1), colour, t)
    return out


def _tile(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return cv2.resize(img, (TILE, TILE), interpolation=cv2.INTER_AREA)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Path("../shared/data/dcshadownet_sfchroma"))
    parser.add_argument("--out", type=Path, default=Path("docs/images"))
    parser.add_argument("--pairs", type=Path, help="by-eye lit/shadow rectangles (tests/data/shadow_pairs.json)")
    args = parser.parse_args()
    pairs = json.loads(args.pairs.read_text()) if args.pairs else {}
    gone: list[bool] = []
    reports: list[tuple] = []
    inputs = sorted((args.data / "0_Shadow-Free_Chromaticity_matlab" / "input").iterdir())
    rows = []
    print(f"{'image':10s} {'angle':>7s} {'finlayson':>9s} {'rho(matlab)':>12s} {'rho(python)':>12s}")
    for path in inputs:
        rgb = _load_rgb(path)
        x = torch.from_numpy(rgb).permute(2, 0, 1)[None].double() / 255
        res = il.IlluminationInvariant(output="all")(x)
        found = il.invariant_angle(x)
        ours = il.shadow_free(x, res.angle)[0, 0].numpy()  # at the layer's angle, trusted or not
        refs = []
        for sub in ("0_Shadow-Free_Chromaticity_matlab", "0_Shadow-Free_Chromaticity_python"):
            matches = sorted((args.data / sub / "sfchroma").glob(path.stem + ".*"))
            ref = _load_rgb(matches[0]) if matches else np.zeros_like(rgb)
            refs.append(cv2.resize(ref, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_AREA))
        rho = [_spearman(cv2.cvtColor(r, cv2.COLOR_RGB2GRAY).astype(np.float64), ours) for r in refs]
        angle = float(res.angle[0])
        fin = il.IlluminationInvariant(output="all", histogram=il.Histogram(estimator="finlayson"))(x)
        print(f"{path.name:10s} {angle:7.1f} {float(fin.angle[0]):9.1f} {rho[0]:12.2f} {rho[1]:12.2f}")
        chi = res.chroma
        if path.name in pairs:
            reports.append((path.name, x, angle, float(found.confidence[0]), pairs[path.name]))
        shown = _draw_pair(rgb, pairs[path.name]) if path.name in pairs else rgb
        row = [
            _tile(shown),
            _tile(refs[0]),
            _tile(refs[1]),
            _tile(_robust_uint8(ours)),
            _tile(_chroma_rendering(chi, angle)),
        ]
        row.append(_tile(_robust_uint8(il.shadow_free(x, fin.angle)[0, 0].numpy())))
        rows.append(np.concatenate(row, axis=1))
    labels = [
        "input",
        "MATLAB sfchroma",
        "Python sfchroma",
        "ours: I'",
        "ours: chroma render",
        "ours: I' (Finlayson)",
    ]
    header = np.full((28, TILE * len(labels), 3), 255, np.uint8)
    for i, label in enumerate(labels):
        cv2.putText(header, label, (i * TILE + 6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    args.out.mkdir(parents=True, exist_ok=True)
    out = args.out / "shadow_free_comparison.png"
    cv2.imwrite(str(out), cv2.cvtColor(np.concatenate([header, *rows], axis=0), cv2.COLOR_RGB2BGR))
    print(f"wrote {out}")
    if reports:
        print("labelled pairs (effect size of I' at the layer's angle; <= 0.5: shadow gone):")
        gone = [_pair_report(*r) for r in reports]
        print(f"shadow gone in {sum(gone)} of {len(gone)}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
