"""Keypoint output across light, chosen by leave-one-camera-out on the TILDE fixed cameras (SIFT and ORB).

For each camera (chamonix, courbevoie, frankfurt): 8 frames spread over the time of day (sorted by the clock in
the file name, every ((n - 1) / 7)-th), at <= 640 px width, all 28 pairs. A correct match is a ratio-test
(0.8) match whose two keypoints lie < 4 px apart (pixel-aligned fixed cameras). SIFT keeps 4000 keypoints, ORB
2000 (Hamming). Every candidate 8-bit image is computed from the layer's outputs (nu, I'', mu); the baselines
are the grey luma and OpenCV CLAHE (clip 2, 8 x 8 tiles) of it, and for reading (never chosen) CLAHE followed by
each binomial smoothing of the grid.

Choice rule (fixed before any held-out number): for each held-out camera, the candidate with the highest
mean over the two other cameras and over SIFT and ORB of log(correct matches / CLAHE's); the final default is the
candidate most folds pick; with three different picks, the pick of the fold with the highest training score.

    python benchmarks/keypoints_loco.py --root ../shared/data --json docs/keypoints_loco.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import kornia
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from illuminv_torch import FusionSettings, IlluminationInvariant, WienerSettings
from illuminv_torch.data import tilde_cameras
from illuminv_torch.evaluation import detect_features, match_features, represent
from illuminv_torch.fusion.mask import gaussian_blur_large
from illuminv_torch.output.uint8 import to_uint8

CAMERAS = ("chamonix", "courbevoie", "frankfurt")
FRAMES = 8
DETECTORS = {"sift": 4000, "orb": 2000}
TOLERANCE = 4.0  # px, strict (<)


def time_of_day(stem: str) -> str:
    return stem.split("_")[1]


def pick_frames(stems: list[str], n: int = FRAMES) -> list[int]:
    order = sorted(range(len(stems)), key=lambda i: time_of_day(stems[i]))
    return [order[round(k)] for k in np.linspace(0, len(order) - 1, n)]


def mm(x: np.ndarray, low: float = 0.5, high: float = 99.5) -> np.ndarray:
    t = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))[None, None]
    return to_uint8(t, equalize=False, low=low, high=high, highpass=None, smooth=None)[0, 0].numpy()


def gauss(x: np.ndarray, cycles: float) -> np.ndarray:
    sigma = math.sqrt(math.log(2.0) / 2.0) / math.pi * x.shape[-1] / cycles
    return cv2.GaussianBlur(x, (0, 0), sigma, borderType=cv2.BORDER_REFLECT_101)


def hp(x: np.ndarray, cycles: float) -> np.ndarray:
    return x - gauss(x, cycles)


def lcn(x: np.ndarray, cycles: float, norm_cycles: float) -> np.ndarray:
    h = hp(x, cycles)
    return h / np.sqrt(gauss(h * h, norm_cycles) + 1e-6)


def tile_norm(x: np.ndarray, grid: int) -> np.ndarray:
    h, w = x.shape
    small = cv2.resize(x, (grid, grid), interpolation=cv2.INTER_AREA)
    small2 = cv2.resize(x * x, (grid, grid), interpolation=cv2.INTER_AREA)
    sd = np.sqrt(np.maximum(small2 - small * small, 1e-8))
    m = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    s = cv2.resize(sd, (w, h), interpolation=cv2.INTER_LINEAR)
    return (x - m) / s


def ceq(u8: np.ndarray, clip: float) -> np.ndarray:
    hist = np.bincount(u8.ravel(), minlength=256).astype(np.float64)
    n = u8.size
    limit = clip * n / 256.0
    excess = np.maximum(hist - limit, 0).sum()
    hist = np.minimum(hist, limit) + excess / 256.0
    cdf = np.cumsum(hist)
    first = int(np.flatnonzero(np.bincount(u8.ravel(), minlength=256))[0])
    lut = np.clip(np.rint(255.0 * (cdf - cdf[first]) / max(n - cdf[first], 1e-9)), 0, 255).astype(np.uint8)
    return lut[u8]


def rank(x: np.ndarray, r: int) -> np.ndarray:
    p = np.pad(x, r, mode="reflect")
    h, w = x.shape
    out = np.zeros(x.shape, np.float32)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dy or dx:
                out += p[r + dy : r + dy + h, r + dx : r + dx + w] < x
    return (out * (255.0 / ((2 * r + 1) ** 2 - 1)) + 0.5).astype(np.uint8)


def clahe(u8: np.ndarray, clip: float = 2.0) -> np.ndarray:
    return cv2.createCLAHE(clipLimit=clip, tileGridSize=(8, 8)).apply(u8)


def u8(x: np.ndarray, smooth: int | None = None) -> np.ndarray:
    """The library's 8-bit stage with its defaults (min-max, contrast-limited equalisation, clip 3), smoothed."""
    return to_uint8(torch.from_numpy(np.ascontiguousarray(x))[None, None], smooth=smooth)[0, 0].numpy()


