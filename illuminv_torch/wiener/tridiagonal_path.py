r"""The Wiener solve of eq. 7 as banded (tridiagonal) solves along one image axis.

Eq. 7: :math:`(\lambda I + D^\top D)\,\mu = \lambda f` with :math:`D` the :math:`(n-1)\times n` forward
difference. :math:`D^\top D` is the Neumann second difference, so the matrix has off-diagonals :math:`-1` and
diagonal :math:`[\lambda+1, \lambda+2, \dots, \lambda+2, \lambda+1]` (for :math:`n = 1`, :math:`D` is empty and
the matrix is :math:`\lambda`). Eq. 5-6 print :math:`+\partial^2/\partial x^2`; the discretisation of eq. 7 is
:math:`\lambda I - \partial^2/\partial x^2`, a sign typo in eq. 5-6 — eq. 7 is the one implemented.

For a Python-float :math:`\lambda` the matrix is the same for every row of every image, so its factorisation is
computed once per ``(n, lambda, dtype, device)`` in float64 and cached, and :math:`\lambda` is folded into the
first sweep; the backward is the same operator again (the matrix is symmetric). A one-element tensor
:math:`\lambda` (the layer's learnable cut-off or :math:`\lambda`, shared by the batch) uses the same blocked
operators, built for its value, with :math:`\partial \mu / \partial \lambda` from :class:`_BlockedLambdaSolve`;
a per-image tensor :math:`\lambda` goes through the general :func:`solve_tridiagonal`, whose adjoint also gives
:math:`\partial \mu / \partial \lambda`.

Speed (Python-float :math:`\lambda`): the sequential sweep costs one PyTorch call per row of the system, ``2n``
calls of a few microseconds each, plus a transposed copy for the row axis. Instead, the same linear map
:math:`\mu = \lambda A^{-1} f` is applied exactly with a handful of large matrix products (a block
"SPIKE" decomposition, :class:`BlockedOperator`): the axis is cut into ``nb`` blocks of ``K`` samples, and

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

Nothing is approximated: the three matrices represent :math:`\lambda A^{-1}` exactly (up to rounding: measured
against LAPACK, <= 5e-7 relative in float32 and <= 1e-15 in float64 for :math:`\lambda \ge 0.02`, ~1.5e-13 in
float64 for :math:`\lambda = 10^{-3}` where ``G`` is less well conditioned; entries that would be subnormal are
flushed to zero, see :func:`_cast`), and since :math:`A` is symmetric the backward is the same operator. Both
axes are processed in the layout they come in (rows: ``f.view(-1, K) @ L``; columns:
``L @ f.view(B, nb, K, W)``), so there is no transposed copy and no Python loop over the samples, and no host
sync (the operators are built once per length on the host and cached per device). Lengths without a divisor
in ``[8, 64]`` (or above 8192) fall back to the cached sweep; lengths up to 32 use the dense inverse. Measured
on 2 Xeon cores, (8, 1, 480, 640) float32: row solve ~16 ms -> ~1.2 ms, column solve ~8.5 ms -> ~1 ms.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from .._cache import tensor_cache
from ..linalg.tridiagonal import Factorization, solve_tridiagonal, substitute

__all__ = [
    "wiener_diagonal",
    "solve_axis_tridiagonal",
    "BlockedOperator",
    "blocked_operator",
    "blocked_operators",
    "apply_blocked",
    "decompose_blocked",
]


def wiener_diagonal(n: int, lam: float | torch.Tensor) -> list[float] | torch.Tensor:
    """Main diagonal of :math:`\\lambda I + D^\\top D` (Neumann ends), as floats or broadcast against ``lam``."""
    if isinstance(lam, torch.Tensor):
        dtd = torch.full((n,), 2.0, dtype=lam.dtype, device=lam.device)
        dtd[0] = dtd[-1] = 1.0
        if n == 1:
            dtd[0] = 0.0
        return lam[..., None] + dtd
    if n == 1:
        return [lam]
    return [lam + 1.0] + [lam + 2.0] * (n - 2) + [lam + 1.0]


@tensor_cache(maxsize=64)
def _cached_factorization(n: int, lam: float, dtype: torch.dtype, device: torch.device) -> Factorization:
    diag = wiener_diagonal(n, lam)
    pivots = [diag[0]]
    for i in range(n - 1):
        pivots.append(diag[i + 1] - 1.0 / pivots[i])  # b_i - a_i c_{i-1} / m_{i-1} with a = c = -1
    inv = [1.0 / m for m in pivots]
    # With a_i = c_i = -1: q_i = -a_i / m_i = 1 / m_i and -c_i / m_i = 1 / m_i (see factorize()).
    q_list = [0.0] + inv[1:]
    negcp_list = inv[:-1] + [0.0]
    scale = torch.tensor([lam * v for v in inv], dtype=torch.float64).to(dtype=dtype, device=device)
    zeros = torch.zeros(n, dtype=dtype, device=device)
    return Factorization(scale, zeros, zeros, q_list, negcp_list)


class _ConstantSymmetricSolve(torch.autograd.Function):
    """``mu = lam * A^{-1} rhs`` for the cached constant matrix; symmetric, so backward is the same solve."""

    @staticmethod
    def forward(ctx, rhs, fact):  # type: ignore[override]
        ctx.fact = fact
        return substitute(fact, rhs)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        return _ConstantSymmetricSolve.apply(grad, ctx.fact), None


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

    Cost model per sample, fitted to CPU timings (Xeon, AVX-512, 1 thread): the local GEMM costs ``~2K``
    along rows (its output dimension is ``K``, small) and ``~K`` along columns (output dimension ``W``), the
    coupling GEMM ``~8n/K^2``; ``K`` a multiple of the SIMD width (16 float32, 8 float64) halves the cost
    (measured: rows of 640, K = 16: 2.0 ms vs K = 20: 4.1 ms for (8, 1, 480, 640) float32).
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


def _neumann_matrix(n: int, lam: float) -> torch.Tensor:
    r"""Dense :math:`\lambda I + D^\top D` (float64)."""
    a = torch.zeros(n, n, dtype=torch.float64)
    diag = wiener_diagonal(n, lam)
    a[range(n), range(n)] = torch.tensor(diag, dtype=torch.float64)
    if n > 1:
        a[range(n - 1), range(1, n)] = -1.0
        a[range(1, n), range(n - 1)] = -1.0
    return a


@tensor_cache(maxsize=64)
def blocked_operator(
    n: int, lam: float, dtype: torch.dtype, device: torch.device, dim: int = -1
) -> BlockedOperator | None:
    """The :class:`BlockedOperator` of length ``n`` along ``dim`` (computed once in float64, cached), or None.

    None means no block size fits (``n`` has no divisor in ``[8, 64]``, or ``n > 8192``): use the sweep.
    """
    if n <= _DENSE_MAX:
        inv = torch.linalg.inv(_neumann_matrix(n, lam)) * lam
        return BlockedOperator(n, n, _cast(inv, dtype, device), None, None)
    k = _choose_block(n, dim, dtype) if n <= _BLOCKED_MAX_N else None
    if k is None:
        return None
    nb = n // k
    t = torch.diag(torch.full((k,), lam + 2.0, dtype=torch.float64))
    t -= torch.diag(torch.ones(k - 1, dtype=torch.float64), 1) + torch.diag(
        torch.ones(k - 1, dtype=torch.float64), -1
    )
    t_inv = torch.linalg.inv(t)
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
    than one rounding error to any result, but a GEMM that meets subnormal operands runs ~40x slower on x86
    (measured: the float32 coupling product took 24 ms instead of 0.6 ms), so they are dropped.
    """
    a = a.clone()
    a[a.abs() < torch.finfo(dtype).tiny] = 0.0
    return a.to(dtype=dtype, device=device)


