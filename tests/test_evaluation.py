"""Metrics against closed forms, representations, descriptors, matching on known geometry, the lambda rule."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from illuminv_torch.evaluation import (
    MADDERN_ALPHA,
    available_representations,
    correct_matches,
    d_prime,
    describe,
    descriptors,
    evaluate_matching,
    get_representation,
    keypoints,
    matching,
    metrics,
    parse_representation,
    place_separation,
    positives_from_ground_truth,
    precision_recall,
    ransac_inliers,
    recall_at_k,
    represent,
    representations,
    resolution_aware_lambda,
    score_vpr,
    sift_match,
    to_uint8,
    wiener_cutoff,
    within_between,
)
from illuminv_torch.evaluation.outputs import write_png


def test_identity_similarity_is_perfect() -> None:
    sim = torch.eye(10)
    pos = positives_from_ground_truth(torch.arange(10), 10)
    assert recall_at_k(sim, pos) == {1: 1.0, 5: 1.0, 10: 1.0}
    pr = precision_recall(sim, pos)
    assert pr.auc == pytest.approx(1.0) and pr.recall_at_100_precision == pytest.approx(1.0)


def test_known_permutation() -> None:
    n = 8
    perm = torch.tensor([1, 0, 2, 3, 5, 4, 6, 7])  # query i retrieves reference perm[i] first, the truth second
    sim = torch.zeros(n, n)
    sim[torch.arange(n), perm] = 1.0
    sim[torch.arange(n), torch.arange(n)] += 0.5
    pos = positives_from_ground_truth(torch.arange(n), n)
    r = recall_at_k(sim, pos, (1, 2))
    assert r[1] == pytest.approx(4 / 8) and r[2] == pytest.approx(1.0)
    assert recall_at_k(sim, positives_from_ground_truth(torch.arange(n), n, tolerance=1), (1,))[1] == 1.0


def test_precision_recall_closed_form() -> None:
    # best-match scores 0.9 (right), 0.8 (wrong), 0.7 (right) of 3 queries: AP = 1/3 * 1 + 1/3 * 2/3.
    sim = torch.tensor([[0.9, 0.0, 0.0], [0.0, 0.0, 0.8], [0.0, 0.0, 0.7]])
    pr = precision_recall(sim, positives_from_ground_truth(torch.arange(3), 3))
    assert pr.auc == pytest.approx(1 / 3 + 2 / 9)
    assert pr.recall_at_100_precision == pytest.approx(1 / 3)
    assert pr.precision.tolist() == pytest.approx([1.0, 0.5, 2 / 3])


def test_d_prime_of_known_gaussians() -> None:
    g = torch.Generator().manual_seed(1)
    w = 2.0 + torch.randn(200_000, generator=g)
    b = torch.randn(200_000, generator=g) * math.sqrt(3.0)
    assert d_prime(w, b) == pytest.approx(2.0 / math.sqrt(2.0), rel=0.02)
    sim = torch.tensor([[1.0, 0.9, 0.1], [0.9, 1.0, 0.2], [0.1, 0.2, 1.0]])
    within, between = within_between(sim, ["a", "a", "b"])
    assert within.tolist() == pytest.approx([0.9]) and between.tolist() == pytest.approx([0.1, 0.2])


def test_representation_registry() -> None:
    names = available_representations()
    for required in ("raw", "stretch", "clahe", "log", "maddern", "nu", "mu", "shadow_free", "fused"):
        assert required in names
    assert parse_representation("nu:lam=4,gamma=2") == ("nu", {"lam": 4.0, "gamma": 2.0})
    with pytest.raises(ValueError, match="unknown representation"):
        get_representation("nope")
    with pytest.raises(ValueError, match="key=number"):
        get_representation("nu:lam")
    assert MADDERN_ALPHA == pytest.approx(0.512, abs=1e-3)
    x = torch.rand(3, 3, 24, 32) * 0.9 + 0.05
    for name in ("raw", "stretch", "clahe", "log", "maddern", "nu", "nu:lam=0.01", "mu"):
        assert represent(name, x, batch_size=2).shape == (3, 1, 24, 32), name


@pytest.mark.parametrize("name", ["shadow_free", "fused", "keypoint"])
def test_layer_representations(name: str) -> None:
    x = torch.rand(2, 3, 24, 32) * 0.9 + 0.05
    out = represent(name, x)
    assert out.shape == (2, 1, 24, 32) and bool(torch.isfinite(out).all())


def test_descriptors_are_zncc() -> None:
    rep = torch.rand(4, 1, 64, 128)
    for name in ("thumbnail", "patchnorm", "hog"):
        d = describe(rep, name)
        assert d.shape[0] == 4
        assert torch.allclose(d.norm(dim=1), torch.ones(4), atol=1e-5)
        assert torch.allclose(d.mean(1), torch.zeros(4), atol=1e-5)
    # ZNCC is invariant to a gain and an offset of the representation.
    assert torch.allclose(describe(rep, "thumbnail"), describe(3.0 * rep - 1.0, "thumbnail"), atol=1e-5)


def test_score_vpr_and_separation_on_synthetic_places() -> None:
    g = torch.Generator().manual_seed(0)
    places = torch.rand(6, 3, 32, 64, generator=g)
    query = (0.5 * places + 0.2).clamp(0, 1)  # darker copies of the same places
    res = score_vpr(represent("raw", query), represent("raw", places), torch.arange(6), "raw")
    assert res.recall[1] == 1.0 and res.pr.auc == pytest.approx(1.0)
    sep = place_separation(
        {"a": torch.stack([places[0], query[0]]), "b": torch.stack([places[1], query[1]])}, "raw"
    )
    assert sep.d_prime > 2.0


def _texture(h: int = 240, w: int = 320) -> np.ndarray:
    rng = np.random.default_rng(0)
    noise = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 2.0)
    return cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def test_matching_counts_correct_matches_of_known_shift() -> None:
    a = _texture()
    shift = np.float32([[1, 0, 7], [0, 1, -4]])
    b = cv2.warpAffine(a, shift, (a.shape[1], a.shape[0]), borderMode=cv2.BORDER_REFLECT)
    m = sift_match(a, b)
    assert len(m) > 50
    h = np.vstack([shift, [0, 0, 1]])
    good = correct_matches(m, h, 3.0)
    assert good.mean() > 0.9
    assert correct_matches(m, None, 3.0).mean() < 0.1  # identity is the wrong geometry here
    assert ransac_inliers(m, "homography").mean() > 0.9
    assert ransac_inliers(m, "fundamental").sum() > 40


def test_evaluate_matching_identity_and_paper_variant() -> None:
    a = torch.from_numpy(_texture()).float().div(255).expand(3, -1, -1)
    images = torch.stack([a, (0.4 * a + 0.1)])  # same view, darker
    for spec in ("raw", "nu+mu"):
        res = evaluate_matching(images, images, [(0, 1)], spec, "identity", 3.0)
        assert res.row()["good"] > 20 and res.row()["good_fraction"] > 0.8, spec


def test_to_uint8_robust_min_max() -> None:
    x = torch.linspace(-5, 5, 1000).view(1, 1, -1)
    u = to_uint8(x[0])
    assert u.dtype == np.uint8 and u.min() == 0 and u.max() == 255
    assert (to_uint8(torch.zeros(1, 4, 4)) == 0).all()


def test_resolution_aware_lambda() -> None:
    assert resolution_aware_lambda(320) == pytest.approx(0.5)
    assert resolution_aware_lambda(160) == pytest.approx(2.0)
    assert resolution_aware_lambda(640, reference_width=320, reference_lambda=0.02) == pytest.approx(0.005)
    assert wiener_cutoff(0.5) == pytest.approx(math.asin(math.sqrt(0.5) / 2) / math.pi)
    assert wiener_cutoff(16.0) == 0.5


def test_representation_keys_come_from_the_signatures():
    from illuminv_torch.evaluation.representations import representation_keys

    # nu and fused are the default layer's outputs: lam None means "from the scale-free cut-off"
    layer_keys = {"lam": None, "cutoff": 2.3, "gamma": 2.0, "eps": 1.0 / 255.0, "fixed_angle": None}
    layer_keys |= {"mask_sigma": 0.1, "shadow_compensation": None, "fusion_weight": None}
    assert representation_keys("nu") == layer_keys
    assert representation_keys("raw") == {}
    assert set(representation_keys("fused")) == set(layer_keys)
    assert set(representation_keys("fused_u8")) == set(layer_keys) | {"equalize", "highpass"}
    assert get_representation("fused:fusion_weight=0.5").keywords == {"fusion_weight": 0.5}


def test_an_unknown_representation_key_lists_the_valid_ones():
    with pytest.raises(
        ValueError,
        match=r"^representation 'nu' has no argument 'lambda'; did you mean 'lam'\? it takes lam, cutoff \(default 2.3\), "
        r"gamma \(default 2\), eps \(default 0.00392157\), fixed_angle, mask_sigma \(default 0.1\), "
        r"shadow_compensation, fusion_weight$",
    ):
        get_representation("nu:lambda=0.002")
    with pytest.raises(ValueError, match=r"^representation 'raw' has no argument 'lam'; it takes no arguments$"):
        get_representation("raw:lam=1")
    assert get_representation("fused:fixed_angle=40,lam=0.01").keywords == {"fixed_angle": 40.0, "lam": 0.01}


# ---------------------------------------------------------------- error cases, one class per function


class TestThumbnailDescriptor:
    def test_error_messages(self) -> None:
        with pytest.raises(
            ValueError, match=r"descriptors take a \(B, 1, H, W\) representation, got \(2, 3, 32, 64\)"
        ):
            descriptors.thumbnail_descriptor(torch.rand(2, 3, 32, 64))


class TestPatchNormalisedDescriptor:
    def test_error_messages(self) -> None:
        rep = torch.rand(1, 1, 16, 16)
        with pytest.raises(ValueError, match=r"thumbnail size \(30, 64\) must be a multiple of patch 8"):
            descriptors.patch_normalised_descriptor(rep, size=(30, 64))


class TestHogDescriptor:
    def test_error_messages(self) -> None:
        rep = torch.rand(1, 1, 16, 16)
        with pytest.raises(ValueError, match=r"thumbnail size \(60, 128\) must be a multiple of cell 8"):
            descriptors.hog_descriptor(rep, size=(60, 128))


class TestDescribe:
    def test_error_messages(self) -> None:
        rep = torch.rand(2, 1, 32, 64)
        with pytest.raises(ValueError, match="unknown descriptor 'bogus'; choose from"):
            descriptors.describe(rep, "bogus")


class TestWienerCutoff:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match="lam and gamma must be positive"):
            wiener_cutoff(-1.0)


class TestResolutionAwareLambda:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match="width, reference_width and reference_lambda must be positive"):
            resolution_aware_lambda(0)


class TestSiftFeatures:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match=r"must be a 2-D uint8 array \(convert with to_uint8\)"):
            matching.sift_features(np.zeros((8, 8), dtype=np.float32))
        with pytest.raises(ValueError, match="the describe image must have the size of its detect image"):
            matching.sift_features(np.zeros((8, 8), np.uint8), np.zeros((8, 9), np.uint8))


class TestDetectFeatures:
    def test_orb_matches_of_a_known_shift_by_hamming_distance(self) -> None:
        a = _texture()
        shift = np.float32([[1, 0, 7], [0, 1, -4]])
        b = cv2.warpAffine(a, shift, (a.shape[1], a.shape[0]), borderMode=cv2.BORDER_REFLECT)
        fa, fb = (matching.detect_features(v, None, "orb", 500) for v in (a, b))
        assert fa.descriptors.dtype == np.uint8 and fa.descriptors.shape[1] == 32 and len(fa) <= 500
        m = matching.match_features(fa, fb)
        assert len(m) > 50 and correct_matches(m, np.vstack([shift, [0, 0, 1]]), 3.0).mean() > 0.9

    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match="detector must be one of sift, orb, got 'surf'"):
            matching.detect_features(np.zeros((8, 8), np.uint8), detector="surf")
        assert len(matching.detect_features(np.zeros((40, 40), np.uint8), detector="orb")) == 0


class TestRansacInliers:
    def test_error_messages(self) -> None:
        m = matching.Matches(np.zeros((8, 2)), np.zeros((8, 2)), 8, 8)
        with pytest.raises(ValueError, match="model must be 'fundamental' or 'homography', got 'affine'"):
            matching.ransac_inliers(m, model="affine")


class TestWithinBetween:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match="need a square similarity matrix and one label per image"):
            metrics.within_between(torch.zeros(2, 3), ["a", "b"])


class TestDPrime:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match="d' needs at least two within-place and two between-place values"):
            metrics.d_prime(torch.ones(1), torch.ones(3))


class TestRecallAtK:
    def test_error_messages(self) -> None:
        with pytest.raises(
            ValueError, match=r"similarity \(2, 3\) and positives \(2, 2\) must be the same 2-D shape"
        ):
            metrics.recall_at_k(torch.zeros(2, 3), torch.zeros(2, 2, dtype=torch.bool))


class TestToUint8:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match=r"to_uint8 takes a \(1, H, W\) or \(H, W\) image, got \(3, 4, 4\)"):
            to_uint8(torch.zeros(3, 4, 4))


class TestParseRepresentation:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match=r"bad argument 'lam' in representation 'nu:lam'; write key=number"):
            representations.parse_representation("nu:lam")


class TestRepresent:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match=r"a representation takes a \(B, 3, H, W\) or \(B, 1, H, W\) batch"):
            representations.represent("raw", torch.rand(3, 8, 8))


class TestRegisterRepresentation:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match="representation name 'raw' is invalid or already registered"):
            representations.register_representation("raw", "duplicate")(lambda batch: batch)


class TestEvaluateMatching:
    def test_error_messages(self) -> None:
        x = torch.rand(2, 3, 6, 6)
        with pytest.raises(ValueError, match="geometry must be identity, fundamental or homography, got 'bogus'"):
            keypoints.evaluate_matching(x, x, [(0, 0)], "raw", geometry="bogus")


class TestPlaceSeparation:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match=r"place separation needs at least two cameras \(places\)"):
            place_separation({"a": torch.rand(2, 1, 32, 64)}, "raw")


class TestWritePng:
    def test_error_messages(self, tmp_path: Path) -> None:
        # OpenCV's PBM writer takes one channel only, so it reports failure for an RGB image
        with pytest.raises(
            ValueError,
            match=r"cannot encode a uint8 image of shape \(4, 4, 3\) as \.pbm for .*x\.pbm: write_png takes 8-bit "
            r"grey \(H, W\) or RGB \(H, W, 3\) images \(\.pgm and \.pbm grey only, \.ppm RGB only\)",
        ):
            write_png(tmp_path / "x.pbm", np.zeros((4, 4, 3), np.uint8))
        # a float64 image makes OpenCV raise its own cv2.error: it comes out as the same ValueError
        with pytest.raises(ValueError, match=r"cannot encode a float64 image of shape \(4, 4, 3\) as \.png for "):
            write_png(tmp_path / "f.png", np.zeros((4, 4, 3)))
        with pytest.raises(
            ValueError,
            match=r"cannot write image file .*x\.txt: unknown image suffix '\.txt'; use one of \.png, \.jpg, "
            r"\.jpeg, \.bmp, \.tif, \.tiff, \.pgm, \.ppm, \.pbm, \.pnm, \.webp",
        ):
            write_png(tmp_path / "sub" / "x.txt", np.zeros((4, 4), np.uint8))
        assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written, no temporary file, no folder
        assert write_png(tmp_path / "UPPER.PNG", np.zeros((4, 4), np.uint8)).is_file()  # suffixes in any case
        assert cv2.imread(str(write_png(tmp_path / "no_suffix", np.zeros((4, 4), np.uint8)))) is not None  # PNG
