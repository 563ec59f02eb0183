"""Keypoint matching between two 8-bit images, and counting the matches that are geometrically right.

Matching follows Lowe: OpenCV SIFT (or ORB, :data:`DETECTORS`), brute-force nearest neighbours (L2 for
SIFT, Hamming for the binary descriptors), ratio test (0.8). Keypoints may be
detected on one image and described on another of the same size (the paper detects on :math:`\\nu` and
describes on :math:`\\mu`). Two ways to judge matches:

* known geometry (e.g. the identity for a fixed webcam): a match is correct when the second keypoint lies
  within ``tolerance`` pixels of the first one mapped by the homography (:func:`correct_matches`);
* unknown geometry (different positions along a route): RANSAC inliers of a fundamental matrix or
  homography (:func:`ransac_inliers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .checks import check_u8

__all__ = [
    "DETECTORS",
    "Features",
    "Matches",
    "correct_matches",
    "detect_features",
    "match_features",
    "ransac_inliers",
    "sift_features",
    "sift_match",
]


@dataclass(frozen=True)
class Matches:
    """Ratio-test matches between image A and image B.

    Attributes:
        points_a: keypoint positions in A, ``(M, 2)`` as ``(x, y)`` pixels.
        points_b: the matched positions in B, ``(M, 2)``.
        keypoints_a: number of keypoints detected in A.
        keypoints_b: number of keypoints detected in B.
    """

    points_a: np.ndarray
    points_b: np.ndarray
    keypoints_a: int
    keypoints_b: int

    def __len__(self) -> int:
        return len(self.points_a)


@dataclass(frozen=True)
class Features:
    """Keypoints and descriptors of one image.

    Attributes:
        points: keypoint positions, ``(K, 2)`` as ``(x, y)`` pixels.
        descriptors: ``(K, D)`` descriptors, float32 (SIFT, ``D = 128``) or uint8 bit strings (ORB,
            ``D = 32``, matched by Hamming distance); ``K`` may be 0.
    """

    points: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


#: The detectors :func:`detect_features` runs: name -> ``max_keypoints -> OpenCV Feature2D``.
DETECTORS = {
    "sift": lambda n: cv2.SIFT_create(nfeatures=n),
    "orb": lambda n: cv2.ORB_create(nfeatures=n or 500),
}


def detect_features(
    detect: np.ndarray, describe: np.ndarray | None = None, detector: str = "sift", max_keypoints: int = 0
) -> Features:
    """Detect keypoints on ``detect`` and compute their descriptors on ``describe``.

    Args:
        detect: 8-bit image for detection.
        describe: 8-bit image of the same size for the descriptors (defaults to ``detect``).
        detector: a key of :data:`DETECTORS` (``"sift"``, ``"orb"``).
        max_keypoints: keep at most this many keypoints (0: no limit; ORB's own default, 500, for ``"orb"``).

    Returns:
        The features.
    """
    describe = detect if describe is None else describe
    check_u8(detect, "detect")
    check_u8(describe, "describe")
    if describe.shape != detect.shape:
        raise ValueError("the describe image must have the size of its detect image")
    if detector not in DETECTORS:
        raise ValueError(f"detector must be one of {', '.join(DETECTORS)}, got {detector!r}")
    engine = DETECTORS[detector](max_keypoints)
    keypoints = engine.detect(detect, None)
    descriptors = None
    if keypoints:
        keypoints, descriptors = engine.compute(describe, keypoints)
    if descriptors is None or not keypoints:
        empty = np.zeros((0, 128), np.float32) if detector == "sift" else np.zeros((0, 32), np.uint8)
        return Features(np.zeros((0, 2), np.float32), empty)
    points = np.array([k.pt for k in keypoints], dtype=np.float32).reshape(-1, 2)
    return Features(points, descriptors)


def sift_features(detect: np.ndarray, describe: np.ndarray | None = None, max_keypoints: int = 0) -> Features:
    """:func:`detect_features` with SIFT (arguments as there)."""
    return detect_features(detect, describe, "sift", max_keypoints)


def match_features(a: Features, b: Features, ratio: float = 0.8) -> Matches:
    """Lowe ratio-test nearest-neighbour matches from the features of A to those of B (L2; Hamming for uint8).

    Args:
        a: features of image A.
        b: features of image B.
        ratio: Lowe's ratio threshold (best / second-best distance).

    Returns:
        The matches.
    """
    empty = np.zeros((0, 2), dtype=np.float32)
    if len(a) == 0 or len(b) < 2:
        return Matches(empty, empty, len(a), len(b))
    norm = cv2.NORM_HAMMING if a.descriptors.dtype == np.uint8 else cv2.NORM_L2
    knn = cv2.BFMatcher(norm).knnMatch(a.descriptors, b.descriptors, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    pa = a.points[[m.queryIdx for m in good]].reshape(-1, 2)
    pb = b.points[[m.trainIdx for m in good]].reshape(-1, 2)
    return Matches(pa, pb, len(a), len(b))


def sift_match(
    detect_a: np.ndarray,
    detect_b: np.ndarray,
    describe_a: np.ndarray | None = None,
    describe_b: np.ndarray | None = None,
    ratio: float = 0.8,
    max_keypoints: int = 0,
) -> Matches:
    """Detect SIFT keypoints, describe them, and keep Lowe ratio-test matches from A to B.

    Args:
        detect_a: 8-bit image A for detection.
        detect_b: 8-bit image B for detection.
        describe_a: 8-bit image A for the descriptors (defaults to ``detect_a``); same size as ``detect_a``.
        describe_b: likewise for B.
        ratio: Lowe's ratio threshold (best / second-best distance).
        max_keypoints: keep at most this many keypoints per image (0: no limit).

    Returns:
        The matches.
    """
    return match_features(
        sift_features(detect_a, describe_a, max_keypoints),
        sift_features(detect_b, describe_b, max_keypoints),
        ratio,
    )


def correct_matches(matches: Matches, homography: np.ndarray | None = None, tolerance: float = 3.0) -> np.ndarray:
    """Which matches agree with a known geometry.

    Args:
        matches: the matches.
        homography: 3 x 3 map from A's pixels to B's (identity when ``None``).
        tolerance: largest reprojection distance in pixels for a correct match.

    Returns:
        Boolean mask of length ``len(matches)``.
    """
    if len(matches) == 0:
        return np.zeros(0, dtype=bool)
    pa = matches.points_a.astype(np.float64)
    if homography is not None:
        ph = np.c_[pa, np.ones(len(pa))] @ np.asarray(homography, dtype=np.float64).T
        pa = ph[:, :2] / ph[:, 2:3]
    return np.linalg.norm(pa - matches.points_b, axis=1) <= tolerance


def ransac_inliers(
    matches: Matches, model: str = "fundamental", threshold: float = 3.0, seed: int = 0
) -> np.ndarray:
    """RANSAC inliers of a fundamental matrix or a homography fitted to the matches.

    Args:
        matches: the matches.
        model: ``"fundamental"`` (needs >= 8 matches) or ``"homography"`` (>= 4).
        threshold: RANSAC inlier distance in pixels.
        seed: OpenCV's RNG seed, for repeatable counts.

    Returns:
        Boolean inlier mask of length ``len(matches)`` (all ``False`` when too few matches).
    """
    need = {"fundamental": 8, "homography": 4}
    if model not in need:
        raise ValueError(f"model must be 'fundamental' or 'homography', got {model!r}")
    if len(matches) < need[model]:
        return np.zeros(len(matches), dtype=bool)
    cv2.setRNGSeed(seed)
    if model == "fundamental":
        _, mask = cv2.findFundamentalMat(matches.points_a, matches.points_b, cv2.FM_RANSAC, threshold, 0.999)
    else:
        _, mask = cv2.findHomography(matches.points_a, matches.points_b, cv2.RANSAC, threshold)
    if mask is None:
        return np.zeros(len(matches), dtype=bool)
    return mask.ravel().astype(bool)