def apply_blocked(op: BlockedOperator, x: torch.Tensor, dim: int) -> torch.Tensor:
    """``lam A^{-1}`` applied along ``dim`` (-1 or -2) of ``x`` (``(..., H, W)``); returns a new contiguous tensor."""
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
    h, w = x.shape[-2:]
    xb = x.reshape(-1, k, w)
    y = torch.matmul(op.local, xb)
    if op.coupling is not None:
        r = xb.shape[0] // nb
        ends = y.view(r, nb, k, w)[:, :, :: k - 1, :].reshape(r, 2 * nb, w)
        g = torch.matmul(op.coupling, ends)  # (R, 2nb, W)
        y.baddbmm_(op.spikes.expand(r * nb, k, 2), g.view(r * nb, 2, w))
    return y.view(x.shape)


def _accumulate_columns(
    op: BlockedOperator, out: torch.Tensor, x: torch.Tensor, alpha: float = 1.0
) -> torch.Tensor:
    """``out += alpha lam A^{-1} x`` along dim -2, in place on the contiguous ``out`` (same shape as ``x``); no
    autograd.

    Speed: the column GEMM accumulates straight into ``out`` (``baddbmm_``), so ``M_x a + M_y b`` costs no extra
    buffer and no separate addition; the coupling needs the block ends of ``M_y``'s local part alone, which are
    the ends of ``out`` after the GEMM minus before it (a 2/K-sized copy).
    """
    k = op.block
    nb = op.n // k
    h, w = x.shape[-2:]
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


