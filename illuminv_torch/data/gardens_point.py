"""Gardens Point Walking (Glover 2014): three frame-synchronised traverses of the QUT campus.

``ImageNNN`` in ``day_left``, ``day_right`` and ``night_right`` is the same place. The standard pairs are
``day_right -> night_right`` (illumination only), ``day_left -> night_right`` (illumination and lateral
viewpoint) and ``day_left -> day_right`` (viewpoint only). Night frames are grey (R = G = B).
"""

from __future__ import annotations

from pathlib import Path

from .errors import DatasetError
from .pairs import PlaceRecognitionPairs, paired_folders

__all__ = ["GARDENS_POINT_TRAVERSES", "gardens_point", "gardens_point_root"]

GARDENS_POINT_TRAVERSES: tuple[str, ...] = ("day_left", "day_right", "night_right")


def gardens_point_root(root: str | Path) -> Path:
    """The folder that holds the traverse folders, given it or any parent down to ``PR_bench``.

    Accepts ``.../GardensPointWalking``, ``.../PR_bench`` or the extracted archive's top folder.

    Raises:
        DatasetError: none of these holds a ``day_right`` or ``night_right`` folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"Gardens Point folder not found: {root}")
    for candidate in (root, root / "GardensPointWalking", root / "PR_bench" / "GardensPointWalking"):
        if any((candidate / t).is_dir() for t in GARDENS_POINT_TRAVERSES):
            return candidate
    raise DatasetError(f"no Gardens Point traverse folders ({', '.join(GARDENS_POINT_TRAVERSES)}) found in {root}")


def gardens_point(
    root: str | Path, reference: str = "day_right", query: str = "night_right"
) -> PlaceRecognitionPairs:
    """One Gardens Point query/reference pair; ground truth is frame identity.

    Args:
        root: the dataset folder (see :func:`gardens_point_root`).
        reference: the database traverse, one of :data:`GARDENS_POINT_TRAVERSES`.
        query: the query traverse.

    Returns:
        The paired dataset, named ``"<reference>-><query>"``.

    Raises:
        DatasetError: unknown traverse name, or a traverse folder is missing.
    """
    for traverse in (reference, query):
        if traverse not in GARDENS_POINT_TRAVERSES:
            raise DatasetError(
                f"unknown Gardens Point traverse {traverse!r}; choose from {', '.join(GARDENS_POINT_TRAVERSES)}"
            )
    base = gardens_point_root(root)
    return paired_folders(base / reference, base / query, name=f"{reference}->{query}")
