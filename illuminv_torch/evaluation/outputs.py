"""Writing result files atomically: a temporary file in the target folder, then ``os.replace``.

A crash or an error while writing never leaves a truncated file under the final name.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

__all__ = [
    "WRITE_SUFFIXES",
    "atomic_write_bytes",
    "safe_name",
    "write_csv",
    "write_figure",
    "write_json",
    "write_png",
    "write_text",
]


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary sibling file and ``os.replace``.

    Args:
        path: the final file; its parent folder is created if needed.
        data: the content.

    Returns:
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        if hasattr(os, "fchmod"):  # mkstemp makes 0600 files; give the result the usual 0666 & ~umask
            os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def safe_name(text: str) -> str:
    """``text`` with every character other than letters, digits, ``-``, ``_`` and ``.`` replaced by ``_``
    (representation specs such as ``nu:lam=0.5`` become file-name parts)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def write_text(path: str | Path, text: str) -> Path:
    """Atomically write UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any) -> Path:
    """Atomically write ``obj`` as indented JSON (NaN/inf written as ``null``)."""

    def clean(x: Any) -> Any:
        if isinstance(x, float) and not np.isfinite(x):
            return None
        if isinstance(x, Mapping):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    return write_text(path, json.dumps(clean(obj), indent=2) + "\n")


def write_csv(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Atomically write dict rows as CSV; the header is the union of keys in first-seen order."""
    fields = list(dict.fromkeys(k for row in rows for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()})
    return write_text(path, buffer.getvalue())


WRITE_SUFFIXES: tuple[str, ...] = (
    ".png",
    ".jpg",
    ".jpeg",
    ".bmp",
    ".tif",
    ".tiff",
    ".pgm",
    ".ppm",
    ".pbm",
    ".pnm",
    ".webp",
)
"""The file suffixes :func:`write_png` writes (case-insensitive), each checked with OpenCV's encoders;
``.pgm`` and ``.pbm`` take grey images only, ``.ppm`` RGB ones only."""


def _encode_error(path: str | Path, image: np.ndarray, suffix: str) -> ValueError:
    return ValueError(
        f"cannot encode a {image.dtype} image of shape {tuple(image.shape)} as {suffix} for {path}: "
        "write_png takes 8-bit grey (H, W) or RGB (H, W, 3) images (.pgm and .pbm grey only, .ppm RGB only)"
    )


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Atomically write an 8-bit grey ``(H, W)`` or RGB ``(H, W, 3)`` image as PNG (or another format by suffix).

    Args:
        path: the final file; its suffix (one of :data:`WRITE_SUFFIXES`, none means PNG) picks the format.
        image: the pixels.

    Returns:
        ``path``.

    Raises:
        ValueError: the suffix is not one OpenCV writes, or OpenCV cannot encode the image in that format;
            nothing is written then.
    """
    suffix = Path(path).suffix.lower() or ".png"
    if suffix not in WRITE_SUFFIXES:
        raise ValueError(
            f"cannot write image file {path}: unknown image suffix {Path(path).suffix!r}; "
            f"use one of {', '.join(WRITE_SUFFIXES)}"
        )
    try:
        array = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
        ok, encoded = cv2.imencode(suffix, array)
    except cv2.error as error:
        raise _encode_error(path, image, suffix) from error
    if not ok:
        raise _encode_error(path, image, suffix)
    return atomic_write_bytes(path, encoded.tobytes())


def write_figure(path: str | Path, figure: Any, dpi: int = 110, tight: bool = True) -> Path:
    """Atomically save a Matplotlib figure as PNG and close it.

    Args:
        path: the PNG to write.
        figure: the Matplotlib figure.
        dpi: pixels per inch.
        tight: crop to the drawn content (``False`` keeps the figure's own pixel size, for report layouts).
    """
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight" if tight else None)
    plt.close(figure)
    return atomic_write_bytes(path, buffer.getvalue())
