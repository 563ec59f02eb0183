"""Evaluation: representations, global descriptors, place-recognition metrics, keypoint matching, reports."""

from ..wiener.cutoff import resolution_aware_lambda, wiener_cutoff
from .bootstrap import RatioInterval, paired_ratio_interval
from .descriptors import DESCRIPTORS, describe, hog_descriptor, patch_normalised_descriptor, thumbnail_descriptor
from .keypoints import MatchResult, PairScore, evaluate_matching, split_matching_spec
from .matching import (
    Features,
    Matches,
    correct_matches,
    detect_features,
    match_features,
    ransac_inliers,
    sift_features,
    sift_match,
)
from .metrics import (
    PrecisionRecall,
    d_prime,
    positives_from_ground_truth,
    precision_recall,
    recall_at_k,
    top1_hits,
    within_between,
)
from .report import markdown_table
from .representations import (
    MADDERN_ALPHA,
    Representation,
    available_representations,
    describe_representation,
    get_representation,
    parse_representation,
    register_representation,
    represent,
)
from .separation import SeparationResult, place_separation
from .uint8 import to_uint8
from .vpr import VPRResult, score_vpr

__all__ = [
    "DESCRIPTORS",
    "MADDERN_ALPHA",
    "Features",
    "MatchResult",
    "Matches",
    "PairScore",
    "PrecisionRecall",
    "RatioInterval",
    "Representation",
    "SeparationResult",
    "VPRResult",
    "available_representations",
    "correct_matches",
    "d_prime",
    "describe",
    "describe_representation",
    "detect_features",
    "evaluate_matching",
    "get_representation",
    "hog_descriptor",
    "markdown_table",
    "match_features",
    "paired_ratio_interval",
    "parse_representation",
    "patch_normalised_descriptor",
    "place_separation",
    "positives_from_ground_truth",
    "precision_recall",
    "ransac_inliers",
    "recall_at_k",
    "register_representation",
    "represent",
    "resolution_aware_lambda",
    "score_vpr",
    "sift_features",
    "sift_match",
    "split_matching_spec",
    "thumbnail_descriptor",
    "to_uint8",
    "top1_hits",
    "wiener_cutoff",
    "within_between",
]
