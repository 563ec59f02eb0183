"""Linear algebra used by the pipeline: batched, differentiable tridiagonal solves."""

from .tridiagonal import solve_tridiagonal

__all__ = ["solve_tridiagonal"]
