"""The package namespace: public names import on first use, and the command line's help needs no torch."""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import illuminv_torch as il
from illuminv_torch import compiled

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(code: str) -> str:
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout


def test_every_public_name_resolves():
    for name in il.__all__:
        assert getattr(il, name) is not None, name
    assert set(il.__all__) <= set(dir(il))
    assert il.wiener.WienerReflectance is il.WienerReflectance  # subpackages resolve too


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


HEAVY = ("cv2", "matplotlib", "yaml", "scipy", "numba")
"""Modules the core must not import: only the applications (cli, data, evaluation, training, transform) use them,
and the 8-bit output's CPU path (OpenCV, the faster tool there), loaded on its first call; numba with the first
compiled kernel (:mod:`illuminv_torch.compiled`), which brings its own imports of SciPy (its BLAS check) and
PyYAML (its configuration)."""

NUMBA_IMPORTS = {"numba", "scipy", "yaml"}

CORE_SUBPACKAGES = ("angle", "baselines", "chromaticity", "config", "frontend", "fusion", "layer", "linalg", "output", "wiener")


def test_the_core_loads_no_heavy_module():
    """In a clean interpreter: ``import illuminv_torch``, then each public name and core subpackage in turn, then
    the default layer, front end and a mapping config in use, then the 8-bit output; after each step, which of
    :data:`HEAVY` it loaded (a module loaded once stays loaded, so each one is charged to the first step that
    loaded it)."""
    steps = ["import"] + list(il.__all__) + [f"illuminv_torch.{name}" for name in CORE_SUBPACKAGES] + ["use", "uint8"]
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
for step in {steps[1:-2]!r}:
    importlib.import_module(step) if "." in step else getattr(il, step)
    record(step)
import torch
x = torch.rand(1, 3, 24, 32)
il.IlluminationInvariant()(x), il.Frontend("default")(x), il.FrontendTransform("rgb")(x[0])
il.layer_from_config({{"layer": {{"lam": 0.5}}}}), il.available_presets()
il.layer_from_config({{"layer": {{"lam": {{"rule": "resolution_aware", "width": 112}}}}}})  # a lambda rule
record("use")
il.to_uint8(il.IlluminationInvariant()(x)), il.keypoint_image(x)
record("uint8")
print(json.dumps(loaded))
"""
    loaded = json.loads(_child(code).strip().splitlines()[-1])
    assert list(loaded) == steps
    expected = {"uint8": ["cv2"]}
    if compiled.available():  # the first layer call runs a kernel: numba and what numba imports
        expected["use"] = sorted(NUMBA_IMPORTS)
    assert {step: mods for step, mods in loaded.items() if mods} == expected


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


# ---------------------------------------------------------------- the shape of the code (issue #17)

PACKAGE = Path(ROOT) / "illuminv_torch"


def _module_names() -> dict[str, Path]:
    """Every module of the package, by dotted name (``illuminv_torch.angle.search``), without ``__main__``."""
    names = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__main__":
            continue
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = path
    return names


def _public_callables() -> dict[str, object]:
    """``{qualified name: function}`` for every function in the ``__all__`` of a module of the package, and for
    ``__init__`` and every public method (no leading underscore) of every class there."""
    found: dict[str, object] = {}
    for module_name in _module_names():
        module = importlib.import_module(module_name)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if inspect.isfunction(obj):
                found[name] = obj
            elif inspect.isclass(obj):
                for attr, value in vars(obj).items():
                    fn = value.__func__ if isinstance(value, (classmethod, staticmethod)) else value
                    if inspect.isfunction(fn) and (attr == "__init__" or not attr.startswith("_")):
                        found[f"{name}.{attr}"] = fn
    return found


def test_no_public_function_takes_more_than_ten_parameters():
    over = sorted(
        name
        for name, fn in _public_callables().items()
        if len([p for p in inspect.signature(fn).parameters if p not in ("self", "cls")]) > 10
    )
    assert over == [], f"public functions with more than 10 parameters (group them in a settings object): {over}"


def _imported_names(module_name: str, path: Path) -> list[tuple[str, str]]:
    """``(source module, name)`` of every ``from ... import name`` of a package module in ``path`` (also inside
    functions), with relative imports resolved."""
    package = module_name if path.name == "__init__.py" else module_name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = package.split(".")[: len(package.split(".")) - node.level + 1]
            source = ".".join(base + ([node.module] if node.module else []))
        else:
            source = node.module or ""
        if source.split(".")[0] == "illuminv_torch":
            out += [(source, alias.name) for alias in node.names]
    return out


def test_no_module_imports_a_private_name_of_another_module():
    """A name with a leading underscore is private to its module: no ``from illuminv_torch.x import _name``
    (a private module such as ``illuminv_torch._checks`` is fine; its public names are the package's own)."""
    modules = _module_names()
    private = sorted(
        (importer, f"{source}.{name}")
        for importer, path in modules.items()
        for source, name in _imported_names(importer, path)
        if name.startswith("_") and not name.startswith("__") and f"{source}.{name}" not in modules
    )
    assert private == [], f"private names imported across modules: {private}"


def test_no_public_function_has_a_private_twin():
    """No module-level ``_f`` (or ``_f_image``, the one other spelling the package used) anywhere in the package
    beside a public function ``f``: one function, its checks at the top, switched off by ``checks_disabled()``."""
    public = {name.partition(".")[0] for name, fn in _public_callables().items() if "." not in name}
    twins = sorted(
        f"{module}.{node.name}"
        for module, path in _module_names().items()
        for node in ast.parse(path.read_text()).body
        if isinstance(node, ast.FunctionDef)
        and node.name.startswith("_")
        and not node.name.startswith("__")
        and (node.name[1:] in public or node.name.removesuffix("_image")[1:] in public)
    )
    assert twins == [], f"unchecked private twins of public functions: {twins}"
