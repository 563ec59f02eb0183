"""The ``illuminv`` command line: errors (message and exit code), atomic transform, the demo end to end."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from illuminv_torch import cli
from illuminv_torch.cli import main
from illuminv_torch.evaluation.demo import DEMO_REPRESENTATIONS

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
    """A broken file does not stop the job: it is a reported failure with exit status 3; ``--strict`` stops at
    it with exit status 2."""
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


def test_mixed_sizes_in_one_folder_keep_their_own_size(tmp_path: Path) -> None:
    _img(tmp_path / "in" / "a.png", 24, 32)
    _img(tmp_path / "in" / "b.png", 30, 32)
    assert main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "-r", "raw"]) == 0
    assert cv2.imread(str(tmp_path / "out" / "a.png"), cv2.IMREAD_UNCHANGED).shape == (24, 32)
    assert cv2.imread(str(tmp_path / "out" / "b.png"), cv2.IMREAD_UNCHANGED).shape == (30, 32)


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
    assert "transform nu: 3 images in " in capsys.readouterr().err  # the progress line (stderr is no terminal)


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


@pytest.mark.slow
def test_demo_end_to_end(tmp_path: Path) -> None:
    """The demo as a user runs it (a fresh process, stderr a pipe, from another folder): a report a person can
    read, with relative paths, metrics defined before the table, and a table that agrees in direction with the
    full-data results of docs/results.md (held-out thumbnail R@1: raw 0.05, paper 0.05, nu 0.15, fused 0.15)."""
    env = {**os.environ, "PYTHONPATH": str(SAMPLE.parents[1]), "OMP_NUM_THREADS": "2"}
    run = subprocess.run(
        [sys.executable, "-m", "illuminv_torch", "demo", "--out", "demo"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert "\r" not in run.stderr  # plain progress lines in a log, no redraws
    assert re.search(r"^demo: \d+ images done$", run.stderr, re.MULTILINE)
    assert run.stdout.strip() == f"wrote {Path('demo') / 'report.md'}"
    report = (tmp_path / "demo" / "report.md").read_text()
    metrics = json.loads((tmp_path / "demo" / "metrics.json").read_text())
    # one duration: the report's, also in metrics.json; the progress lines end without one
    assert re.findall(r"\d+\.\d s\b", report) == [f"{metrics['seconds']:.1f} s"]
    assert not re.search(r"\d+\.\d s$", run.stderr, re.MULTILINE)
    assert str(tmp_path) not in report and str(SAMPLE.parents[1]) not in report  # relative paths only
    table = report.index("| representation | GP R@1")
    for defined in ("**GP R@1**", "**GP AUC**", "**TILDE d'**", "**TILDE correct matches**", "Read this first"):
        assert report.index(defined) < table, defined
    images = [re.search(r"\]\(([^()]+)\)$", line)[1] for line in report.splitlines() if line.startswith("![")]
    # day|night of Gardens Point and of TILDE, the shadow photo, the similarity matrices, raw / CLAHE / default
    # matches of one pair
    assert images == [
        "day_night_gardens_point.png",
        "day_night_tilde.png",
        "shadow.png",
        "gp_similarity.png",
        "tilde_matches_raw.png",
        "tilde_matches_clahe.png",
        "tilde_matches_keypoint.png",
    ]
    assert all((tmp_path / "demo" / name).exists() for name in images)
    for name in images:  # legible at a Markdown viewer's width: no strip wider than 1000 px
        height, width = cv2.imread(str(tmp_path / "demo" / name)).shape[:2]
        assert 600 <= width <= 1000 and height >= 300, (name, width, height)
    rows = {r["representation"]: r for r in metrics["results"]}
    # the match figures' pair is named, and it is the default's median pair of the table
    pair = re.fullmatch(r"pair (\d+) of (\d+): (\w+) night (\w+) vs day (\w+)", metrics["match_pair"])
    assert pair and int(pair[1]) <= int(pair[2]) and f"The {metrics['match_pair']}, for each" in report
    night, day = (SAMPLE / "tilde" / pair[3] / f"{pair[i]}.jpg" for i in (4, 5))
    assert night.is_file() and day.is_file()
    counts = metrics["match_pair_counts"]  # the keypoint output's correct matches per pair, in pair order
    keypoints = rows["keypoint"]
    assert len(counts) == int(pair[2]) and sum(counts) == keypoints["TILDE correct matches"]
    assert counts[int(pair[1]) - 1] == sorted(counts)[(len(counts) - 1) // 2] == keypoints["median per pair"]
    assert next(iter(rows)) == "raw"
    r1 = {name: rows[name]["GP R@1"] for name in ("raw", "nu", "fused", "paper")}
    assert r1["nu"] > 2 * r1["raw"] and r1["fused"] > 2 * r1["raw"] and r1["paper"] <= r1["raw"], r1
    assert rows["fused"]["TILDE d'"] > 2 * rows["raw"]["TILDE d'"]  # docs/results.md: 4.34 vs 2.09


def test_module_entry_point() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "illuminv_torch", "--help"], capture_output=True, text=True, timeout=60, check=False
    )
    assert result.returncode == 0 and "transform" in result.stdout and "eval-vpr" in result.stdout


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def test_every_subcommand_has_a_description_and_every_option_help() -> None:
    """Walks the parser: a subcommand without a description, an option without help text, or a help text that
    prints argparse's ``(default None)`` fails."""
    parser = cli.build_parser()
    commands = _subcommands(parser)
    assert sorted(commands) == ["calibrate", "demo", "eval-match", "eval-shadow", "eval-vpr", "representations", "transform"]
    missing = []
    for name, sub in commands.items():
        if not (sub.description or "").strip():
            missing.append(f"{name}: no description")
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            text = action.help or ""
            label = f"{name} {'/'.join(action.option_strings) or action.dest}"
            if not text.strip() or action.help == argparse.SUPPRESS:
                missing.append(f"{label}: no help")
        if "default None" in " ".join(sub.format_help().split()):
            missing.append(f"{name}: --help says default None")
    assert not missing, missing


