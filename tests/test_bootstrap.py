"""Paired bootstrap interval of a recall ratio: SciPy's paired percentile bootstrap, coverage on simulated
queries with a known ratio, the edge cases and the errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats

from illuminv_torch.evaluation import paired_ratio_interval


def _hits(rng: np.random.Generator, p: float, q: int) -> np.ndarray:
    return (rng.random(q) < p).astype(np.float64)


class TestPairedRatioInterval:
    def test_smoke(self) -> None:
        r = paired_ratio_interval(torch.tensor([1, 1, 0, 1]), torch.tensor([1, 0, 0, 1]), resamples=500)
        assert r.ratio == pytest.approx(1.5) and r.queries == 4 and r.level == 0.95
        assert r.low <= r.ratio <= r.high

    def test_matches_scipy_paired_percentile_bootstrap(self) -> None:
        """The same statistic, resampled by SciPy's own paired bootstrap (another generator): the percentile
        bounds agree to the Monte Carlo error of 20000 resamples."""
        rng = np.random.default_rng(1)
        a = _hits(rng, 0.30, 400)
        b = np.where(rng.random(400) < 0.7, a, _hits(rng, 0.22, 400))  # correlated with a, as two setups are
        ours = paired_ratio_interval(a, b, resamples=20000, seed=3)
        ref = stats.bootstrap(
            (a, b), lambda x, y, axis=-1: x.sum(axis=axis) / y.sum(axis=axis), paired=True, vectorized=True,
            n_resamples=20000, method="percentile", confidence_level=0.95, random_state=np.random.default_rng(4),
        )  # fmt: skip
        assert ours.ratio == pytest.approx(a.sum() / b.sum())
        assert ours.low == pytest.approx(ref.confidence_interval.low, abs=0.02)
        assert ours.high == pytest.approx(ref.confidence_interval.high, abs=0.02)

    def test_coverage_of_a_known_ratio(self) -> None:
        """Simulated queries with recalls 0.3 and 0.2 (true ratio 1.5): the 95 % interval holds 1.5 in about
        95 % of 300 simulated evaluations (binomial 3-sigma band 0.91-0.99)."""
        rng = np.random.default_rng(0)
        inside = 0
        for k in range(300):
            a, b = _hits(rng, 0.3, 300), _hits(rng, 0.2, 300)
            r = paired_ratio_interval(a, b, resamples=1000, seed=k)
            inside += r.low <= 1.5 <= r.high
        assert 0.91 <= inside / 300 <= 0.99

    def test_pairing_narrows_the_interval(self) -> None:
        """Queries both setups get right or both miss do not widen a paired interval: b is a with 10 of its
        hits removed; the unpaired interval (independent resamples) is wider."""
        rng = np.random.default_rng(2)
        a = _hits(rng, 0.4, 400)
        b = a.copy()
        b[np.flatnonzero(a)[:10]] = 0
        paired = paired_ratio_interval(a, b, resamples=4000)
        draw = np.random.default_rng(5).integers(0, 400, size=(2, 4000, 400))
        unpaired = np.quantile(a[draw[0]].sum(1) / b[draw[1]].sum(1), [0.025, 0.975])
        assert paired.low >= 1.0 and paired.high - paired.low < 0.5 * (unpaired[1] - unpaired[0])

    def test_seeds_are_averaged_per_query(self) -> None:
        a = np.array([[1, 0, 1, 1], [1, 1, 0, 1]])
        b = np.array([[1, 0, 0, 1], [0, 0, 1, 1]])
        two = paired_ratio_interval(a, b, resamples=300, seed=7)
        one = paired_ratio_interval(a.mean(0), b.mean(0), resamples=300, seed=7)
        assert two == one and two.ratio == pytest.approx(6 / 4)

    def test_identical_setups(self) -> None:
        a = np.array([1, 0, 1, 0, 0, 1])
        assert paired_ratio_interval(a, a, resamples=200)[:3] == (1.0, 1.0, 1.0)

    def test_exception(self) -> None:
        with pytest.raises(ValueError, match=r"hits and baseline must be on the same queries, got 3 and 4"):
            paired_ratio_interval(np.ones(3), np.ones(4))
        with pytest.raises(ValueError, match=r"hits must be per-query hits, shape \(Q,\) or \(seeds, Q\)"):
            paired_ratio_interval(np.ones((2, 2, 2)), np.ones(2))
        with pytest.raises(ValueError, match=r"baseline must hold hits in \[0, 1\] \(finite\)"):
            paired_ratio_interval(np.ones(2), np.array([1.0, np.nan]))
        with pytest.raises(ValueError, match=r"hits must hold hits in \[0, 1\]"):
            paired_ratio_interval(np.array([2, 0]), np.ones(2))
        with pytest.raises(ValueError, match="the baseline has no hit: the ratio is undefined"):
            paired_ratio_interval(np.ones(3), np.zeros(3))
        with pytest.raises(ValueError, match=r"level must be in \(0, 1\), got 1.5"):
            paired_ratio_interval(np.ones(3), np.ones(3), level=1.5)
        with pytest.raises(ValueError, match="resamples must be at least 1, got 0"):
            paired_ratio_interval(np.ones(3), np.ones(3), resamples=0)
