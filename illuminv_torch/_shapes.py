"""Image sizes that the layer's constants depend on, static under ``torch.compile``.

The blocked Wiener operators and the brightness mask's blur are built for one image size; ``operator.index`` of a
symbolic size makes dynamo guard on its value, so those frames get a static graph per image size while the batch
size stays symbolic.
"""

from __future__ import annotations

import operator

import torch


def static_sizes(x: torch.Tensor) -> tuple[int, int]:
    """``(H, W)`` of ``x`` ``(..., H, W)`` as Python ints, specialised under ``torch.compile``."""
    return operator.index(x.shape[-2]), operator.index(x.shape[-1])