def test_demo_help_names_the_representations_the_demo_runs() -> None:
    assert cli.DEMO_DEFAULTS == DEMO_REPRESENTATIONS
    text = " ".join(_subcommands(cli.build_parser())["demo"].format_help().split())
    assert f"(default {' '.join(DEMO_REPRESENTATIONS)})" in text


def test_transform_with_a_config_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("a", "b"):
        _img(tmp_path / "in" / f"{name}.png")
    preset = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
    assert main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--config", str(preset)]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.png", "b.png", "transform_report.json"]
    captured = capsys.readouterr()
    assert "transform config paper.yaml: 2 images in " in captured.err and "wrote 2 images to" in captured.out


def test_transform_rejects_a_bad_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _img(tmp_path / "in" / "a.png")
    bad = tmp_path / "bad.yaml"
    bad.write_text("layer:\n  lamda: 0.5\n")
    assert main(["transform", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "illuminv transform: error: config" in err and "unknown key 'lamda'" in err
    assert not (tmp_path / "out").exists()  # nothing written


def _illuminv(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(SAMPLE.parents[1]), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "illuminv_torch", *args],
        capture_output=True, text=True, env=env, cwd=cwd, timeout=300, check=False,
    )  # fmt: skip


def test_presets_by_name_and_helpful_errors_from_another_folder(tmp_path: Path) -> None:
    """A user's first commands, run from a folder without configs/, on the shipped photos."""
    frames = [str(SAMPLE / "tilde" / "frankfurt" / f"{s}.jpg") for s in ("20131005_002412", "20131107_112408")]
    run = _illuminv(["transform", *frames, "-o", "out", "--config", "robot_tracking"], tmp_path)
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "20131005_002412.png",
        "20131107_112408.png",
        "transform_report.json",
    ]
    assert run.stdout.startswith(f"finished: wrote 2 images to {Path('out')} (0 already done, 0 failed, of 2 inputs)")

    run = _illuminv(["transform", frames[0], "-o", "out2", "--config", "paper.yaml"], tmp_path)
    assert run.returncode == 2 and not (tmp_path / "out2").exists()
    assert "config file not found: paper.yaml. Did you mean the preset 'paper'?" in run.stderr
    assert "paper, resolution_aware, robot_tracking, train (e.g. --config paper)" in run.stderr

    run = _illuminv(["transform", frames[0], "-o", "out3", "-r", "nu:lambda=0.002"], tmp_path)
    assert run.returncode == 2 and "Traceback" not in run.stderr and "unexpected keyword" not in run.stderr
    assert "representation 'nu' has no argument 'lambda'; did you mean 'lam'? it takes lam, cutoff (default 2.3)" in (
        run.stderr
    )