class _BlockedSymmetricSolve(torch.autograd.Function):
    """``mu = lam A^{-1} x`` along ``dim`` by the blocked operator; ``A`` is symmetric, so backward is the same."""

    @staticmethod
    def forward(ctx, x, op, dim):  # type: ignore[override]
        ctx.op, ctx.dim = op, dim
        return apply_blocked(op, x, dim)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        return _BlockedSymmetricSolve.apply(grad, ctx.op, ctx.dim), None, None


def _nu_map(g: torch.Tensor, op_x: BlockedOperator, op_y: BlockedOperator) -> torch.Tensor:
    """``2 g - M_x g - M_y g`` (``M`` = ``lam A^{-1}`` along rows / columns) into one new buffer; no autograd.

    The map ``f -> nu`` of eq. 7 and Sec. III-C; it is symmetric, so it is also its own adjoint. Three passes:
    the row solve, ``lerp_(t, g, 2) = 2 g - t`` in place, and the column solve accumulated with ``alpha = -1``
    (no ``mu_y`` buffer, no separate subtraction).
    """
    t = apply_blocked(op_x, g, -1).lerp_(g, 2.0)
    return _accumulate_columns(op_y, t, g, alpha=-1.0)


class _BlockedNu(torch.autograd.Function):
    """``nu`` alone of a log image ``f`` on the blocked path (:func:`_nu_map`), for callers that do not need
    ``mu_x`` and ``mu_y``; the backward is the same map (symmetric). Under ``create_graph=True`` it is built from
    differentiable pieces, so double backward works."""

    @staticmethod
    def forward(ctx, f, op_x, op_y):  # type: ignore[override]
        ctx.ops = (op_x, op_y)
        return _nu_map(f, op_x, op_y)

    @staticmethod
    def backward(ctx, g):  # type: ignore[override]
        op_x, op_y = ctx.ops
        if not torch.is_grad_enabled():
            return _nu_map(g, op_x, op_y), None, None
        return _BlockedNu.apply(g, op_x, op_y), None, None


