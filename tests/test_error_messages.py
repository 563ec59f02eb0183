"""Every user-triggerable error message that no other test file asserts, each shown once with its text.

Found by listing every ``raise`` in the package and grepping ``tests/`` for its message; the contract messages
of ``_checks.py`` are asserted for every entry point in ``test_robustness.py``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import illuminv_torch as iv
from illuminv_torch import AngleTracker
from illuminv_torch.cli import main
from illuminv_torch.config import ConfigError, layer_from_config
from illuminv_torch.data import DatasetError, ImageSequence, list_images, pairs_from_csv, tilde_cameras
from illuminv_torch.data.io import resized_shape
from illuminv_torch.data.nordland import nordland
from illuminv_torch.data.pairs import PlaceRecognitionPairs
from illuminv_torch.evaluation import descriptors, keypoints, lambda_rule, matching, metrics, representations
from illuminv_torch.evaluation.uint8 import to_uint8

X = torch.rand(2, 3, 6, 6)


def _img(path: Path, h: int = 8, w: int = 10) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((h, w, 3), 128, dtype=np.uint8))
    return path


# ---------------------------------------------------------------- angle search


def test_angle_argument_messages() -> None:
    with pytest.raises(ValueError, match=r"max_pixels must be None or an int >= 1, got 0"):
        iv.invariant_angle(X, max_pixels=0)
    with pytest.raises(ValueError, match=r"step \(5\) must not exceed refine \(2\)"):
        iv.invariant_angle(X, step=5, refine=2)
    with pytest.raises(ValueError, match="window needs center: it is the half-width of the search around center"):
        iv.invariant_angle(X, window=3.0)
    with pytest.raises(ValueError, match=r"step \(5.0\) must not exceed window \(2.0\)"):
        iv.invariant_angle(X, center=100.0, window=2.0, step=5.0, refine=10.0)
    with pytest.raises(ValueError, match=r"min_fraction must be in \(0, 1\], got 0"):
        iv.is_achromatic(X, min_fraction=0)
    with pytest.raises(ValueError, match=r"angle must be finite, got nan"):
        iv.shadow_free(X, float("nan"))


def test_tracker_stream_count_message() -> None:
    tracker = AngleTracker()
    tracker(X)
    with pytest.raises(ValueError, match=r"the tracker holds 2 streams but got a batch of 3 .*call reset\(\)"):
        tracker(torch.rand(3, 3, 6, 6))


def test_wavelength_messages() -> None:
    with pytest.raises(ValueError, match=r"peak wavelengths must be positive \(nanometres\)"):
        iv.invariant_angle_from_wavelengths([610.0, -540.0, 450.0])
    with pytest.raises(ValueError, match="peak wavelengths must be ordered lambda_R > lambda_G > lambda_B"):
        iv.invariant_angle_from_wavelengths([450.0, 540.0, 610.0])


# ---------------------------------------------------------------- config


def test_config_messages() -> None:
    with pytest.raises(ConfigError, match=r"learnable must be true, false or a list of names from"):
        layer_from_config({"layer": {"learnable": 3}})
    with pytest.raises(ConfigError, match=r"layer must be a mapping of layer settings, got 5"):
        layer_from_config({"layer": 5})


# ---------------------------------------------------------------- data


def test_data_messages(tmp_path: Path) -> None:
    _img(tmp_path / "file.png")
    with pytest.raises(DatasetError, match="not a folder: "):
        list_images(tmp_path / "file.png")
    with pytest.raises(DatasetError, match="folder not found: "):
        list_images(tmp_path / "nope")
    with pytest.raises(ValueError, match="resize width must be positive, got 0"):
        resized_shape(10, 10, 0)
    with pytest.raises(ValueError, match=r"resize size must be positive, got \(0, 4\)"):
        resized_shape(10, 10, (0, 4))
    with pytest.raises(DatasetError, match="image sequence 'empty' is empty"):
        ImageSequence("empty", []).load()
    with pytest.raises(DatasetError, match="Nordland folder not found: "):
        nordland(tmp_path / "nope")
    (tmp_path / "nordland").mkdir()
    with pytest.raises(DatasetError, match="Nordland season folders 'summer' and 'winter' not found in"):
        nordland(tmp_path / "nordland")
    with pytest.raises(DatasetError, match="TILDE webcam folder not found: "):
        tilde_cameras(tmp_path / "nope")
    (tmp_path / "tilde").mkdir()
    with pytest.raises(DatasetError, match="no camera folders in"):
        tilde_cameras(tmp_path / "tilde")
    with pytest.raises(DatasetError, match="TILDE camera folder not found: "):
        tilde_cameras(tmp_path / "tilde", ["Courbevoie"])
    seq = ImageSequence("s", [tmp_path / "file.png"])
    with pytest.raises(DatasetError, match=r"ground_truth has shape \(2,\), expected \(1,\)"):
        PlaceRecognitionPairs("p", seq, seq, torch.zeros(2, dtype=torch.long))


def test_pairs_csv_messages(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="pairs CSV not found: "):
        pairs_from_csv(tmp_path / "none.csv")
    csv = tmp_path / "p.csv"
    csv.write_text("query,reference\n")
    with pytest.raises(DatasetError, match="pairs CSV .* has no rows"):
        pairs_from_csv(csv)
    csv.write_text("query,reference\nq.png,r.png\n")
    with pytest.raises(DatasetError, match="pairs CSV .* names a missing image: "):
        pairs_from_csv(csv)


# ---------------------------------------------------------------- evaluation


def test_evaluation_messages() -> None:
    rep = torch.rand(2, 1, 32, 64)
    with pytest.raises(
        ValueError, match=r"descriptors take a \(B, 1, H, W\) representation, got \(2, 3, 32, 64\)"
    ):
        descriptors.thumbnail_descriptor(torch.rand(2, 3, 32, 64))
    with pytest.raises(ValueError, match="unknown descriptor 'bogus'; choose from"):
        descriptors.describe(rep, "bogus")
    with pytest.raises(ValueError, match="lam and gamma must be positive"):
        lambda_rule.wiener_cutoff(-1.0)
    with pytest.raises(ValueError, match="width, reference_width and reference_lambda must be positive"):
        lambda_rule.resolution_aware_lambda(0)
    with pytest.raises(ValueError, match=r"must be a 2-D uint8 array \(convert with to_uint8\)"):
        matching.sift_features(np.zeros((8, 8), dtype=np.float32))
    with pytest.raises(ValueError, match="need a square similarity matrix and one label per image"):
        metrics.within_between(torch.zeros(2, 3), ["a", "b"])
    with pytest.raises(ValueError, match=r"to_uint8 takes a \(1, H, W\) or \(H, W\) image, got \(3, 4, 4\)"):
        to_uint8(torch.zeros(3, 4, 4))
    with pytest.raises(ValueError, match=r"bad argument 'lam' in representation 'nu:lam'; write key=number"):
        representations.parse_representation("nu:lam")
    with pytest.raises(ValueError, match=r"a representation takes a \(B, 3, H, W\) or \(B, 1, H, W\) batch"):
        representations.represent("raw", torch.rand(3, 8, 8))
    with pytest.raises(ValueError, match="representation name 'raw' is invalid or already registered"):
        representations.register_representation("raw", "duplicate")(lambda batch: batch)
    with pytest.raises(ValueError, match="geometry must be identity, fundamental or homography, got 'bogus'"):
        keypoints.evaluate_matching(X, X, [(0, 0)], "raw", geometry="bogus")


# ---------------------------------------------------------------- command line


def _err(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 2) -> str:
    assert main(argv) == code
    return capsys.readouterr().err


def test_cli_messages(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _img(tmp_path / "a" / "x.png")
    _img(tmp_path / "b" / "x.png")
    err = _err(capsys, ["transform", str(tmp_path / "a"), str(tmp_path / "b"), "-o", str(tmp_path / "o")])
    assert "two inputs would write the same output x.png" in err
    out = str(tmp_path / "o")
    err = _err(capsys, ["eval-vpr", "--dataset", "folders", "--out", out, "--representations", "raw"])
    assert "illuminv eval-vpr: error: this dataset needs --reference" in err
    _img(tmp_path / "q" / "x.png", 12, 10)
    argv = ["--dataset", "folders", "--reference", str(tmp_path / "a"), "--query", str(tmp_path / "q")]
    err = _err(
        capsys, ["eval-vpr", *argv, "--out", out, "--representations", "raw", "--size", "8x10", "--queries", "0:5"]
    )
    assert "--queries 0:5 exceeds the 1 queries of" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["transform", "x", "-o", "o", "--batch-size", "0"], "--batch-size: must be an integer >= 1, got '0'"),
        (["transform", "x", "-o", "o", "--batch-size", "-1"], "--batch-size: must be an integer >= 1, got '-1'"),
        (["transform", "x", "-o", "o", "--batch-size", "two"], "--batch-size: must be an integer >= 1, got 'two'"),
        (["transform", "x", "-o", "o", "--width", "0"], "--width: must be an integer >= 1, got '0'"),
        (["eval-match", "--dataset", "tilde", "--out", "o", "--tolerance", "nan"], "must be a finite number in"),
        (
            ["eval-match", "--dataset", "tilde", "--out", "o", "--ratio", "2"],
            r"--ratio: must be a finite number in (0, 1]",
        ),
        (
            ["eval-match", "--dataset", "tilde", "--out", "o", "--ratio", "x"],
            "--ratio: must be a number in (0, 1]",
        ),
        (["eval-match", "--dataset", "tilde", "--out", "o", "--step", "0"], "--step: must be an integer >= 1"),
        (
            ["eval-vpr", "--dataset", "tilde", "--out", "o", "--tolerance", "-1"],
            "--tolerance: must be an integer >= 0",
        ),
    ],
)
def test_cli_numeric_flags_are_validated(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before the fix ``--batch-size 0`` raised ``ValueError: range() arg 3 must not be zero`` (a traceback),
    ``--batch-size -1`` printed "wrote N images" and wrote none, and ``--width 0`` a traceback."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_image_sets_of_different_sizes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _img(tmp_path / "r" / "x.png", 8, 10)
    _img(tmp_path / "q" / "x.png", 12, 10)
    argv = ["--dataset", "folders", "--reference", str(tmp_path / "r"), "--query", str(tmp_path / "q")]
    err = _err(capsys, ["eval-vpr", *argv, "--out", str(tmp_path / "o"), "--representations", "raw"])
    assert (
        "query images are 320x384 but reference images are 320x256 after resizing; pass --width or --size" in err
    )
    err = _err(capsys, ["eval-match", *argv, "--out", str(tmp_path / "o"), "--representations", "raw"])
    assert "the two image sets differ in size after resizing; pass --width or --size" in err


def test_more_evaluation_and_stage_messages() -> None:
    rep = torch.rand(1, 1, 16, 16)
    with pytest.raises(ValueError, match=r"thumbnail size \(30, 64\) must be a multiple of patch 8"):
        descriptors.patch_normalised_descriptor(rep, size=(30, 64))
    with pytest.raises(ValueError, match=r"thumbnail size \(60, 128\) must be a multiple of cell 8"):
        descriptors.hog_descriptor(rep, size=(60, 128))
    m = matching.Matches(np.zeros((8, 2)), np.zeros((8, 2)), 8, 8)
    with pytest.raises(ValueError, match="model must be 'fundamental' or 'homography', got 'affine'"):
        matching.ransac_inliers(m, model="affine")
    with pytest.raises(TypeError, match="lam must be a floating-point tensor, got torch.int64"):
        iv.wiener_decompose(X, lam=torch.tensor(1))
    with pytest.raises(ValueError, match=r"lam must be a float, a 0-d tensor or a \(2,\) tensor, got \(3,\)"):
        iv.wiener_decompose(X, lam=torch.ones(3))


def test_demo_sample_folder_not_found(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["demo", "--out", str(tmp_path / "o"), "--sample", str(tmp_path / "nope"), "--representations", "raw"]
    assert "illuminv demo: error: sample folder not found: " in _err(capsys, argv)
