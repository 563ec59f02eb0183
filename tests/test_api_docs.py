"""The API reference (docs/api) builds with Sphinx, warnings as errors, and documents every public name."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import illuminv_torch as il

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_api_reference_builds_without_warnings(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(ROOT / "docs" / "api"), str(tmp_path / "html")],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    html = (tmp_path / "html" / "index.html").read_text()
    missing = [name for name in il.__all__ if f'id="illuminv_torch.{name}"' not in html]
    assert not missing, missing
    assert 'class="math' in html  # the equations render (mathjax)
    assert "Shape:" not in html  # napoleon turned the Google sections into fields


def test_the_reference_lists_every_public_name() -> None:
    text = (ROOT / "docs" / "api" / "index.rst").read_text()
    directives = (".. autoclass:: illuminv_torch.", ".. autofunction:: illuminv_torch.")
    listed = [line.split("illuminv_torch.", 1)[1] for line in text.splitlines() if line.startswith(directives)]
    assert listed == sorted(il.__all__)
