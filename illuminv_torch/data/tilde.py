"""TILDE webcams (Verdie et al. 2015, from AMOS): each folder is one fixed, pixel-aligned camera.

Variation within a camera is illumination and weather only (day, dusk, night, fog, snow), so all frames of
one camera show one place with identity geometry. Day/night labels are not part of the dataset; the night
frames below were identified by eye (see the data's MANIFEST.txt).
"""

from __future__ import annotations

from pathlib import Path

from .errors import DatasetError
from .sequence import ImageSequence

__all__ = ["TILDE_NIGHT_FRAMES", "tilde_cameras", "tilde_night_day_split", "tilde_root"]

TILDE_NIGHT_FRAMES: dict[str, tuple[str, ...]] = {
    "frankfurt": ("20131005_002412", "20131113_182415", "20130920_192409", "20130930_205414", "20130809_032409"),
    "courbevoie": ("20140604_025707",),
}
"""Frames checked by eye as night (frankfurt's last one is blue hour), keyed by camera, by file stem."""

_DAY_HOURS_UTC = range(9, 16)


def tilde_root(root: str | Path) -> Path:
    """The folder whose sub-folders are cameras, given it, its ``webcam`` parent or the archive's top.

    Raises:
        DatasetError: the folder is missing.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"TILDE webcam folder not found: {root}")
    for candidate in (root / "data" / "webcam", root / "webcam"):
        if candidate.is_dir():
            return candidate
    return root


def tilde_cameras(root: str | Path, cameras: list[str] | None = None) -> dict[str, ImageSequence]:
    """The camera sequences, each sorted by time stamp (file name).

    Args:
        root: see :func:`tilde_root`.
        cameras: the camera folder names to read; all sub-folders holding images by default.

    Returns:
        Camera name -> its image sequence, in sorted camera order.

    Raises:
        DatasetError: a named camera is missing, or no camera folder is found.
    """
    base = tilde_root(root)
    names = cameras if cameras is not None else sorted(p.name for p in base.iterdir() if p.is_dir())
    result: dict[str, ImageSequence] = {}
    for name in names:
        folder = base / name
        if not folder.is_dir():
            raise DatasetError(f"TILDE camera folder not found: {folder}")
        result[name] = ImageSequence.from_folder(folder)
    if not result:
        raise DatasetError(f"no camera folders in {base}")
    return result


def tilde_night_day_split(camera: str, sequence: ImageSequence) -> tuple[list[int], list[int]]:
    """Indices of the night frames (:data:`TILDE_NIGHT_FRAMES`) and of daytime frames of one camera.

    Daytime frames are those whose time stamp (``YYYYMMDD_HHMMSS``, UTC for these European cameras) falls
    between 09:00 and 15:59 and that are not listed as night; auto-exposure makes brightness unreliable, so
    the clock is the only label used.

    Args:
        camera: the camera name (key of :data:`TILDE_NIGHT_FRAMES`).
        sequence: that camera's images.

    Returns:
        ``(night_indices, day_indices)``; ``night_indices`` is empty for a camera without listed nights.
    """
    night = set(TILDE_NIGHT_FRAMES.get(camera, ()))
    night_idx, day_idx = [], []
    for i, stem in enumerate(sequence.stems):
        if stem in night:
            night_idx.append(i)
        elif len(stem) >= 11 and stem[9:11].isdigit() and int(stem[9:11]) in _DAY_HOURS_UTC:
            day_idx.append(i)
    return night_idx, day_idx
