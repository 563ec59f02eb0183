r"""Off-the-shelf comparison of front ends in front of a frozen ImageNet backbone (no training).

Every front end (:class:`~illuminv_torch.frontend.Frontend`) feeds the same EfficientNet-Lite0 (ImageNet
weights from the PyPI wheel, cut at its stride-16 stage, :class:`~illuminv_torch.training.model.EfficientNetLite0`),
whose feature map is GeM-pooled (:math:`p = 3`) and L2-normalised; images are compared by cosine similarity.

* Gardens Point ``day_right`` (reference; ``--reference``) -> ``night_right`` (query; ``--query``), frames
  100-199 of both (the frames the training recipe holds out; frame identity is the ground truth): Recall@1
  and Recall@5, exact.
* TILDE webcams (each fixed camera is one place): :math:`d'` of the within- vs between-camera similarities
  (:func:`~illuminv_torch.evaluation.d_prime`, the protocol of
  :func:`~illuminv_torch.evaluation.place_separation`).

Learnable front ends (``ciconv_w``, ``learnable``) are measured at their initial values.

Run: ``OMP_NUM_THREADS=1 python -m illuminv_torch.training.offshelf --root ../shared/data --out DIR``
(the table on stdout; ``DIR/offshelf.json`` and the bar chart ``DIR/offshelf.png`` with ``--out``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from ..data import ImageSequence, gardens_point_root, tilde_cameras
from ..evaluation import d_prime, markdown_table, positives_from_ground_truth, recall_at_k, within_between
from ..evaluation.figures import plot_metric_bars
from ..evaluation.outputs import write_json
from ..frontend import Frontend
from .model import EfficientNetLite0, GeM

__all__ = ["OFFSHELF_FRONTENDS", "embed", "gardens_point_recall", "main", "offshelf_rows", "tilde_d_prime"]

#: The front ends compared by default.
OFFSHELF_FRONTENDS: tuple[str, ...] = (
    "rgb", "grey", "clahe", "clahe_kornia", "ciconv_w", "paper", "default", "learnable",
)  # fmt: skip


def embed(frontend: Frontend, backbone: nn.Module, images: torch.Tensor, batch: int = 25) -> torch.Tensor:
    """Front end -> backbone -> GeM -> L2, without gradients.

    Args:
        frontend: the front end (3 channels).
        backbone: e.g. :class:`~illuminv_torch.training.model.EfficientNetLite0`.
        images: RGB in :math:`[0, 1]`, :math:`(N, 3, H, W)`.
        batch: images per forward pass.

    Returns:
        L2-normalised descriptors, :math:`(N, D)`.
    """
    pool = GeM()
    with torch.no_grad():
        parts = [
            F.normalize(pool(backbone(frontend(images[i : i + batch]))), dim=1)
            for i in range(0, len(images), batch)
        ]
    return torch.cat(parts)


def gardens_point_recall(
    frontend: Frontend,
    backbone: nn.Module,
    reference: torch.Tensor,
    query: torch.Tensor,
    ks: Sequence[int] = (1, 5),
) -> dict[int, float]:
    """Recall@K of queries against references with the same index (exact ground truth).

    Args:
        frontend: the front end.
        backbone: the frozen backbone.
        reference: reference images, :math:`(N, 3, H, W)`.
        query: query images; query ``i`` shows the place of reference ``i``, :math:`(N, 3, H, W)`.
        ks: the K of Recall@K.

    Returns:
        ``{K: recall}``.
    """
    sim = embed(frontend, backbone, query) @ embed(frontend, backbone, reference).T
    return recall_at_k(sim, positives_from_ground_truth(torch.arange(len(query)), sim.shape[1]), ks)


def tilde_d_prime(frontend: Frontend, backbone: nn.Module, cameras: dict[str, torch.Tensor]) -> float:
    """:math:`d'` of within- vs between-camera cosine similarities (each camera one place).

    Args:
        frontend: the front end.
        backbone: the frozen backbone.
        cameras: camera name -> its images, :math:`(N_c, 3, H_c, W_c)` (sizes may differ between cameras).

    Returns:
        :math:`d'`.
    """
    descs = [embed(frontend, backbone, images) for images in cameras.values()]
    labels = [name for name, images in cameras.items() for _ in range(len(images))]
    d = torch.cat(descs)
    return d_prime(*within_between(d @ d.T, labels))


def offshelf_rows(
    frontends: Sequence[str],
    reference: torch.Tensor,
    query: torch.Tensor,
    cameras: dict[str, torch.Tensor] | None,
) -> list[dict[str, object]]:
    """One row per front end: ``frontend``, ``R@1``, ``R@5``, ``d_prime`` (``None`` without cameras), ``seconds``.

    Args:
        frontends: front end names (see :class:`~illuminv_torch.frontend.Frontend`).
        reference: Gardens Point reference images.
        query: the matching query images.
        cameras: TILDE camera images, or ``None`` to skip :math:`d'`.

    Returns:
        The rows, in the order of ``frontends``.
    """
    backbone = EfficientNetLite0()
    rows: list[dict[str, object]] = []
    for kind in frontends:
        start = time.monotonic()
        frontend = Frontend(kind).eval()
        recall = gardens_point_recall(frontend, backbone, reference, query)
        sep = tilde_d_prime(frontend, backbone, cameras) if cameras else None
        rows.append(
            {
                "frontend": kind,
                "R@1": recall[1],
                "R@5": recall[5],
                "d_prime": sep,
                "seconds": round(time.monotonic() - start, 1),
            }
        )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: print the off-the-shelf table (markdown)."""
    parser = argparse.ArgumentParser(
        prog="python -m illuminv_torch.training.offshelf",
        description="Front ends in front of a frozen EfficientNet-Lite0 + GeM: Gardens Point R@K, TILDE d'",
    )
    parser.add_argument("--root", type=Path, default=Path("../shared/data"), help="the shared data folder")
    parser.add_argument("--width", type=int, default=320, help="images are resized to this width (320)")
    parser.add_argument("--frames", type=int, nargs=2, default=[100, 200], help="Gardens Point frames [a, b)")
    parser.add_argument("--reference", default="day_right", help="Gardens Point reference traverse (day_right)")
    parser.add_argument("--query", default="night_right", help="Gardens Point query traverse (night_right)")
    parser.add_argument("--frontends", nargs="+", default=list(OFFSHELF_FRONTENDS), help="front end names")
    parser.add_argument("--tilde", nargs="*", default=None, help="TILDE cameras (default all; none: skip d')")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (1)")
    parser.add_argument("--out", type=Path, help="also write offshelf.json and the figure offshelf.png here")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    start = time.monotonic()
    gp, frames = gardens_point_root(args.root / "gardens_point"), range(*args.frames)
    reference = ImageSequence.from_folder(gp / args.reference).subset(frames).load(args.width)
    query = ImageSequence.from_folder(gp / args.query).subset(frames).load(args.width)
    cameras = None
    if args.tilde is None or args.tilde:
        seqs = tilde_cameras(args.root / "webcam_tilde", args.tilde or None)
        cameras = {name: seq.load(args.width) for name, seq in seqs.items()}
    rows = offshelf_rows(args.frontends, reference, query, cameras)
    tilde = f"TILDE {', '.join(f'{n} ({len(v)})' for n, v in cameras.items())}" if cameras else "no TILDE"
    title = (
        f"EfficientNet-Lite0 (ImageNet, stride 16) + GeM + L2, width {args.width}; Gardens Point {args.reference} "
        f"-> {args.query} frames {args.frames[0]}-{args.frames[1] - 1}; {tilde}"
    )
    seconds = round(time.monotonic() - start, 1)
    if args.out:
        write_json(args.out / "offshelf.json", {"title": title, "seconds": seconds, "rows": rows})
        metrics = ["R@1", "R@5"] + (["d_prime"] if cameras else [])
        plot_metric_bars(rows, "frontend", metrics, args.out / "offshelf.png", title.replace("; ", "\n", 1))
    print(f"{title}; {seconds:.0f} s")
    print(markdown_table(rows, ["frontend", "R@1", "R@5", "d_prime", "seconds"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
