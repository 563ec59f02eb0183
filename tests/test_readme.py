"""README: its two set-up commands are the ones CI and users run, its examples run, and its numbers are the
ones ``docs/make_results.py`` wrote into ``docs/results.json``."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from illuminv_torch.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
RESULTS = json.loads((ROOT / "docs" / "results.json").read_text())["entries"]
WRITTEN_FOR_USERS = ["README.md", "docs/usage.md", "docs/cli.md", "docs/transform.md", "docs/choices.md"]


def _last_command(script: str) -> str:
    return [line for line in script.splitlines() if line.strip() and not line.startswith("#")][-1].strip()


def _python_block(text: str) -> str:
    return text.split("```python\n", 1)[1].split("```", 1)[0]


def test_ci_runs_readme_test_command_verbatim():
    command = _last_command((ROOT / ".ci" / "run").read_text())
    assert command.startswith("python3 -m pip install torch==2.13.0")
    assert command in README
    assert command.endswith("python3 -m pytest -n 2 --doctest-modules tests illuminv_torch")  # the docstrings too


def test_readme_has_demo_command():
    assert "python3 -m pip install torch==2.13.0 && python3 -m pip install -e . && illuminv demo --out demo_output" in (
        README
    )


def test_readme_is_short_and_names_no_session_or_issue():
    assert len(README.splitlines()) <= 200
    for name in WRITTEN_FOR_USERS:
        text = (ROOT / name).read_text()
        found = re.findall(r"(?i)\b(?:sessions?|issues?)\b(?: \d+| #\d+)?|#\d+\b", text)
        assert not found, (name, found)


def test_readme_lists_every_subcommand():
    (action,) = [a for a in build_parser()._actions if hasattr(a, "choices") and isinstance(a.choices, dict)]
    missing = [name for name in action.choices if f"`illuminv {name}`" not in README]
    assert not missing, missing


def test_readme_code_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(_python_block(README), "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert capsys.readouterr().out == "I'' (8, 1, 480, 640) torch.float32, keypoint image (8, 1, 480, 640) torch.uint8\n"
    assert namespace["paper"].wiener.lam == 0.5  # the paper's lambda, in pixels
    assert list(tmp_path.iterdir()) == []  # and wrote nothing


def test_usage_example_runs(tmp_path, monkeypatch, capsys):
    # the whole-API example of docs/usage.md: it must run as printed from any folder (the presets ship inside
    # the package) and say what it computed
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    block = _python_block((ROOT / "docs" / "usage.md").read_text())
    exec(compile(block, "docs/usage.md", "exec"), namespace)  # noqa: S102 - our own docs
    assert namespace["fused"].shape == (8, 1, 480, 640) and namespace["nu"].shape == (8, 1, 480, 640)
    assert namespace["sol"].shape == (4, 256)
    assert namespace["robot"].tracker is not None  # robot_tracking: angles tracked per stream
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "I'' (8, 1, 480, 640), nu (8, 1, 480, 640), I' (8, 1, 480, 640)"
    angles = [float(a) for a in lines[1].removeprefix("invariant angles: ").removesuffix(" degrees").split(", ")]
    assert len(angles) == 8 and all(0.0 <= a < 180.0 for a in angles)
    assert lines[2] == "presets: paper, resolution_aware, robot_tracking, train; tridiagonal solution (4, 256)"
    assert list(tmp_path.iterdir()) == []  # and wrote nothing


def _results_table() -> list[dict[str, str]]:
    """README's results table (the one after its marker comment) as rows of header -> cell, bold removed."""
    lines = README.split("<!-- results table:", 1)[1].splitlines()[1:]
    table = [line for line in lines[lines.index(next(ln for ln in lines if ln.startswith("|"))) :]]
    table = table[: next(i for i, ln in enumerate(table) if not ln.startswith("|"))]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    return [dict(zip(header, (c.strip().replace("**", "") for c in row.strip("|").split("|")), strict=True))
            for row in table[2:]]  # fmt: skip


