"""Shared fixtures: where the real data lives, and how data-dependent tests skip.

Tests that need ``../shared/data`` skip cleanly on a user's machine, but fail (never skip) when the ``CI``
environment variable is set, so a missing data folder can never turn a red CI run green.

Nothing is written outside temporary folders: the caches that libraries keep under the home directory
(onnxruntime's device id in ``$XDG_CACHE_HOME/Microsoft``, Matplotlib's font list) and Hypothesis' example
database (``./.hypothesis``) go to one scratch folder per test process, removed at exit. The variables are set
here, at import, before any of those libraries is imported; subprocesses inherit them.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

_SCRATCH = Path(tempfile.mkdtemp(prefix="illuminv-tests-"))
atexit.register(shutil.rmtree, _SCRATCH, ignore_errors=True)
os.environ["XDG_CACHE_HOME"] = str(_SCRATCH / "cache")
os.environ["MPLCONFIGDIR"] = str(_SCRATCH / "matplotlib")

import hypothesis.configuration  # after the environment above: these libraries read it when imported
import pytest
import torch

hypothesis.configuration.set_hypothesis_home_dir(_SCRATCH / "hypothesis")

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(autouse=True)
def _deterministic() -> None:
    torch.manual_seed(0)


DEVICES = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
"""The devices the device-parametrised tests run on: the CPU, and CUDA when this machine has it."""


@pytest.fixture(params=DEVICES, ids=str)
def device(request: pytest.FixtureRequest) -> torch.device:
    """Each available device in turn (CUDA only where ``torch.cuda.is_available()``)."""
    return request.param


@pytest.fixture(params=[torch.float32, torch.float64], ids=["float32", "float64"])
def dtype(request: pytest.FixtureRequest) -> torch.dtype:
    """Each floating dtype the layer computes in (float16/bfloat16 inputs are computed in float32)."""
    return request.param


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The ``../shared/data`` folder; skips without it, fails without it under CI."""
    if not SHARED_DATA.is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but the shared data folder {SHARED_DATA} is missing")
        pytest.skip(f"needs {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture
def one_thread():
    """One intra-op thread for the test: on a shared 2-core machine several threads per process run many times
    slower (training and compile tests use it)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def tiny_training(tmp_path: Path) -> dict:
    """A training section that runs the recipe end to end in seconds: synthetic places, 24 x 32, 3 steps; the
    results table goes to ``tmp_path / "out.json"``."""
    return {
        "data": "synthetic",
        "size": [24, 32],
        "pad": 2,
        "synthetic_places": 9,
        "steps": 3,
        "places_per_batch": {"synthetic": 4},
        "embedding_dim": 8,
        "angle_frames": 2,
        "output": str(tmp_path / "out.json"),
    }
