"""The package namespace: public names import on first use, and the command line's help needs no torch."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

import illuminv_torch as il

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(code: str) -> str:
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout


def test_every_public_name_resolves():
    for name in il.__all__:
        assert getattr(il, name) is not None, name
    assert set(il.__all__) <= set(dir(il))
    assert il.wiener.wiener_reflectance is il.wiener_reflectance  # subpackages resolve too


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match=r"^module 'illuminv_torch' has no attribute 'IlluminationInvarien'$"):
        il.IlluminationInvarien  # noqa: B018 - the attribute access is the test


@pytest.mark.parametrize("argv", [["--help"], ["transform", "--help"], ["eval-vpr", "--help"], ["demo", "--help"]])
def test_help_does_not_import_torch(argv):
    code = (
        "import sys\nfrom illuminv_torch.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        "print('heavy:', sorted(m for m in ('torch', 'numpy', 'cv2', 'kornia', 'matplotlib') if m in sys.modules))"
    )
    out = _child(code)
    assert out.strip().endswith("heavy: []"), out[-300:]
    assert "usage: illuminv" in out


HEAVY = ("cv2", "matplotlib", "yaml", "scipy")
"""Modules the core must not import: only the applications (cli, data, evaluation, training, transform) use them."""

CORE_SUBPACKAGES = ("angle", "chromaticity", "config", "frontend", "fusion", "layer", "linalg", "output", "wiener")


def test_the_core_loads_no_heavy_module():
    """In a clean interpreter: ``import illuminv_torch``, then each public name and core subpackage in turn, then
    the default layer, front end and a mapping config in use; after each step, which of :data:`HEAVY` it loaded
    (a module loaded once stays loaded, so each one is charged to the first step that loaded it)."""
    steps = ["import"] + list(il.__all__) + [f"illuminv_torch.{name}" for name in CORE_SUBPACKAGES] + ["use"]
    code = f"""
import importlib, json, sys
HEAVY = {HEAVY!r}
loaded, seen = {{}}, set()
def record(step):
    now = {{m for m in HEAVY if m in sys.modules}}
    loaded[step] = sorted(now - seen)
    seen.update(now)
import illuminv_torch as il
record("import")
for step in {steps[1:-1]!r}:
    importlib.import_module(step) if "." in step else getattr(il, step)
    record(step)
import torch
x = torch.rand(1, 3, 24, 32)
il.to_uint8(il.IlluminationInvariant()(x)), il.Frontend("default")(x), il.FrontendTransform("rgb")(x[0])
il.layer_from_config({{"layer": {{"lam": 0.5}}}}), il.available_presets()
record("use")
print(json.dumps(loaded))
"""
    loaded = json.loads(_child(code).strip().splitlines()[-1])
    assert list(loaded) == steps
    assert {step: mods for step, mods in loaded.items() if mods} == {}


def test_descriptor_choices_match_the_registry():
    from illuminv_torch.cli import DESCRIPTOR_NAMES
    from illuminv_torch.evaluation import DESCRIPTORS

    assert DESCRIPTOR_NAMES == tuple(DESCRIPTORS)


def test_help_is_faster_than_importing_torch():
    """`illuminv --help` in a fresh process against `python -c "import torch"`, alternating, best of 2 each."""
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}

    def seconds(args: list[str]) -> float:
        t = time.perf_counter()
        subprocess.run([sys.executable, *args], capture_output=True, env=env, check=True)
        return time.perf_counter() - t

    helps, torches = [], []
    for _ in range(2):
        helps.append(seconds(["-m", "illuminv_torch.cli", "--help"]))
        torches.append(seconds(["-c", "import torch"]))
    assert min(helps) < 0.6 * min(torches), (helps, torches)


def test_the_lazy_table_matches_all():
    from illuminv_torch import _EXPORTS

    assert sorted(_EXPORTS) == il.__all__


def test_the_test_run_keeps_library_caches_in_a_temporary_folder():
    """conftest.py points the caches libraries keep under $HOME (onnxruntime's device id, Matplotlib's font list)
    and Hypothesis' database away from the home directory and the checkout."""
    import tempfile
    from pathlib import Path

    import hypothesis.configuration

    tmp = Path(tempfile.gettempdir()).resolve()
    hypothesis_home = hypothesis.configuration.storage_directory().home_directory
    for path in (os.environ["XDG_CACHE_HOME"], os.environ["MPLCONFIGDIR"], hypothesis_home):
        assert tmp in Path(path).resolve().parents, path
    import matplotlib

    assert Path(matplotlib.get_cachedir()).resolve() == Path(os.environ["MPLCONFIGDIR"]).resolve()
