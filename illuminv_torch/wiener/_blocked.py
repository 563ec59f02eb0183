r"""Eq. 7 on the CPU as a few exact GEMMs: :math:`\mu = \lambda A^{-1} f` in block (SPIKE) form.

:math:`A = \lambda I + D^\top D` (:mod:`~illuminv_torch.wiener.operator`), :math:`\lambda` shared by the batch. The
axis is cut into ``nb`` blocks of ``K`` samples. Each block is solved locally with the interior matrix
:math:`T = \mathrm{tridiag}(-1, \lambda+2, -1)`, ``y = (lambda T^{-1}) f_J`` (one GEMM for all blocks); the true
solution differs only through the neighbours' adjacent values, :math:`\mu_J = y_J + v g^L_J + w g^R_J` with the
spikes :math:`v = T^{-1} e_0`, :math:`w = T^{-1} e_{K-1}` (Neumann ends: the ghost values :math:`g^L_0 = \mu_0`,
:math:`g^R_{nb-1} = \mu_{n-1}`). The ``2 nb`` neighbour values are a fixed matrix ``G`` applied to the block ends
of ``y``. Nothing is approximated, and :math:`A` is symmetric, so the backward is the same operator. Lengths
without a divisor in ``[8, 64]`` (or above 8192) have no blocked form; lengths up to 32 use the dense inverse.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from .. import compiled
from .._cache import tensor_cache
from .._shapes import static_sizes
from .operator import wiener_matrix

__all__ = ["BlockedOperator", "apply_blocked", "blocked_operator", "blocked_reflectance", "solve_blocked"]

_DENSE_MAX = 32  # lengths up to this use the dense n x n inverse
_BLOCK_MIN, _BLOCK_MAX = 8, 64  # candidate block sizes K
_BLOCKED_MAX_N = 8192  # above this the (2n/K)^2 coupling matrix is too large


class BlockedOperator(NamedTuple):
    """Blocked ``lam A^-1`` of length ``n``: ``local`` ``(K, K)``, ``coupling`` ``G`` and ``spikes`` ``[v w]``
    (both ``None`` in the dense form, where ``block == n``)."""

    n: int
    block: int
    local: torch.Tensor
    coupling: torch.Tensor | None
    spikes: torch.Tensor | None


def _choose_block(n: int, dim: int, dtype: torch.dtype) -> int | None:
    """The divisor ``K`` of ``n`` in ``[8, 64]`` (two blocks or more) of least modelled cost, or None.

    Cost per sample (docs/performance.md): the local GEMM ``2K`` along rows, ``K`` along columns, the coupling
    ``8n / K^2``; halved when ``K`` is a multiple of the SIMD width.
    """
    simd = 64 // torch.empty((), dtype=dtype).element_size()
    best, best_cost = None, float("inf")
    for k in range(_BLOCK_MIN, min(_BLOCK_MAX, n // 2) + 1):
        if n % k:
            continue
        cost = (2.0 if dim == -1 else 1.0) * k + 8.0 * n / (k * k)
        if k % simd == 0:
            cost *= 0.5
        if cost < best_cost:
            best, best_cost = k, cost
    return best


@tensor_cache(maxsize=64)
def blocked_operator(
    n: int, lam: float, dtype: torch.dtype, device: torch.device, dim: int = -1
) -> BlockedOperator | None:
    """The :class:`BlockedOperator` of length ``n`` along ``dim`` (built in float64, cached), or None if none fits."""
    if n <= _DENSE_MAX:
        inv = torch.linalg.inv(wiener_matrix(n, lam)) * lam
        return BlockedOperator(n, n, _cast(inv, dtype, device), None, None)
    k = _choose_block(n, dim, dtype) if n <= _BLOCKED_MAX_N else None
    if k is None:
        return None
    nb = n // k
    t_inv = torch.linalg.inv(wiener_matrix(k, lam) + torch.diag(torch.tensor([1.0] + [0.0] * (k - 2) + [1.0])))
    v, w = t_inv[:, 0], t_inv[:, k - 1]
    # beta = (mu_{J,0}, mu_{J,K-1}) for J = 0..nb-1, interleaved; beta = B y + E beta, g = P beta.
    m = 2 * nb
    e = torch.zeros(m, m, dtype=torch.float64)
    p = torch.zeros(m, m, dtype=torch.float64)
    for j in range(nb):
        left = 2 * j - 1 if j > 0 else 0  # mu_{J-1,K-1}, or the Neumann ghost mu_{0,0}
        right = 2 * j + 2 if j < nb - 1 else m - 1  # mu_{J+1,0}, or the Neumann ghost mu_{n-1}
        for r, pos in ((0, 0), (1, k - 1)):
            e[2 * j + r, left] += v[pos]
            e[2 * j + r, right] += w[pos]
        p[2 * j, left] = 1.0
        p[2 * j + 1, right] = 1.0
    g = p @ torch.linalg.inv(torch.eye(m, dtype=torch.float64) - e)
    spikes = torch.stack([v, w], dim=1)
    return BlockedOperator(
        n, k, _cast(lam * t_inv, dtype, device), _cast(g, dtype, device), _cast(spikes, dtype, device)
    )


def _cast(a: torch.Tensor, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Cast a float64 operator, flushing entries that would be subnormal (far below one rounding error) to zero."""
    a = a.clone()
    a[a.abs() < torch.finfo(dtype).tiny] = 0.0
    return a.to(dtype=dtype, device=device)


