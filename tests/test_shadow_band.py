"""The shadow-band evaluation (evaluation/shadow_band.py, ``illuminv eval-shadow``) on the bundled shadow photos."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_real_shadows import PAIRS, effect_size

from illuminv_torch.cli import main
from illuminv_torch.data import DatasetError
from illuminv_torch.evaluation.shadow_band import shadow_band_effect, shadow_band_table

SAMPLE = Path(__file__).resolve().parents[1] / "illuminv_torch" / "sample_data" / "shadow"


def test_effect_matches_the_issue_11_definition():
    rng = np.random.default_rng(0)
    image = rng.standard_normal((40, 50))
    image[20:, :25] += 1.5
    lit, shadow = [0, 0, 25, 20], [0, 20, 25, 40]
    assert shadow_band_effect(image, lit, shadow) == pytest.approx(effect_size(image, lit, shadow), rel=1e-12)
    assert shadow_band_effect(image, lit, shadow) > 1.0
    flat = np.zeros((10, 10))
    assert shadow_band_effect(flat, [0, 0, 5, 5], [5, 5, 10, 10]) == 0.0
    flat[5:, 5:] = 1.0
    assert shadow_band_effect(flat, [0, 0, 5, 5], [5, 5, 10, 10]) == float("inf")


def test_rectangle_errors():
    with pytest.raises(ValueError, match=r"lit rectangle \[0, 0, 0, 5\] is empty or outside the 10x10 image"):
        shadow_band_effect(np.zeros((10, 10)), [0, 0, 0, 5], [0, 0, 5, 5])
    with pytest.raises(ValueError, match=r"shadow rectangle \[0, 0, 5, 11\] is empty or outside the 10x10 image"):
        shadow_band_effect(np.zeros((10, 10)), [0, 0, 5, 5], [0, 0, 5, 11])


def test_table_on_the_bundled_photos_scales_the_labels():
    rows = shadow_band_table(SAMPLE, PAIRS, ["log"])
    assert [r["photo"] for r in rows] == ["27.jpg", "88.jpg"]
    assert all(float(r["log"]) > 2.0 for r in rows)  # the labels mark a real shadow in the log intensity
    wide = shadow_band_table(SAMPLE, PAIRS, ["log"], width=320)  # the demo's working width
    assert [r["size"] for r in wide] == ["320x320", "320x320"]
    for a, b in zip(rows, wide, strict=True):
        assert float(b["log"]) == pytest.approx(float(a["log"]), rel=0.15)


def test_table_errors(tmp_path: Path):
    with pytest.raises(DatasetError, match="cannot read the shadow labels"):
        shadow_band_table(SAMPLE, tmp_path / "missing.json", ["log"])
    cv2.imwrite(str(tmp_path / "other.png"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(
        DatasetError, match=r"no photo in .* has a label in .*shadow_pairs.json \(labels: 1, 27, 28"
    ):
        shadow_band_table(tmp_path, PAIRS, ["log"])


def test_cli_writes_the_table(tmp_path: Path, capsys):
    out = tmp_path / "out"
    args = [
        "eval-shadow",
        "--root",
        str(SAMPLE),
        "--pairs",
        str(PAIRS),
        "--representations",
        "log",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    assert "| 27.jpg | 256x256 |" in capsys.readouterr().out
    with open(out / "shadow_band.csv") as fh:
        assert [r["photo"] for r in csv.DictReader(fh)] == ["27.jpg", "88.jpg"]
    assert (out / "metrics.json").is_file()
