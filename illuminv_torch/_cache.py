"""A cache for operators built once per shape/dtype/device (factorisations, interpolation matrices, ...).

``functools.lru_cache`` alone is wrong for tensors under tracing: while ``torch.export`` (or ``torch.compile``)
traces, every tensor a cached builder creates is a fake tensor, and caching it would hand that fake tensor to
every later eager call. :func:`tensor_cache` therefore builds without caching while tracing and caches only
real tensors.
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
    """``functools.lru_cache(maxsize)`` that is bypassed while ``torch.compile``/``torch.export`` trace."""

    def decorate(build: Callable[P, R]) -> Callable[P, R]:
        cached = functools.lru_cache(maxsize=maxsize)(build)

        @functools.wraps(build)
        def get(*args: P.args, **kwargs: P.kwargs) -> R:
            if torch.compiler.is_compiling():
                return build(*args, **kwargs)
            return cached(*args, **kwargs)

        return get

    return decorate
