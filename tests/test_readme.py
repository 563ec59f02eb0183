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


def test_readme_has_demo_command():
    readme = (ROOT / "README.md").read_text()
    assert "illuminv demo" in readme


def test_readme_code_example_runs(monkeypatch):
    # the minimal example users copy first: it must run as printed (from the repository root)
    readme = (ROOT / "README.md").read_text()
    block = readme.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert namespace["fused"].shape == (8, 1, 480, 640) and namespace["nu"].shape == (8, 1, 480, 640)
    assert namespace["sol"].shape == (4, 256)
