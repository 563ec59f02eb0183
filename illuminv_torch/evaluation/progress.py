"""A dependency-free progress bar on stderr."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TextIO, TypeVar

__all__ = ["progress"]

T = TypeVar("T")


def progress(
    items: Iterable[T], total: int, desc: str = "", stream: TextIO | None = None, width: int = 30
) -> Iterator[T]:
    """Yield ``items`` while drawing ``desc [#####-----] k/total  t s`` on ``stream`` (stderr by default).

    Args:
        items: the iterable.
        total: how many items it yields.
        desc: a label in front of the bar.
        stream: where to draw; ``None`` means ``sys.stderr``.
        width: bar width in characters.
    """
    out = stream if stream is not None else sys.stderr
    start = time.monotonic()

    def draw(done: int) -> None:
        filled = int(width * done / total) if total else width
        out.write(
            f"\r{desc} [{'#' * filled}{'-' * (width - filled)}] {done}/{total} {time.monotonic() - start:5.1f}s"
        )
        out.flush()

    draw(0)
    done = 0
    for item in items:
        yield item
        done += 1
        draw(done)
    out.write("\n")
    out.flush()
