"""Nordland summer/winter thumbnails (every 10th frame, 64 x 32), frame-synchronised by file name."""

from __future__ import annotations

from pathlib import Path

from .errors import DatasetError
from .pairs import PlaceRecognitionPairs, paired_folders

__all__ = ["NORDLAND_SEASONS", "nordland"]

NORDLAND_SEASONS: tuple[str, ...] = ("summer", "winter", "spring", "fall")


def nordland(root: str | Path, reference: str = "summer", query: str = "winter") -> PlaceRecognitionPairs:
    """One Nordland season pair; ``images-N.png`` is the same place in every season.

    Args:
        root: the folder holding the season folders, or a parent of ``datasets/nordland_trimmed``.
        reference: the database season.
        query: the query season.

    Returns:
        The paired dataset, named ``"<reference>-><query>"``.

    Raises:
        DatasetError: the season folders are not found.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"Nordland folder not found: {root}")
    for base in (root, root / "nordland_trimmed", root / "datasets" / "nordland_trimmed"):
        if (base / reference).is_dir() and (base / query).is_dir():
            return paired_folders(base / reference, base / query, name=f"{reference}->{query}")
    raise DatasetError(f"Nordland season folders {reference!r} and {query!r} not found in {root}")
