r"""Batched, differentiable tridiagonal solves.

The Thomas algorithm (Gaussian elimination without pivoting, specialised to three bands), vectorised across every
system of the batch and sequential along the length ``n``: the work buffer is laid out ``(n, *systems)``, so one
step is one in-place ``addcmul`` over a contiguous slab. Without pivoting it is stable for diagonally dominant
matrices (the Wiener operator :math:`\lambda I + D^\top D` is strictly so for :math:`\lambda > 0`); a zero or
non-finite pivot raises.

The backward is the adjoint: for :math:`x = A^{-1} b`, :math:`h = A^{-\top} g` is one more solve with the bands
swapped, and :math:`\partial L/\partial A_{ij} = -h_i x_j` on the three bands. The backward calls the
differentiable solve, so double backward works.
"""

from __future__ import annotations

import torch

from .._checks import check_finite, checks_enabled

__all__ = ["solve_tridiagonal"]


def _factorize(
    lower: torch.Tensor, diag: torch.Tensor, upper: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(1 / m, -a_i / m_i, -c_i / m_i)`` (pivots ``m``) of bands given with the system axis first; raises if singular."""
    n = diag.shape[0]
    pivots = [diag[0]]
    ratios = []
    for i in range(n - 1):
        ratio = upper[i] / pivots[i]
        ratios.append(ratio)
        pivots.append(diag[i + 1] - lower[i] * ratio)
    m = torch.stack(pivots)
    if checks_enabled() and not bool(torch.isfinite(1.0 / m).all()):
        raise ValueError("solve_tridiagonal: the matrix is singular (a zero or non-finite pivot in elimination)")
    scale = 1.0 / m
    zero = torch.zeros_like(diag[:1])
    q = torch.cat([zero, -lower * scale[1:]]) if n > 1 else zero
    negcp = torch.cat([-torch.stack(ratios), zero]) if n > 1 else zero
    return scale, q, negcp


def _substitute(scale: torch.Tensor, q: torch.Tensor, negcp: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
    """Forward and back substitution of ``rhs (*S, n)``; a view of a buffer laid out ``(n, *S)``."""
    n = rhs.shape[-1]
    src = rhs.movedim(-1, 0)
    expand = (n,) + (1,) * (src.ndim - scale.ndim) + tuple(scale.shape[1:])
    if scale.ndim != src.ndim:
        scale, q, negcp = scale.reshape(expand), q.reshape(expand), negcp.reshape(expand)
    work = torch.empty(torch.broadcast_shapes(src.shape, scale.shape), dtype=rhs.dtype, device=rhs.device)
    torch.mul(src, scale, out=work)
    for i in range(1, n):
        work[i].addcmul_(q[i], work[i - 1])
    for i in range(n - 2, -1, -1):
        work[i].addcmul_(negcp[i], work[i + 1])
    return work.movedim(0, -1)


class _TridiagonalSolve(torch.autograd.Function):
    """``x = A^{-1} rhs`` for bands given with the system axis LAST; adjoint backward."""

    @staticmethod
    def forward(ctx, lower, diag, upper, rhs):  # type: ignore[override]
        batch = torch.broadcast_shapes(lower.shape[:-1], diag.shape[:-1], upper.shape[:-1])
        coef = [t.expand(*batch, t.shape[-1]).movedim(-1, 0) for t in (lower, diag, upper)]
        x = _substitute(*_factorize(*coef), rhs)
        ctx.save_for_backward(lower, diag, upper, x)
        ctx.rhs_shape = rhs.shape
        return x

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        lower, diag, upper, x = ctx.saved_tensors
        h = _TridiagonalSolve.apply(upper, diag, lower, grad)  # adjoint system A^T h = g
        grads = [None, None, None, None]
        if ctx.needs_input_grad[0]:
            grads[0] = (-h[..., 1:] * x[..., :-1]).sum_to_size(lower.shape)
        if ctx.needs_input_grad[1]:
            grads[1] = (-h * x).sum_to_size(diag.shape)
        if ctx.needs_input_grad[2]:
            grads[2] = (-h[..., :-1] * x[..., 1:]).sum_to_size(upper.shape)
        if ctx.needs_input_grad[3]:
            grads[3] = h.sum_to_size(ctx.rhs_shape)
        return tuple(grads)


def solve_tridiagonal(
    lower: torch.Tensor, diag: torch.Tensor, upper: torch.Tensor, rhs: torch.Tensor
) -> torch.Tensor:
    r"""Solve many tridiagonal systems :math:`A x = b` at once.

    .. math::
        a_i x_{i-1} + b_i x_i + c_i x_{i+1} = r_i, \qquad i = 0, \dots, n-1.

    Leading dimensions broadcast (``diag (n,)`` with ``rhs (B, H, n)`` solves ``B * H`` systems sharing one
    matrix). Differentiable in all four inputs (adjoint backward); float32 and float64, any device.

    Args:
        lower: sub-diagonal :math:`a_1 \dots a_{n-1}` (``A[i, i-1]``), shape :math:`(*, n-1)`.
        diag: main diagonal :math:`b_0 \dots b_{n-1}`, shape :math:`(*, n)`.
        upper: super-diagonal :math:`c_0 \dots c_{n-2}` (``A[i, i+1]``), shape :math:`(*, n-1)`.
        rhs: right-hand sides, shape :math:`(*, n)`.

    Returns:
        The solution :math:`x`, shape ``broadcast(*) + (n,)``.

    Raises:
        TypeError: a non-tensor, a non-floating dtype, or mixed dtypes/devices.
        ValueError: band lengths that do not match ``n``, batch shapes that do not broadcast, non-finite
            values, or a singular matrix (zero pivot).

    Example:
        >>> diag = torch.full((5,), 4.0); band = torch.ones(4)
        >>> x = solve_tridiagonal(band, diag, band, torch.ones(2, 5))
        >>> x.shape
        torch.Size([2, 5])
    """
    named = {"lower": lower, "diag": diag, "upper": upper, "rhs": rhs}
    for name, t in named.items():
        if not isinstance(t, torch.Tensor):
            raise TypeError(f"solve_tridiagonal: {name} must be a torch.Tensor, got {type(t).__name__}")
        if t.dtype not in (torch.float32, torch.float64):
            raise TypeError(f"solve_tridiagonal: {name} must be float32 or float64, got {t.dtype}")
        if t.ndim == 0:
            raise ValueError(f"solve_tridiagonal: {name} must have at least one dimension")
    for attr, rule in (("dtype", "share one dtype"), ("device", "be on one device")):
        if len({getattr(t, attr) for t in named.values()}) > 1:
            got = ", ".join(f"{k}={getattr(v, attr)}" for k, v in named.items())
            raise TypeError(f"solve_tridiagonal: all inputs must {rule}, got {got}")
    n = diag.shape[-1]
    if n == 0:
        raise ValueError("solve_tridiagonal: diag is empty (n = 0)")
    for name in ("lower", "upper"):
        if named[name].shape[-1] != n - 1:
            raise ValueError(
                f"solve_tridiagonal: {name} must have n - 1 = {n - 1} entries in its last dimension "
                f"(diag has n = {n}), got shape {tuple(named[name].shape)}"
            )
    if rhs.shape[-1] != n:
        raise ValueError(
            f"solve_tridiagonal: rhs must have n = {n} entries in its last dimension, got shape {tuple(rhs.shape)}"
        )
    try:
        batch = torch.broadcast_shapes(*(t.shape[:-1] for t in named.values()))
    except RuntimeError as err:
        shapes = ", ".join(f"{k}={tuple(v.shape)}" for k, v in named.items())
        raise ValueError(f"solve_tridiagonal: batch dimensions do not broadcast: {shapes}") from err
    for name, t in named.items():
        check_finite(t, f"solve_tridiagonal: {name}")
    return _TridiagonalSolve.apply(lower, diag, upper, rhs.expand(*batch, n))