COLUMNS = {
    "GP R@1, thumbnail": lambda rep: f"{RESULTS['gardens_point_retrieval']['results'][rep]['thumbnail']['R@1']:.2f}",
    "GP R@1, HOG": lambda rep: f"{RESULTS['gardens_point_retrieval']['results'][rep]['hog']['R@1']:.2f}",
    "TILDE correct matches": lambda rep: f"{RESULTS['tilde_matching']['results'][rep]['good']}",
    "median per pair": lambda rep: f"{RESULTS['tilde_matching']['results'][rep]['median_good']:g}",
}


def test_readme_numbers_are_the_results_file():
    rows = _results_table()
    assert [re.findall(r"\(`(\w+)`\)$", r["representation"]) for r in rows] == [
        ["raw"], ["clahe"], ["ciconv_w"], ["fused"], ["keypoint"]
    ]  # fmt: skip
    assert set(rows[0]) == {"representation", *COLUMNS}
    for row in rows:
        rep = re.findall(r"\(`(\w+)`\)$", row["representation"])[0]
        for column, value in COLUMNS.items():
            assert row[column] == value(rep), (rep, column, row[column], value(rep))


@pytest.mark.parametrize("entry", sorted(RESULTS))
def test_results_file_entries_say_what_and_how(entry):
    """Each entry holds the command that measured it, what it measures, its values and the versions."""
    record = RESULTS[entry]
    assert record["command"].startswith("illuminv ") and record["what"] and record["results"]
    assert {"commit", "torch", "python"} <= set(record["versions"])


def test_readme_keypoint_table_is_the_leave_one_camera_out_file():
    loco = json.loads((ROOT / "docs" / "keypoints_loco.json").read_text())
    lines = README.split("<!-- keypoint table:", 1)[1].splitlines()[1:]
    start = next(i for i, ln in enumerate(lines) if ln.startswith("|"))
    table = lines[start:]
    table = table[: next(i for i, ln in enumerate(table) if not ln.startswith("|"))][2:]
    expected = {(r["camera"], r["detector"].upper()): r for r in loco["table"]}
    assert len(table) == len(expected) == 6
    for line in table:
        cells = [c.strip().replace("**", "") for c in line.strip("|").split("|")]
        record = expected[(cells[0].split(" ")[0], cells[1])]
        keys = ("raw", "clahe", "clahe_s3", "nu", "I''", "chosen")
        assert len(cells) == 2 + len(keys), cells
        for cell, key in zip(cells[2:], keys):
            count = record[key]["correct"]
            assert cell == (f"{count}" if key == "clahe" else f"{count} ({record[key]['x_clahe']:.2f}×)"), (cells, key)
    picks = [f["choice"] for f in loco["folds"].values()]
    assert loco["default"] == "nu_c8_ceq3_s3" and picks.count(loco["default"]) >= 2


def test_readme_speed_table_is_the_benchmark_output():
    """README's speed table is the one ``python benchmarks/run.py --quick --speed-table docs/speed_table.md``
    wrote, heading line included."""
    written = (ROOT / "docs" / "speed_table.md").read_text().strip().splitlines()
    lines = README.split("<!-- speed table:", 1)[1].splitlines()[1:]
    start = next(i for i, ln in enumerate(lines) if ln.strip())
    assert lines[start : start + len(written)] == written


def test_readme_frontend_tables_are_the_comparison_output():
    """README's two front-end tables are the ones ``python -m illuminv_torch.training.comparison --tables
    docs/frontend_tables.md`` wrote."""
    written = (ROOT / "docs" / "frontend_tables.md").read_text().strip().splitlines()
    lines = README.split("<!-- front-end tables:", 1)[1].splitlines()[1:]
    start = next(i for i, ln in enumerate(lines) if ln.strip())
    assert lines[start : start + len(written)] == written