class _BlockedWiener(torch.autograd.Function):
    """``(mu_x, mu_y, nu)`` of a log image ``f`` on the blocked path, in as few passes as possible.

    Forward: ``mu_x``, ``mu_y`` by :func:`apply_blocked` (each in the layout it comes in) and
    ``nu = lerp(mu_x + mu_y, f, 2) = 2f - mu_x - mu_y`` (two passes). The map ``f -> nu`` is linear and
    symmetric (``2I - M_x - M_y`` with ``M`` symmetric), so the backward is the same fused computation on the
    incoming gradient, ``2 g_nu - M_x (g_nu - g_mu_x) - M_y (g_nu - g_mu_y)``, instead of the five autograd
    nodes (two scalings, two solves, two accumulations) the unfused expression records; the first-order
    backward accumulates ``M_y`` into ``M_x``'s buffer in place (:func:`_accumulate_columns`), and under
    ``create_graph=True`` the same is built from differentiable operations, so double backward works.
    """

    @staticmethod
    def forward(ctx, f, op_x, op_y):  # type: ignore[override]
        ctx.ops = (op_x, op_y)
        ctx.set_materialize_grads(False)
        mu_x = apply_blocked(op_x, f, -1)
        mu_y = apply_blocked(op_y, f, -2)
        nu = torch.add(mu_x, mu_y).lerp_(f, 2.0)  # t + 2 (f - t) = 2f - t
        return mu_x, mu_y, nu

    @staticmethod
    def backward(ctx, g_mu_x, g_mu_y, g_nu):  # type: ignore[override]
        op_x, op_y = ctx.ops
        if g_nu is None:
            parts = [
                _BlockedSymmetricSolve.apply(g, op, d)
                for g, op, d in ((g_mu_x, op_x, -1), (g_mu_y, op_y, -2))
                if g is not None
            ]
            return (parts[0] if len(parts) == 1 else parts[0] + parts[1]) if parts else None, None, None
        if g_mu_x is None and g_mu_y is None and not torch.is_grad_enabled():
            return _nu_map(g_nu, op_x, op_y), None, None
        a_x = g_nu if g_mu_x is None else g_nu - g_mu_x
        a_y = g_nu if g_mu_y is None else g_nu - g_mu_y
        if not torch.is_grad_enabled():
            # the usual first-order backward: one buffer, M_y accumulated into M_x's result in place
            t = _accumulate_columns(op_y, apply_blocked(op_x, a_x, -1), a_y)
            return t.lerp_(g_nu, 2.0), None, None
        # create_graph=True (double backward): the same from differentiable pieces
        t = torch.add(_BlockedSymmetricSolve.apply(a_x, op_x, -1), _BlockedSymmetricSolve.apply(a_y, op_y, -2))
        return t.lerp_(g_nu, 2.0), None, None


