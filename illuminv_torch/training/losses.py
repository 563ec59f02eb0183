r"""Multi-similarity loss (Wang et al., CVPR 2019) for place-recognition embeddings.

For anchor :math:`i` with cosine similarities :math:`S_{ij}`, positives :math:`P_i` (same place) and negatives
:math:`N_i` (other places), pairs are first mined — a negative is kept when
:math:`S_{ij} + \epsilon > \min_{k \in P_i} S_{ik}`, a positive when :math:`S_{ij} - \epsilon < \max_{k \in N_i}
S_{ik}` — then

.. math::
    L = \frac{1}{|B|} \sum_i \frac{1}{\alpha} \log\Big(1 + \sum_{j \in P_i} e^{-\alpha (S_{ij} - \lambda)}\Big)
      + \frac{1}{\beta} \log\Big(1 + \sum_{j \in N_i} e^{\beta (S_{ij} - \lambda)}\Big).
"""

from __future__ import annotations

import torch

__all__ = ["multi_similarity_loss"]


def _log1p_sum_exp(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """:math:`\\log(1 + \\sum_{mask} e^{x})` per row, stable; 0 for a row with an empty mask."""
    x = x.masked_fill(~mask, float("-inf"))
    zero = x.new_zeros(x.shape[0], 1)
    return torch.logsumexp(torch.cat([zero, x], dim=1), dim=1)


def multi_similarity_loss(
    embeddings: torch.Tensor,
    labels: torch.Tensor,
    ignore: torch.Tensor | None = None,
    alpha: float = 2.0,
    beta: float = 50.0,
    lam: float = 0.5,
    margin: float = 0.1,
) -> torch.Tensor:
    """Multi-similarity loss with its pair mining (see the module notes).

    Args:
        embeddings: L2-normalised embeddings.
        labels: place label of each embedding.
        ignore: pairs to leave out of the negatives (e.g. neighbouring frames of one traverse).
        alpha: positive scale :math:`\\alpha`.
        beta: negative scale :math:`\\beta`.
        lam: similarity offset :math:`\\lambda`.
        margin: mining margin :math:`\\epsilon`.

    Returns:
        The scalar loss (0 when no anchor has a positive and a negative).

    Shape:
        - embeddings: :math:`(B, D)`
        - labels: :math:`(B,)`
        - ignore: :math:`(B, B)` bool.
    """
    sim = embeddings @ embeddings.T
    same = labels.view(-1, 1) == labels.view(1, -1)
    eye = torch.eye(len(labels), dtype=torch.bool, device=labels.device)
    pos = same & ~eye
    neg = ~same if ignore is None else ~same & ~ignore
    valid = pos.any(1) & neg.any(1)
    if not valid.any():
        return sim.sum() * 0.0
    detached = sim.detach()
    min_pos = detached.masked_fill(~pos, float("inf")).min(1, keepdim=True).values
    max_neg = detached.masked_fill(~neg, float("-inf")).max(1, keepdim=True).values
    hard_neg = neg & (detached + margin > min_pos)
    hard_pos = pos & (detached - margin < max_neg)
    pos_term = _log1p_sum_exp(-alpha * (sim - lam), hard_pos) / alpha
    neg_term = _log1p_sum_exp(beta * (sim - lam), hard_neg) / beta
    return (pos_term + neg_term)[valid].mean()
