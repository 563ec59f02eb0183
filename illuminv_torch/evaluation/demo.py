"""The ``illuminv demo`` report: before/after images and a headline table on the bundled sample.

The sample (``illuminv_torch/sample_data``, see its ``ATTRIBUTION.md``) holds the 100 held-out Gardens Point
places (Image100-199) of ``day_right`` and ``night_right`` (320 px wide), 6 Frankfurt and 3 Courbevoie TILDE
webcam frames including night (480 px wide) and 2 shadow photos. The demo computes, per representation,
Recall@1/5 and the precision-recall AUC of night -> day place recognition (thumbnail ZNCC), the TILDE place
separation :math:`d'` and the correct SIFT matches of TILDE night vs day frames, and writes ``report.md``,
``metrics.json`` and PNG figures laid out for a Markdown viewer: one grid of panels per input image (each
representation named in words, its code name in small print, :math:`I'` included), the similarity matrices on
one colour scale with the true places outlined, and one titled, counted match drawing per representation.
Every metric is defined in the report next to the table; paths in it are relative.

Sample size: with 100 places one place is 0.01 of Recall@1. On this sample the Recall@1 column agrees in
direction with the full-data results of ``docs/results.md`` (the default layer's :math:`\\nu` and :math:`I''`
find about three times as many places as raw, the paper's layer no more than raw); with 8 or 40 frames it did
not. The report says so, with the full-data numbers, before its table.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..data import (
    IMAGE_SUFFIXES,
    DatasetError,
    PlaceRecognitionPairs,
    gardens_point,
    list_images,
    read_image,
    tilde_cameras,
    tilde_night_day_split,
)
from .figures import draw_matches, image_grid, similarity_grid
from .keypoints import evaluate_matching
from .outputs import safe_name, write_json, write_text
from .progress import progress
from .report import markdown_table
from .representations import parse_representation, represent
from .separation import place_separation
from .uint8 import to_uint8
from .vpr import score_vpr

__all__ = ["DEMO_REPRESENTATIONS", "display_name", "run_demo"]

DEMO_REPRESENTATIONS: tuple[str, ...] = ("raw", "stretch", "clahe", "nu", "nu_clahe", "fused", "fused_u8", "paper")
"""The representations the demo compares by default."""

SHOWN_ALWAYS: tuple[str, ...] = ("shadow_free",)
"""Representations the before/after figures show even when not compared in the table (:math:`I'`)."""

_NAMES: dict[str, str] = {
    "raw": "Grey image (luma)",
    "stretch": "Contrast stretch",
    "clahe": "CLAHE (local contrast)",
    "log": "Log grey",
    "maddern": "Maddern 2014 invariant",
    "nu": "Wiener reflectance ν",
    "mu": "Wiener illumination μ",
    "nu_clahe": "CLAHE on 8-bit ν",
    "shadow_free": "Shadow-free invariant I′",
    "fused": "Fused I″ (default layer)",
    "fused_u8": "8-bit output to_uint8(I″)",
    "paper": "The paper's layer I″ (λ = 0.5, eq. 14)",
    "clahe_kornia": "CLAHE (kornia, differentiable)",
    "msr": "Multi-scale retinex",
    "ciconv_w": "CIConv W invariant",
}
_SYMBOLS: dict[str, str] = {"lam": "λ", "gamma": "γ", "mask_sigma": "σ"}
_NEEDS_COLOUR = ("shadow_free", "maddern")  # blank (constant) on achromatic input such as the GP night frames


def display_name(spec: str) -> str:
    """A representation spec in words, for figure titles.

    ``"nu:lam=0.002"`` -> ``"Wiener reflectance ν, λ = 0.002"``.

    Unregistered names and unknown keys are shown as written.
    """
    try:
        name, kwargs = parse_representation(spec)
    except ValueError:
        return spec
    words = _NAMES.get(name, name)
    if not kwargs and name == "nu":
        return f"{words}, default cut-off"
    args = ", ".join(f"{_SYMBOLS.get(k, k)} = {v:g}" for k, v in kwargs.items())
    return f"{words}, {args}" if args else words


def _rgb8(image: torch.Tensor) -> np.ndarray:
    return (image.permute(1, 2, 0).clamp(0, 1).numpy() * 255 + 0.5).astype(np.uint8)


def _shown(sample: Path) -> str:
    """The sample folder as the report names it: never an absolute path of this machine."""
    bundled = Path(__file__).resolve().parents[1] / "sample_data"
    if sample.resolve() == bundled:
        return "illuminv_torch/sample_data (shipped with the package)"
    try:
        return os.path.relpath(sample)
    except ValueError:  # another drive (Windows): the folder's name only
        return sample.name


def run_demo(sample: str | Path, out: str | Path, representations: Sequence[str] = DEMO_REPRESENTATIONS) -> Path:
    """Run the demo on ``sample`` and write the report into ``out``.

    Args:
        sample: the sample folder (with ``gardens_point/``, ``tilde/`` and ``shadow/``).
        out: output folder (created; existing files of the same names are replaced atomically).
        representations: representation specs to compare; the first is the baseline of the ratios.

    Returns:
        The path of ``report.md``.

    Raises:
        DatasetError: the sample folder or one of its parts is missing.
    """
    sample, out = Path(sample), Path(out)
    if not sample.is_dir():
        raise DatasetError(f"sample folder not found: {sample}")
    start = time.monotonic()
    gp = gardens_point(sample / "gardens_point", "day_right", "night_right")
    day, night = gp.reference.load(320), gp.query.load(320)
    cams = tilde_cameras(sample / "tilde")
    cam_images = {n: s.load(480) for n, s in cams.items()}
    try:
        shadow_paths = list_images(sample / "shadow")  # missing folder, not a folder or no image file
    except DatasetError:
        raise DatasetError(
            f"no shadow photos (files ending {', '.join(IMAGE_SUFFIXES)}, any case) in {sample / 'shadow'}"
        ) from None
    shadow = read_image(shadow_paths[0], 320)[None]

    night_cam = next((n for n, s in cams.items() if tilde_night_day_split(n, s)[0]), None)
    if night_cam is None:
        raise DatasetError(f"no TILDE camera in {sample / 'tilde'} has a listed night frame")
    night_index = tilde_night_day_split(night_cam, cams[night_cam])[0][0]
    place = len(gp.query) // 4  # a place away from the start of the traverse
    scenes = {
        "gp_day": (f"Gardens Point by day ({gp.reference.paths[place].stem})", day[place]),
        "gp_night": (f"Gardens Point by night, same place ({gp.query.paths[place].stem})", night[place]),
        "tilde_night": (
            f"TILDE webcam {night_cam} at night ({cams[night_cam].paths[night_index].stem})",
            cam_images[night_cam][night_index],
        ),
        "shadow": (f"Photo with a hard shadow ({shadow_paths[0].stem})", shadow[0]),
    }
    panels: dict[str, list[np.ndarray]] = {label: [_rgb8(image)] for label, (_, image) in scenes.items()}
    shown = [*representations, *(s for s in SHOWN_ALWAYS if s not in representations)]

    per_spec = len(day) + len(night) + sum(len(x) for x in cam_images.values())
    rows: list[dict[str, object]] = []
    similarities, match_results = [], []
    for spec in progress(shown, len(shown) * per_spec, "demo", count=lambda _: per_spec):
        rep_night, rep_day = represent(spec, night), represent(spec, day)
        cam_reps = {n: represent(spec, x) for n, x in cam_images.items()}
        for label, rep in (
            ("gp_day", rep_day[place]),
            ("gp_night", rep_night[place]),
            ("tilde_night", cam_reps[night_cam][night_index]),
            ("shadow", represent(spec, shadow)[0]),
        ):
            panels[label].append(to_uint8(rep))
        if spec not in representations:
            continue
        res = score_vpr(rep_night, rep_day, gp.ground_truth, spec, "thumbnail", 0)
        similarities.append(res)
        sep = place_separation(cam_reps, spec, precomputed=True)
        matches = {}
        for name, seq in cams.items():
            nights, days = tilde_night_day_split(name, seq)
            if nights and days:
                pre = {spec: (cam_reps[name], cam_reps[name])}
                pairs = [(i, j) for i in nights for j in days]
                matches[name] = evaluate_matching(
                    cam_images[name], cam_images[name], pairs, spec, "identity", 3.0, precomputed=pre
                )
        match_results.append(matches)
        good = sum(p.num_good for mr in matches.values() for p in mr.pairs)
        total = sum(len(p.matches) for mr in matches.values() for p in mr.pairs)
        rows.append(
            {
                "representation": spec,
                "GP R@1": res.recall[1],
                "GP R@5": res.recall[5],
                "GP AUC": res.pr.auc,
                "TILDE d'": sep.d_prime,
                "TILDE correct matches": good,
                "correct fraction": good / total if total else 0.0,
            }
        )

    grids = []
    for label, (caption, _) in scenes.items():
        path = out / f"before_after_{label}.png"
        titles = ["Input (RGB)"] + [display_name(s) for s in shown]
        notes = ["input"] + [
            f"{s}  (blank: no colour in a grey image)" if s in _NEEDS_COLOUR and not p.any() else s
            for s, p in zip(shown, panels[label][1:], strict=True)
        ]
        image_grid(panels[label], titles, notes, path, title=caption)
        grids.append((caption, path.name))
    similarity_grid(
        [r.similarity for r in similarities],
        [f"{display_name(r.representation)}\nR@1 = {r.recall[1]:.2f}" for r in similarities],
        gp.ground_truth,
        out / "gp_similarity.png",
        title=f"Night query x day reference similarity, {len(gp.query)} Gardens Point places "
        "(the true place lies between the red lines)",
    )
    match_files = _match_drawings(match_results, representations, cams, out)

    lines = _report(sample, gp, cams, rows, representations, grids, match_files, time.monotonic() - start)
    write_json(out / "metrics.json", {"command": "demo", "sample": _shown(sample), "results": rows})
    return write_text(out / "report.md", "\n".join(lines) + "\n")


def _match_drawings(match_results: list, representations: Sequence[str], cams: dict, out: Path) -> list[str]:
    """One titled drawing per representation, all of the same night/day pair (the baseline's best), so that
    the drawings compare; returns the file names."""
    first = next((mr for mr in match_results[0].values()), None)
    if first is None:
        return []
    cam = next(iter(match_results[0]))
    best = max(range(len(first.pairs)), key=lambda k: first.pairs[k].num_good)
    files = []
    for spec, matches in zip(representations, match_results, strict=True):
        mr = matches[cam]
        pair = mr.pairs[best]
        a, b = (cams[cam].paths[i].stem for i in pair.pair)
        name = f"tilde_matches_{safe_name(spec)}.png"
        draw_matches(
            mr.images_a[pair.pair[0]],
            mr.images_b[pair.pair[1]],
            pair,
            out / name,
            title=f"{display_name(spec)}: TILDE {cam}, night {a} (left) vs day {b} (right)",
        )
        files.append(name)
    return files


def _report(
    sample: Path,
    gp: PlaceRecognitionPairs,
    cams: dict,
    rows: list[dict[str, object]],
    representations: Sequence[str],
    grids: list[tuple[str, str]],
    match_files: list[str],
    seconds: float,
) -> list[str]:
    n = len(gp.query)
    base = rows[0]
    frames = sum(len(s) for s in cams.values())
    lines = [
        "# illuminv demo report",
        "",
        f"Sample: `{_shown(sample)}` (sources and licences in its ATTRIBUTION.md). Ran in {seconds:.1f} s.",
        "",
        "## Headline table",
        "",
        (
            f"**Read this first.** The sample is small: {n} Gardens Point places, so one place is "
            f"{1 / n:.3f} of R@1 and a difference of one or two places is noise; {frames} TILDE webcam frames. "
            "For conclusions use the full data (docs/results.md in the repository, Gardens Point day_right -> "
            "night_right, 100 held-out queries, thumbnail R@1: raw 0.05, CLAHE 0.06, the paper's layer 0.05, "
            "ν of the default layer 0.15, I″ of the default layer 0.16). "
            + (
                "On this bundled sample the Gardens Point R@1 column agrees with those in direction: the default "
                "layer's ν and I″ find about three times as many places as raw, the paper's layer no more than "
                "raw (the test suite checks this)."
                if _shown(sample).endswith("(shipped with the package)")
                else "Your own sample's numbers may point elsewhere: compare directions, not values."
            )
        ),
        "",
        "What the columns mean:",
        "",
        (
            "* **GP R@1**, **GP R@5** (Gardens Point Recall@1 / @5): the fraction of night_right query frames "
            "whose most similar (top 5 most similar) day_right frame is the same place. Similarity: zero-mean "
            "normalised cross-correlation (ZNCC) of 64 x 32 thumbnails of the representation at 320 px width; "
            f"ground truth: the same frame number. 1 is perfect; chance is about 1 / {n}."
        ),
        (
            "* **GP AUC**: the area under the precision-recall curve of the same night -> day matching (each "
            "query accepts its best match when the similarity clears a threshold swept over all values; "
            "precision: the fraction of accepted matches that are correct, recall: the fraction of queries "
            "correctly matched). 1 is perfect."
        ),
        (
            "* **TILDE d'**: how well the webcam images separate places: (mean within-camera ZNCC - mean "
            f"between-camera ZNCC) / the pooled standard deviation, over the frames of {', '.join(cams)}. "
            "Larger is better; 0 means no separation."
        ),
        (
            "* **TILDE correct matches**: SIFT keypoints matched (Lowe ratio test 0.8) between the night and the "
            "day frames of one fixed webcam whose positions agree within 3 px, summed over all night x day "
            "pairs; **correct fraction**: those / all matches."
        ),
        "",
        markdown_table(rows, list(rows[0])),
        f"Each representation relative to `{base['representation']}` "
        f"({display_name(str(base['representation']))}): "
        + ", ".join(
            f"`{r['representation']}` R@1 x{_ratio(r['GP R@1'], base['GP R@1'])}, "
            f"correct matches x{_ratio(r['TILDE correct matches'], base['TILDE correct matches'])}"
            for r in rows[1:]
        )
        + ".",
        "",
        "## Before / after",
        "",
        (
            "Each panel is one representation of the same input, converted to 8 bits for display (each "
            "panel's 0.5th..99.5th percentile stretched to black..white); its code name (for `-r` / "
            "`--representations`) is in small print."
        ),
        "",
    ]
    for caption, name in grids:
        lines += [f"![{caption}]({name})", ""]
    lines += [
        "## Similarity matrices (night queries x day references)",
        "",
        (
            "Each row is one night query; its similarities to all day references are standardised (z-score) "
            "so that one colour scale serves every panel. The true place of each query lies between the two "
            "red lines: a bright diagonal there means the representation recognises places; R@1 counts the "
            "rows whose brightest cell is the true one."
        ),
        "",
        "![similarity matrices](gp_similarity.png)",
        "",
        "## TILDE night vs day matches",
        "",
        "The same night/day pair for every representation; green: correct within 3 px, red: wrong.",
        "",
    ]
    lines += [f"![{display_name(s)}]({f})" for s, f in zip(representations, match_files, strict=False)]
    return lines


def _ratio(value: object, base: object) -> str:
    v, b = float(value), float(base)  # type: ignore[arg-type]
    return f"{v / b:.1f}" if b > 0 else "inf" if v > 0 else "n/a"
