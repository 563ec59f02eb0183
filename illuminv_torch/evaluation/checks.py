"""Input checks of the evaluation: representation batches, similarity matrices, 8-bit keypoint images."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["check_representation_batch", "check_similarity", "check_u8"]


def check_representation_batch(batch: torch.Tensor) -> torch.Tensor:
    """Check the input of an evaluation representation and return it as ``float32``.

    Args:
        batch: :math:`(B, 3, H, W)` RGB or :math:`(B, 1, H, W)` grey (the values are not read).

    Returns:
        ``batch.float()``.

    Raises:
        ValueError: not 4-D, or neither 1 nor 3 channels.
    """
    if batch.ndim != 4 or batch.shape[1] not in (1, 3):
        raise ValueError(f"a representation takes a (B, 3, H, W) or (B, 1, H, W) batch, got {tuple(batch.shape)}")
    return batch.float()


def check_similarity(similarity: torch.Tensor, positives: torch.Tensor) -> None:
    """Check a query-by-reference similarity matrix and its boolean ground truth (place-recognition metrics).

    Raises:
        ValueError: the two are not 2-D or not of the same shape.
    """
    if similarity.ndim != 2 or similarity.shape != positives.shape:
        raise ValueError(
            f"similarity {tuple(similarity.shape)} and positives {tuple(positives.shape)} "
            "must be the same 2-D shape"
        )


def check_u8(image: np.ndarray, name: str) -> None:
    """Check an 8-bit grey image for OpenCV's keypoint detectors.

    Args:
        image: the image.
        name: the argument's name, used in the message.

    Raises:
        ValueError: not a 2-D ``uint8`` NumPy array.
    """
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D uint8 array (convert with to_uint8), got {getattr(image, 'dtype', type(image))}"
        )
