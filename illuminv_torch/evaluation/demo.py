"""The ``illuminv demo`` report: the default layer next to raw and CLAHE, by day and by night, and a headline table.

The sample (``illuminv_torch/sample_data``, see its ``ATTRIBUTION.md``) holds the 100 held-out Gardens Point
places (Image100-199) of ``day_right`` and ``night_right`` (320 px wide), 6 Frankfurt and 3 Courbevoie TILDE
webcam frames including night (480 px wide) and 2 shadow photos. The demo computes, per representation,
Recall@1/5 and the precision-recall AUC of night -> day place recognition (thumbnail ZNCC), the TILDE place
separation :math:`d'` and the correct SIFT matches of TILDE night vs day frames (total and median per pair),
and writes ``report.md``, ``metrics.json`` and PNG figures laid out for a Markdown viewer. The figures show
:data:`FIGURE_REPRESENTATIONS` (the default layer's :math:`I''` next to the grey image and CLAHE): one
Gardens Point place and one TILDE camera, each representation by day and by night side by side; the shadow
photo; the similarity matrices on one colour scale with the true places outlined; and the SIFT matches of each
on one named night/day pair, the median pair of :data:`KEYPOINT_REPRESENTATION` (one parameter of
:func:`run_demo`), whose count is the table's median per pair. Every metric is defined in the report next to
the table; paths in it are relative; the report gives one duration (also in ``metrics.json``).

Sample size: with 100 places one place is 0.01 of Recall@1. On this sample the Recall@1 column agrees in
direction with the full-data results of ``docs/results.md`` (the default layer's :math:`\\nu` and :math:`I''`
find about three times as many places as raw, the paper's layer no more than raw); with 8 or 40 frames it did
not. The report says so before its table.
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
from .keypoints import MatchResult, PairScore, evaluate_matching
from .outputs import safe_name, write_json, write_text
from .progress import progress
from .report import markdown_table
from .representations import parse_representation, represent
from .separation import place_separation
from .uint8 import to_uint8
from .vpr import score_vpr

__all__ = ["DEMO_REPRESENTATIONS", "display_name", "run_demo"]

DEMO_REPRESENTATIONS: tuple[str, ...] = ("raw", "stretch", "clahe", "nu", "nu_clahe", "fused", "keypoint", "paper")
"""The representations the demo compares by default."""

FIGURE_REPRESENTATIONS: tuple[str, ...] = ("raw", "clahe", "fused")
"""What the figures show: the default layer's output next to the grey image and CLAHE (computed for the figures
when the table does not compare them)."""

KEYPOINT_REPRESENTATION = "keypoint"
"""The representation whose per-pair SIFT matches pick the pair that the match figures draw (its median pair)."""

MATCH_REPRESENTATIONS: tuple[str, ...] = ("raw", "clahe", KEYPOINT_REPRESENTATION)
"""What the match figures draw: the keypoint output next to the grey image and CLAHE."""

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
    "keypoint": "Keypoint output keypoint_image",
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


def run_demo(
    sample: str | Path,
    out: str | Path,
    representations: Sequence[str] = DEMO_REPRESENTATIONS,
    shown: Sequence[str] = FIGURE_REPRESENTATIONS,
    keypoints: str = KEYPOINT_REPRESENTATION,
    matched: Sequence[str] = MATCH_REPRESENTATIONS,
) -> Path:
    """Run the demo on ``sample`` and write the report into ``out``.

    Args:
        sample: the sample folder (with ``gardens_point/``, ``tilde/`` and ``shadow/``).
        out: output folder (created; existing files of the same names are replaced atomically).
        representations: representation specs to compare in the table; the first is the baseline of the ratios.
        shown: the representations the figures show, each by day and by night side by side.
        keypoints: the representation whose median TILDE night/day pair (by correct SIFT matches) the match
            figures draw.
        matched: the representations whose matches on that pair are drawn.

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

    splits = [tilde_night_day_split(n, s) for n, s in cams.items()]
    if not any(nights for nights, _ in splits):
        raise DatasetError(f"no TILDE camera in {sample / 'tilde'} has a listed night frame")
    if not any(nights and days for nights, days in splits):
        raise DatasetError(f"no TILDE camera in {sample / 'tilde'} has both a listed night frame and a day frame")
    place = len(gp.query) // 4  # a place away from the start of the traverse
    computed = [*representations, *dict.fromkeys(s for s in (*shown, keypoints, *matched) if s not in representations)]
    per_spec = len(day) + len(night) + sum(len(x) for x in cam_images.values())
    reps: dict[str, dict[str, torch.Tensor]] = {}
    rows: list[dict[str, object]] = []
    similarities, matches = {}, {}
    for spec in progress(computed, len(computed) * per_spec, "demo", count=lambda _: per_spec, timed=False):
        rep_night, rep_day = represent(spec, night), represent(spec, day)
        cam_reps = {n: represent(spec, x) for n, x in cam_images.items()}
        reps[spec] = {"gp_day": rep_day[place], "gp_night": rep_night[place], "shadow": represent(spec, shadow)[0]}
        reps[spec] |= {f"tilde_{n}_{i}": r for n, x in cam_reps.items() for i, r in enumerate(x)}
        res = score_vpr(rep_night, rep_day, gp.ground_truth, spec, "thumbnail", 0)
        similarities[spec] = res
        matches[spec] = _tilde_matches(spec, cams, cam_images, cam_reps)
        if spec not in representations:
            continue
        sep = place_separation(cam_reps, spec, precomputed=True)
        goods = [p.num_good for _, _, p in matches[spec]]
        total = sum(len(p.matches) for _, _, p in matches[spec])
        rows.append(
            {
                "representation": spec,
                "GP R@1": res.recall[1],
                "GP R@5": res.recall[5],
                "GP AUC": res.pr.auc,
                "TILDE d'": sep.d_prime,
                "TILDE correct matches": sum(goods),
                "median per pair": _lower_median(goods),
                "correct fraction": sum(goods) / total if total else 0.0,
            }
        )

    k, cam, pair = _median_pair(matches[keypoints])
    a, b = (cams[cam].paths[i].stem for i in pair)
    n_pairs = len(matches[keypoints])
    named = f"pair {k + 1} of {n_pairs}: {cam} night {a} vs day {b}"
    figures = [
        _day_night(
            [day[place], night[place]],
            [reps[s]["gp_day"] for s in shown],
            [reps[s]["gp_night"] for s in shown],
            shown,
            out / "day_night_gardens_point.png",
            f"Gardens Point {gp.reference.paths[place].stem}: day (left), night (right)",
        ),
        _day_night(
            [cam_images[cam][pair[1]], cam_images[cam][pair[0]]],
            [reps[s][f"tilde_{cam}_{pair[1]}"] for s in shown],
            [reps[s][f"tilde_{cam}_{pair[0]}"] for s in shown],
            shown,
            out / "day_night_tilde.png",
            f"TILDE {cam}: day {b} (left), night {a} (right)",
        ),
    ]
    image_grid(
        [_rgb8(shadow[0]), *(to_uint8(reps[s]["shadow"]) for s in shown)],
        ["Input (RGB)", *(display_name(s) for s in shown)],
        ["input", *shown],
        out / "shadow.png",
        columns=2,
        title=f"A photo with a hard shadow ({shadow_paths[0].stem})",
    )
    figures.append(("A photo with a hard shadow", "shadow.png"))
    similarity_grid(
        [similarities[s].similarity for s in shown],
        [f"{display_name(s)}\nR@1 = {similarities[s].recall[1]:.2f}" for s in shown],
        gp.ground_truth,
        out / "gp_similarity.png",
        columns=len(shown),
        title=f"Night query x day reference similarity, {len(gp.query)} Gardens Point places "
        "(the true place lies between the red lines)",
    )
    match_files = []
    for spec in matched:
        _, mr, score = matches[spec][k]
        name = f"tilde_matches_{safe_name(spec)}.png"
        draw_matches(
            mr.images_a[pair[0]],
            mr.images_b[pair[1]],
            score,
            out / name,
            title=f"{display_name(spec)}: TILDE {named}",
        )
        match_files.append((spec, name))
    seconds = time.monotonic() - start
    facts = {"shown": shown, "keypoints": keypoints, "matched": matched, "named": named, "n_pairs": n_pairs}
    lines = _report(sample, gp, cams, rows, representations, figures, match_files, facts, seconds)
    write_json(
        out / "metrics.json",
        {
            "command": "demo",
            "sample": _shown(sample),
            "seconds": round(seconds, 1),
            "match_pair": named,
            "match_pair_counts": [p.num_good for _, _, p in matches[keypoints]],
            "results": rows,
        },
    )
    return write_text(out / "report.md", "\n".join(lines) + "\n")


