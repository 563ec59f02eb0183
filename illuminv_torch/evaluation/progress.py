"""Progress of the command-line runs on stderr, counted in images.

On a terminal it is a `tqdm <https://tqdm.github.io>`_ bar with a count, a rate and the time left,
``eval-vpr gardens_point:  40%|####      | 80/200 images [00:04<00:06, 19.8 image/s]``. When the stream is not a
terminal (a log file, a pipe, CI) nothing is redrawn: a plain line is written at most every
:data:`LOG_EVERY` seconds and once at the end (``eval-vpr gardens_point: 200 images in 10.1 s``), so a log holds
no ``\\r`` redraws. The bar or line is always finished by a newline before anything else is printed, also when
the loop stops on an error, so the error message starts a line of its own.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TextIO, TypeVar

from tqdm import tqdm

__all__ = ["LOG_EVERY", "plural", "progress"]

T = TypeVar("T")

LOG_EVERY: float = 10.0
"""Seconds between two plain progress lines when the stream is not a terminal."""


def plural(count: int, noun: str) -> str:
    """``"1 image"``, ``"2 images"``, ``"0 images"``."""
    return f"{count} {noun}" if count == 1 else f"{count} {noun}s"


def progress(
    items: Iterable[T],
    total: int,
    desc: str = "",
    stream: TextIO | None = None,
    *,
    count: Callable[[T], int] | None = None,
    unit: str = "image",
    timed: bool = True,
) -> Iterator[T]:
    """Yield ``items`` while reporting how many ``unit``\\ s are done out of ``total``.

    Args:
        items: the iterable (images, batches of images, jobs).
        total: how many ``unit``\\ s the items hold together (the number of images, not of batches).
        desc: a label in front of the count.
        stream: where to write; ``None`` means ``sys.stderr``. A bar is drawn only if ``stream.isatty()``.
        count: how many units one item holds (``len`` for a batch of paths); ``None``: one per item.
        unit: the singular noun of what is counted.
        timed: end with the elapsed time (``False``: the caller reports its own, single duration; the lines
            while it runs still give the rate and the time left).

    Yields:
        The items, unchanged.
    """
    out = stream if stream is not None else sys.stderr
    per_item = count if count is not None else (lambda _item: 1)
    if out.isatty():
        yield from _bar(items, total, desc, out, per_item, unit, timed)
    else:
        yield from _lines(items, total, desc, out, per_item, unit, timed)


def _bar(
    items: Iterable[T], total: int, desc: str, out: TextIO, per_item: Callable[[T], int], unit: str, timed: bool
) -> Iterator[T]:
    noun = unit if total == 1 else f"{unit}s"
    left = "{elapsed}<{remaining}" if timed else "{remaining} left"
    fmt = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} " + noun + " [" + left + ", {rate_fmt}]"
    with tqdm(total=total, desc=desc, file=out, unit=f" {unit}", bar_format=fmt, dynamic_ncols=True) as bar:
        for item in items:
            yield item
            bar.update(per_item(item))


def _lines(
    items: Iterable[T], total: int, desc: str, out: TextIO, per_item: Callable[[T], int], unit: str, timed: bool
) -> Iterator[T]:
    start = last = time.monotonic()
    done = 0
    try:
        for item in items:
            yield item
            done += per_item(item)
            now = time.monotonic()
            if now - last >= LOG_EVERY and done < total:
                rate = done / (now - start)
                left = (total - done) / rate if rate > 0 else float("inf")
                out.write(
                    f"{desc}: {done}/{plural(total, unit)} ({100 * done / max(total, 1):.0f}%), "
                    f"{rate:.3g} {unit}/s, about {left:.0f} s left\n"
                )
                out.flush()
                last = now
    finally:
        if done == total:
            took = f" in {time.monotonic() - start:.1f} s" if timed else " done"
            out.write(f"{desc}: {plural(total, unit)}{took}\n")
        else:
            out.write(f"{desc}: stopped after {done}/{plural(total, unit)}\n")
        out.flush()