def binomial(x: np.ndarray, size: int) -> np.ndarray:
    """The binomial smoothing of ``to_uint8(..., smooth=size)`` applied to an 8-bit image."""
    return cv2.GaussianBlur(x, (size, size), 0)


def before(x: np.ndarray) -> np.ndarray:
    """The earlier default 8-bit output: a high-pass at 40 cycles per width, the min-max, kornia's CLAHE (clip 3)."""
    t = torch.from_numpy(np.ascontiguousarray(x))[None, None]
    t = t - gaussian_blur_large(t, math.sqrt(math.log(2.0) / 2.0) / math.pi * t.shape[-1] / 40.0)
    lo, hi = torch.quantile(t.flatten(), torch.tensor([0.005, 0.995]))
    unit = ((t - lo) / (hi - lo)).clamp(0, 1)
    unit = kornia.enhance.equalize_clahe(unit, clip_limit=3.0, grid_size=(8, 8))
    return (unit * 255.0 + 0.5).clamp(0, 255).to(torch.uint8)[0, 0].numpy()


Image = dict[str, np.ndarray]
Candidate = Callable[[Image], tuple[np.ndarray, np.ndarray]]


def same(f: Callable[[Image], np.ndarray]) -> Candidate:
    def both(s: Image) -> tuple[np.ndarray, np.ndarray]:
        u = f(s)
        return u, u

    return both


