"""Dataset readers: the bundled sample, the real data (via ``shared_data``) and error messages."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from illuminv_torch.data import (
    DatasetError,
    ImageSequence,
    gardens_point,
    list_images,
    nordland,
    paired_folders,
    pairs_from_csv,
    read_image,
    resized_shape,
    tilde_cameras,
    tilde_night_day_split,
)
from illuminv_torch.data.pairs import PlaceRecognitionPairs

SAMPLE = Path(__file__).resolve().parents[1] / "illuminv_torch" / "sample_data"


def _write(path: Path, h: int, w: int, value: int = 128) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((h, w, 3), value, np.uint8))
    return path


def test_read_image_rgb_float_and_resize(tmp_path: Path) -> None:
    img = np.zeros((10, 20, 3), np.uint8)
    img[..., 2] = 255  # BGR red
    cv2.imwrite(str(tmp_path / "r.png"), img)
    x = read_image(tmp_path / "r.png")
    assert x.shape == (3, 10, 20) and x.dtype == torch.float32
    assert torch.allclose(x[0], torch.ones(10, 20)) and float(x[1:].abs().max()) == 0.0
    assert read_image(tmp_path / "r.png", 10).shape == (3, 5, 10)
    assert read_image(tmp_path / "r.png", (7, 9)).shape == (3, 7, 9)


def test_read_image_grey_and_16bit(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "g.png"), np.full((4, 4), 65535, np.uint16))
    x = read_image(tmp_path / "g.png")
    assert x.shape == (3, 4, 4) and torch.allclose(x, torch.ones_like(x))


def test_resized_shape() -> None:
    assert resized_shape(540, 960, 320) == (180, 320)
    assert resized_shape(540, 960, None) == (540, 960)
    with pytest.raises(ValueError):
        resized_shape(10, 10, 0)


def test_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="folder not found"):
        list_images(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="no image files"):
        list_images(tmp_path / "empty")
    (tmp_path / "bad.png").write_bytes(b"not an image")
    with pytest.raises(DatasetError, match="cannot read image file"):
        read_image(tmp_path / "bad.png")
    _write(tmp_path / "mixed" / "a.png", 10, 20)
    _write(tmp_path / "mixed" / "b.png", 12, 20)
    with pytest.raises(DatasetError, match="mixed image sizes.*b.png is 20x12"):
        ImageSequence.from_folder(tmp_path / "mixed").load()
    assert ImageSequence.from_folder(tmp_path / "mixed").load((8, 8)).shape == (2, 3, 8, 8)


def test_paired_folders_and_csv(tmp_path: Path) -> None:
    for name in ("a", "b", "c"):
        _write(tmp_path / "ref" / f"{name}.png", 8, 8)
    for name in ("c", "a", "z"):
        _write(tmp_path / "qry" / f"{name}.png", 8, 8)
    pairs = paired_folders(tmp_path / "ref", tmp_path / "qry")
    assert pairs.query.stems == ["a", "c"] and pairs.ground_truth.tolist() == [0, 2]
    (tmp_path / "pairs.csv").write_text(
        "query,reference\nqry/a.png,ref/b.png\nqry/c.png,ref/b.png\nqry/z.png,ref/a.png\n"
    )
    csv_pairs = pairs_from_csv(tmp_path / "pairs.csv")
    assert csv_pairs.ground_truth.tolist() == [0, 0, 1] and len(csv_pairs.reference) == 2
    (tmp_path / "bad.csv").write_text("q,r\n")
    with pytest.raises(DatasetError, match="columns 'query' and 'reference'"):
        pairs_from_csv(tmp_path / "bad.csv")
    _write(tmp_path / "other" / "q.png", 8, 8)
    with pytest.raises(DatasetError, match="no common file names"):
        paired_folders(tmp_path / "ref", tmp_path / "other")


def test_sample_gardens_point_and_tilde() -> None:
    gp = gardens_point(SAMPLE / "gardens_point")
    assert len(gp.query) == len(gp.reference) == 100 and gp.ground_truth.tolist() == list(range(100))
    assert gp.query.paths[0].name == "Image100.jpg" and gp.reference.paths[-1].name == "Image199.jpg"
    night = gp.query.load()
    assert night.shape[1:] == (3, 180, 320) and torch.equal(night[:, 0], night[:, 1])  # grey night frames
    cams = tilde_cameras(SAMPLE / "tilde")
    assert set(cams) == {"frankfurt", "courbevoie"}
    nights, days = tilde_night_day_split("frankfurt", cams["frankfurt"])
    assert len(nights) == 2 and len(days) == 4
    with pytest.raises(DatasetError, match="unknown Gardens Point traverse"):
        gardens_point(SAMPLE / "gardens_point", "day_middle")


def test_real_data_readers(shared_data: Path) -> None:
    gp = gardens_point(shared_data / "gardens_point", "day_left", "night_right")
    assert len(gp.query) == len(gp.reference) == 200
    assert gp.query.subset([0, 199]).load(320).shape == (2, 3, 180, 320)
    cams = tilde_cameras(shared_data / "webcam_tilde")
    assert {k: len(v) for k, v in cams.items()} == {"chamonix": 40, "courbevoie": 50, "frankfurt": 40}
    assert len(tilde_night_day_split("frankfurt", cams["frankfurt"])[0]) == 5
    nl = nordland(shared_data / "nordland_64x32")
    assert len(nl.query) == 3576 and nl.query.subset([0]).load().shape == (1, 3, 32, 64)


# ---------------------------------------------------------------- error cases, one class per function


class TestListImages:
    def test_error_messages(self, tmp_path: Path) -> None:
        _write(tmp_path / "file.png", 8, 10)
        with pytest.raises(DatasetError, match="not a folder: "):
            list_images(tmp_path / "file.png")
        with pytest.raises(DatasetError, match="folder not found: "):
            list_images(tmp_path / "nope")


class TestResizedShape:
    def test_error_messages(self) -> None:
        with pytest.raises(ValueError, match="resize width must be positive, got 0"):
            resized_shape(10, 10, 0)
        with pytest.raises(ValueError, match=r"resize size must be positive, got \(0, 4\)"):
            resized_shape(10, 10, (0, 4))


class TestImageSequence:
    def test_error_messages(self, tmp_path: Path) -> None:
        with pytest.raises(DatasetError, match="image sequence 'empty' is empty"):
            ImageSequence("empty", []).load()
        _write(tmp_path / "s" / "a.png", 8, 10)
        _write(tmp_path / "s" / "b.png", 12, 10)
        with pytest.raises(
            DatasetError,
            match=r"mixed image sizes in 's': a.png is 10x8 but b.png is 10x12 \(W x H\); resize them to one size "
            r"\(an exact \(H, W\) working size\)",
        ):
            ImageSequence.from_folder(tmp_path / "s").load()


class TestNordland:
    def test_error_messages(self, tmp_path: Path) -> None:
        with pytest.raises(DatasetError, match="Nordland folder not found: "):
            nordland(tmp_path / "nope")
        (tmp_path / "nordland").mkdir()
        with pytest.raises(DatasetError, match="Nordland season folders 'summer' and 'winter' not found in"):
            nordland(tmp_path / "nordland")


class TestTildeCameras:
    def test_error_messages(self, tmp_path: Path) -> None:
        with pytest.raises(DatasetError, match="TILDE webcam folder not found: "):
            tilde_cameras(tmp_path / "nope")
        (tmp_path / "tilde").mkdir()
        with pytest.raises(DatasetError, match="no camera folders in"):
            tilde_cameras(tmp_path / "tilde")
        with pytest.raises(DatasetError, match="TILDE camera folder not found: "):
            tilde_cameras(tmp_path / "tilde", ["Courbevoie"])


class TestPlaceRecognitionPairs:
    def test_error_messages(self, tmp_path: Path) -> None:
        _write(tmp_path / "file.png", 8, 10)
        seq = ImageSequence("s", [tmp_path / "file.png"])
        with pytest.raises(DatasetError, match=r"ground_truth has shape \(2,\), expected \(1,\)"):
            PlaceRecognitionPairs("p", seq, seq, torch.zeros(2, dtype=torch.long))


class TestPairsFromCsv:
    def test_error_messages(self, tmp_path: Path) -> None:
        with pytest.raises(DatasetError, match="pairs CSV not found: "):
            pairs_from_csv(tmp_path / "none.csv")
        csv = tmp_path / "p.csv"
        csv.write_text("query,reference\n")
        with pytest.raises(DatasetError, match="pairs CSV .* has no rows"):
            pairs_from_csv(csv)
        csv.write_text("query,reference\nq.png,r.png\n")
        with pytest.raises(DatasetError, match="pairs CSV .* names a missing image: "):
            pairs_from_csv(csv)
        csv.write_text("q,r\na.png,b.png\n")
        with pytest.raises(DatasetError, match="pairs CSV .* needs a header with columns 'query' and 'reference'"):
            pairs_from_csv(csv)


class TestGardensPoint:
    def test_error_messages(self, tmp_path: Path) -> None:
        (tmp_path / "gp").mkdir()
        with pytest.raises(
            DatasetError, match=r"no Gardens Point traverse folders \(day_left, day_right, night_right\) found in "
        ):
            gardens_point(tmp_path / "gp")


class TestReadImage:
    def test_error_messages(self, tmp_path: Path) -> None:
        with pytest.raises(DatasetError, match="image file not found: "):
            read_image(tmp_path / "none.png")
        tif = tmp_path / "float.tif"
        cv2.imwrite(str(tif), np.zeros((4, 4, 3), np.float32))
        with pytest.raises(DatasetError, match="unsupported pixel type float32 in image file: "):
            read_image(tif)
