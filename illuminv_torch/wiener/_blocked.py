r"""Fast path of eq. 7 on the CPU: :math:`\mu = \lambda A^{-1} f` as a few exact GEMMs (block "SPIKE" form).

The reference is :func:`~illuminv_torch.wiener.tridiagonal_path.solve_axis_reference` (a sweep of
:func:`~illuminv_torch.linalg.solve_tridiagonal`); this module applies the same linear map, for a :math:`\lambda`
shared by every row of every image (a float, or a one-element tensor such as the layer's learnable cut-off), with
a handful of large matrix products instead of ``2n`` sequential steps. Fast path; see docs/performance.md,
Wiener stage. :math:`A = \lambda I + D^\top D` (:mod:`~illuminv_torch.wiener.operator`); the axis is cut into
``nb`` blocks of ``K`` samples, and

1. every block is solved locally with the interior block matrix :math:`T = \mathrm{tridiag}(-1, \lambda+2, -1)`
   of size ``K``: ``y = (lambda T^{-1}) f_J`` -- one GEMM with a precomputed ``K x K`` matrix for all blocks;
2. the true solution of block ``J`` differs from ``y`` only through its two neighbours' adjacent values,
   :math:`\mu_J = y_J + v\,g^L_J + w\,g^R_J` with the spikes :math:`v = T^{-1} e_0`, :math:`w = T^{-1} e_{K-1}`
   and :math:`g^L_J = \mu_{J-1, K-1}`, :math:`g^R_J = \mu_{J+1, 0}` (the Neumann ends are the ghost values
   :math:`g^L_0 = \mu_{0,0}`, :math:`g^R_{nb-1} = \mu_{n-1}`, which turns the end diagonal
   :math:`\lambda + 2` back into :math:`\lambda + 1`);
3. restricted to the ``2 nb`` block-end values this is a small linear system whose solution is a fixed
   ``2nb x 2nb`` matrix ``G`` applied to the block-end values of ``y`` (precomputed in float64 by inverting it);
4. ``mu = y + [v w] g`` -- one more small-inner-dimension GEMM, in place.

Nothing is approximated: the three matrices represent :math:`\lambda A^{-1}` exactly up to rounding (entries that
would be subnormal are flushed to zero, see :func:`_cast`; the accuracy against LAPACK is in
docs/performance.md), and since :math:`A` is symmetric the backward is the same operator. Both axes are
processed in the layout they come in (rows: ``f.view(-1, K) @ L``; columns: ``L @ f.view(B, nb, K, W)``), with
no transposed copy, no Python loop over the samples and no host sync (the operators are built once per length on
the host and cached per device). Lengths without a divisor in ``[8, 64]`` (or above 8192) have no blocked form
(:func:`solve_blocked` returns None); lengths up to 32 use the dense inverse.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from .._cache import tensor_cache
from .._shapes import static_sizes
from .operator import wiener_matrix

__all__ = ["BlockedOperator", "apply_blocked", "blocked_operator", "blocked_reflectance", "solve_blocked"]

#: Lengths up to this use the dense ``n x n`` inverse (cost ``2n`` flops per sample, as cheap as blocking).
_DENSE_MAX = 32
#: Candidate block sizes. The cost per sample is about ``2K`` flops for the local GEMM plus ``8n / K^2`` for
#: the coupling GEMM, so the best ``K`` grows slowly with ``n``; see :func:`_choose_block`.
_BLOCK_MIN, _BLOCK_MAX = 8, 64
#: Above this length the ``(2n/K)^2`` coupling matrix stops being cheap; the sweep is used instead.
_BLOCKED_MAX_N = 8192


class BlockedOperator(NamedTuple):
    r"""The exact blocked form of :math:`\mu = \lambda A^{-1} f` for one length ``n`` (see the module doc).

    Attributes:
        n: system length.
        block: block size ``K`` (``n`` itself for the dense form, where ``local`` is :math:`\lambda A^{-1}`).
        local: ``(K, K)`` symmetric matrix :math:`\lambda T^{-1}` (dense form: :math:`\lambda A^{-1}`).
        coupling: ``(2nb, 2nb)`` matrix ``G``: block-end values of ``y`` -> the neighbour values
            ``(g^L_J, g^R_J)`` of every block, interleaved; ``None`` for the dense form.
        spikes: ``(K, 2)`` matrix ``[v w]``; ``None`` for the dense form.
    """

    n: int
    block: int
    local: torch.Tensor
    coupling: torch.Tensor | None
    spikes: torch.Tensor | None


def _choose_block(n: int, dim: int, dtype: torch.dtype) -> int | None:
    """The divisor ``K`` of ``n`` in ``[8, 64]`` (at least two blocks) of least estimated cost, or None.

    Cost model per sample, fitted to CPU timings (1 thread): the local GEMM costs ``~2K`` along rows (its output
    dimension is ``K``, small) and ``~K`` along columns (output dimension ``W``), the coupling GEMM ``~8n/K^2``;
    ``K`` a multiple of the SIMD width (16 float32, 8 float64) halves the cost (docs/performance.md).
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
    """The :class:`BlockedOperator` of length ``n`` along ``dim`` (computed once in float64, cached), or None.

    None means no block size fits (``n`` has no divisor in ``[8, 64]``, or ``n > 8192``).
    """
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
    """Cast a float64 operator matrix, flushing entries below the dtype's smallest normal to zero.

    The entries decay like ``(2 + lam)^-distance``; those that would become subnormal contribute far less
    than one rounding error to any result, but a GEMM that meets subnormal operands runs far slower on x86
    (docs/performance.md), so they are dropped.
    """
    a = a.clone()
    a[a.abs() < torch.finfo(dtype).tiny] = 0.0
    return a.to(dtype=dtype, device=device)


