"""A cache for operators built once per shape/dtype/device (factorisations, interpolation matrices, ...).

``functools.lru_cache`` alone is wrong for tensors under tracing: while ``torch.export`` traces, every tensor a
cached builder creates is a fake tensor, and caching it would hand that fake tensor to every later eager call.
:func:`tensor_cache` therefore builds without caching under ``torch.export``. Under ``torch.compile`` the
builder is not traced at all: it runs eagerly through ``torch.compiler.disable`` (real tensors, cached as in
eager mode), so the compiled graph receives the cached operator as an input instead of rebuilding it on every
call (a traced builder would re-run its host-side construction, e.g. the angle search's sparse ``coalesce``, in
every compiled call; docs/performance.md, "torch.compile").
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import torch

__all__ = ["tensor_cache"]

P = ParamSpec("P")
R = TypeVar("R")


def tensor_cache(maxsize: int) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """``functools.lru_cache(maxsize)`` that ``torch.compile`` calls eagerly and ``torch.export`` bypasses."""

    def decorate(build: Callable[P, R]) -> Callable[P, R]:
        cached = functools.lru_cache(maxsize=maxsize)(build)
        eager = torch.compiler.disable(cached, recursive=True)

        @functools.wraps(build)
        def get(*args: P.args, **kwargs: P.kwargs) -> R:
            if torch.compiler.is_exporting():
                return build(*args, **kwargs)
            if torch.compiler.is_compiling():
                return eager(*args, **kwargs)
            return cached(*args, **kwargs)

        return get

    return decorate
