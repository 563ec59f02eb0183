"""Decoding for a ``transform`` job, in ``torch.utils.data.DataLoader`` workers.

A file that cannot be decoded is not an exception here: it comes back as a :class:`Decoded` with ``image=None``
and the reason, so that one broken file never stops a worker or the job.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import torch
from torch.utils.data import Dataset, IterableDataset

from ..data.io import Resize, image_from_array, read_image

__all__ = ["Decoded", "ImageBatches", "SequenceFrames", "loader"]


@dataclass
class Decoded:
    """One decoded input: ``key`` is its index (images) or frame index (sequences); ``image`` is ``(3, H, W)``
    or ``None`` with ``reason`` saying why."""

    key: int
    image: torch.Tensor | None
    reason: str = ""


def _decode(path: Path, key: int, resize: Resize) -> Decoded:
    try:
        return Decoded(key, read_image(path, resize))
    except Exception as exc:  # noqa: BLE001 - any decoder failure is this input's failure, with its reason
        return Decoded(key, None, str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}")


class ImageBatches(Dataset):
    """Item ``i`` is the ``i``-th batch: a list of :class:`Decoded` for ``batches[i]`` (indices into ``paths``)."""

    def __init__(self, paths: Sequence[Path], batches: Sequence[Sequence[int]], resize: Resize) -> None:
        self.paths, self.batches, self.resize = list(paths), [list(b) for b in batches], resize

    def __len__(self) -> int:
        return len(self.batches)

    def __getitem__(self, index: int) -> list[Decoded]:
        return [_decode(self.paths[i], i, self.resize) for i in self.batches[index]]


class SequenceFrames(IterableDataset):
    """The frames of one sequence, in order, as lists of :class:`Decoded` of ``batch_size`` frames.

    Position ``p`` is the ``p``-th frame kept by ``every`` (frame index ``p * every``); iteration starts at
    position ``start`` (a batch boundary of an earlier run, for resuming), and batches are
    ``[start, start + batch_size)``, ... A video ends where OpenCV stops returning frames; a video OpenCV cannot
    open yields one failed :class:`Decoded` with key ``-1``.

    Args:
        source: the video file, or ``None`` when ``frames`` are given.
        frames: the frame files (a folder of frames), in order.
        every: keep frame ``0, every, 2 every, ...``.
        start: first position to yield.
        batch_size: frames per yielded list.
        resize: working resolution.
    """

    def __init__(
        self,
        source: Path | None,
        frames: Sequence[Path],
        every: int,
        start: int,
        batch_size: int,
        resize: Resize,
    ) -> None:
        self.source, self.frames = source, list(frames)
        self.every, self.start, self.batch_size, self.resize = every, start, batch_size, resize

    def _video(self) -> Iterator[Decoded]:
        capture = cv2.VideoCapture(str(self.source))
        try:
            if not capture.isOpened():
                reason = f"cannot open video file (no OpenCV decoder for it, or corrupt): {self.source}"
                yield Decoded(-1, None, reason)
                return
            index = 0
            while capture.grab():
                if index % self.every == 0 and index // self.every >= self.start:
                    ok, array = capture.retrieve()
                    if ok and array is not None and array.size:
                        yield Decoded(index, image_from_array(array, self.resize, self.source))
                    else:
                        yield Decoded(index, None, f"cannot decode frame {index} of video file {self.source}")
                index += 1
        finally:
            capture.release()

    def _files(self) -> Iterator[Decoded]:
        for position in range(self.start, (len(self.frames) + self.every - 1) // self.every):
            index = position * self.every
            yield _decode(self.frames[index], index, self.resize)

    def __iter__(self) -> Iterator[list[Decoded]]:
        batch: list[Decoded] = []
        for item in self._video() if self.source is not None else self._files():
            batch.append(item)
            if len(batch) == self.batch_size:
                yield batch
                batch = []
        if batch:
            yield batch


def _as_is(batch: list[Decoded]) -> list[Decoded]:
    return batch


def loader(dataset: Dataset | IterableDataset, workers: int) -> torch.utils.data.DataLoader:
    """A DataLoader that yields ``dataset``'s lists as they are, decoded by ``workers`` processes (0: here),
    at most two lists ahead per worker (memory stays flat whatever the number of files)."""
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=None,
        num_workers=workers,
        collate_fn=_as_is,
        prefetch_factor=2 if workers else None,
        persistent_workers=False,
    )