def apply_blocked(op: BlockedOperator, x: torch.Tensor, dim: int) -> torch.Tensor:
    """``lam A^{-1}`` applied along ``dim`` (-1 or -2) of ``x`` (``(..., H, W)``); returns a new contiguous tensor."""
    static_sizes(x)  # the operator is built for one size: no symbolic H, W under torch.compile
    k = op.block
    nb = op.n // k
    if dim == -1:
        # Rows are contiguous: every block of every row is one row of a (rows * nb, K) matrix.
        y = torch.mm(x.reshape(-1, k), op.local)  # local is symmetric: x L^T = x L
        if op.coupling is not None:
            ends = y.view(-1, nb, k)[:, :, :: k - 1]  # (rows, nb, 2): samples 0 and K-1 of each block (a view)
            g = torch.mm(ends.reshape(-1, 2 * nb), op.coupling.t())  # (rows, 2nb) neighbour values
            y.addmm_(g.view(-1, 2), op.spikes.t())  # mu = y + [v w] g, in place
        return y.view(x.shape)
    # Columns: block the H axis in place, (R * nb, K, W), and multiply from the left (no transpose, no copy).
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
    r"""``mu = M(lam) x`` along ``dim`` with :math:`M = \lambda A^{-1}` by the blocked operator built for the value
    of a one-element tensor ``lam`` (learnable, shared by the batch); differentiable in ``x`` and ``lam``.

    With :math:`A = \lambda I + D^\top D`, :math:`\partial M / \partial \lambda = A^{-1} - \lambda A^{-2}
    = \lambda^{-1} M (I - M)`, and :math:`M` is symmetric, so the backward of a cotangent :math:`g` is
    :math:`\bar x = M g` (the same operator) and :math:`\bar\lambda = \lambda^{-1} \langle M g, x - \mu
    \rangle` (one product-sum more); under ``create_graph=True`` both are built from this Function again.
    The :math:`\lambda` gradient's terms are large and cancel, so :math:`\mu`'s rounding reaches it amplified
    by :math:`1/\lambda` (its accuracy against LAPACK is in docs/performance.md).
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
    r"""Eq. 7 along ``dim`` of ``f`` ``(B, 1, H, W)`` by the blocked operator, or None where it has no blocked form.

    ``lam``: a float, or a one-element tensor (the operators are built for its value, a host read: this path
    serves the CPU); a per-image tensor returns None. The result is contiguous and equals the reference
    :func:`~illuminv_torch.wiener.tridiagonal_path.solve_axis_reference` up to rounding, gradients included.
    """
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
    """``out += alpha lam A^{-1} x`` along dim -2, in place on the contiguous ``out`` (same shape as ``x``); no
    autograd. The column GEMM accumulates straight into ``out`` (``baddbmm_``); the coupling needs the block ends
    of the local part alone, which are the ends of ``out`` after the GEMM minus before it (a 2/K-sized copy)."""
    k = op.block
    nb = op.n // k
    w = x.shape[-1]
    ob = out.view(-1, k, w)
    if op.coupling is None:
        return ob.baddbmm_(op.local.expand(ob.shape[0], k, k), x.reshape(-1, k, w), alpha=alpha).view(out.shape)
    r = ob.shape[0] // nb
    before = out.view(r, nb, k, w)[:, :, :: k - 1, :].clone()
    ob.baddbmm_(op.local.expand(ob.shape[0], k, k), x.reshape(-1, k, w), alpha=alpha)
    # the ends of alpha * (local part): the coupling then gives alpha * g, and the spikes add alpha * [v w] g
    ends = (out.view(r, nb, k, w)[:, :, :: k - 1, :] - before).reshape(r, 2 * nb, w)
    g = torch.matmul(op.coupling, ends)
    ob.baddbmm_(op.spikes.expand(r * nb, k, 2), g.view(r * nb, 2, w))
    return out


def _nu_map(g: torch.Tensor, op_x: BlockedOperator, op_y: BlockedOperator) -> torch.Tensor:
    """``2 g - M_x g - M_y g`` (``M = lam A^{-1}`` along rows / columns) into one new buffer; no autograd.

    The map ``f -> nu`` of eq. 7 and Sec. III-C; it is symmetric, so it is also its own adjoint. Three passes:
    the row solve, ``lerp_(t, g, 2) = 2 g - t`` in place, and the column solve accumulated with ``alpha = -1``.
    """
    t = apply_blocked(op_x, g, -1).lerp_(g, 2.0)
    return _accumulate_columns(op_y, t, g, alpha=-1.0)


class _BlockedReflectance(torch.autograd.Function):
    """``nu`` of a log image ``f`` by :func:`_nu_map`; the backward is the same map (symmetric). Under
    ``create_graph=True`` it is built from this Function again, so double backward works."""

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
    r""":math:`\nu = (f - \mu_x) + (f - \mu_y)` of ``f`` ``(B, 1, H, W)`` without materialising :math:`\mu_x,
    \mu_y` (one full-size pass and two buffers less), or None where it does not apply.

    It applies to a float ``lam``, or a one-element tensor that does not require grad, when both lengths have a
    blocked form. Equals the reference (eq. 7 by :func:`~illuminv_torch.linalg.solve_tridiagonal` along both
    axes) up to rounding, gradients included.
    """
    if isinstance(lam, torch.Tensor):
        if lam.numel() != 1 or (torch.is_grad_enabled() and lam.requires_grad):
            return None
        lam = float(lam.detach().reshape(()))
    op_x = blocked_operator(f.shape[-1], float(lam), f.dtype, f.device, -1)
    op_y = blocked_operator(f.shape[-2], float(lam), f.dtype, f.device, -2)
    if op_x is None or op_y is None:
        return None
    return _BlockedReflectance.apply(f, op_x, op_y)
