"""The ``illuminv demo`` report: before/after images and a headline table on the bundled sample.

The sample (``illuminv_torch/sample_data``, see its ``ATTRIBUTION.md``) holds 8 Gardens Point frames of
``day_right`` and the same 8 of ``night_right`` (320 px wide), 6 Frankfurt and 3 Courbevoie TILDE webcam
frames including night (480 px wide) and 2 shadow photos. The demo computes, per representation, Recall@1
of night -> day place recognition (thumbnail ZNCC), the TILDE place separation :math:`d'` and the correct
SIFT matches of TILDE night vs day frames, and writes ``report.md``, ``metrics.json`` and PNG figures.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..data import (
    IMAGE_SUFFIXES,
    DatasetError,
    gardens_point,
    list_images,
    read_image,
    tilde_cameras,
    tilde_night_day_split,
)
from .figures import draw_matches, image_strip, plot_similarity
from .keypoints import evaluate_matching
from .outputs import safe_name, write_json, write_text
from .report import markdown_table
from .representations import represent
from .separation import place_separation
from .uint8 import to_uint8
from .vpr import score_vpr

__all__ = ["DEMO_REPRESENTATIONS", "run_demo"]

DEMO_REPRESENTATIONS: tuple[str, ...] = ("raw", "stretch", "clahe", "nu", "nu_clahe", "fused", "fused_u8", "paper")
"""The representations the demo compares by default."""


def _rgb8(image: torch.Tensor) -> np.ndarray:
    return (image.permute(1, 2, 0).clamp(0, 1).numpy() * 255 + 0.5).astype(np.uint8)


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
    shadows = [read_image(p, 320) for p in shadow_paths]

    night_cam = next((n for n, s in cams.items() if tilde_night_day_split(n, s)[0]), None)
    if night_cam is None:
        raise DatasetError(f"no TILDE camera in {sample / 'tilde'} has a listed night frame")
    night_index = tilde_night_day_split(night_cam, cams[night_cam])[0][0]
    inputs = {
        "gp_day": day[0],
        "gp_night": night[0],
        "tilde_night": cam_images[night_cam][night_index],
        "shadow": shadows[0],
    }
    tiles: dict[str, list[np.ndarray]] = {label: [_rgb8(image)] for label, image in inputs.items()}

    rows: list[dict[str, object]] = []
    for spec in representations:
        rep_night, rep_day = represent(spec, night), represent(spec, day)
        res = score_vpr(rep_night, rep_day, gp.ground_truth, spec, "thumbnail", 0)
        cam_reps = {n: represent(spec, x) for n, x in cam_images.items()}
        for label, rep in (
            ("gp_day", rep_day[0]),
            ("gp_night", rep_night[0]),
            ("tilde_night", cam_reps[night_cam][night_index]),
            ("shadow", represent(spec, shadows[0][None])[0]),
        ):
            tiles[label].append(to_uint8(rep))
        sep = place_separation(cam_reps, spec, precomputed=True)
        match_cells = {}
        for name, seq in cams.items():
            nights, days = tilde_night_day_split(name, seq)
            if nights and days:
                pairs = [(i, j) for i in nights for j in days]
                pre = {spec: (cam_reps[name], cam_reps[name])}
                mr = evaluate_matching(
                    cam_images[name], cam_images[name], pairs, spec, "identity", 3.0, precomputed=pre
                )
                match_cells[name] = mr
        good = sum(p.num_good for mr in match_cells.values() for p in mr.pairs)
        total = sum(len(p.matches) for mr in match_cells.values() for p in mr.pairs)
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
        plot_similarity(res.similarity, out / f"gp_similarity_{safe_name(spec)}.png", f"sample night->day, {spec}")
        first = next(iter(match_cells.values()), None)
        if first is not None:
            best = max(first.pairs, key=lambda p: p.num_good)
            draw_matches(
                first.images_a[best.pair[0]],
                first.images_b[best.pair[1]],
                best,
                out / f"tilde_matches_{safe_name(spec)}.png",
            )

    strips = [
        image_strip(t, ["input", *representations], out / f"before_after_{label}.png")
        for label, t in tiles.items()
    ]

    base = rows[0]
    lines = [
        "# illuminv demo report",
        "",
        f"Sample: `{sample}` (see its ATTRIBUTION.md). Ran in {time.monotonic() - start:.1f} s.",
        "",
        "* **GP R@1 / R@5 / AUC**: Gardens Point night_right queries against day_right references "
        f"({len(gp.query)} frames each, 320 px wide, 64x32 thumbnail ZNCC, exact frame ground truth).",
        f"* **TILDE d'**: separation of within-camera vs between-camera ZNCC over "
        f"{sum(len(s) for s in cams.values())} "
        "webcam frames of " + ", ".join(cams) + ".",
        "* **TILDE correct matches**: SIFT ratio-test matches between night and day frames of a fixed camera "
        "whose keypoints lie within 3 px (identity geometry), summed over pairs.",
        "",
        markdown_table(rows, list(rows[0])),
        f"Baseline `{base['representation']}`: ratios of each representation to it — "
        + ", ".join(
            f"`{r['representation']}` R@1 x{_ratio(r['GP R@1'], base['GP R@1'])}, "
            f"matches x{_ratio(r['TILDE correct matches'], base['TILDE correct matches'])}"
            for r in rows[1:]
        )
        + ".",
        "",
        "This 8-frame sample only shows the pipeline working; see docs/results.md for the full-data tables.",
        "",
        "## Before / after",
        "",
    ]
    lines += [f"![{p.stem}]({p.name})" for p in strips]
    lines += ["", "## Similarity matrices (night queries x day references)", ""]
    lines += [f"![{s}](gp_similarity_{safe_name(s)}.png)" for s in representations]
    lines += ["", "## TILDE night vs day matches (green: correct within 3 px, red: wrong)", ""]
    lines += [f"![{s}](tilde_matches_{safe_name(s)}.png)" for s in representations]
    write_json(out / "metrics.json", {"command": "demo", "sample": str(sample), "results": rows})
    return write_text(out / "report.md", "\n".join(lines) + "\n")


def _ratio(value: object, base: object) -> str:
    v, b = float(value), float(base)  # type: ignore[arg-type]
    return f"{v / b:.1f}" if b > 0 else "inf" if v > 0 else "n/a"
