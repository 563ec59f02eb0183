"""Reading image files as float RGB tensors, with an optional resize to a working resolution."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
from PIL import Image

from .errors import DatasetError

__all__ = ["IMAGE_SUFFIXES", "Resize", "image_from_array", "list_images", "read_image", "resized_shape"]

IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")

Resize = int | tuple[int, int] | None
"""A working resolution: ``None`` keeps the file's size, an ``int`` is a width (height follows the aspect
ratio, rounded), a ``(H, W)`` tuple is an exact size."""


def list_images(folder: str | Path) -> list[Path]:
    """The image files directly inside ``folder``, sorted by name.

    Args:
        folder: a directory.

    Returns:
        The paths whose suffix is one of :data:`IMAGE_SUFFIXES` (case-insensitive), sorted.

    Raises:
        DatasetError: ``folder`` does not exist, is not a directory, or holds no image file.
    """
    folder = Path(folder)
    if not folder.exists():
        raise DatasetError(f"folder not found: {folder}")
    if not folder.is_dir():
        raise DatasetError(f"not a folder: {folder}")
    paths = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise DatasetError(f"no image files ({', '.join(IMAGE_SUFFIXES)}) in folder {folder}")
    return paths


def resized_shape(height: int, width: int, resize: Resize) -> tuple[int, int]:
    """The ``(H, W)`` an image of ``height x width`` gets under ``resize``.

    Args:
        height: source height in pixels.
        width: source width in pixels.
        resize: see :data:`Resize`.

    Returns:
        The target ``(H, W)``; at least 1 x 1.
    """
    if resize is None:
        return height, width
    if isinstance(resize, int):
        if resize <= 0:
            raise ValueError(f"resize width must be positive, got {resize}")
        return max(1, round(height * resize / width)), resize
    h, w = resize
    if h <= 0 or w <= 0:
        raise ValueError(f"resize size must be positive, got {resize}")
    return int(h), int(w)


def read_image(path: str | Path, resize: Resize = None) -> torch.Tensor:
    """Read one image file as an RGB float tensor in ``[0, 1]``.

    Grey files are replicated to three channels; 16-bit files are scaled by their own maximum code
    (65535); an alpha channel is dropped. Downscaling uses area averaging, upscaling bilinear interpolation.
    A JPEG or PNG file whose compressed data ends early (a truncated download or copy) is refused: OpenCV
    would return it padded with grey below the cut, with only a warning on stderr.

    Args:
        path: the file.
        resize: optional working resolution, see :data:`Resize`.

    Returns:
        The image, ``float32``.

    Shape:
        - Output: :math:`(3, H, W)`.

    Raises:
        DatasetError: the file is missing, cannot be decoded as an image, or is a truncated JPEG or PNG.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"image file not found: {path}")
    _check_complete(path)
    try:
        array = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error:  # OpenCV raises (not returns None) for some corrupt headers, e.g. absurd BMP sizes
        array = None
    if array is None or array.size == 0:
        raise DatasetError(f"cannot read image file (not an image, or corrupt): {path}")
    return image_from_array(array, resize, path)


def _check_complete(path: Path) -> None:
    """Refuse a JPEG or PNG file whose pixels do not decode completely (Pillow's full decode raises on data
    that ends early); other formats, and files whose header Pillow does not read, are left to OpenCV."""
    try:
        image = Image.open(path)
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError):
        return
    with image:
        if image.format not in ("JPEG", "PNG"):
            return
        try:
            image.load()
        except (OSError, SyntaxError, ValueError) as exc:
            raise DatasetError(
                f"image file does not decode completely (truncated or corrupt: {exc}): {path}"
            ) from exc


def image_from_array(array: np.ndarray, resize: Resize = None, source: str | Path = "array") -> torch.Tensor:
    """An OpenCV image array (BGR/BGRA/grey, as ``cv2.imread`` or ``cv2.VideoCapture.read`` give) as RGB float.

    The conversion behind :func:`read_image`, also used for video frames: grey is replicated to three
    channels, 16-bit codes are scaled by 65535, an alpha channel is dropped, then the optional resize
    (area averaging down, bilinear up).

    Args:
        array: ``uint8`` or ``uint16`` pixels, ``(H, W)`` or ``(H, W, C)``.
        resize: optional working resolution, see :data:`Resize`.
        source: the file the pixels came from, for the error message.

    Returns:
        The image, ``float32`` in ``[0, 1]``.

    Shape:
        - Output: :math:`(3, H, W)`.

    Raises:
        DatasetError: the pixel type is neither ``uint8`` nor ``uint16``.
    """
    scale = 65535.0 if array.dtype == np.uint16 else 255.0
    if array.dtype not in (np.uint8, np.uint16):
        raise DatasetError(f"unsupported pixel type {array.dtype} in image file: {source}")
    if array.ndim == 2:
        array = np.repeat(array[:, :, None], 3, axis=2)
    elif array.shape[2] == 4:
        array = cv2.cvtColor(array, cv2.COLOR_BGRA2RGB)
    elif array.shape[2] == 3:
        array = cv2.cvtColor(array, cv2.COLOR_BGR2RGB)
    else:
        array = np.repeat(array[:, :, :1], 3, axis=2)
    image = array.astype(np.float32) / scale
    h, w = image.shape[:2]
    th, tw = resized_shape(h, w, resize)
    if (th, tw) != (h, w):
        interpolation = cv2.INTER_AREA if th * tw < h * w else cv2.INTER_LINEAR
        image = cv2.resize(image, (tw, th), interpolation=interpolation)
    return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1))).clamp_(0.0, 1.0)
