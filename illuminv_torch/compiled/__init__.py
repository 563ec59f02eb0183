"""Compiled CPU kernels (numba) for the layer's no-grad forward; the torch code is the reference.

A stage takes its compiled kernel when :func:`usable` holds for its tensors: numba imports, the backend is on
(environment variable ``ILLUMINV_COMPILED`` not ``0``, and not inside :func:`disabled`), every tensor is a float32
or float64 CPU tensor, no gradient is recorded for any of them and neither ``torch.compile`` nor ``torch.export``
is tracing. Otherwise the stage runs its torch code: the CUDA path, the autograd path and the reference the
kernels are tested equal to. Kernels are compiled on first use and cached on disk (numba's ``cache=True``); no
compiler is needed at install or at run time. They release the GIL and split their work over
``torch.get_num_threads()`` threads (:func:`~illuminv_torch.compiled._threads.split`). torch's OpenMP threads
spin for a while after each of its parallel operators and hold the cores those threads need
(``OMP_WAIT_POLICY=PASSIVE`` before ``import torch`` lets them sleep: ``docs/performance.md``, "Compiled CPU
kernels", measures both).

Float32 results differ from the torch code's in the last bits: the Wiener kernel solves eq. 7 in float64 and
rounds once, where the torch code's blocked GEMMs round at every step (``tests/test_compiled_layer.py``).
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
from collections.abc import Iterator

import torch

__all__ = ["available", "disabled", "enabled", "usable"]

_LOCAL = threading.local()  # per-thread depth of disabled() blocks


@functools.cache
def available() -> bool:
    """Whether ``ILLUMINV_COMPILED`` is not ``0`` and numba imports (decided once per process)."""
    if os.environ.get("ILLUMINV_COMPILED", "1").strip() == "0":
        return False
    try:
        import numba  # noqa: F401
    except (ImportError, OSError):  # not installed, or its LLVM library does not load here
        return False
    return True


def enabled() -> bool:
    """Whether the compiled kernels are used in the calling thread (:func:`available`, outside :func:`disabled`)."""
    return available() and getattr(_LOCAL, "disabled", 0) == 0


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Context manager: the torch path inside its block, in the calling thread only."""
    _LOCAL.disabled = getattr(_LOCAL, "disabled", 0) + 1
    try:
        yield
    finally:
        _LOCAL.disabled -= 1


def usable(*tensors: torch.Tensor) -> bool:
    """Whether a compiled kernel may replace the torch code for these tensors (see the module doc)."""
    if torch.compiler.is_compiling() or torch.compiler.is_exporting():
        return False
    grad = torch.is_grad_enabled()
    return all(
        t.device.type == "cpu" and t.dtype in (torch.float32, torch.float64) and not (grad and t.requires_grad)
        for t in tensors
    ) and enabled()