BASELINES: dict[str, Candidate] = {
    "raw": same(lambda s: s["grey_u8"]),
    "clahe": same(lambda s: clahe(s["grey_u8"])),
    "nu": same(lambda s: mm(s["nu"])),
    "I''": same(lambda s: mm(s["fused"])),
    "I''_before": same(lambda s: before(s["fused"])),
}
REFERENCE: dict[str, Candidate] = {  # not of the layer: for reading the table only, never chosen
    "log_hp40": same(lambda s: mm(hp(s["log"], 40))),
    "log": same(lambda s: mm(s["log"])),
    "raw_eq": same(lambda s: cv2.equalizeHist(s["grey_u8"])),
}
#: The grid the default is chosen from: global maps of the layer's outputs (a high-pass, percentiles of the
#: min-max, histogram equalisation, contrast-limited equalisation ``ceqC`` with clip limit C x the mean bin count,
#: the binomial smoothing ``_sK`` of ``to_uint8(..., smooth=K)`` after it), all within the cost goal
#: (<= 0.5 x OpenCV CLAHE per image).
CANDIDATES: dict[str, Candidate] = {
    "I''": BASELINES["I''"],
    "I''_p2": same(lambda s: mm(s["fused"], 2, 98)),
    "I''_p5": same(lambda s: mm(s["fused"], 5, 95)),
    "nu+mu": lambda s: (mm(s["nu"]), mm(s["mu"])),
    "I''_hp10": same(lambda s: mm(hp(s["fused"], 10))),
    "I''_hp20": same(lambda s: mm(hp(s["fused"], 20))),
    "I''_hp40": same(lambda s: mm(hp(s["fused"], 40))),
    "I''_hp20_p2": same(lambda s: mm(hp(s["fused"], 20), 2, 98)),
    "I''_hp20_p5": same(lambda s: mm(hp(s["fused"], 20), 5, 95)),
    "I''_eq": same(lambda s: cv2.equalizeHist(mm(s["fused"]))),
    "I''_hp5_eq": same(lambda s: cv2.equalizeHist(mm(hp(s["fused"], 5)))),
    "I''_hp10_eq": same(lambda s: cv2.equalizeHist(mm(hp(s["fused"], 10)))),
    "I''_hp20_eq": same(lambda s: cv2.equalizeHist(mm(hp(s["fused"], 20)))),
    "I''_ceq2": same(lambda s: ceq(mm(s["fused"]), 2)),
    "I''_ceq3": same(lambda s: ceq(mm(s["fused"]), 3)),
    "I''_ceq4": same(lambda s: ceq(mm(s["fused"]), 4)),
    "I''_hp20_ceq3": same(lambda s: ceq(mm(hp(s["fused"], 20)), 3)),
    "I''sr_eq": same(lambda s: cv2.equalizeHist(mm(s["fused_sr"]))),
    "I''sr_ceq3": same(lambda s: ceq(mm(s["fused_sr"]), 3)),
    "I''w_ceq3": same(lambda s: ceq(mm(s["fused_w"]), 3)),
    "nu_c1_eq": same(lambda s: cv2.equalizeHist(mm(s["nu_c1"]))),
    "nu_c1_ceq3": same(lambda s: ceq(mm(s["nu_c1"]), 3)),
    "nu_c5_ceq3": same(lambda s: ceq(mm(s["nu_c5"]), 3)),
    "I''_ceq3_s3": same(lambda s: u8(s["fused"], 3)),
    "I''_ceq3_s5": same(lambda s: u8(s["fused"], 5)),
    "nu_c5_ceq3_s3": same(lambda s: u8(s["nu_c5"], 3)),
    "nu_c5_ceq3_s5": same(lambda s: u8(s["nu_c5"], 5)),
    "nu_c8_ceq3_s3": same(lambda s: u8(s["nu_c8"], 3)),
    "nu_c8_ceq3_s5": same(lambda s: u8(s["nu_c8"], 5)),
}
#: CLAHE followed by each smoothing of the grid (the share of a smoothed candidate's gain that the smoothing
#: alone gives a baseline); never chosen.
SMOOTHED_CLAHE: dict[str, Candidate] = {
    "clahe_s3": same(lambda s: binomial(clahe(s["grey_u8"]), 3)),
    "clahe_s5": same(lambda s: binomial(clahe(s["grey_u8"]), 5)),
}
#: Local normalisations of I'' tried beside the grid (``--explored``): each costs about one CLAHE or more, over the
#: cost goal, so none is chosen; ``I''_clahe`` (OpenCV CLAHE, clip 2, on the min-max of I'') is always run, as the
#: reference for what a local step adds.
EXPLORED: dict[str, Candidate] = {
    "I''_clahe": same(lambda s: clahe(mm(s["fused"]))),
    "I''_clahe4": same(lambda s: clahe(mm(s["fused"]), 4.0)),
    "I''_hp40_clahe": same(lambda s: clahe(mm(hp(s["fused"], 40)))),
    "I''_lcn20_10": same(lambda s: mm(lcn(s["fused"], 20, 10))),
    "I''_lcn4": same(lambda s: mm(lcn(s["fused"], 4, 4))),
    "I''_tile4": same(lambda s: mm(tile_norm(s["fused"], 4))),
    "I''_tile8": same(lambda s: mm(tile_norm(s["fused"], 8))),
    "I''_rank3": same(lambda s: rank(s["fused"], 3)),
}
ROWS = ["raw", "clahe", "clahe_s3", "clahe_s5", "nu", "I''", "I''_before", "I''_clahe"]