def apply_blocked(op: BlockedOperator, x: torch.Tensor, dim: int) -> torch.Tensor:
    """``lam A^{-1}`` along ``dim`` (-1 or -2) of ``x`` ``(..., H, W)``, a new contiguous tensor."""
    static_sizes(x)  # the operator is built for one size: no symbolic H, W under torch.compile
    k = op.block
    nb = op.n // k
    if dim == -1:
        y = torch.mm(x.reshape(-1, k), op.local)  # local is symmetric: x L^T = x L
        if op.coupling is not None:
            ends = y.view(-1, nb, k)[:, :, :: k - 1]  # (rows, nb, 2): samples 0 and K-1 of each block (a view)
            g = torch.mm(ends.reshape(-1, 2 * nb), op.coupling.t())  # (rows, 2nb) neighbour values
            y.addmm_(g.view(-1, 2), op.spikes.t())  # mu = y + [v w] g, in place
        return y.view(x.shape)
    # columns: block the H axis in place, (R * nb, K, W), and multiply from the left (no transpose)
    w = x.shape[-1]
    xb = x.reshape(-1, k, w)
    y = torch.matmul(op.local, xb)
    if op.coupling is not None:
        r = xb.shape[0] // nb
        ends = y.view(r, nb, k, w)[:, :, :: k - 1, :].reshape(r, 2 * nb, w)
        g = torch.matmul(op.coupling, ends)  # (R, 2nb, W)
        y.baddbmm_(op.spikes.expand(r * nb, k, 2), g.view(r * nb, 2, w))
    return y.view(x.shape)


class _BlockedSymmetricSolve(torch.autograd.Function):
    """``mu = lam A^{-1} x`` along ``dim`` by the blocked operator; ``A`` is symmetric, so backward is the same."""

    @staticmethod
    def forward(ctx, x, op, dim):  # type: ignore[override]
        ctx.op, ctx.dim = op, dim
        return apply_blocked(op, x, dim)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        return _BlockedSymmetricSolve.apply(grad, ctx.op, ctx.dim), None, None


class _BlockedLambdaSolve(torch.autograd.Function):
    r"""``mu = M x``, :math:`M = \lambda A^{-1}`, differentiable in ``x`` and a one-element tensor ``lam``.

    :math:`\partial M / \partial \lambda = \lambda^{-1} M (I - M)` and :math:`M` is symmetric, so
    :math:`\bar x = M g` and :math:`\bar\lambda = \lambda^{-1} \langle M g, x - \mu \rangle`.
    """

    @staticmethod
    def forward(ctx, x, lam, op, dim):  # type: ignore[override]
        mu = apply_blocked(op, x, dim)
        ctx.op, ctx.dim = op, dim
        ctx.save_for_backward(x, lam, mu)
        return mu

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        x, lam, mu = ctx.saved_tensors
        if torch.is_grad_enabled():  # create_graph=True: differentiable pieces
            m_grad = _BlockedLambdaSolve.apply(grad, lam, ctx.op, ctx.dim)
        else:
            m_grad = apply_blocked(ctx.op, grad.contiguous(), ctx.dim)
        grad_lam = None
        if ctx.needs_input_grad[1]:
            grad_lam = ((x - mu) * m_grad).sum() / lam
        return m_grad, grad_lam, None, None


