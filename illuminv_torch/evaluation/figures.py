"""Result figures: similarity heat maps, precision-recall curves, d' histograms, drawn matches, image grids.

Plots use Matplotlib with the non-interactive Agg backend; match lines are drawn with OpenCV. Figures meant
for a report (:func:`image_grid`, :func:`similarity_grid`, a titled :func:`draw_matches`) are laid out to stay
legible at the width of a Markdown viewer (about 1000 px). Every figure is written atomically (see
:mod:`illuminv_torch.evaluation.outputs`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from .keypoints import PairScore
from .metrics import PrecisionRecall
from .outputs import write_figure, write_png

__all__ = [
    "draw_matches",
    "image_grid",
    "plot_metric_bars",
    "plot_pr_curves",
    "plot_separation",
    "plot_similarity",
    "similarity_grid",
]

_DPI = 100  # report figures are sized in pixels: figsize = pixels / _DPI


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_similarity(
    similarity: torch.Tensor, path: str | Path, title: str, xlabel: str = "reference", ylabel: str = "query"
) -> Path:
    """Heat map of a similarity matrix (ZNCC, colour scale -1..1 clipped to the data range)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.2, 3.6))
    im = ax.imshow(similarity.numpy(), cmap="viridis", interpolation="nearest")
    fig.colorbar(im, ax=ax, fraction=0.046)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    return write_figure(path, fig)