def load_camera(root: Path, name: str, width: int) -> tuple[list[str], Image]:
    seq = tilde_cameras(root / "webcam_tilde", [name])[name]
    idx = pick_frames(list(seq.stems))
    sub = seq.subset(idx)
    images = sub.load(width)
    with torch.no_grad():
        nu = IlluminationInvariant(output="nu")(images)
        fused = IlluminationInvariant()(images)
        extra = {
            "fused_sr": IlluminationInvariant(fusion=FusionSettings(shadow_compensation=1.0))(images),
            "fused_w": IlluminationInvariant(fusion=FusionSettings(weights=(1.0, 0.5)))(images),
            "nu_c1": IlluminationInvariant(WienerSettings(cutoff=1.0), output="nu")(images),
            "nu_c5": IlluminationInvariant(WienerSettings(cutoff=5.5), output="nu")(images),
            "nu_c8": IlluminationInvariant(WienerSettings(cutoff=8.0), output="nu")(images),
        }
    mu = represent("mu", images)
    grey = represent("raw", images)
    log = represent("log", images)
    stack = {
        "grey_u8": (grey.clamp(0, 1) * 255 + 0.5).to(torch.uint8)[:, 0].numpy(),
        "nu": nu[:, 0].float().numpy(),
        "fused": fused[:, 0].float().numpy(),
        "mu": mu[:, 0].numpy(),
        "log": log[:, 0].numpy(),
        **{k: v[:, 0].float().numpy() for k, v in extra.items()},
    }
    return list(sub.stems), stack


def score_camera(stack: Image, cands: dict[str, Candidate]) -> dict[str, dict[str, list[int]]]:
    n = len(stack["nu"])
    out: dict[str, dict[str, list[int]]] = {}
    seen: dict[bytes, str] = {}
    for name, cand in cands.items():
        imgs = [cand({k: v[i] for k, v in stack.items()}) for i in range(n)]
        key = hashlib.sha1(b"".join(d.tobytes() + e.tobytes() for d, e in imgs)).digest()
        if key in seen:  # the same 8-bit images as an earlier candidate (e.g. I'' = nu without shadow evidence)
            out[name] = out[seen[key]]
            continue
        seen[key] = name
        out[name] = {}
        for det, k in DETECTORS.items():
            feats = [detect_features(d, e, det, k) for d, e in imgs]
            goods = []
            for i, j in PAIRS:
                m = match_features(feats[i], feats[j], 0.8)
                goods.append(int((np.linalg.norm(m.points_a - m.points_b, axis=1) < TOLERANCE).sum()) if len(m) else 0)
            out[name][det] = goods
    return out


PAIRS = [(i, j) for i in range(FRAMES) for j in range(i + 1, FRAMES)]

#: What changes across each camera's 8 frames (checked by eye).
CONDITIONS = {
    "chamonix": "daylight only: dawn, fog, sun with moving mountain and roof shadows, low evening sun",
    "courbevoie": "night under sodium street lamps, overcast dawn, sun with moving cast shadows, dull evening",
    "frankfurt": "night city lights (2), blue hour with lamps, night haze, clear, overcast and sunny day",
}