def _tilde_matches(
    spec: str, cams: dict, cam_images: dict[str, torch.Tensor], cam_reps: dict[str, torch.Tensor]
) -> list[tuple[str, MatchResult, PairScore]]:
    """``(camera, its result, pair)`` for every night x day pair of every TILDE camera, in camera then pair
    order."""
    found = []
    for name, seq in cams.items():
        nights, days = tilde_night_day_split(name, seq)
        if nights and days:
            pre = {spec: (cam_reps[name], cam_reps[name])}
            pairs = [(i, j) for i in nights for j in days]
            mr = evaluate_matching(cam_images[name], cam_images[name], pairs, spec, "identity", 3.0, precomputed=pre)
            found += [(name, mr, p) for p in mr.pairs]
    return found


def _lower_median(values: Sequence[int]) -> int:
    """The middle value, the lower of the two middle ones for an even count (a count some pair has)."""
    return sorted(values)[(len(values) - 1) // 2] if values else 0


def _median_pair(matches: list[tuple[str, MatchResult, PairScore]]) -> tuple[int, str, tuple[int, int]]:
    """``(k, camera, (night, day))``: the ``k``-th pair, whose correct matches are the :func:`_lower_median`
    of all pairs (the first such pair in camera then pair order)."""
    goods = [p.num_good for _, _, p in matches]
    k = goods.index(_lower_median(goods))
    return k, matches[k][0], matches[k][2].pair


def _day_night(
    inputs: list[torch.Tensor],
    days: list[torch.Tensor],
    nights: list[torch.Tensor],
    shown: Sequence[str],
    path: Path,
    title: str,
) -> tuple[str, str]:
    """One figure: the input and each representation in ``shown``, by day (left) and by night (right)."""
    panels = [_rgb8(inputs[0]), _rgb8(inputs[1])]
    titles, notes = ["Input by day (RGB)", "Input by night (RGB)"], ["input", "input"]
    for spec, d, n in zip(shown, days, nights, strict=True):
        panels += [to_uint8(d), to_uint8(n)]
        titles += [f"{display_name(spec)}, day", f"{display_name(spec)}, night"]
        notes += [spec, spec]
    image_grid(panels, titles, notes, path, columns=2, title=title)
    return title, path.name


def _report(
    sample: Path,
    gp: PlaceRecognitionPairs,
    cams: dict,
    rows: list[dict[str, object]],
    representations: Sequence[str],
    figures: list[tuple[str, str]],
    match_files: list[tuple[str, str]],
    facts: dict,
    seconds: float,
) -> list[str]:
    n = len(gp.query)
    base = rows[0]
    frames = sum(len(s) for s in cams.values())
    shown = ", ".join(f"{display_name(s)} (`{s}`)" for s in facts["shown"])
    lines = [
        "# illuminv demo report",
        "",
        f"Sample: `{_shown(sample)}` (sources and licences in its ATTRIBUTION.md). Ran in {seconds:.1f} s.",
        "",
        (
            f"The figures show {shown}: each by day and by night side by side; then the night/day SIFT matches of "
            f"{', '.join(f'`{s}`' for s in facts['matched'])} on one TILDE pair, {facts['named']}, the median of the "
            f"{facts['n_pairs']} pairs by `{facts['keypoints']}`'s correct matches (the table's median per pair)."
        ),
        "",
        "## Headline table",
        "",
        (
            f"**Read this first.** The sample is small: {n} Gardens Point places, so one place is "
            f"{1 / n:.3f} of R@1 and a difference of one or two places is noise; {frames} TILDE webcam frames. "
            "For conclusions use the full-data results (README and docs/results.md in the repository). "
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
            "day frames of one fixed webcam whose positions agree within 3 px, summed over all "
            f"{facts['n_pairs']} night x day pairs; **median per pair**: the middle pair's count (the lower of "
            "the two middle ones for an even number of pairs); **correct fraction**: correct / all matches."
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
        "## By day and by night",
        "",
        (
            "Each panel is converted to 8 bits for display (each panel's 0.5th..99.5th percentile stretched to "
            "black..white); its code name (for `-r` / `--representations`) is in small print."
        ),
        "",
    ]
    for caption, name in figures:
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
        f"The {facts['named']}, for each representation; green: correct within 3 px, red: wrong.",
        "",
    ]
    lines += [f"![{display_name(s)}]({f})" for s, f in match_files]
    return lines


def _ratio(value: object, base: object) -> str:
    v, b = float(value), float(base)  # type: ignore[arg-type]
    return f"{v / b:.1f}" if b > 0 else "inf" if v > 0 else "n/a"
