"""A cache for operators built once per shape, dtype and device.

Under ``torch.export`` a builder makes fake tensors, which must not be cached, so it runs uncached; under
``torch.compile`` it runs eagerly (``torch.compiler.disable``), so the graph receives the cached operator.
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
