"""An ordered sequence of images from one camera or traverse, loaded as one batch."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from .errors import DatasetError
from .io import Resize, list_images, read_image

__all__ = ["ImageSequence"]


@dataclass(frozen=True)
class ImageSequence:
    """The images of one traverse or one fixed camera, in order.

    Attributes:
        name: a label for reports (the folder name by default).
        paths: the image files, in sequence order.
    """

    name: str
    paths: tuple[Path, ...]

    @classmethod
    def from_folder(cls, folder: str | Path, name: str | None = None) -> ImageSequence:
        """All images directly inside ``folder``, sorted by file name.

        Raises:
            DatasetError: the folder is missing or holds no image.
        """
        folder = Path(folder)
        return cls(name or folder.name, tuple(list_images(folder)))

    def __len__(self) -> int:
        return len(self.paths)

    @property
    def stems(self) -> list[str]:
        """The file names without suffix (the key that pairs frames across traverses)."""
        return [p.stem for p in self.paths]

    def subset(self, indices: Sequence[int]) -> ImageSequence:
        """The sequence restricted to ``indices`` (in that order)."""
        return ImageSequence(self.name, tuple(self.paths[i] for i in indices))

    def load(self, resize: Resize = None) -> torch.Tensor:
        """Read every image into one batch.

        Args:
            resize: optional working resolution (see :data:`illuminv_torch.data.io.Resize`).

        Returns:
            The images as ``float32`` RGB in ``[0, 1]``.

        Shape:
            - Output: :math:`(N, 3, H, W)`.

        Raises:
            DatasetError: a file is unreadable, or the images do not share one size after ``resize``.
        """
        if not self.paths:
            raise DatasetError(f"image sequence {self.name!r} is empty")
        images = [read_image(p, resize) for p in self.paths]
        first = images[0].shape[1:]
        for path, image in zip(self.paths, images, strict=True):
            if image.shape[1:] != first:
                raise DatasetError(
                    f"mixed image sizes in {self.name!r}: {self.paths[0].name} is {first[1]}x{first[0]} but "
                    f"{path.name} is {image.shape[2]}x{image.shape[1]} (W x H); resize them to one size "
                    "(an exact (H, W) working size)"
                )
        return torch.stack(images)
