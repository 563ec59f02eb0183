"""Progress output: counted in images, a bar on a terminal, plain lines in logs, ended before an error."""

from __future__ import annotations

import io

import pytest

from illuminv_torch.evaluation import progress as progress_module
from illuminv_torch.evaluation.progress import plural, progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plural():
    assert [plural(n, "image") for n in (0, 1, 2)] == ["0 images", "1 image", "2 images"]


def test_a_terminal_gets_a_bar_in_images_with_rate_and_eta():
    out = _Terminal()
    batches = [["a", "b", "c"], ["d", "e", "f"], ["g"]]
    assert list(progress(batches, 7, "transform", out, count=len)) == batches
    text = out.getvalue()
    assert "\r" in text and text.endswith("\n")
    last = text.rstrip("\n").split("\r")[-1]
    assert "transform: 100%" in last and "7/7 images" in last and "image/s" in last and "<00:00" in last


def test_a_single_image_is_singular():
    out = _Terminal()
    list(progress(["x"], 1, "transform", out))
    assert "1/1 image [" in out.getvalue()
    log = io.StringIO()
    list(progress(["x"], 1, "transform", log))
    assert log.getvalue().startswith("transform: 1 image in ")


def test_a_log_gets_plain_periodic_lines(monkeypatch):
    now = [0.0]
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: now[0])
    out = io.StringIO()
    for _ in progress(range(10), 10, "eval-vpr", out):
        now[0] += 4.0  # every item takes 4 s
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    # a line at most every LOG_EVERY (10 s): after 12, 24 and 36 s, then the final summary
    assert lines == [
        "eval-vpr: 3/10 images (30%), 0.25 image/s, about 28 s left",
        "eval-vpr: 6/10 images (60%), 0.25 image/s, about 16 s left",
        "eval-vpr: 9/10 images (90%), 0.25 image/s, about 4 s left",
        "eval-vpr: 10 images in 40.0 s",
    ]


@pytest.mark.parametrize("stream", [_Terminal, io.StringIO])
def test_an_error_starts_on_its_own_line(stream):
    out = stream()
    with pytest.raises(RuntimeError):
        for k in progress(range(5), 5, "transform", out):
            if k == 2:
                raise RuntimeError("boom")
    out.write("illuminv transform: error: boom\n")
    lines = out.getvalue().replace("\r", "\n").splitlines()
    assert lines[-1] == "illuminv transform: error: boom" and "transform" in lines[-2]


def test_untimed_progress_leaves_the_duration_to_the_caller():
    """``timed=False`` (the demo, whose report gives its one duration): no elapsed time at the end."""
    log = io.StringIO()
    assert list(progress(["a", "b"], 2, "demo", log, timed=False)) == ["a", "b"]
    assert log.getvalue() == "demo: 2 images done\n"
    out = _Terminal()
    list(progress(["a", "b"], 2, "demo", out, timed=False))
    last = out.getvalue().rstrip("\n").split("\r")[-1]
    assert "2/2 images" in last and "00:00 left" in last and "<" not in last
