r"""Off-the-shelf comparison of front ends in front of frozen ImageNet backbones (no training).

Every front end (:class:`~illuminv_torch.frontend.Frontend`) feeds the same frozen EfficientNet-Lite0, -Lite1
and -Lite2 (ImageNet weights from their PyPI wheels, cut at the end of the stride-16 stage,
:class:`~illuminv_torch.training.model.EfficientNetLite`), whose feature map is GeM-pooled (:math:`p = 3`)
and L2-normalised; images are compared by cosine similarity. The front end's output is computed once per
image and fed to every backbone.

Benchmarks, each with a held-out split (reported) and a disjoint tuning split (for choosing settings;
``--split tuning``):

* Gardens Point ``day_right`` -> ``night_right`` and ``day_left`` -> ``night_right`` (references ->
  queries; frame identity is the ground truth, exact Recall@1 and Recall@5): held-out frames 100-199 (the
  frames the training recipe holds out), tuning frames 0-99. Images ``--width`` px wide. ``GP pairs R@1``
  pools these two with the reverse pairs (night references, day queries): 4 x 100 queries, whose per-query
  hits give each front end's paired bootstrap interval against the best of :data:`BASELINES`
  (:func:`paired_rows`).
* Nordland ``summer`` -> ``winter`` (64 x 32 thumbnails of every 10th frame, upsampled to
  ``--nordland-width`` px so that the stride-16 map is not 4 x 2; exact frame identity, Recall@1/5):
  held-out the second half of the route, tuning the first half, every ``--nordland-step``-th frame of it
  (references and queries alike).
* TILDE webcams (each fixed camera is one place): :math:`d'` of the within- vs between-camera similarities
  (:func:`~illuminv_torch.evaluation.d_prime`): held-out the even-numbered frames of every camera, tuning the
  odd-numbered ones.

Learnable front ends (``ciconv_w``, ``learnable``) are measured at their initial values (so ``learnable``
equals ``default``; it is not in the default list).

Run: ``OMP_NUM_THREADS=1 python -m illuminv_torch.training.offshelf --root ../shared/data --out DIR``
(the table on stdout; ``DIR/offshelf.json`` and the bar chart ``DIR/offshelf.png`` with ``--out``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from ..data import ImageSequence, gardens_point_root, nordland, tilde_cameras
from ..evaluation import (
    d_prime,
    markdown_table,
    paired_ratio_interval,
    positives_from_ground_truth,
    recall_at_k,
    top1_hits,
    within_between,
)
from ..evaluation.figures import plot_metric_bars
from ..evaluation.outputs import write_json
from ..frontend import SCALINGS, Frontend
from .model import EFFICIENTNET_LITE, EfficientNetLite, GeM

__all__ = [
    "BASELINES",
    "OFFSHELF_BACKBONES",
    "OFFSHELF_FRONTENDS",
    "Benchmarks",
    "benchmark_metrics",
    "descriptors",
    "frontend_outputs",
    "load_benchmarks",
    "main",
    "offshelf_rows",
    "paired_rows",
    "recall_pair",
    "tilde_d_prime",
]

#: The front ends compared by default (``learnable`` at its initial values is ``default``, so it is left out).
OFFSHELF_FRONTENDS: tuple[str, ...] = ("rgb", "grey", "clahe", "clahe_kornia", "ciconv_w", "paper", "default")
#: The backbones compared by default (names of :data:`~illuminv_torch.training.model.EFFICIENTNET_LITE`).
OFFSHELF_BACKBONES: tuple[str, ...] = tuple(EFFICIENTNET_LITE)
#: Gardens Point reference traverses; the query traverse is ``night_right``.
GARDENS_POINT_REFERENCES: tuple[str, ...] = ("day_right", "day_left")
#: Metric columns of a row, in table order.
METRICS: tuple[str, ...] = (
    "GP dr R@1", "GP dr R@5", "GP dl R@1", "GP dl R@5", "GP pairs R@1", "Nordland R@1", "Nordland R@5", "TILDE d'",
)  # fmt: skip
#: The field front ends every other one is compared with, paired by query (:func:`paired_rows`).
BASELINES: tuple[str, ...] = ("rgb", "clahe", "ciconv_w")


@dataclass
class Benchmarks:
    """The images of one split of every benchmark, RGB in :math:`[0, 1]`, :math:`(N, 3, H, W)` each.

    Attributes:
        split: ``"heldout"`` or ``"tuning"``.
        gardens_point: ``day_right``, ``day_left`` (references) and ``night_right`` (queries), frame ``i`` of
            each the same place.
        nordland: ``summer`` (references) and ``winter`` (queries), frame ``i`` of both the same place, or
            empty (not measured).
        tilde: camera name -> its frames, or empty (not measured).
        description: what was loaded, for the report.
    """

    split: str
    gardens_point: dict[str, torch.Tensor]
    nordland: dict[str, torch.Tensor]
    tilde: dict[str, torch.Tensor]
    description: str


def load_benchmarks(
    root: Path,
    split: str = "heldout",
    width: int = 320,
    nordland_width: int = 128,
    nordland_step: int = 2,
    with_nordland: bool = True,
    with_tilde: bool = True,
    limit: int | None = None,
) -> Benchmarks:
    """Load one split (see the module docstring) of Gardens Point, Nordland and TILDE.

    Args:
        root: the shared data folder.
        split: ``"heldout"`` (reported) or ``"tuning"``.
        width: Gardens Point and TILDE images are resized to this width.
        nordland_width: Nordland thumbnails are resized to this width.
        nordland_step: every ``nordland_step``-th frame of the half route is used.
        with_nordland: load Nordland.
        with_tilde: load TILDE.
        limit: at most this many frames of each traverse, season and camera (quick checks); ``None``: all.

    Returns:
        The images.

    Raises:
        ValueError: ``split`` is neither ``"heldout"`` nor ``"tuning"``.
    """
    if split not in ("heldout", "tuning"):
        raise ValueError(f"split must be 'heldout' or 'tuning', got {split!r}")
    held = split == "heldout"
    gp = gardens_point_root(root / "gardens_point")
    frames = (range(100, 200) if held else range(100))[:limit]
    gardens = {
        name: ImageSequence.from_folder(gp / name).subset(frames).load(width)
        for name in (*GARDENS_POINT_REFERENCES, "night_right")
    }
    parts = [f"Gardens Point frames {frames.start}-{frames.stop - 1}"]
    route: dict[str, torch.Tensor] = {}
    if with_nordland:
        pairs = nordland(root / "nordland_64x32")
        half = len(pairs.query) // 2
        pick = list(range(half, len(pairs.query)) if held else range(half))[::nordland_step][:limit]
        route = {
            "summer": pairs.reference.subset(pick).load(nordland_width),
            "winter": pairs.query.subset(pick).load(nordland_width),
        }
        parts.append(f"Nordland {'second' if held else 'first'} half, every {nordland_step}: {len(pick)} frames")
    cameras: dict[str, torch.Tensor] = {}
    if with_tilde:
        for name, seq in tilde_cameras(root / "webcam_tilde").items():
            cameras[name] = seq.subset(range(0 if held else 1, len(seq), 2)[:limit]).load(width)
        parts.append(
            f"TILDE {'even' if held else 'odd'} frames: " + ", ".join(f"{n} {len(v)}" for n, v in cameras.items())
        )
    return Benchmarks(split, gardens, route, cameras, "; ".join(parts))


def frontend_outputs(frontend: Frontend, images: torch.Tensor, batch: int = 25) -> torch.Tensor:
    """The front end's output for every image, without gradients.

    Args:
        frontend: the front end (3 channels).
        images: RGB in :math:`[0, 1]`, :math:`(N, 3, H, W)`.
        batch: images per call.

    Returns:
        :math:`(N, 3, H, W)`.
    """
    with torch.no_grad():
        return torch.cat([frontend(images[i : i + batch]) for i in range(0, len(images), batch)])


def descriptors(backbone: nn.Module, inputs: torch.Tensor, batch: int = 25) -> torch.Tensor:
    """Backbone -> GeM (:math:`p = 3`) -> L2, without gradients.

    Args:
        backbone: e.g. :class:`~illuminv_torch.training.model.EfficientNetLite`.
        inputs: front-end outputs, :math:`(N, 3, H, W)`.
        batch: images per forward pass.

    Returns:
        L2-normalised descriptors, :math:`(N, D)`.
    """
    pool = GeM()
    with torch.no_grad():
        parts = [F.normalize(pool(backbone(inputs[i : i + batch])), dim=1) for i in range(0, len(inputs), batch)]
    return torch.cat(parts)


def recall_pair(reference: torch.Tensor, query: torch.Tensor, ks: Sequence[int] = (1, 5)) -> dict[int, float]:
    """Recall@K of query descriptors against reference descriptors with the same index (exact ground truth).

    Args:
        reference: L2-normalised reference descriptors, :math:`(N, D)`.
        query: query descriptors; query ``i`` shows the place of reference ``i``, :math:`(N, D)`.
        ks: the K of Recall@K.

    Returns:
        ``{K: recall}``.
    """
    sim = query @ reference.T
    return recall_at_k(sim, positives_from_ground_truth(torch.arange(len(query)), sim.shape[1]), ks)


def tilde_d_prime(descs: dict[str, torch.Tensor]) -> float:
    """:math:`d'` of within- vs between-camera cosine similarities (each camera one place).

    Args:
        descs: camera name -> L2-normalised descriptors of its frames, :math:`(N_c, D)`.

    Returns:
        :math:`d'`.
    """
    labels = [name for name, d in descs.items() for _ in range(len(d))]
    d = torch.cat(list(descs.values()))
    return d_prime(*within_between(d @ d.T, labels))


def benchmark_metrics(
    gardens_point: dict[str, torch.Tensor], nordland: dict[str, torch.Tensor], tilde: dict[str, torch.Tensor]
) -> dict[str, object]:
    """The :data:`METRICS` of one front end and backbone from its descriptors (``None`` where a benchmark is
    empty).

    Args:
        gardens_point: ``day_right``, ``day_left`` and ``night_right`` descriptors (frame ``i`` the same place).
        nordland: ``summer`` and ``winter`` descriptors, or empty.
        tilde: camera name -> descriptors of its frames, or empty.

    Returns:
        Gardens Point Recall@1/5 for both references, the pooled Recall@1 of the four pairs and its per-query
        ``hits`` (day -> night for both references, then night -> day), Nordland Recall@1/5 and TILDE
        :math:`d'`.
    """
    out: dict[str, object] = {}
    night = gardens_point["night_right"]
    for ref, tag in zip(GARDENS_POINT_REFERENCES, ("dr", "dl"), strict=True):
        recall = recall_pair(gardens_point[ref], night)
        out[f"GP {tag} R@1"], out[f"GP {tag} R@5"] = recall[1], recall[5]
    directions = [(gardens_point[r], night) for r in GARDENS_POINT_REFERENCES]
    directions += [(night, gardens_point[r]) for r in GARDENS_POINT_REFERENCES]
    hits = [h for ref, query in directions for h in top1_hits(query @ ref.T, torch.arange(len(query)))]
    out["GP pairs R@1"], out["hits"] = sum(hits) / len(hits), hits
    recall = recall_pair(nordland["summer"], nordland["winter"]) if nordland else {}
    out["Nordland R@1"], out["Nordland R@5"] = recall.get(1), recall.get(5)
    out["TILDE d'"] = tilde_d_prime(tilde) if tilde else None
    return out


def offshelf_rows(
    frontends: Sequence[str], backbones: Sequence[str], data: Benchmarks, scaling: str = "standard"
) -> list[dict[str, object]]:
    """One row per backbone and front end: ``backbone``, ``frontend``, the :data:`METRICS` (``None`` where a
    benchmark was not loaded) and ``seconds`` (front end and backbone time of that row).

    Args:
        frontends: front end names (see :class:`~illuminv_torch.frontend.Frontend`).
        backbones: backbone names (keys of :data:`~illuminv_torch.training.model.EFFICIENTNET_LITE`).
        data: the benchmark images.
        scaling: the single-channel front ends' scaling (see :class:`~illuminv_torch.frontend.Frontend`).

    Returns:
        The rows, backbone-major, in the order given.
    """
    nets = {name: EfficientNetLite(EFFICIENTNET_LITE[name]) for name in backbones}
    rows = {(b, f): {"backbone": b, "frontend": f, "seconds": 0.0} for b in backbones for f in frontends}
    began = time.monotonic()
    for kind in frontends:
        frontend = Frontend(kind, scaling=scaling).eval()
        sets = {"gp": data.gardens_point, "nordland": data.nordland, "tilde": data.tilde}
        for key, images in sets.items():
            for name, batch in images.items():
                start = time.monotonic()
                inputs = frontend_outputs(frontend, batch)
                share = (time.monotonic() - start) / len(nets)
                for b, net in nets.items():
                    start = time.monotonic()
                    rows[b, kind].setdefault(key, {})[name] = descriptors(net, inputs)  # type: ignore[index]
                    rows[b, kind]["seconds"] += share + time.monotonic() - start  # type: ignore[operator]
        print(f"  {kind}: {time.monotonic() - began:.0f} s", file=sys.stderr, flush=True)
        for b in backbones:
            row = rows[b, kind]
            descs = (row.pop("gp"), row.pop("nordland", {}), row.pop("tilde", {}))
            row.update(benchmark_metrics(*descs))  # type: ignore[arg-type]
            row["seconds"] = round(float(row["seconds"]), 1)  # type: ignore[arg-type]
    return [{k: row[k] for k in ("backbone", "frontend", *METRICS, "seconds", "hits")} for row in rows.values()]


def paired_rows(rows: Sequence[dict[str, object]], level: float = 0.95) -> list[dict[str, object]]:
    """Every front end outside :data:`BASELINES` against the best baseline of its backbone, per metric.

    Args:
        rows: the rows of :func:`offshelf_rows` (with ``hits``; at least one baseline per backbone).
        level: coverage of the bootstrap interval.

    Returns:
        One row per backbone and front end: the best baseline in ``GP pairs R@1`` and the ratio to it with its
        paired bootstrap interval over the queries (:func:`~illuminv_torch.evaluation.paired_ratio_interval`),
        and the best baseline in TILDE :math:`d'` and the ratio to it (``None`` without TILDE).
    """
    out = []
    for backbone in dict.fromkeys(str(r["backbone"]) for r in rows):
        group = [r for r in rows if r["backbone"] == backbone]
        base = [r for r in group if r["frontend"] in BASELINES]
        if not base:
            continue
        best_gp = max(base, key=lambda r: float(r["GP pairs R@1"]))  # type: ignore[arg-type]
        with_d = [r for r in base if r["TILDE d'"] is not None]
        best_d = max(with_d, key=lambda r: float(r["TILDE d'"])) if with_d else None  # type: ignore[arg-type]
        for row in group:
            if row["frontend"] in BASELINES:
                continue
            interval = paired_ratio_interval(row["hits"], best_gp["hits"], level)  # type: ignore[arg-type]
            entry: dict[str, object] = {
                "backbone": backbone, "frontend": row["frontend"], "GP best baseline": best_gp["frontend"],
                "GP ratio": round(interval.ratio, 3), "GP interval": f"[{interval.low:.3f}, {interval.high:.3f}]",
                "TILDE best baseline": None, "TILDE ratio": None,
            }  # fmt: skip
            if best_d is not None and row["TILDE d'"] is not None:
                entry["TILDE best baseline"] = best_d["frontend"]
                entry["TILDE ratio"] = round(float(row["TILDE d'"]) / float(best_d["TILDE d'"]), 3)  # type: ignore[arg-type]
            out.append(entry)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: print the off-the-shelf table (markdown)."""
    parser = argparse.ArgumentParser(
        prog="python -m illuminv_torch.training.offshelf",
        description="Front ends in front of frozen EfficientNet-Lite0/1/2 + GeM: Gardens Point and Nordland "
        "R@1/5, TILDE d'",
    )
    parser.add_argument("--root", type=Path, default=Path("../shared/data"), help="the shared data folder")
    parser.add_argument("--split", choices=("heldout", "tuning"), default="heldout", help="which frames (heldout)")
    parser.add_argument("--width", type=int, default=320, help="Gardens Point / TILDE width (320)")
    parser.add_argument("--nordland-width", type=int, default=128, help="Nordland width (128; files are 64)")
    parser.add_argument("--nordland-step", type=int, default=2, help="every N-th Nordland frame (2)")
    parser.add_argument("--no-nordland", action="store_true", help="skip Nordland")
    parser.add_argument("--no-tilde", action="store_true", help="skip TILDE")
    parser.add_argument("--frontends", nargs="+", default=list(OFFSHELF_FRONTENDS), help="front end names")
    parser.add_argument(
        "--backbones", nargs="+", default=list(OFFSHELF_BACKBONES), choices=list(EFFICIENTNET_LITE),
        help="backbones (all three by default)",
    )  # fmt: skip
    parser.add_argument("--scaling", choices=list(SCALINGS), default="standard", help="single-channel scaling")
    parser.add_argument("--limit", type=int, help="at most N frames per traverse/season/camera (quick checks)")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (1)")
    parser.add_argument("--out", type=Path, help="also write offshelf.json and the figure offshelf.png here")
    parser.add_argument(
        "--replot",
        type=Path,
        metavar="DIR",
        help="only redraw DIR/offshelf.png and the table from DIR/offshelf.json",
    )
    args = parser.parse_args(argv)
    if args.replot:
        saved = json.loads((args.replot / "offshelf.json").read_text())
        _report(saved["title"], saved["seconds"], saved["rows"], args.replot / "offshelf.png")
        return 0
    torch.set_num_threads(args.threads)
    start = time.monotonic()
    data = load_benchmarks(
        args.root, args.split, args.width, args.nordland_width, args.nordland_step,
        not args.no_nordland, not args.no_tilde, args.limit,
    )  # fmt: skip
    rows = offshelf_rows(args.frontends, args.backbones, data, args.scaling)
    title = (
        f"EfficientNet-Lite (ImageNet, stride 16) + GeM + L2, {args.split} split, {args.scaling} scaling: "
        f"{data.description}; "
        f"GP dr/dl: day_right/day_left -> night_right, width {args.width}"
    )
    seconds = round(time.monotonic() - start, 1)
    if args.out:
        write_json(args.out / "offshelf.json", {"title": title, "seconds": seconds, "rows": rows})
    _report(title, seconds, rows, args.out / "offshelf.png" if args.out else None)
    return 0


def _report(title: str, seconds: float, rows: list[dict[str, object]], figure: Path | None) -> None:
    """Print the table and, with ``figure``, draw the grouped bar chart (one colour per backbone)."""
    if figure is not None:
        metrics = [m for m in METRICS if any(r[m] is not None for r in rows)]
        plot_metric_bars(rows, "frontend", metrics, figure, title.replace("; ", "\n"), group="backbone")
    print(f"{title}; {seconds:.0f} s")
    print(markdown_table(rows, ["backbone", "frontend", *METRICS, "seconds"]))
    paired = paired_rows(rows) if all(r.get("hits") for r in rows) else []
    if paired:
        print("\nAgainst the best of " + ", ".join(BASELINES) + " per backbone (GP pairs: 95 % paired bootstrap):")
        columns = ["backbone", "frontend", "GP best baseline", "GP ratio", "GP interval", "TILDE best baseline"]
        print(markdown_table(paired, [*columns, "TILDE ratio"]))


if __name__ == "__main__":
    sys.exit(main())
