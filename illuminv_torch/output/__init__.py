"""Output stage: the layer's output for keypoint pipelines (8 bits); networks take the standardised tensor."""

from .uint8 import DEFAULT_CLIP, DEFAULT_EQUALIZE, DEFAULT_HIGHPASS, to_uint8

__all__ = ["DEFAULT_CLIP", "DEFAULT_EQUALIZE", "DEFAULT_HIGHPASS", "to_uint8"]
