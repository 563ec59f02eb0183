"""Place recognition on a query/reference pair: representation -> descriptor -> ZNCC matrix -> metrics."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from .descriptors import describe
from .metrics import PrecisionRecall, positives_from_ground_truth, precision_recall, recall_at_k

__all__ = ["VPRResult", "score_vpr"]


@dataclass(frozen=True)
class VPRResult:
    """Metrics of one representation + descriptor on one query/reference pair.

    Attributes:
        representation: the representation spec.
        descriptor: the descriptor name.
        similarity: query x reference ZNCC, :math:`(N_q, N_r)`.
        recall: Recall@K with exact ground truth.
        recall_tolerant: Recall@K accepting ``±tolerance`` frames.
        tolerance: the frame tolerance of ``recall_tolerant`` and ``pr_tolerant``.
        pr: precision-recall with exact ground truth.
        pr_tolerant: precision-recall accepting ``±tolerance`` frames.
    """

    representation: str
    descriptor: str
    similarity: torch.Tensor
    recall: dict[int, float]
    recall_tolerant: dict[int, float]
    tolerance: int
    pr: PrecisionRecall
    pr_tolerant: PrecisionRecall

    def row(self) -> dict[str, object]:
        """A flat dict for CSV and JSON."""
        out: dict[str, object] = {"representation": self.representation, "descriptor": self.descriptor}
        out.update({f"R@{k}": v for k, v in self.recall.items()})
        out.update({f"R@{k}_tol{self.tolerance}": v for k, v in self.recall_tolerant.items()})
        out.update(
            {
                "AUC": self.pr.auc,
                f"AUC_tol{self.tolerance}": self.pr_tolerant.auc,
                "R@100P": self.pr.recall_at_100_precision,
                f"R@100P_tol{self.tolerance}": self.pr_tolerant.recall_at_100_precision,
            }
        )
        return out


def score_vpr(
    query_rep: torch.Tensor,
    reference_rep: torch.Tensor,
    ground_truth: torch.Tensor,
    representation: str,
    descriptor: str = "thumbnail",
    tolerance: int = 2,
    ks: Sequence[int] = (1, 5, 10),
) -> VPRResult:
    """Score the representations of queries and references: ``score_vpr(represent(spec, queries),
    represent(spec, references), ground_truth, spec)`` (computed once, several descriptors can share them).

    Args:
        query_rep: query representation, :math:`(N_q, 1, H, W)`.
        reference_rep: reference representation, :math:`(N_r, 1, H', W')`.
        ground_truth: reference index of each query, :math:`(N_q,)`.
        representation: the spec, recorded in the result.
        descriptor: descriptor name.
        tolerance: frames either side accepted by the tolerant metrics.
        ks: the K of Recall@K.

    Returns:
        The result.
    """
    sim = describe(query_rep, descriptor) @ describe(reference_rep, descriptor).T
    exact = positives_from_ground_truth(ground_truth, sim.shape[1], 0)
    tolerant = positives_from_ground_truth(ground_truth, sim.shape[1], tolerance)
    return VPRResult(
        representation,
        descriptor,
        sim,
        recall_at_k(sim, exact, ks),
        recall_at_k(sim, tolerant, ks),
        tolerance,
        precision_recall(sim, exact),
        precision_recall(sim, tolerant),
    )
