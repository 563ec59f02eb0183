"""The threads a compiled kernel runs on: ``torch.get_num_threads()`` of them, the calling thread among them.

numba's own parallel backend costs about 0.5 s to start in a fresh process; a kernel compiled with
``nogil=True`` that takes a ``[start, stop)`` range of its outer loop runs on a plain thread pool instead.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import torch

__all__ = ["split"]

_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_LOCK = threading.Lock()

_MIN_WORK = 64  # rows of work per thread below which a call stays in the calling thread


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL, _POOL_SIZE
    with _LOCK:
        if _POOL is None or _POOL_SIZE < workers:
            if _POOL is not None:
                _POOL.shutdown(wait=False)
            _POOL, _POOL_SIZE = ThreadPoolExecutor(workers, thread_name_prefix="illuminv"), workers
        return _POOL


def split(kernel: Callable[..., Any], n: int, *args: Any, cost: int = 1) -> None:
    """Run ``kernel(start, stop, *args)`` over ``[0, n)`` cut into one contiguous range per thread.

    Args:
        kernel: a numba function compiled with ``nogil=True`` whose first two arguments are the range.
        n: the length of the range (rows, images, ...).
        args: the kernel's other arguments (NumPy arrays and scalars).
        cost: the work per item in image rows, so that a small call stays on one thread.
    """
    threads = max(1, min(torch.get_num_threads(), n, cost * n // _MIN_WORK))
    if threads == 1:
        kernel(0, n, *args)
        return
    bounds = [n * i // threads for i in range(threads + 1)]
    futures = [_pool(threads - 1).submit(kernel, bounds[i], bounds[i + 1], *args) for i in range(1, threads)]
    kernel(bounds[0], bounds[1], *args)
    for future in futures:
        future.result()
