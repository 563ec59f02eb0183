"""What a ``transform`` job reads and where each result goes: images, videos and folders of frames.

Listing is deterministic (sorted names), reads no pixels and is the same on every rank of a torchrun job.

Output layout (relative to the output folder; ``<stem>`` is the file name without suffix):

* one input folder, or input files that all sit in one folder: ``<stem>.png`` (flat);
* several inputs in different places (``day/ night/``): each input's path relative to the deepest folder that
  holds all of them is mirrored, ``day/<stem>.png`` and ``night/<stem>.png``; two inputs never write the same
  file: a clash (``a.jpg`` and ``a.png`` in one folder, a folder given twice) is refused before anything is
  written;
* a video file (one of :data:`VIDEO_SUFFIXES`, inside a folder or given directly) is a sequence written to the
  folder ``<stem>/``, one ``<index>.png`` per frame (``000000.png``, the index of the frame in the video);
* with ``sequence=True`` each input folder's images are one sequence, frames in name order, written as
  ``<index>.png`` (the frame's position in that order) into that folder's output place.

Folders are read one level deep (no recursion).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2

from ..data.errors import DatasetError
from ..data.io import IMAGE_SUFFIXES

__all__ = ["VIDEO_SUFFIXES", "FrameSequence", "ImageInput", "Inputs", "frame_name", "list_inputs", "video_info"]

VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")
"""File suffixes (case-insensitive) read as videos through ``cv2.VideoCapture``."""


def frame_name(index: int) -> str:
    """The output file name of frame ``index`` of a sequence: ``000042.png``."""
    return f"{index:06d}.png"


@dataclass(frozen=True)
class ImageInput:
    """One independent image: its file and its output path relative to the output folder."""

    path: Path
    output: Path


@dataclass(frozen=True)
class FrameSequence:
    """A video file or an ordered list of frame files, transformed with the angle tracked across frames.

    Attributes:
        source: the video file, or the folder the frames come from.
        output: the folder, relative to the output folder, that receives ``<index>.png`` per frame.
        frames: the frame files in order (empty for a video).
    """

    source: Path
    output: Path
    frames: tuple[Path, ...] = ()

    @property
    def is_video(self) -> bool:
        return not self.frames


@dataclass(frozen=True)
class Inputs:
    """The images and sequences of a job, in a fixed order."""

    images: tuple[ImageInput, ...]
    sequences: tuple[FrameSequence, ...]


def video_info(path: Path) -> tuple[int, int, int] | None:
    """``(frames, height, width)`` from a video's header (the count may be approximate), ``None`` if unreadable."""
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            return None
        count = max(0, int(capture.get(cv2.CAP_PROP_FRAME_COUNT)))
        return count, int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)), int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
    finally:
        capture.release()


def _is_video(path: Path) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES


def _folder_files(folder: Path) -> list[Path]:
    files = sorted(
        p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES + VIDEO_SUFFIXES
    )
    if not files:
        raise DatasetError(
            f"no image files ({', '.join(IMAGE_SUFFIXES)}) or videos ({', '.join(VIDEO_SUFFIXES)}) "
            f"in folder {folder}"
        )
    return files


def list_inputs(inputs: Sequence[str | Path], sequence: bool = False) -> Inputs:
    """List the images and sequences of ``inputs`` (files and folders) with their output paths.

    Args:
        inputs: image files, video files and folders.
        sequence: read each folder's images as one sequence of frames.

    Returns:
        The job's inputs (see the module docstring for the output layout).

    Raises:
        DatasetError: an input does not exist, a folder holds no image or video, or two inputs would write
            the same output.
    """
    roots = [Path(p) for p in inputs]
    for root in roots:
        if not root.exists():
            raise DatasetError(f"input not found: {root}")
    places = [os.path.abspath(r if r.is_dir() else r.parent) for r in roots]
    base = Path(os.path.commonpath(places)) if len(set(places)) > 1 else None
    images: list[ImageInput] = []
    sequences: list[FrameSequence] = []
    for root, place in zip(roots, places, strict=True):
        prefix = Path(os.path.relpath(place, base)) if base is not None else Path()
        files = _folder_files(root) if root.is_dir() else [root]
        videos = [f for f in files if _is_video(f)]
        stills = [f for f in files if not _is_video(f)]
        sequences += [FrameSequence(v, prefix / v.stem) for v in videos]
        if sequence and root.is_dir() and stills:
            sequences.append(FrameSequence(root, prefix, tuple(stills)))
        else:
            images += [ImageInput(f, prefix / f"{f.stem}.png") for f in stills]
    check_collisions(images, sequences)
    return Inputs(tuple(images), tuple(sequences))


def check_collisions(images: Sequence[ImageInput], sequences: Sequence[FrameSequence]) -> None:
    """Refuse two inputs of a transform job that would write one file (frames are ``<index>.png`` inside their
    sequence's folder).

    Raises:
        DatasetError: two images, two sequences, or a sequence's folder and an image named like a frame would
            write the same output.
    """
    owners: dict[Path, Path] = {}
    for item in images:
        if item.output in owners:
            raise DatasetError(
                f"two inputs would write the same output {item.output}: {owners[item.output]} and {item.path}"
            )
        owners[item.output] = item.path
    folders: dict[Path, Path] = {}
    for seq in sequences:
        if seq.output in folders:
            raise DatasetError(
                f"two inputs would write the same output {seq.output / frame_name(0)}: "
                f"{folders[seq.output]} and {seq.source}"
            )
        folders[seq.output] = seq.source
    for item in images:
        if item.output.parent in folders and item.output.name[:-4].isdigit():
            raise DatasetError(
                f"two inputs would write the same output folder {item.output.parent}: the frames of "
                f"{folders[item.output.parent]} and the image {item.path}"
            )