class _BlockedLambdaSolve(torch.autograd.Function):
    r"""``mu = M(lam) x`` along ``dim`` with :math:`M = \lambda A^{-1}` by the blocked operator built for the value
    of a one-element tensor ``lam`` (learnable, shared by the batch); differentiable in ``x`` and ``lam``.

    With :math:`A = \lambda I + D^\top D`, :math:`\partial M / \partial \lambda = A^{-1} - \lambda A^{-2}
    = \lambda^{-1} M (I - M)`, and :math:`M` is symmetric, so the backward of a cotangent :math:`g` is
    :math:`\bar x = M g` (the same operator) and :math:`\bar\lambda = \lambda^{-1} \langle M g, x - \mu
    \rangle` (one product-sum more); under ``create_graph=True`` both are built from this Function again.
    The :math:`\lambda` gradient's terms are large and cancel, so :math:`\mu`'s rounding reaches it amplified
    by :math:`1/\lambda` (measured against LAPACK in float64: 1e-13 relative at :math:`\lambda = 0.5`,
    4.5e-8 at the default cut-off's :math:`\lambda = 5 \cdot 10^{-4}` at 640 px; the Thomas path 2e-11).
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


def _decompose_blocked_tensor(
    f: torch.Tensor, lam: torch.Tensor, nu_only: bool
) -> tuple[torch.Tensor | None, torch.Tensor | None, torch.Tensor] | None:
    """:func:`decompose_blocked` for a one-element tensor ``lam`` (a learnable cut-off or lambda), or None.

    The operators are built for ``float(lam)`` (a host read; this path serves the CPU, see
    :func:`~illuminv_torch.wiener.decompose._resolve_method`) and cached per value like a float ``lam``'s. Without
    a graph to record the result is the float path's; otherwise ``mu_x``, ``mu_y`` come from
    :class:`_BlockedLambdaSolve` (gradients to ``f`` and ``lam``) and ``nu = 2f - mu_x - mu_y``.
    """
    if lam.numel() != 1:
        return None
    value = float(lam.detach().reshape(()))
    if not (torch.is_grad_enabled() and (f.requires_grad or lam.requires_grad)):
        return decompose_blocked(f, value, nu_only)
    ops = blocked_operators(f.shape[-2], f.shape[-1], value, f.dtype, f.device)
    if ops is None:
        return None
    lam_t = lam.to(f.dtype).reshape(())
    f = f.contiguous()
    mu_x = _BlockedLambdaSolve.apply(f, lam_t, ops[0], -1)
    mu_y = _BlockedLambdaSolve.apply(f, lam_t, ops[1], -2)
    nu = torch.add(mu_x, mu_y).lerp_(f, 2.0)  # 2f - (mu_x + mu_y), see decompose_log
    return (None, None, nu) if nu_only else (mu_x, mu_y, nu)


def blocked_operators(
    h: int, w: int, lam: float, dtype: torch.dtype, device: torch.device
) -> tuple[BlockedOperator, BlockedOperator] | None:
    """``(op_x, op_y)``, the blocked operators along rows (length ``w``) and columns (``h``), or None if a length
    has none."""
    op_x = blocked_operator(w, float(lam), dtype, device, -1)
    op_y = blocked_operator(h, float(lam), dtype, device, -2)
    return None if op_x is None or op_y is None else (op_x, op_y)


def decompose_blocked(
    f: torch.Tensor, lam: float | torch.Tensor, nu_only: bool = False
) -> tuple[torch.Tensor | None, torch.Tensor | None, torch.Tensor] | None:
    """``(mu_x, mu_y, nu)`` of ``f`` ``(B, 1, H, W)`` on the blocked path, or None if a length has no blocked
    operator or ``lam`` is a per-image tensor (the caller then uses :func:`solve_axis_tridiagonal`). ``lam``: a
    float, or a one-element tensor that may require grad (see :func:`_decompose_blocked_tensor`). With
    ``nu_only`` the two illuminances are not materialised (``(None, None, nu)``, one full-size pass and buffer
    less)."""
    if isinstance(lam, torch.Tensor):
        return _decompose_blocked_tensor(f, lam, nu_only)
    ops = blocked_operators(f.shape[-2], f.shape[-1], lam, f.dtype, f.device)
    if ops is None:
        return None
    op_x, op_y = ops
    if nu_only:
        return None, None, _BlockedNu.apply(f, op_x, op_y)
    return _BlockedWiener.apply(f, op_x, op_y)


def solve_axis_tridiagonal(f: torch.Tensor, lam: float | torch.Tensor, dim: int) -> torch.Tensor:
    r"""Solve eq. 7 along ``dim`` (``-1``: rows, giving :math:`\mu_x`; ``-2``: columns, :math:`\mu_y`).

    Args:
        f: log image, shape :math:`(B, 1, H, W)`.
        lam: :math:`\lambda > 0`, a float or a tensor of shape :math:`(B,)` (per image).
        dim: ``-1`` or ``-2``.

    Returns:
        :math:`\mu`, shape :math:`(B, 1, H, W)` (contiguous on the blocked path, a strided view on the sweep
        path; values are exact up to rounding).
    """
    x = f if dim == -1 else f.transpose(-1, -2)
    n = x.shape[-1]
    if isinstance(lam, torch.Tensor):
        lam_b = lam.reshape(-1, 1, 1).to(x.dtype)  # (B, 1, 1) against (B, 1, rows)
        diag = wiener_diagonal(n, lam_b)  # (B, 1, 1, n)
        band = torch.full((n - 1,), -1.0, dtype=x.dtype, device=x.device)
        mu = solve_tridiagonal(band, diag, band, lam_b[..., None] * x)
    else:
        op = blocked_operator(f.shape[dim], float(lam), f.dtype, f.device, dim)
        if op is not None:
            return _BlockedSymmetricSolve.apply(f, op, dim)  # no transpose: each axis in its own layout
        mu = _ConstantSymmetricSolve.apply(x, _cached_factorization(n, float(lam), x.dtype, x.device))
    return mu if dim == -1 else mu.transpose(-1, -2)
