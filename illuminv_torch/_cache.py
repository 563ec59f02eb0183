"""A cache for operators built once per shape, dtype and device, and eager calls under ``torch.compile``.

Under ``torch.export`` a builder makes fake tensors, which must not be cached, so it runs uncached; under
``torch.compile`` it runs eagerly (``torch.compiler.disable``), so the graph receives the cached operator. The
``torch.compiler.disable`` wrappers are made on the first compiled call: making one imports ``torch._dynamo``
(about 1.5 s), which an eager process never needs.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import torch

__all__ = ["eager_under_compile", "tensor_cache"]

P = ParamSpec("P")
R = TypeVar("R")


def eager_under_compile(fn: Callable[P, R]) -> Callable[P, R]:
    """``fn``, run eagerly (``torch.compiler.disable``) when called under ``torch.compile``."""
    disabled: list[Callable[P, R]] = []

    @functools.wraps(fn)
    def call(*args: P.args, **kwargs: P.kwargs) -> R:
        if not torch.compiler.is_compiling():
            return fn(*args, **kwargs)
        if not disabled:
            disabled.append(torch.compiler.disable(fn, recursive=True))
        return disabled[0](*args, **kwargs)

    return call


def tensor_cache(maxsize: int) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """``functools.lru_cache(maxsize)`` that ``torch.compile`` calls eagerly and ``torch.export`` bypasses."""

    def decorate(build: Callable[P, R]) -> Callable[P, R]:
        cached = functools.lru_cache(maxsize=maxsize)(build)
        eager = eager_under_compile(cached)

        @functools.wraps(build)
        def get(*args: P.args, **kwargs: P.kwargs) -> R:
            if torch.compiler.is_exporting():
                return build(*args, **kwargs)
            return eager(*args, **kwargs)

        return get

    return decorate
