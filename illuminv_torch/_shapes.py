"""Image sizes that the layer's constants depend on, static under ``torch.compile``.

The blocked Wiener operators (``wiener/_blocked.py``) and the brightness mask's blur (``fusion/mask.py``) are
built for one image size. Under ``torch.compile`` with its default ``dynamic=None``, a second input size makes
dynamo trace the sizes as symbols, and inductor's range analysis of the floor-division and float arithmetic on
them can run for minutes (docs/performance.md, "torch.compile"). :func:`static_sizes`, called
by ``apply_blocked`` and ``brightness_mask``, specialises them instead (``operator.index`` of a symbolic size makes
dynamo guard on its value): those frames get a static graph per image size, as with ``dynamic=False``, while the
batch size stays symbolic. Outside a compiler it returns the sizes unchanged.
"""

from __future__ import annotations

import operator

import torch


def static_sizes(x: torch.Tensor) -> tuple[int, int]:
    """``(H, W)`` of ``x`` ``(..., H, W)`` as Python ints, specialised under ``torch.compile`` (module docstring)."""
    return operator.index(x.shape[-2]), operator.index(x.shape[-1])