def plot_pr_curves(curves: Mapping[str, PrecisionRecall], path: str | Path, title: str) -> Path:
    """Precision-recall curves of several representations, AUC in the legend."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.8, 3.8))
    colours = plt.cm.tab20(np.linspace(0, 1, 20))
    for k, (name, pr) in enumerate(curves.items()):
        colour = colours[(2 * k) % 20 + (2 * k) // 20 % 2]
        ax.plot(pr.recall.numpy(), pr.precision.numpy(), color=colour, label=f"{name} (AUC {pr.auc:.3f})")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return write_figure(path, fig)


def plot_separation(
    within: Mapping[str, tuple[torch.Tensor, torch.Tensor]],
    d_primes: Mapping[str, float],
    path: str | Path,
    title: str,
) -> Path:
    """Within- vs between-place ZNCC histograms, one panel per representation."""
    plt = _pyplot()
    n = len(within)
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.5 * rows), squeeze=False)
    for ax, (name, (w, b)) in zip(axes.ravel(), within.items(), strict=False):
        bins = np.linspace(-1, 1, 41)
        ax.hist(b.numpy(), bins=bins, alpha=0.6, density=True, label="between")
        ax.hist(w.numpy(), bins=bins, alpha=0.6, density=True, label="within")
        ax.set_title(f"{name}: d'={d_primes[name]:.2f}", fontsize=8)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    return write_figure(path, fig)


def plot_metric_bars(
    rows: Sequence[Mapping[str, object]],
    label: str,
    metrics: Sequence[str],
    path: str | Path,
    title: str,
    group: str | None = None,
    columns: int = 4,
) -> Path:
    """One bar chart per metric (a panel each), one bar per row labelled by ``row[label]``; empty cells skipped.

    With ``group``, the rows sharing a ``row[label]`` are drawn side by side, one colour per ``row[group]``
    (e.g. one colour per backbone, one cluster per front end), with a legend.

    Args:
        rows: result rows (e.g. one per front end).
        label: the key naming each bar (each cluster with ``group``).
        metrics: the keys plotted, one panel each.
        path: the PNG written.
        title: the figure title.
        group: the key whose values get one colour each, or ``None`` (one bar per row).
        columns: panels per figure row.

    Returns:
        ``path``.
    """
    plt = _pyplot()
    ncols = min(columns, len(metrics))
    nrows = -(-len(metrics) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.4 * ncols, 3.6 * nrows), squeeze=False)
    groups = list(dict.fromkeys(str(r[group]) for r in rows)) if group else [None]
    width = 0.8 / len(groups)
    for ax in axes.ravel()[len(metrics) :]:
        ax.set_visible(False)
    for ax, metric in zip(axes.ravel(), metrics, strict=False):
        kept = [r for r in rows if r.get(metric) is not None]
        labels = list(dict.fromkeys(str(r[label]) for r in kept))
        for g, name in enumerate(groups):
            members = [r for r in kept if group is None or str(r[group]) == name]
            x = [labels.index(str(r[label])) + (g - (len(groups) - 1) / 2) * width for r in members]
            values = [float(r[metric]) for r in members]  # type: ignore[arg-type]
            ax.bar(x, values, width=width, color=f"C{g}" if group else "tab:blue", label=name)
        ax.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
        ax.set_title(metric, fontsize=8)
    if group:
        axes.ravel()[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    lines = title.count("\n") + 1  # room above the panels for every title line (about 0.18 in each)
    fig.subplots_adjust(top=1 - (0.25 + 0.18 * lines) / (3.6 * nrows), bottom=0.28 / nrows, wspace=0.3, hspace=0.6)
    return write_figure(path, fig)


def draw_matches(
    image_a: np.ndarray,
    image_b: np.ndarray,
    score: PairScore,
    path: str | Path,
    max_lines: int = 200,
    title: str | None = None,
) -> Path:
    """Side-by-side 8-bit images with matches: green = correct / inlier, red = wrong.

    Args:
        image_a: the left 8-bit image.
        image_b: the right 8-bit image.
        score: the pair's matches and which of them are good.
        path: the PNG to write.
        max_lines: draw at most this many matches (the good ones first).
        title: a line above the images (Matplotlib text, any Unicode); ``None``: the bare drawing. The count of
            good and all matches is appended to it.
    """
    h = max(image_a.shape[0], image_b.shape[0])
    canvas = np.zeros((h, image_a.shape[1] + image_b.shape[1], 3), dtype=np.uint8)
    canvas[: image_a.shape[0], : image_a.shape[1]] = image_a[..., None]
    canvas[: image_b.shape[0], image_a.shape[1] :] = image_b[..., None]
    order = np.argsort(~score.good, kind="stable")[:max_lines]
    for k in order:
        pa = tuple(round(v) for v in score.matches.points_a[k])
        pb = score.matches.points_b[k]
        pb = (round(pb[0]) + image_a.shape[1], round(pb[1]))
        colour = (0, 200, 0) if score.good[k] else (220, 0, 0)
        cv2.line(canvas, pa, pb, colour, 1, cv2.LINE_AA)
        cv2.circle(canvas, pa, 2, colour, -1)
        cv2.circle(canvas, pb, 2, colour, -1)
    if title is None:
        return write_png(path, canvas)
    plt = _pyplot()
    fig = plt.figure(figsize=(canvas.shape[1] / _DPI, canvas.shape[0] / _DPI + 0.5), dpi=_DPI)
    ax = fig.add_axes((0, 0, 1, canvas.shape[0] / (canvas.shape[0] + 0.5 * _DPI)))
    ax.imshow(canvas, interpolation="nearest")
    ax.axis("off")
    n_good, n = int(score.good.sum()), len(score.matches)
    counts = f"{n_good} of {n} matches correct (green), {n - n_good} wrong (red)"
    fig.suptitle(f"{title}\n{counts}", fontsize=10, y=0.995, va="top")
    return write_figure(path, fig, dpi=_DPI, tight=False)


def image_grid(
    images: Sequence[np.ndarray],
    titles: Sequence[str],
    subtitles: Sequence[str],
    path: str | Path,
    columns: int = 3,
    width: int = 960,
    title: str | None = None,
) -> Path:
    """8-bit grey or RGB images of one size in a grid, each with a title in words and a small-print subtitle.

    Args:
        images: ``(H, W)`` or ``(H, W, 3)`` uint8 arrays, all of one shape.
        titles: one line per panel (e.g. "Wiener reflectance ν, λ = 0.002").
        subtitles: one small line per panel (e.g. the code name ``nu:lam=0.002``).
        path: the PNG to write.
        columns: panels per row.
        width: the figure width in pixels (960 fits a Markdown viewer).
        title: a heading above the grid.

    Returns:
        ``path``.
    """
    plt = _pyplot()
    n = len(images)
    rows = (n + columns - 1) // columns
    h, w = images[0].shape[:2]
    panel_w = width / columns
    label_h = 44  # two text lines above each panel, in pixels
    height = rows * (panel_w * h / w + label_h) + (36 if title else 8)
    fig = plt.figure(figsize=(width / _DPI, height / _DPI), dpi=_DPI)
    top = 1.0 - (36 if title else 8) / height
    cell_h = (top * height) / rows
    for k, (image, text, small) in enumerate(zip(images, titles, subtitles, strict=True)):
        r, c = divmod(k, columns)
        y0 = top - (r + 1) * cell_h / height
        ax = fig.add_axes((c / columns + 0.004, y0, 1 / columns - 0.008, (cell_h - label_h) / height))
        ax.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="antialiased")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.text((c + 0.5) / columns, y0 + (cell_h - 22) / height, text, ha="center", va="center", fontsize=10.5)
        fig.text((c + 0.5) / columns, y0 + (cell_h - 38) / height, small, ha="center", va="center", fontsize=7.5,
                 color="0.4", family="monospace")  # fmt: skip
    if title:
        fig.text(0.5, 1.0 - 16 / height, title, ha="center", va="center", fontsize=12, weight="bold")
    return write_figure(path, fig, dpi=_DPI, tight=False)


def similarity_grid(
    matrices: Sequence[torch.Tensor],
    titles: Sequence[str],
    ground_truth: torch.Tensor,
    path: str | Path,
    columns: int = 4,
    width: int = 960,
    title: str | None = None,
) -> Path:
    """Query x reference similarity matrices on one shared colour scale, the true matches marked.

    Each row is standardised (z-score over the references of that query) before drawing: the ranking within
    a row is what place recognition uses, and it makes one colour scale (z from -2 to 4) mean the same in every
    panel, whatever the representation's similarity range (ZNCC of raw images spans about -0.6..0.8, of
    :math:`\nu` about -0.1..0.3).

    Args:
        matrices: ``(N_q, N_r)`` similarity matrices (ZNCC), one per panel.
        titles: one or two lines per panel.
        ground_truth: ``(N_q,)`` the reference index of each query's true place. It is outlined by red squares
            when ``N_q <= 30``; otherwise it lies between two thin red lines 3 cells either side (so that the
            cells themselves stay visible).
        path: the PNG to write.
        columns: panels per row.
        width: the figure width in pixels.
        title: a heading above the grid.

    Returns:
        ``path``; one colour bar is drawn for all panels.
    """
    plt = _pyplot()
    n = len(matrices)
    rows = (n + columns - 1) // columns
    height = rows * (width / (columns + 0.6) + 60) + 50
    fig, axes = plt.subplots(
        rows, columns, figsize=(width / _DPI, height / _DPI), dpi=_DPI, squeeze=False, layout="constrained"
    )
    gt = np.asarray(ground_truth.tolist(), dtype=np.float64)
    queries = np.arange(len(gt))
    image = None
    for ax, m, text in zip(axes.ravel(), matrices, titles, strict=False):
        m = m.double()
        z = (m - m.mean(dim=1, keepdim=True)) / m.std(dim=1, keepdim=True).clamp_min(1e-12)
        image = ax.imshow(z.numpy(), cmap="viridis", vmin=-2.0, vmax=4.0, interpolation="nearest")
        if len(gt) <= 30:
            ax.scatter(gt, queries, s=60, marker="s", facecolors="none", edgecolors="red", linewidths=0.8)
        else:
            for offset in (-3.5, 3.5):
                ax.plot(gt + offset, queries, color="red", linewidth=0.7)
        ax.set_xlim(-0.5, m.shape[1] - 0.5)
        ax.set_ylim(m.shape[0] - 0.5, -0.5)
        ax.set_title(text, fontsize=9)
        ax.set_xlabel("day reference", fontsize=8)
        ax.set_ylabel("night query", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.colorbar(image, ax=axes.ravel().tolist(), shrink=0.8, label="similarity, z-score within each query row")
    if title:
        fig.suptitle(title, fontsize=11)
    return write_figure(path, fig, dpi=_DPI, tight=False)
