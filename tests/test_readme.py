"""The README's two set-up commands are the ones CI and users run."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _last_command(script: str) -> str:
    return [line for line in script.splitlines() if line.strip() and not line.startswith("#")][-1].strip()


def test_ci_runs_readme_test_command_verbatim():
    readme = (ROOT / "README.md").read_text()
    command = _last_command((ROOT / ".ci" / "run").read_text())
    assert command.startswith("python3 -m pip install torch==2.13.0")
    assert command in readme
    assert command.endswith("python3 -m pytest -n 2 --doctest-modules tests illuminv_torch")  # the docstrings too


def test_readme_has_demo_command():
    readme = (ROOT / "README.md").read_text()
    assert "illuminv demo" in readme


def test_readme_code_example_runs(tmp_path, monkeypatch, capsys):
    # the minimal example users copy first: it must run as printed from any folder (the presets ship inside
    # the package) and say what it computed
    readme = (ROOT / "README.md").read_text()
    block = readme.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert namespace["fused"].shape == (8, 1, 480, 640) and namespace["nu"].shape == (8, 1, 480, 640)
    assert namespace["sol"].shape == (4, 256)
    assert namespace["robot"].tracker is not None  # robot_tracking: angles tracked per stream
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "I'' (8, 1, 480, 640), nu (8, 1, 480, 640), I' (8, 1, 480, 640)"
    angles = [float(a) for a in lines[1].removeprefix("invariant angles: ").removesuffix(" degrees").split(", ")]
    assert len(angles) == 8 and all(0.0 <= a < 180.0 for a in angles)
    assert lines[2] == "presets: paper, resolution_aware, robot_tracking, train; tridiagonal solution (4, 256)"
    assert list(tmp_path.iterdir()) == []  # and wrote nothing
