r"""Place-recognition metrics on a query x reference similarity matrix.

Conventions: ``similarity[i, j]`` is how alike query ``i`` and reference ``j`` are (higher is more alike);
``positives[i, j]`` is ``True`` when reference ``j`` shows query ``i``'s place.

* Recall@K: the fraction of queries (having at least one positive) with a positive among their K most
  similar references.
* Precision-recall: each query retrieves its single best reference with that similarity as confidence; a
  threshold sweep keeps the queries above it. Precision = correct kept / kept; recall = correct kept / queries
  with a positive. AUC is the area under the step curve (average precision,
  :math:`\sum_k (R_k - R_{k-1}) P_k`), 1 for a perfect ranking.
* Recall at 100 % precision: the largest recall reached before the first wrong retrieval.
* :math:`d' = (\mu_w - \mu_b) / \sqrt{(\sigma_w^2 + \sigma_b^2)/2}` between within-place and between-place
  similarity distributions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from .checks import check_similarity

__all__ = [
    "PrecisionRecall",
    "d_prime",
    "positives_from_ground_truth",
    "precision_recall",
    "recall_at_k",
    "top1_hits",
    "within_between",
]


def positives_from_ground_truth(
    ground_truth: torch.Tensor, num_references: int, tolerance: int = 0
) -> torch.Tensor:
    """Positive mask from one ground-truth reference index per query, widened by ``±tolerance`` frames.

    Args:
        ground_truth: reference index of each query.
        num_references: number of references.
        tolerance: frames either side that also count as correct (0: exact).

    Returns:
        Boolean mask.

    Shape:
        - ground_truth: :math:`(N_q,)`
        - Output: :math:`(N_q, N_r)`.
    """
    ref = torch.arange(num_references).view(1, -1)
    return (ref - ground_truth.view(-1, 1)).abs() <= tolerance


def recall_at_k(
    similarity: torch.Tensor, positives: torch.Tensor, ks: Sequence[int] = (1, 5, 10)
) -> dict[int, float]:
    """Recall@K for each K (queries without any positive are left out).

    Args:
        similarity: query x reference similarities.
        positives: query x reference ground truth.
        ks: the K values (clipped to the number of references).

    Returns:
        ``{K: recall}``.

    Shape:
        - similarity, positives: :math:`(N_q, N_r)`.
    """
    check_similarity(similarity, positives)
    has_pos = positives.any(1)
    order = similarity.argsort(dim=1, descending=True)
    hit = positives.gather(1, order)[has_pos]
    out: dict[int, float] = {}
    for k in ks:
        kk = min(k, similarity.shape[1])
        out[int(k)] = float(hit[:, :kk].any(1).float().mean()) if hit.shape[0] else float("nan")
    return out


def top1_hits(similarity: torch.Tensor, ground_truth: torch.Tensor) -> list[int]:
    """Per query, 1 if its most similar reference is its ground-truth reference, else 0 (exact Recall@1 per
    query, the record a paired comparison resamples).

    Args:
        similarity: query x reference similarities, :math:`(N_q, N_r)`.
        ground_truth: the reference index of each query, :math:`(N_q,)`.

    Returns:
        One 0 or 1 per query.

    Example:
        >>> top1_hits(torch.tensor([[0.9, 0.1], [0.8, 0.2]]), torch.tensor([0, 1]))
        [1, 0]
    """
    return (similarity.argmax(dim=1) == ground_truth).int().tolist()


@dataclass(frozen=True)
class PrecisionRecall:
    """A precision-recall curve of best-match retrieval.

    Attributes:
        precision: precision after keeping the k most confident queries, k = 1..N.
        recall: recall at the same points.
        thresholds: the similarity of the k-th most confident query.
        auc: area under the curve (average precision).
        recall_at_100_precision: the largest recall with no wrong retrieval kept.
    """

    precision: torch.Tensor
    recall: torch.Tensor
    thresholds: torch.Tensor
    auc: float
    recall_at_100_precision: float


def precision_recall(similarity: torch.Tensor, positives: torch.Tensor) -> PrecisionRecall:
    """Precision-recall of best-match retrieval (see the module notes).

    Args:
        similarity: query x reference similarities.
        positives: query x reference ground truth.

    Returns:
        The curve, its AUC and the recall at 100 % precision.

    Shape:
        - similarity, positives: :math:`(N_q, N_r)`.
    """
    check_similarity(similarity, positives)
    score, best = similarity.max(1)
    correct = positives.gather(1, best.view(-1, 1)).squeeze(1).double()
    n_pos = int(positives.any(1).sum())
    order = score.argsort(descending=True, stable=True)
    tp = correct[order].cumsum(0)
    kept = torch.arange(1, len(order) + 1, dtype=torch.float64)
    precision = tp / kept
    recall = tp / max(n_pos, 1)
    prev = torch.cat([recall.new_zeros(1), recall[:-1]])
    auc = float(((recall - prev) * precision).sum())
    perfect = precision >= 1.0 - 1e-12
    first_wrong = int((~perfect).nonzero()[0]) if (~perfect).any() else len(order)
    r100 = float(recall[first_wrong - 1]) if first_wrong > 0 else 0.0
    return PrecisionRecall(precision.float(), recall.float(), score[order], auc, r100)


def within_between(similarity: torch.Tensor, labels: Sequence[object]) -> tuple[torch.Tensor, torch.Tensor]:
    """Split a square similarity matrix's off-diagonal upper triangle by whether two images share a label.

    Args:
        similarity: image x image similarities (symmetric).
        labels: the place label of each image.

    Returns:
        ``(within, between)``: 1-D tensors of the same-place and different-place similarities.

    Shape:
        - similarity: :math:`(N, N)`.
    """
    n = similarity.shape[0]
    if similarity.shape != (n, n) or len(labels) != n:
        raise ValueError(
            f"need a square similarity matrix and one label per image, "
            f"got {tuple(similarity.shape)}, {len(labels)}"
        )
    codes = {label: i for i, label in enumerate(dict.fromkeys(labels))}
    lab = torch.tensor([codes[label] for label in labels])
    iu = torch.triu_indices(n, n, offset=1)
    same = lab[iu[0]] == lab[iu[1]]
    values = similarity[iu[0], iu[1]]
    return values[same], values[~same]


def d_prime(within: torch.Tensor, between: torch.Tensor) -> float:
    r"""Separation :math:`d' = (\mu_w - \mu_b) / \sqrt{(\sigma_w^2 + \sigma_b^2) / 2}` (sample variances).

    Args:
        within: same-place similarities.
        between: different-place similarities.

    Returns:
        :math:`d'` (``inf`` when both spreads are zero and the means differ).
    """
    if within.numel() < 2 or between.numel() < 2:
        raise ValueError("d' needs at least two within-place and two between-place values")
    w, b = within.double(), between.double()
    spread = torch.sqrt((w.var() + b.var()) / 2.0)
    diff = w.mean() - b.mean()
    if float(spread) == 0.0:
        return float("inf") if float(diff) != 0.0 else 0.0
    return float(diff / spread)
