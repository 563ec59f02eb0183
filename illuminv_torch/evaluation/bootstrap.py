r"""Paired bootstrap interval of the ratio of two setups' recall, resampling queries.

Two setups evaluated on the same queries give per-query hits :math:`a_q, b_q \in [0, 1]` (top-1 correct, or its
mean over seeds). Their recall ratio is :math:`r = \sum_q a_q / \sum_q b_q`. The interval resamples the
queries with replacement, the same draw for both setups (paired by query, so what both get right or both miss
does not widen it), and takes the percentile interval of the resampled ratios (Efron & Tibshirani 1993, ch. 13).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

__all__ = ["RatioInterval", "paired_ratio_interval"]


class RatioInterval(NamedTuple):
    """A ratio of two recalls with its bootstrap interval."""

    ratio: float
    low: float
    high: float
    level: float
    queries: int


def _per_query(hits: torch.Tensor | np.ndarray, name: str) -> np.ndarray:
    """Hits as a float array of one value per query: a :math:`(Q,)` array, or :math:`(S, Q)` averaged over S."""
    a = np.asarray(hits, dtype=np.float64)
    if a.ndim not in (1, 2) or a.shape[-1] == 0:
        raise ValueError(f"{name} must be per-query hits, shape (Q,) or (seeds, Q) with Q > 0, got {a.shape}")
    if not np.isfinite(a).all() or a.min() < 0 or a.max() > 1:
        raise ValueError(f"{name} must hold hits in [0, 1] (finite), got values in [{a.min()}, {a.max()}]")
    return a.mean(axis=0) if a.ndim == 2 else a


def paired_ratio_interval(
    hits: torch.Tensor | np.ndarray,
    baseline: torch.Tensor | np.ndarray,
    level: float = 0.95,
    resamples: int = 10000,
    seed: int = 0,
) -> RatioInterval:
    r"""Recall ratio of ``hits`` to ``baseline`` and its paired percentile bootstrap interval over queries.

    Args:
        hits: per-query hits of the setup, :math:`(Q,)` or :math:`(S, Q)` (S seeds, averaged per query).
        baseline: the other setup's hits on the same queries, same shape rules and the same :math:`Q`.
        level: the interval's coverage, in :math:`(0, 1)`.
        resamples: bootstrap resamples of the :math:`Q` queries.
        seed: seed of the resampling.

    Returns:
        :math:`r = \sum_q a_q / \sum_q b_q` and the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of
        the resampled ratios (``inf`` for a resample where only the baseline has no hit; resamples where
        neither has one are left out).

    Raises:
        ValueError: shapes that are not per-query hits, different query counts, hits outside :math:`[0, 1]`,
            a baseline with no hit at all, ``level`` outside :math:`(0, 1)` or ``resamples < 1``.

    Example:
        >>> r = paired_ratio_interval(torch.tensor([1, 1, 0, 1]), torch.tensor([1, 0, 0, 1]), resamples=200)
        >>> round(r.ratio, 2), r.queries
        (1.5, 4)
    """
    a, b = _per_query(hits, "hits"), _per_query(baseline, "baseline")
    if a.shape != b.shape:
        raise ValueError(f"hits and baseline must be on the same queries, got {a.shape[0]} and {b.shape[0]}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if resamples < 1:
        raise ValueError(f"resamples must be at least 1, got {resamples}")
    if b.sum() == 0:
        raise ValueError("the baseline has no hit: the ratio is undefined")
    q = a.shape[0]
    draw = np.random.default_rng(seed).integers(0, q, size=(resamples, q))
    num, den = a[draw].sum(axis=1), b[draw].sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = num / den  # x / 0 = inf; 0 / 0 = nan, a resample where neither has a hit, left out
    low, high = np.nanquantile(ratios, [(1 - level) / 2, (1 + level) / 2], method="inverted_cdf")
    return RatioInterval(float(a.sum() / b.sum()), float(low), float(high), float(level), int(q))
