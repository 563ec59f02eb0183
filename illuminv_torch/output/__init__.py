"""Output stage: 8-bit images for keypoint pipelines (:func:`keypoint_image` of RGB, :func:`to_uint8` of any
single-channel output); networks take the standardised tensor."""

from .keypoints import KEYPOINT_CUTOFF, keypoint_image
from .uint8 import DEFAULT_CLIP, DEFAULT_EQUALIZE, DEFAULT_HIGHPASS, DEFAULT_SMOOTH, to_uint8

__all__ = [
    "DEFAULT_CLIP",
    "DEFAULT_EQUALIZE",
    "DEFAULT_HIGHPASS",
    "DEFAULT_SMOOTH",
    "KEYPOINT_CUTOFF",
    "keypoint_image",
    "to_uint8",
]
