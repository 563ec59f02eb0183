"""``illuminv calibrate``: the camera preset (angle, atomic write, loaded by the layer) and its errors."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml
from bench import angle_error, camera_frames

from illuminv_torch import IlluminationInvariant
from illuminv_torch.calibrate import calibrate_preset
from illuminv_torch.cli import main


def _write_frames(folder: Path, frames: np.ndarray) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, f in enumerate(frames):
        p = folder / f"frame{i:02d}.png"
        cv2.imwrite(str(p), np.round(f.transpose(1, 2, 0)[..., ::-1] * 255).astype(np.uint8))
        paths.append(str(p))
    return paths


def _error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("illuminv calibrate: error: ")
    return err


class TestRunCalibrate:
    """The ``illuminv calibrate`` command."""

    def test_writes_a_preset_the_layer_loads(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        video, truth = camera_frames(3, "narrow", frames=6)
        paths = _write_frames(tmp_path / "cam", video.numpy())
        out = tmp_path / "camera.yaml"
        assert main(["calibrate", *paths, "-o", str(out)]) == 0
        assert "angle" in capsys.readouterr().out
        preset = yaml.safe_load(out.read_text())
        assert set(preset) == {"layer"} and set(preset["layer"]) == {"fixed_angle"}
        angle = preset["layer"]["fixed_angle"]
        # the bench's truth for this camera (pooled known shadow steps); the PNGs are the frames the bench delivers
        assert float(angle_error(angle, truth)) < 6.0
        assert "confidence" in out.read_text().splitlines()[0] and "6 frames, 6 chromatic" in out.read_text()
        layer = IlluminationInvariant.from_config(out)
        assert layer.fixed_angle == pytest.approx(angle)
        assert {p.name for p in tmp_path.iterdir()} == {"cam", "camera.yaml"}  # no temporary file left behind

    def test_an_error_leaves_an_existing_preset_alone(
        self, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        out = tmp_path / "camera.yaml"
        out.write_text("layer:\n  fixed_angle: 100.0\n")
        grey = np.full((3, 3, 16, 16), 0.5)
        err = _error(capsys, ["calibrate", *_write_frames(tmp_path / "grey", grey), "-o", str(out)])
        assert "all 3 frames are achromatic" in err
        assert out.read_text() == "layer:\n  fixed_angle: 100.0\n"

    def test_errors(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        out = str(tmp_path / "c.yaml")
        assert "no frames given: pass the image files of one camera" in _error(capsys, ["calibrate", "-o", out])
        bad = tmp_path / "notes.png"
        bad.write_text("not an image")
        assert "cannot read image file (not an image, or corrupt)" in _error(
            capsys, ["calibrate", str(bad), "-o", out]
        )
        a = _write_frames(tmp_path / "a", np.random.default_rng(0).uniform(0.2, 0.8, (1, 3, 16, 16)))
        b = _write_frames(tmp_path / "b", np.random.default_rng(1).uniform(0.2, 0.8, (1, 3, 16, 24)))
        err = _error(capsys, ["calibrate", *a, *b, "-o", out])
        assert "frames of one camera must have one size, got 16x16, 16x24" in err
        assert not Path(out).exists()

    def test_the_prior_and_no_prior(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        """``calibrate`` searches with the sRGB prior (the frames are JPEG-engine sRGB here); ``--no-prior`` is the
        plain entropy search of :func:`estimate_camera_angle` with ``AngleSearch(prior=None)``."""
        from illuminv_torch.angle import AngleSearch, estimate_camera_angle
        from illuminv_torch.data import read_image

        video, _ = camera_frames(4, "measured+ccm", frames=4, jpeg=95)
        paths = _write_frames(tmp_path / "cam", video.numpy())
        frames = torch.stack([read_image(p) for p in paths])
        runs = (([], AngleSearch()), (["--no-prior"], AngleSearch(prior=None)))
        for flag, search in runs:
            out = tmp_path / "camera.yaml"
            assert main(["calibrate", *paths, "-o", str(out), *flag]) == 0
            capsys.readouterr()
            found = estimate_camera_angle(frames, search=search)
            expected = float(found.angle)
            assert f"{found.frames} chromatic; confidence" in out.read_text().splitlines()[0]
            assert yaml.safe_load(out.read_text())["layer"]["fixed_angle"] == pytest.approx(expected, abs=0.006)


class TestCalibratePreset:
    """calibrate_preset: the preset text, angle and confidence of frames."""

    def test_smoke_dtype(self, dtype: torch.dtype) -> None:
        video, truth = camera_frames(5, "narrow", frames=4)
        text, angle, confidence = calibrate_preset(video.to(dtype))
        assert yaml.safe_load(text) == {"layer": {"fixed_angle": pytest.approx(angle, abs=0.006)}}
        assert float(angle_error(angle, truth)) < 6.0 and 0.0 <= confidence <= 1.0
        assert re.match(r"# illuminv calibrate: 4 frames, 4 chromatic; confidence ", text)

    def test_rejects_all_achromatic_frames(self) -> None:
        from illuminv_torch.data import DatasetError

        msg = (
            r"all 2 frames are achromatic \(grey, black, white or saturated\): no invariant angle can be estimated"
        )
        with pytest.raises(DatasetError, match=msg):
            calibrate_preset(torch.full((2, 3, 8, 8), 0.5))
