"""How large a batch is processed at once: balanced chunks whose temporaries stay below glibc's mmap threshold.

:data:`CHUNK_BYTES` bounds the bytes of the largest temporary one chunk makes. 32 MiB is glibc's largest
dynamic mmap threshold on 64-bit Linux: a larger block is ``mmap``-ed afresh on every allocation and the kernel
zero-fills each of its pages on first touch, while smaller blocks are reused from the heap. The measurements
behind it are in docs/performance.md, Wiener stage.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

__all__ = ["CHUNK_BYTES", "chunk_sizes", "in_chunks"]

CHUNK_BYTES = 32 * 2**20


def chunk_sizes(batch: int, bytes_per_item: int, limit: int | None = None) -> list[int]:
    """Balanced batch sizes, in order, whose items take at most ``limit`` bytes together (at least one each).

    Args:
        batch: the batch size ``B >= 0``.
        bytes_per_item: the bytes of the largest temporary per batch element.
        limit: the bytes a chunk may take, ``None`` for :data:`CHUNK_BYTES` (a smaller limit keeps a stage's
            temporaries in the CPU cache, e.g. the angle search's fine stage).

    Returns:
        Sizes summing to ``batch``, differing by at most one; ``[batch]`` when it fits at once (``[0]`` for an
        empty batch, so that it runs once and returns an empty result).
    """
    limit = CHUNK_BYTES if limit is None else limit
    n = max(1, math.ceil(batch / max(1, limit // max(1, bytes_per_item))))
    base, extra = divmod(batch, n)
    return [base + 1] * extra + [base] * (n - extra)


def in_chunks(fn: Callable[..., torch.Tensor], bytes_per_item: int, **batch: torch.Tensor) -> torch.Tensor:
    """``fn(**batch)`` computed on balanced chunks of the batch (:func:`chunk_sizes`) and concatenated.

    Args:
        fn: a function of batched tensors returning one batched tensor.
        bytes_per_item: the bytes of ``fn``'s largest temporary per batch element.
        batch: ``fn``'s arguments, each with the batch as its first dimension.

    Returns:
        ``fn(**batch)``: called once when the batch fits in one chunk, else chunk by chunk.
    """
    first = next(iter(batch.values()))
    sizes = chunk_sizes(first.shape[0], bytes_per_item)
    if len(sizes) == 1:
        return fn(**batch)
    parts = zip(*(t.split(sizes) for t in batch.values()))
    return torch.cat([fn(**dict(zip(batch, part))) for part in parts])