def train_score(scores: dict, cand: str, cams: list[str]) -> float:
    vals = []
    for c in cams:
        for det in ("sift", "orb"):
            a, b = sum(scores[c][cand][det]), sum(scores[c]["clahe"][det])
            vals.append(math.log(max(a, 1) / max(b, 1)))
    return float(np.mean(vals))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=Path("../shared/data"))
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--explored", action="store_true", help="also run the local normalisations and references")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    print(f"{platform.processor() or platform.machine()}, torch {torch.__version__}, opencv {cv2.__version__}, 1 thread")
    cands = {**BASELINES, **CANDIDATES, **SMOOTHED_CLAHE, "I''_clahe": EXPLORED["I''_clahe"]}
    if args.explored:
        cands |= {**REFERENCE, **EXPLORED}
    scores, frames = {}, {}
    for cam in CAMERAS:
        t0 = time.time()
        frames[cam], stack = load_camera(args.root, cam, args.width)
        scores[cam] = score_camera(stack, cands)
        print(f"{cam}: frames {', '.join(frames[cam])} ({time.time() - t0:.0f} s)", file=sys.stderr)
        for name in cands:
            print(
                f"  {name:16s} "
                + "  ".join(
                    f"{d} {sum(scores[cam][name][d]):5d} ({sum(scores[cam][name][d]) / max(sum(scores[cam]['clahe'][d]), 1):.2f}x)"
                    for d in DETECTORS
                ),
                file=sys.stderr,
            )
    eligible = [c for c in CANDIDATES if c in cands]
    folds = {}
    for held in CAMERAS:
        train = [c for c in CAMERAS if c != held]
        ranked = sorted(eligible, key=lambda c: -train_score(scores, c, train))
        folds[held] = {"train": train, "choice": ranked[0], "train_score": train_score(scores, ranked[0], train),
                       "runners_up": ranked[1:4]}
        print(f"held out {held}: chosen on {' + '.join(train)} -> {ranked[0]} "
              f"(training score {folds[held]['train_score']:.3f}; next {', '.join(ranked[1:4])})")
    picks = [f["choice"] for f in folds.values()]
    common = max(set(picks), key=picks.count)
    final = common if picks.count(common) > 1 else max(folds.values(), key=lambda f: f["train_score"])["choice"]
    print(f"default (most folds' pick): {final}\n")
    table = report(scores, folds, final, [c for c in ROWS if c in cands], frames)
    if args.json:
        args.json.write_text(json.dumps(
            {"protocol": __doc__.split("\n\n")[1].replace("\n", " "), "conditions": CONDITIONS, "frames": frames,
             "folds": folds, "default": final, "table": table, "correct_matches_per_pair": scores}, indent=1) + "\n")
    return 0


def report(scores: dict, folds: dict, final: str, rows: list[str], frames: dict) -> list[dict]:
    """Print and return the held-out table: per camera and detector, correct matches and the ratio to CLAHE."""
    table = []
    for det, keep in DETECTORS.items():
        print(f"{det.upper()} ({keep} keypoints): correct matches over 28 pairs (x CLAHE)\n")
        print("| held-out camera (conditions) | " + " | ".join(rows) + f" | default {final} | chosen in the fold |")
        print("|---" * (len(rows) + 3) + "|")
        for cam in CAMERAS:
            clahe = sum(scores[cam]["clahe"][det])
            cells = {r: sum(scores[cam][r][det]) for r in rows}
            cells["default"] = sum(scores[cam][final][det])
            pick = folds[cam]["choice"]
            cells["chosen"] = sum(scores[cam][pick][det])
            text = [f"{v} ({v / clahe:.2f}x)" for v in cells.values()]
            print(f"| {cam} ({CONDITIONS[cam]}) | " + " | ".join(text[:-1]) + f" | {pick}: {text[-1]} |")
            table.append({"detector": det, "camera": cam, "chosen": pick,
                          **{k: {"correct": v, "x_clahe": round(v / clahe, 3)} for k, v in cells.items()}})
        mean = np.mean([t["chosen"]["x_clahe"] for t in table if t["detector"] == det])
        print(f"\nmean over held-out cameras of the fold's choice: {mean:.2f}x CLAHE\n")
    for cam in CAMERAS:
        for det in DETECTORS:
            ours, base = scores[cam][folds[cam]["choice"]][det], scores[cam]["clahe"][det]
            worst = sorted(range(len(ours)), key=lambda k: ours[k] - base[k])[:3]
            print(f"{cam} {det}: pairs won {sum(o > b for o, b in zip(ours, base))}/28, lost "
                  f"{sum(o < b for o, b in zip(ours, base))}; worst " + ", ".join(
                      f"{time_of_day(frames[cam][PAIRS[k][0]])[:4]} x {time_of_day(frames[cam][PAIRS[k][1]])[:4]} "
                      f"{ours[k]} vs {base[k]}" for k in worst))
    return table


if __name__ == "__main__":
    raise SystemExit(main())
