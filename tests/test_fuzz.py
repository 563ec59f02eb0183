"""Fuzz targets (hypothesis, bounded and derandomised): the image reader and the command-line parser.

* :func:`illuminv_torch.data.read_image` on random, truncated and corrupted PNG / JPEG / BMP / TIFF bytes must
  return a valid image (``(3, H, W)`` float32, finite, in ``[0, 1]``) or raise
  :class:`~illuminv_torch.data.DatasetError`, never another exception;
* :func:`illuminv_torch.cli.main` on random argv lists drawn from a small alphabet of flags and values must
  return an exit code (0, 1 or 2) or raise ``SystemExit`` with code 0 or 2 (argparse), never a traceback.

Example counts scale with ``ILLUMINV_HYPOTHESIS_SCALE`` (default 1); ``ILLUMINV_CASE_LOG`` records them.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from case_budget import CaseCounter, budget, report_at_module_end
from hypothesis import given, settings
from hypothesis import strategies as st

from illuminv_torch import cli
from illuminv_torch.data import DatasetError, read_image
from illuminv_torch.evaluation import demo

CASES = CaseCounter("test_fuzz")


def _settings(n: int) -> settings:
    return budget(n)


_report_cases = report_at_module_end(CASES)


def _encoded_seeds() -> list[tuple[str, bytes]]:
    """Valid files of several formats, depths and channel counts, to truncate and corrupt."""
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (9, 7, 3), dtype=np.uint8)
    seeds = []
    for suffix, image in [
        (".png", rgb),
        (".png", rgb[:, :, 0]),
        (".png", np.concatenate([rgb, rgb[:, :, :1]], axis=2)),  # with alpha
        (".png", (rgb.astype(np.uint16) * 257)),  # 16-bit
        (".jpg", rgb),
        (".jpg", rgb[:, :, 0]),
        (".bmp", rgb),
        (".tif", rgb),
        (".tif", rgb.astype(np.float32) / 255),  # float TIFF: an unsupported pixel type
        (".ppm", rgb),
    ]:
        ok, data = cv2.imencode(suffix, image)
        assert ok
        seeds.append((suffix, data.tobytes()))
    return seeds


SEEDS = _encoded_seeds()
_TMP = tempfile.TemporaryDirectory(prefix="illuminv_fuzz_")
_COUNTER = iter(range(10**9))


@st.composite
def image_files(draw: st.DrawFn) -> tuple[str, bytes]:
    mode = draw(st.sampled_from(["random", "truncated", "corrupted", "valid", "spliced"]))
    if mode == "random":
        suffix = draw(st.sampled_from([".png", ".jpg", ".bmp", ".tif", ".ppm", ".pgm"]))
        return suffix, draw(st.binary(max_size=256))
    suffix, data = draw(st.sampled_from(SEEDS))
    if mode == "truncated":
        return suffix, data[: draw(st.integers(0, len(data)))]
    if mode == "corrupted":
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            out[draw(st.integers(0, len(out) - 1))] = draw(st.integers(0, 255))
        return suffix, bytes(out)
    if mode == "spliced":
        other = draw(st.sampled_from(SEEDS))[1]
        cut = draw(st.integers(0, len(data)))
        return suffix, data[:cut] + other[draw(st.integers(0, len(other))) :]
    return suffix, data


@_settings(2000)
@given(case=image_files(), resize=st.sampled_from([None, 4, (3, 5)]))
def test_read_image_returns_an_image_or_raises_dataset_error(case: tuple[str, bytes], resize: object) -> None:
    CASES.count("read_image")
    suffix, data = case
    path = Path(_TMP.name) / f"f{next(_COUNTER)}{suffix}"
    path.write_bytes(data)
    try:
        image = read_image(path, resize)
    except DatasetError as exc:
        assert str(exc) and str(path) in str(exc)
        return
    finally:
        path.unlink()
    assert isinstance(image, torch.Tensor) and image.dtype == torch.float32
    assert image.ndim == 3 and image.shape[0] == 3 and image.shape[1] >= 1 and image.shape[2] >= 1
    assert bool(torch.isfinite(image).all()) and float(image.min()) >= 0.0 and float(image.max()) <= 1.0
    if resize == 4:
        assert image.shape[2] == 4
    elif resize == (3, 5):
        assert image.shape[1:] == (3, 5)


# ---------------------------------------------------------------- command line


def _cli_world() -> dict[str, str]:
    root = Path(_TMP.name) / "cli"
    (root / "in").mkdir(parents=True)
    rng = np.random.default_rng(1)
    for name in ("a", "b"):
        cv2.imwrite(str(root / "in" / f"{name}.png"), rng.integers(0, 256, (6, 8, 3), dtype=np.uint8))
    (root / "bad.png").write_bytes(b"junk")
    (root / "file").write_text("a regular file")
    (root / "empty").mkdir()
    (root / "preset.yaml").write_text("layer:\n  output: nu\n")
    return {
        "IMG": str(root / "in" / "a.png"),
        "DIR": str(root / "in"),
        "BAD": str(root / "bad.png"),
        "EMPTY": str(root / "empty"),
        "UNDERFILE": str(root / "file" / "out"),
        "FILE": str(root / "file"),
        "OUT": str(root / "out"),
        "MISSING": str(root / "missing"),
        "YAML": str(root / "preset.yaml"),
    }


WORLD = _cli_world()
COMMANDS = ["transform", "eval-vpr", "eval-match", "demo", "bogus"]
FLAGS = [
    "-o", "--out", "-r", "--representation", "--config", "--batch-size", "--width", "--size", "--dataset",
    "--root", "--reference", "--query", "--pairs", "--queries", "--representations", "--descriptors",
    "--tolerance", "--geometry", "--sample", "--step", "-h", "--", "-",
]  # fmt: skip
VALUES = [
    "raw", "nu", "fused", "bogus", "nu:lam=0.5", "nu:lam=-1", "nu:bogus=1", "", "0", "-1", "3", "1e9", "16x20",
    "0x5", "x", "1:2", "5:1", "folders", "tilde", "gardens_point", "csv", "thumbnail", "homography", "nan",
    *WORLD,
]  # fmt: skip


TEMPLATES = [
    [],
    ["transform", "DIR", "-o", "OUT"],
    ["transform", "IMG", "-o", "OUT", "-r", "raw"],
    ["eval-vpr", "--dataset", "folders", "--reference", "DIR", "--query", "DIR", "--out", "OUT"],
    ["eval-match", "--dataset", "folders", "--reference", "DIR", "--query", "DIR", "--out", "OUT"],
    ["demo", "--out", "OUT"],
]


@st.composite
def argvs(draw: st.DrawFn) -> list[str]:
    """Either free token soup, or a valid command with a few random flags and values appended (to reach past
    the first argparse error into the subcommands' own checks)."""
    if draw(st.booleans()):
        argv = list(draw(st.sampled_from(TEMPLATES)))
    else:
        argv = [draw(st.sampled_from(COMMANDS))] if draw(st.integers(0, 9)) else []
    for _ in range(draw(st.integers(0, 4))):
        if draw(st.integers(0, 3)):  # mostly a flag with a value
            argv += [draw(st.sampled_from(FLAGS)), draw(st.sampled_from(VALUES))]
        else:
            argv.append(draw(st.sampled_from(FLAGS + VALUES)))
    if "eval-" in " ".join(argv[:1]) and "--representations" not in argv:
        argv += ["--representations", "raw"]  # keep the evaluation examples cheap
    return [WORLD.get(t, t) for t in argv]


@pytest.fixture(scope="module")
def _no_demo() -> Iterator[None]:
    """Run in a scratch folder (a relative value such as ``3`` may become an output folder) with the demo
    stubbed: it is tested in test_cli.py; here only its argument handling runs (it is slow)."""
    real, cwd = demo.run_demo, os.getcwd()
    scratch = Path(_TMP.name) / "cwd"
    scratch.mkdir(exist_ok=True)
    demo.run_demo = lambda sample, out, reps: Path(out) / "report.md"
    os.chdir(scratch)
    try:
        yield
    finally:
        os.chdir(cwd)
        demo.run_demo = real


@_settings(400)
@given(argv=argvs())
def test_cli_argv_never_tracebacks(_no_demo: None, argv: list[str]) -> None:
    CASES.count("cli_argv")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            assert exc.code in (0, 2), (argv, exc.code, err.getvalue())
            return
    assert isinstance(code, int) and code in (0, 1, 2), (argv, code)
    assert "Traceback" not in err.getvalue()
    if code == 2:
        assert "error:" in err.getvalue()