def test_representations_lists_names_and_keys(tmp_path: Path) -> None:
    run = _illuminv(["representations"], tmp_path)
    assert run.returncode == 0
    lines = run.stdout.splitlines()
    names = [line.split()[0] for line in lines[::2]]
    from illuminv_torch.evaluation import available_representations

    assert names == available_representations()
    nu = lines[2 * names.index("nu") + 1].strip()
    assert nu == (
        "takes lam, cutoff (default 2.3), gamma (default 2), eps (default 0.00392157), fixed_angle, "
        "mask_sigma (default 0.1), shadow_compensation, fusion_weight"
    )


# ---------------------------------------------------------------- error cases, one class per command


def _demo_sample(root: Path) -> Path:
    """A minimal demo sample folder: one Gardens Point pair, one TILDE camera without a night frame."""
    _img(root / "gardens_point" / "day_right" / "Image000.png", 8, 10)
    _img(root / "gardens_point" / "night_right" / "Image000.png", 8, 10)
    _img(root / "tilde" / "frankfurt" / "20131107_112408.png", 8, 10)
    (root / "shadow").mkdir()
    return root


class TestTransformCommand:
    def test_two_inputs_that_would_write_one_file(
        self, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        # two folders a/ b/ are mirrored; one folder can still clash
        _img(tmp_path / "a" / "x.png", 8, 10)
        _img(tmp_path / "a" / "x.jpg", 8, 10)
        err = _error(capsys, ["transform", str(tmp_path / "a"), "-o", str(tmp_path / "o")])
        assert "two inputs would write the same output x.png" in err

    def test_error_messages(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        _img(tmp_path / "m" / "a.png", 8, 10)
        _img(tmp_path / "m" / "b.png", 12, 10)
        argv = ["transform", str(tmp_path / "m"), "-o", str(tmp_path / "o"), "-r", "raw", "--size", "16x20"]
        err = _error(capsys, argv)
        assert (
            "illuminv transform: error: --size 16x20 would distort b.png: it is 12x10 (H x W), another aspect ratio; "
            "pass --width 20 to scale each image to that width keeping its aspect ratio, or neither --width nor "
            "--size to keep every image at its own size" in err
        )
        (tmp_path / "all.yaml").write_text("layer:\n  output: all\n")
        err = _error(
            capsys,
            ["transform", str(tmp_path / "m"), "-o", str(tmp_path / "o"), "--config", str(tmp_path / "all.yaml")],
        )
        assert "layer.output must be an image ('fused', 'nu' or 'shadow_free'), not 'all'" in err
        assert not (tmp_path / "o").exists()


class TestEvalVprCommand:
    def test_error_messages(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        _img(tmp_path / "a" / "x.png", 8, 10)
        out = str(tmp_path / "o")
        err = _error(capsys, ["eval-vpr", "--dataset", "folders", "--out", out, "--representations", "raw"])
        assert "illuminv eval-vpr: error: this dataset needs --reference" in err
        _img(tmp_path / "q" / "x.png", 12, 10)
        argv = ["--dataset", "folders", "--reference", str(tmp_path / "a"), "--query", str(tmp_path / "q")]
        err = _error(
            capsys,
            ["eval-vpr", *argv, "--out", out, "--representations", "raw", "--size", "8x10", "--queries", "0:5"],
        )
        assert "--queries 0:5 exceeds the 1 queries of" in err

    def test_image_sets_of_different_sizes(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        _img(tmp_path / "r" / "x.png", 8, 10)
        _img(tmp_path / "q" / "x.png", 12, 10)
        argv = ["--dataset", "folders", "--reference", str(tmp_path / "r"), "--query", str(tmp_path / "q")]
        err = _error(capsys, ["eval-vpr", *argv, "--out", str(tmp_path / "o"), "--representations", "raw"])
        assert (
            "query images are 320x384 but reference images are 320x256 after resizing; pass --width or --size"
            in err
        )


class TestEvalMatchCommand:
    def test_image_sets_of_different_sizes(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        _img(tmp_path / "r" / "x.png", 8, 10)
        _img(tmp_path / "q" / "x.png", 12, 10)
        argv = ["--dataset", "folders", "--reference", str(tmp_path / "r"), "--query", str(tmp_path / "q")]
        err = _error(capsys, ["eval-match", *argv, "--out", str(tmp_path / "o"), "--representations", "raw"])
        assert "the two image sets differ in size after resizing; pass --width or --size" in err

    def test_a_camera_without_night_frames(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        _img(tmp_path / "tilde" / "frankfurt" / "20131107_112408.png", 8, 10)  # a daytime frame, no night frame
        argv = [
            "eval-match",
            "--dataset",
            "tilde",
            "--root",
            str(tmp_path / "tilde"),
            "--out",
            str(tmp_path / "o"),
        ]
        err = _error(capsys, [*argv, "--representations", "raw"])
        assert "illuminv eval-match: error: no TILDE camera under " in err
        assert "has both listed night frames and daytime frames" in err
        assert not (tmp_path / "o").exists()


class TestDemoCommand:
    def test_sample_folder_not_found(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        argv = [
            "demo",
            "--out",
            str(tmp_path / "o"),
            "--sample",
            str(tmp_path / "nope"),
            "--representations",
            "raw",
        ]
        assert "illuminv demo: error: sample folder not found: " in _error(capsys, argv)

    def test_sample_part_messages(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        sample = _demo_sample(tmp_path / "sample")
        argv = ["demo", "--out", str(tmp_path / "o"), "--sample", str(sample), "--representations", "raw"]
        (sample / "shadow" / "notes.txt").write_text("not an image")
        err = _error(capsys, argv)
        assert (
            "illuminv demo: error: no shadow photos (files ending .png, .jpg, .jpeg, .bmp, .tif, .tiff, .ppm, .pgm, "
            "any case) in "
        ) in err and "shadow" in err
        _img(sample / "shadow" / "s.PNG", 8, 10)  # any listed suffix, in any case, is read: the demo gets further
        err = _error(capsys, argv)
        assert "illuminv demo: error: no TILDE camera in " in err and " has a listed night frame" in err
        (sample / "tilde" / "frankfurt" / "20131107_112408.png").unlink()  # its one day frame
        _img(sample / "tilde" / "frankfurt" / "20131005_002412.png", 8, 10)  # a listed night frame
        err = _error(capsys, argv)
        assert "no TILDE camera in " in err and " has both a listed night frame and a day frame" in err


class TestNumericFlags:
    @pytest.mark.parametrize(
        ("argv", "message"),
        [
            (["transform", "x", "-o", "o", "--batch-size", "0"], "--batch-size: must be an integer >= 1, got '0'"),
            (
                ["transform", "x", "-o", "o", "--batch-size", "-1"],
                "--batch-size: must be an integer >= 1, got '-1'",
            ),
            (
                ["transform", "x", "-o", "o", "--batch-size", "two"],
                "--batch-size: must be an integer >= 1, got 'two'",
            ),
            (["transform", "x", "-o", "o", "--width", "0"], "--width: must be an integer >= 1, got '0'"),
            (
                ["transform", "x", "-o", "o", "--size", "0x4"],
                "argument --size: size must be HxW with positive integers, got '0x4'",
            ),
            (
                ["eval-vpr", "--dataset", "folders", "--out", "o", "--queries", "5:2"],
                "argument --queries: range must be START:STOP with 0 <= START < STOP, got '5:2'",
            ),
            (
                ["eval-match", "--dataset", "tilde", "--out", "o", "--tolerance", "nan"],
                "must be a finite number in",
            ),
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
    def test_flags_are_validated(self, argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
        """Before the fix ``--batch-size 0`` raised ``ValueError: range() arg 3 must not be zero`` (a traceback),
        ``--batch-size -1`` printed "wrote N images" and wrote none, and ``--width 0`` a traceback."""
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert message in capsys.readouterr().err


class TestVprPairs:
    def test_guard_for_an_unhandled_dataset(self) -> None:
        """Unreachable from the command line (argparse's choices; tilde is handled first): an internal guard."""
        with pytest.raises(
            AssertionError,
            match=r"internal error: _vpr_pairs has no query/reference pairs for --dataset 'tilde'; its caller "
            r"\(eval-vpr, eval-match\) must handle that dataset first",
        ):
            cli._vpr_pairs(argparse.Namespace(dataset="tilde"))