def solve_blocked(f: torch.Tensor, lam: float | torch.Tensor, dim: int) -> torch.Tensor | None:
    r"""Eq. 7 along ``dim`` of ``f`` ``(B, 1, H, W)`` by the blocked operator (contiguous), or None where it has
    no blocked form or ``lam`` is per-image (a one-element tensor is read on the host)."""
    tensor = isinstance(lam, torch.Tensor)
    if tensor and lam.numel() != 1:
        return None
    value = float(lam.detach().reshape(())) if tensor else float(lam)
    op = blocked_operator(f.shape[dim], value, f.dtype, f.device, dim)
    if op is None:
        return None
    if tensor and torch.is_grad_enabled() and lam.requires_grad:
        return _BlockedLambdaSolve.apply(f.contiguous(), lam.to(f.dtype).reshape(()), op, dim)
    return _BlockedSymmetricSolve.apply(f, op, dim)


def _accumulate_columns(op: BlockedOperator, out: torch.Tensor, x: torch.Tensor, alpha: float) -> torch.Tensor:
    """``out += alpha lam A^{-1} x`` along dim -2, in place on the contiguous ``out``; no autograd."""
    k = op.block
    nb = op.n // k
    w = x.shape[-1]
    ob = out.view(-1, k, w)
    if op.coupling is None:
        return ob.baddbmm_(op.local.expand(ob.shape[0], k, k), x.reshape(-1, k, w), alpha=alpha).view(out.shape)
    r = ob.shape[0] // nb
    before = out.view(r, nb, k, w)[:, :, :: k - 1, :].clone()
    ob.baddbmm_(op.local.expand(ob.shape[0], k, k), x.reshape(-1, k, w), alpha=alpha)
    # the block ends of alpha * (local part) alone: after the GEMM minus before it
    ends = (out.view(r, nb, k, w)[:, :, :: k - 1, :] - before).reshape(r, 2 * nb, w)
    g = torch.matmul(op.coupling, ends)
    ob.baddbmm_(op.spikes.expand(r * nb, k, 2), g.view(r * nb, 2, w))
    return out


def _nu_map(g: torch.Tensor, op_x: BlockedOperator, op_y: BlockedOperator) -> torch.Tensor:
    """``2 g - M_x g - M_y g`` (``M = lam A^{-1}`` along rows / columns; the map f -> nu), no autograd."""
    t = apply_blocked(op_x, g, -1).lerp_(g, 2.0)
    return _accumulate_columns(op_y, t, g, alpha=-1.0)


class _BlockedReflectance(torch.autograd.Function):
    """``nu`` of ``f`` by :func:`_nu_map`; the map is symmetric, so the backward is the same map."""

    @staticmethod
    def forward(ctx, f, op_x, op_y):  # type: ignore[override]
        ctx.ops = (op_x, op_y)
        return _nu_map(f.contiguous(), op_x, op_y)

    @staticmethod
    def backward(ctx, g):  # type: ignore[override]
        op_x, op_y = ctx.ops
        if not torch.is_grad_enabled():
            return _nu_map(g.contiguous(), op_x, op_y), None, None
        return _BlockedReflectance.apply(g, op_x, op_y), None, None


def blocked_reflectance(f: torch.Tensor, lam: float | torch.Tensor) -> torch.Tensor | None:
    r""":math:`\nu = (f - \mu_x) + (f - \mu_y)` of ``f`` ``(B, 1, H, W)`` without materialising :math:`\mu`, or
    None unless ``lam`` is a float or a one-element tensor without grad and both lengths have a blocked form
    (any lengths when the compiled kernel, :func:`~illuminv_torch.compiled.wiener.reflectance`, is usable)."""
    if isinstance(lam, torch.Tensor):
        if lam.numel() != 1 or (torch.is_grad_enabled() and lam.requires_grad):
            return None
        lam = float(lam.detach().reshape(()))
    if compiled.usable(f):
        from ..compiled import wiener as compiled_wiener  # lazy: numba is imported only when used

        return compiled_wiener.reflectance(f, lam)
    op_x = blocked_operator(f.shape[-1], float(lam), f.dtype, f.device, -1)
    op_y = blocked_operator(f.shape[-2], float(lam), f.dtype, f.device, -2)
    if op_x is None or op_y is None:
        return None
    return _BlockedReflectance.apply(f, op_x, op_y)
