"""Balanced batch chunks whose largest temporary stays below :data:`CHUNK_BYTES` (glibc's largest mmap threshold)."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

__all__ = ["CHUNK_BYTES", "chunk_sizes", "in_chunks"]

CHUNK_BYTES = 32 * 2**20


def chunk_sizes(batch: int, bytes_per_item: int, limit: int | None = None) -> list[int]:
    """Balanced sizes summing to ``batch`` (``[0]`` for 0) whose items take at most ``limit`` bytes together.

    ``limit``: ``None`` for :data:`CHUNK_BYTES`; every chunk has at least one item.
    """
    limit = CHUNK_BYTES if limit is None else limit
    n = max(1, math.ceil(batch / max(1, limit // max(1, bytes_per_item))))
    base, extra = divmod(batch, n)
    return [base + 1] * extra + [base] * (n - extra)


def in_chunks(fn: Callable[..., torch.Tensor], bytes_per_item: int, **batch: torch.Tensor) -> torch.Tensor:
    """``fn(**batch)`` on the balanced chunks of :func:`chunk_sizes` (``bytes_per_item``), concatenated."""
    first = next(iter(batch.values()))
    sizes = chunk_sizes(first.shape[0], bytes_per_item)
    if len(sizes) == 1:
        return fn(**batch)
    parts = zip(*(t.split(sizes) for t in batch.values()))
    return torch.cat([fn(**dict(zip(batch, part))) for part in parts])
