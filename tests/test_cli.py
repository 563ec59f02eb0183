"""The ``illuminv`` command line: errors (message and exit code), atomic transform, the demo end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from illuminv_torch.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "illuminv_torch" / "sample_data"


def _img(path: Path, h: int = 24, w: int = 32) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(zlib.crc32(path.name.encode()))
    cv2.imwrite(str(path), rng.integers(20, 230, (h, w, 3), dtype=np.uint8))
    return path


def _error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error:" in err
    return err


def test_missing_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = _error(capsys, ["transform", str(tmp_path / "nope"), "-o", str(tmp_path / "out"), "-r", "raw"])
    assert "illuminv transform: error: input not found" in err and "nope" in err
    err = _error(
        capsys,
        [
            "eval-vpr",
            "--dataset",
            "gardens_point",
            "--root",
            str(tmp_path / "gp"),
            "--representations",
            "raw",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert "Gardens Point folder not found" in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "o").exists()


def test_unreadable_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 16 changed the contract: a broken file no longer stops the job (it wrote nothing before); it is a
    reported failure with exit status 3, and ``--strict`` keeps the old stop with exit status 2."""
    _img(tmp_path / "in" / "a.png")
    (tmp_path / "in" / "b.png").write_bytes(b"\x89PNG broken")
    assert main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "-r", "raw"]) == 3
    err = capsys.readouterr().err
    assert "cannot read image file" in err and "b.png" in err
    assert (tmp_path / "out" / "a.png").is_file() and not (tmp_path / "out" / "b.png").exists()
    report = json.loads((tmp_path / "out" / "transform_report.json").read_text())
    assert [f["input"] for f in report["failures"]] == [str(tmp_path / "in" / "b.png")]
    err = _error(capsys, ["transform", str(tmp_path / "in"), "-o", str(tmp_path / "s"), "-r", "raw", "--strict"])
    assert "cannot read image file" in err and "b.png" in err


def test_mixed_sizes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _img(tmp_path / "in" / "a.png", 24, 32)
    _img(tmp_path / "in" / "b.png", 30, 32)
    err = _error(capsys, ["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "-r", "raw"])
    assert "mixed image sizes" in err and "--size" in err and "--width" in err
    assert not (tmp_path / "out").exists()
    assert (
        main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "-r", "raw", "--size", "16x20"]) == 0
    )
    assert cv2.imread(str(tmp_path / "out" / "b.png"), cv2.IMREAD_UNCHANGED).shape == (16, 20)


def test_unknown_representation_and_usage(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _img(tmp_path / "in" / "a.png")
    err = _error(capsys, ["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "-r", "bogus"])
    assert "unknown representation 'bogus'" in err
    with pytest.raises(SystemExit) as exc:
        main(["eval-vpr", "--dataset", "nowhere", "--out", str(tmp_path)])
    assert exc.value.code == 2


def test_transform_writes_atomically(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    for name in ("a", "b", "c"):
        _img(tmp_path / "in" / f"{name}.png")
    replaced: list[tuple[str, str]] = []
    real_replace = os.replace

    def spy(src: str, dst: str) -> None:
        assert Path(src).exists() and Path(src).parent == Path(dst).parent and Path(src).name.endswith(".tmp")
        replaced.append((str(src), str(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    assert (
        main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "-r", "nu", "--batch-size", "2"])
        == 0
    )
    assert sorted(Path(d).name for _, d in replaced if d.endswith(".png")) == ["a.png", "b.png", "c.png"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "a.png",
        "b.png",
        "c.png",
        "transform_report.json",
    ]  # no temp files left
    assert "transform nu [" in capsys.readouterr().err  # the progress bar


def test_eval_vpr_and_match_on_sample(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "vpr"
    assert (
        main(
            [
                "eval-vpr",
                "--dataset",
                "gardens_point",
                "--root",
                str(SAMPLE / "gardens_point"),
                "--representations",
                "raw",
                "clahe",
                "--descriptors",
                "thumbnail",
                "patchnorm",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(metrics["results"]) == 4 and {"R@1", "AUC", "R@1_tol2"} <= set(metrics["results"][0])
    assert (out / "vpr.csv").exists() and (out / "pr_thumbnail.png").exists()
    assert (out / "similarity_clahe_patchnorm.png").exists()
    out = tmp_path / "match"
    assert (
        main(
            [
                "eval-match",
                "--dataset",
                "tilde",
                "--root",
                str(SAMPLE / "tilde"),
                "--width",
                "320",
                "--representations",
                "raw",
                "nu+mu",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = json.loads((out / "metrics.json").read_text())["results"]
    assert [r["representation"] for r in rows] == ["raw", "nu+mu"] and rows[0]["pairs"] == 2 * 4 + 1 * 2
    assert (out / "matches_nu_mu.png").exists() and (out / "matches_per_pair.csv").exists()
    out = tmp_path / "sep"
    assert (
        main(
            [
                "eval-vpr",
                "--dataset",
                "tilde",
                "--root",
                str(SAMPLE / "tilde"),
                "--representations",
                "raw",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "d_prime" in (out / "separation.csv").read_text()


def test_demo_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    report = (tmp_path / "demo" / "report.md").read_text()
    assert "| representation | GP R@1" in report and "| fused |" in report
    images = [line[line.index("(") + 1 : -1] for line in report.splitlines() if line.startswith("![")]
    assert len(images) > 10 and all((tmp_path / "demo" / name).exists() for name in images)
    assert json.loads((tmp_path / "demo" / "metrics.json").read_text())["results"][0]["representation"] == "raw"


def test_module_entry_point() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "illuminv_torch", "--help"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0 and "transform" in result.stdout and "eval-vpr" in result.stdout


def test_transform_with_a_config_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("a", "b"):
        _img(tmp_path / "in" / f"{name}.png")
    preset = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
    assert main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--config", str(preset)]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.png", "b.png", "transform_report.json"]
    assert "transform config paper.yaml [" in capsys.readouterr().err


def test_transform_rejects_a_bad_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _img(tmp_path / "in" / "a.png")
    bad = tmp_path / "bad.yaml"
    bad.write_text("layer:\n  lamda: 0.5\n")
    assert main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "illuminv transform: error: config" in err and "unknown key 'lamda'" in err
    assert not (tmp_path / "out").exists()  # nothing written
