"""How large a batch is processed at once: balanced chunks whose temporaries stay below glibc's mmap threshold.

:data:`CHUNK_BYTES` bounds the bytes of the largest temporary one chunk makes. 32 MiB is glibc's largest
dynamic mmap threshold on 64-bit Linux: a larger block is ``mmap``-ed afresh on every allocation and the kernel
zero-fills each of its pages on first touch (~0.9 us per 4 KiB page on the 2-core benchmark machine, so a
fresh 39 MB buffer costs ~9 ms), while smaller blocks are reused from the heap. Measured before chunking: the
layer's batch 32 cost 5.7x its batch 8 and 1080x1920 8.4x 480x640; see ``benchmarks/run.py``.
"""

from __future__ import annotations

import math

__all__ = ["CHUNK_BYTES", "chunk_sizes"]

CHUNK_BYTES = 32 * 2**20


def chunk_sizes(batch: int, bytes_per_item: int) -> list[int]:
    """Balanced batch sizes, in order, whose items take at most :data:`CHUNK_BYTES` together (at least one each).

    Args:
        batch: the batch size ``B >= 0``.
        bytes_per_item: the bytes of the largest temporary per batch element.

    Returns:
        Sizes summing to ``batch``, differing by at most one; ``[batch]`` when it fits at once (``[0]`` for an
        empty batch, so that it runs once and returns an empty result).
    """
    n = max(1, math.ceil(batch / max(1, CHUNK_BYTES // max(1, bytes_per_item))))
    base, extra = divmod(batch, n)
    return [base + (i < extra) for i in range(n)]
