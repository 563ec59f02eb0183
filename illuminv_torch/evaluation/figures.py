"""Result figures: similarity heat maps, precision-recall curves, d' histograms, drawn matches, image strips.

Plots use Matplotlib (the ``plots`` extra) with the non-interactive Agg backend; match drawings and image
strips use OpenCV only. Every figure is written atomically (see :mod:`illuminv_torch.evaluation.outputs`).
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

__all__ = ["draw_matches", "image_strip", "plot_pr_curves", "plot_separation", "plot_similarity"]


def _pyplot():  # noqa: ANN202 - matplotlib.pyplot module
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


def draw_matches(
    image_a: np.ndarray, image_b: np.ndarray, score: PairScore, path: str | Path, max_lines: int = 200
) -> Path:
    """Side-by-side 8-bit images with matches: green = correct / inlier, red = wrong."""
    h = max(image_a.shape[0], image_b.shape[0])
    canvas = np.zeros((h, image_a.shape[1] + image_b.shape[1], 3), dtype=np.uint8)
    canvas[: image_a.shape[0], : image_a.shape[1]] = image_a[..., None]
    canvas[: image_b.shape[0], image_a.shape[1] :] = image_b[..., None]
    order = np.argsort(~score.good, kind="stable")[:max_lines]
    for k in order:
        pa = tuple(int(round(v)) for v in score.matches.points_a[k])
        pb = score.matches.points_b[k]
        pb = (int(round(pb[0])) + image_a.shape[1], int(round(pb[1])))
        colour = (0, 200, 0) if score.good[k] else (220, 0, 0)
        cv2.line(canvas, pa, pb, colour, 1, cv2.LINE_AA)
        cv2.circle(canvas, pa, 2, colour, -1)
        cv2.circle(canvas, pb, 2, colour, -1)
    return write_png(path, canvas)


def image_strip(images: Sequence[np.ndarray], labels: Sequence[str], path: str | Path, height: int = 180) -> Path:
    """A row of 8-bit grey or RGB images scaled to one height, each with a caption."""
    tiles = []
    for image, label in zip(images, labels, strict=True):
        rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
        w = max(1, round(rgb.shape[1] * height / rgb.shape[0]))
        tile = cv2.resize(rgb, (w, height), interpolation=cv2.INTER_AREA)
        tile = np.concatenate([np.full((22, w, 3), 255, np.uint8), tile])
        cv2.putText(tile, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
        tiles.append(np.full((height + 22, 4, 3), 255, np.uint8))
    return write_png(path, np.concatenate(tiles[:-1], axis=1))
