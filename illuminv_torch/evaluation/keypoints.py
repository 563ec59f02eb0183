"""Keypoint matching of image pairs on a representation (paper Fig. 7-9, counted instead of shown).

A matching spec is a representation spec, or ``"detect+describe"`` to detect keypoints on one
representation and compute descriptors on another (the paper's ``"nu+mu"``). Each representation image is
converted to 8 bits by :func:`illuminv_torch.evaluation.to_uint8` (0.5th / 99.5th percentile min-max).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from .matching import Matches, correct_matches, match_features, ransac_inliers, sift_features
from .representations import represent
from .uint8 import to_uint8

__all__ = ["MatchResult", "PairScore", "evaluate_matching", "split_matching_spec"]


def split_matching_spec(spec: str) -> tuple[str, str]:
    """``"nu+mu"`` -> ``("nu", "mu")``; ``"clahe"`` -> ``("clahe", "clahe")``."""
    detect, _, desc = spec.partition("+")
    return detect.strip(), (desc.strip() or detect.strip())


@dataclass(frozen=True)
class PairScore:
    """Matching outcome for one image pair.

    Attributes:
        pair: ``(index_a, index_b)`` into the two image stacks.
        matches: ratio-test matches.
        good: boolean mask of correct matches (known geometry) or RANSAC inliers.
    """

    pair: tuple[int, int]
    matches: Matches
    good: np.ndarray

    @property
    def num_good(self) -> int:
        """Number of correct matches / inliers."""
        return int(self.good.sum())


@dataclass(frozen=True)
class MatchResult:
    """Matching of all pairs on one spec.

    Attributes:
        spec: the matching spec.
        criterion: ``"identity<=Npx"`` or ``"ransac-<model>"``.
        pairs: per-pair outcomes.
        images_a: the 8-bit detection images of side A (for drawing), by index.
        images_b: likewise for side B.
    """

    spec: str
    criterion: str
    pairs: list[PairScore]
    images_a: dict[int, np.ndarray] = field(repr=False)
    images_b: dict[int, np.ndarray] = field(repr=False)

    def row(self) -> dict[str, object]:
        """A flat dict for CSV and JSON: totals and per-pair means."""
        n_match = sum(len(p.matches) for p in self.pairs)
        n_good = sum(p.num_good for p in self.pairs)
        n = max(len(self.pairs), 1)
        return {
            "representation": self.spec,
            "criterion": self.criterion,
            "pairs": len(self.pairs),
            "matches": n_match,
            "good": n_good,
            "good_per_pair": n_good / n,
            "good_fraction": n_good / n_match if n_match else 0.0,
            "median_good": float(np.median([p.num_good for p in self.pairs])) if self.pairs else 0.0,
        }


def _u8(
    spec: str, images: torch.Tensor, indices: Sequence[int], rep: torch.Tensor | None
) -> dict[int, np.ndarray]:
    idx = sorted(set(indices))
    reps = represent(spec, images[idx]) if rep is None else rep[idx]
    return {i: to_uint8(r) for i, r in zip(idx, reps, strict=True)}


def evaluate_matching(
    images_a: torch.Tensor,
    images_b: torch.Tensor,
    pairs: Sequence[tuple[int, int]],
    spec: str,
    geometry: str = "identity",
    tolerance: float = 3.0,
    ratio: float = 0.8,
    precomputed: Mapping[str, tuple[torch.Tensor, torch.Tensor]] | None = None,
) -> MatchResult:
    """Match every pair ``(i, j)`` of ``images_a[i]`` and ``images_b[j]`` on one spec and count good matches.

    Args:
        images_a: RGB images in ``[0, 1]``, :math:`(N_a, 3, H, W)`.
        images_b: RGB images, :math:`(N_b, 3, H, W)` (same size as ``images_a``).
        pairs: the index pairs to match.
        spec: matching spec (``"clahe"``, ``"nu+mu"``, ``"fused:lam=2"``...).
        geometry: ``"identity"`` (fixed camera: a match is correct within ``tolerance`` px),
            ``"fundamental"`` or ``"homography"`` (RANSAC inliers at ``tolerance`` px).
        tolerance: pixel tolerance.
        ratio: Lowe's ratio.
        precomputed: representation spec -> its already computed ``(images_a, images_b)`` representations,
            :math:`(N, 1, H, W)` each, used instead of recomputing them.

    Returns:
        The result.
    """
    if geometry not in ("identity", "fundamental", "homography"):
        raise ValueError(f"geometry must be identity, fundamental or homography, got {geometry!r}")
    detect, desc = split_matching_spec(spec)
    ia, ib = [p[0] for p in pairs], [p[1] for p in pairs]
    pre = precomputed or {}
    none = (None, None)
    det_a = _u8(detect, images_a, ia, pre.get(detect, none)[0])
    det_b = _u8(detect, images_b, ib, pre.get(detect, none)[1])
    if desc == detect:
        des_a, des_b = det_a, det_b
    else:
        des_a = _u8(desc, images_a, ia, pre.get(desc, none)[0])
        des_b = _u8(desc, images_b, ib, pre.get(desc, none)[1])
    feats_a = {i: sift_features(det_a[i], des_a[i]) for i in det_a}
    feats_b = {j: sift_features(det_b[j], des_b[j]) for j in det_b}
    scores = []
    for i, j in pairs:
        m = match_features(feats_a[i], feats_b[j], ratio)
        good = (
            correct_matches(m, None, tolerance)
            if geometry == "identity"
            else ransac_inliers(m, geometry, tolerance)
        )
        scores.append(PairScore((i, j), m, good))
    criterion = f"identity<={tolerance:g}px" if geometry == "identity" else f"ransac-{geometry}@{tolerance:g}px"
    return MatchResult(spec, criterion, scores, det_a, det_b)
