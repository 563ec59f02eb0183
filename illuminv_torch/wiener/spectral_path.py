r"""The Wiener filter of eq. 4 applied exactly in the cosine (DCT-II) basis along one image axis.

The DCT-II diagonalises the Neumann second difference :math:`D^\top D` of eq. 7 (eigenvalues
:math:`\omega_k^2 = 4 \sin^2(\pi k / 2n)`), so eq. 7 scales each cosine coefficient by
:math:`g_k = \lambda / (\lambda + \omega_k^2)`; a general :math:`\gamma` gives eq. 4's
:math:`\lambda / (\lambda + \omega_k^\gamma)`, with :math:`g_0 = 1`.

The DCT is one real FFT of length :math:`n` (Makhoul, 1980): for :math:`v = (f_0, f_2, f_4, \dots, f_3, f_1)`
(even samples ascending, odd ones descending), :math:`Z_k = e^{-i\pi k/2n}\,\mathrm{rfft}(v)_k` holds
:math:`\mathrm{Re}\,Z_k = X_k` and :math:`\mathrm{Im}\,Z_k = -X_{n-k}`; the filter scales them by
:math:`(g_k, g_{n-k})` and :math:`\mu` is the inverse real FFT of :math:`e^{i\pi k/2n} Z'_k`, reordered back.

The map :math:`f \mapsto \mu` is symmetric, so the image gradient is the same filter; the gradient of :math:`g_k`
is :math:`\sum_\text{rows} X_k(f)\,X_k(\bar\mu) / \lVert c_k \rVert^2` (:math:`\lVert c_0 \rVert^2 = n`, else
:math:`n/2`).
"""

from __future__ import annotations

import math

import torch

from .._cache import tensor_cache

__all__ = ["dct_gain", "filter_coefficients", "solve_axis_spectral", "spectral_reflectance"]


def dct_gain(n: int, lam: torch.Tensor | float, gamma: torch.Tensor | float, like: torch.Tensor) -> torch.Tensor:
    r"""Gain :math:`g_k = \lambda / (\lambda + \omega_k^\gamma)`, :math:`k < n`, in ``like``'s dtype and device:
    :math:`(n,)`, or :math:`(B, n)` for a per-image ``lam`` or ``gamma``."""
    k = torch.arange(1, n, dtype=like.dtype, device=like.device)
    log_omega = torch.log(2.0 * torch.sin(k * (math.pi / (2 * n))))  # omega_k > 0 for k >= 1
    power = torch.exp(_per_image(gamma, like) * log_omega)  # omega^gamma, written so that d/dgamma stays finite
    lam = _per_image(lam, like)
    gain = lam / (lam + power)
    one = gain.new_ones(*gain.shape[:-1], 1)  # k = 0: omega = 0, gain 1 (unit DC gain)
    return torch.cat([one, gain], dim=-1)


def _per_image(value: torch.Tensor | float, like: torch.Tensor) -> torch.Tensor | float:
    """A float as is; a one-element tensor as a 0-d tensor; a per-image tensor as a ``(B, 1)`` column."""
    if not isinstance(value, torch.Tensor):
        return value
    value = value.to(like.dtype)
    return value.reshape(()) if value.numel() == 1 else value.reshape(-1, 1)


def filter_coefficients(gain: torch.Tensor) -> torch.Tensor:
    r"""The gain pairs :math:`(g_k, g_{n-k})`, :math:`k \le n/2` (:math:`g_n = 0`): :math:`(..., n)` to
    :math:`(..., n/2 + 1, 2)`."""
    m = gain.shape[-1] // 2 + 1
    mirrored = torch.cat([gain.new_zeros(*gain.shape[:-1], 1), gain[..., 1:].flip(-1)], dim=-1)  # g_{n-k}
    return torch.stack([gain[..., :m], mirrored[..., :m]], dim=-1)


def _twiddle(n: int, like: torch.Tensor, sign: float, dim: int) -> torch.Tensor:
    """``exp(sign i pi k / 2n)``, ``(m,)`` for rows, ``(m, 1)`` for columns (built from real values: ONNX lacks
    ``unsqueeze`` and ``conj`` of complex tensors)."""
    angle = torch.arange(n // 2 + 1, dtype=like.dtype, device=like.device) * (sign * math.pi / (2 * n))
    angle = angle if dim == -1 else angle.unsqueeze(-1)
    return torch.polar(torch.ones_like(angle), angle)


def _order(n: int, device: torch.device) -> torch.Tensor:
    """Makhoul's order: the even indices ascending, then the odd ones descending."""
    return torch.cat([torch.arange(0, n, 2, device=device), torch.arange(1, n, 2, device=device).flip(0)])


def _permute(x: torch.Tensor, index: torch.Tensor, dim: int) -> torch.Tensor:
    """``x`` with its samples along ``dim`` taken in the order ``index`` (a new contiguous tensor)."""
    if dim == -1:
        return x.reshape(-1, x.shape[-1]).index_select(1, index).view(x.shape)
    return x.reshape(-1, *x.shape[-2:]).index_select(1, index).view(x.shape)


def _cosine_spectrum(x: torch.Tensor, dim: int) -> torch.Tensor:
    """``Z = exp(-i pi k / 2n) rfft(v)`` along ``dim`` (``v``: ``x`` in Makhoul's order); differentiable."""
    return _ordered_spectrum(_permute(x, _order(x.shape[dim], x.device), dim), dim)


def _ordered_spectrum(v: torch.Tensor, dim: int) -> torch.Tensor:
    """:func:`_cosine_spectrum` of a signal already in Makhoul's order along ``dim``."""
    n = v.shape[dim]
    return torch.fft.rfft(v, dim=dim).mul_(_twiddle(n, v, -1.0, dim))


def _coefficient_shape(coef: torch.Tensor, dim: int) -> torch.Tensor:
    """The gain pairs shaped to scale ``view_as_real`` of a rows or columns spectrum."""
    m = coef.shape[-2]
    shape = (m, 2) if dim == -1 else (m, 1, 2)
    if coef.dim() == 2:  # shared by the batch
        return coef.reshape(shape)
    return coef.reshape(-1, 1, 1, *shape) if dim == -1 else coef.reshape(-1, 1, *shape)


def _invert(z: torch.Tensor, coef: torch.Tensor, n: int, dim: int) -> torch.Tensor:
    """``mu`` from the cosine spectrum ``z`` (overwritten)."""
    return _permute(_invert_ordered(z, coef, n, dim), torch.argsort(_order(n, z.device)), dim)


def _invert_ordered(z: torch.Tensor, coef: torch.Tensor, n: int, dim: int) -> torch.Tensor:
    """:func:`_invert` without the final reordering: ``mu`` in Makhoul's order along ``dim``."""
    torch.view_as_real(z).mul_(_coefficient_shape(coef, dim))
    z.mul_(_twiddle(n, coef, 1.0, dim))
    return torch.fft.irfft(z, n=n, dim=dim)


def _coefficient_gradient(z: torch.Tensor, z_grad: torch.Tensor, n: int, shared: bool, dim: int) -> torch.Tensor:
    """Gradient of the gain pairs, ``(m, 2)`` or ``(B, m, 2)``: ``X_k(f) X_k(grad) / |c_k|^2`` summed over rows."""
    product = torch.view_as_real(z) * torch.view_as_real(z_grad)
    rows = (1, 2) if dim == -1 else (1, 3)
    grad = product.sum((0, *rows) if shared else rows)
    norm = torch.full((z.shape[dim], 1), 2.0 / n, dtype=grad.dtype, device=grad.device)
    # |c_0|^2 = n, |c_k|^2 = n / 2; for an even n the bin k = n/2 holds X_{n/2} twice, (X, -X), and its two gains
    # are the one g_{n/2}, so each entry of that pair gets half of it
    norm[0] = 1.0 / n
    if n % 2 == 0:
        norm[-1] = 1.0 / n
    return grad * norm


class _SpectralSolve(torch.autograd.Function):
    """``mu`` of ``x`` along ``dim`` for the gain pairs ``coef``; differentiable in ``x`` and ``coef``."""

    @staticmethod
    def forward(ctx, x, coef, dim):  # type: ignore[override]
        ctx.dim = dim
        ctx.save_for_backward(x, coef)
        return _invert(_cosine_spectrum(x, dim), coef, x.shape[dim], dim)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        x, coef = ctx.saved_tensors
        dim = ctx.dim
        n = x.shape[dim]
        shared = coef.dim() == 2
        if torch.is_grad_enabled():  # create_graph=True: differentiable pieces
            grad_x = _SpectralSolve.apply(grad, coef, dim) if ctx.needs_input_grad[0] else None
            grad_coef = None
            if ctx.needs_input_grad[1]:
                z, z_grad = _cosine_spectrum(x, dim), _cosine_spectrum(grad, dim)
                grad_coef = _coefficient_gradient(z, z_grad, n, shared, dim)
            return grad_x, grad_coef, None
        z_grad = _cosine_spectrum(grad, dim)
        grad_coef = None
        if ctx.needs_input_grad[1]:
            grad_coef = _coefficient_gradient(_cosine_spectrum(x, dim), z_grad, n, shared, dim)
        grad_x = _invert(z_grad, coef, n, dim) if ctx.needs_input_grad[0] else None
        return grad_x, grad_coef, None


@tensor_cache(maxsize=32)
def _plane_order(h: int, w: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """Flat indices of Makhoul's order along both axes of an ``h x w`` plane, and their inverse."""
    order = (_order(h, device)[:, None] * w + _order(w, device)[None, :]).reshape(-1)
    return order, torch.argsort(order)


def _plane_gather(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``x`` ``(B, 1, h, w)`` with each plane's samples taken in the flat order ``index``."""
    h, w = x.shape[-2:]
    return x.reshape(-1, h * w).index_select(1, index).view(x.shape)


def _ordered_reflectance(v: torch.Tensor, coef_x: torch.Tensor, coef_y: torch.Tensor) -> torch.Tensor:
    """``2 v - M_x v - M_y v`` of a doubly ordered plane ``v`` (:func:`_plane_order`), in that order."""
    h, w = v.shape[-2:]
    # one axis after the other: 2 v - M_x v, then - M_y v
    nu = _invert_ordered(_ordered_spectrum(v, -1), coef_x, w, -1).lerp_(v, 2.0)
    return nu.sub_(_invert_ordered(_ordered_spectrum(v, -2), coef_y, h, -2))


class _SpectralReflectance(torch.autograd.Function):
    """``nu = 2 f - M_x f - M_y f`` for the gain pairs ``coef_x`` (rows), ``coef_y`` (columns); symmetric backward."""

    @staticmethod
    def forward(ctx, f, coef_x, coef_y):  # type: ignore[override]
        ctx.save_for_backward(f, coef_x, coef_y)
        order, inverse = _plane_order(*f.shape[-2:], f.device)
        return _plane_gather(_ordered_reflectance(_plane_gather(f, order), coef_x, coef_y), inverse)

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        f, coef_x, coef_y = ctx.saved_tensors
        h, w = f.shape[-2:]
        if torch.is_grad_enabled():  # create_graph=True: differentiable pieces
            grad_f = _SpectralReflectance.apply(grad, coef_x, coef_y) if ctx.needs_input_grad[0] else None
            grads = [
                -_coefficient_gradient(
                    _cosine_spectrum(f, dim), _cosine_spectrum(grad, dim), n, coef.dim() == 2, dim
                )
                if ctx.needs_input_grad[i]
                else None
                for i, (coef, n, dim) in enumerate(((coef_x, w, -1), (coef_y, h, -2)), start=1)
            ]
            return grad_f, *grads
        # in the doubly ordered plane (the gain gradients sum over rows, whose order they do not see)
        order, inverse = _plane_order(h, w, f.device)
        v_grad = _plane_gather(grad, order)
        v = _plane_gather(f, order) if ctx.needs_input_grad[1] or ctx.needs_input_grad[2] else None  # gains only
        grads: list[torch.Tensor | None] = [None, None]
        grad_v = None
        for i, (coef, n, dim) in enumerate(((coef_x, w, -1), (coef_y, h, -2))):
            z = _ordered_spectrum(v_grad, dim)
            if v is not None and ctx.needs_input_grad[i + 1]:
                grads[i] = -_coefficient_gradient(_ordered_spectrum(v, dim), z, n, coef.dim() == 2, dim)
            if ctx.needs_input_grad[0]:  # the same map as the forward: 2 g - M_x g - M_y g
                mu = _invert_ordered(z, coef, n, dim)
                grad_v = mu.lerp_(v_grad, 2.0) if grad_v is None else grad_v.sub_(mu)
        grad_f = None if grad_v is None else _plane_gather(grad_v, inverse)
        return grad_f, *grads


def spectral_reflectance(f: torch.Tensor, lam: torch.Tensor | float, gamma: torch.Tensor | float) -> torch.Tensor:
    r""":math:`\nu = (f - \mu_x) + (f - \mu_y)` of eq. 4 of ``f`` ``(B, 1, H, W)``, :math:`\mu` not materialised;
    ``lam``, ``gamma`` floats or :math:`()`, :math:`(1,)`, :math:`(B,)` tensors."""
    if f.numel() == 0:  # an empty batch: MKL's FFT refuses empty input, and nu is empty too
        return f.clone()
    h, w = f.shape[-2:]
    coef_x = filter_coefficients(dct_gain(w, lam, gamma, f))
    coef_y = filter_coefficients(dct_gain(h, lam, gamma, f))
    return _SpectralReflectance.apply(f.contiguous(), coef_x, coef_y)


def solve_axis_spectral(
    f: torch.Tensor, lam: torch.Tensor | float, gamma: torch.Tensor | float, dim: int
) -> torch.Tensor:
    r""":math:`\mu` of eq. 4 along ``dim`` (``-1``: rows, :math:`\mu_x`; ``-2``: columns, :math:`\mu_y`), contiguous;
    ``f``, ``lam``, ``gamma`` as in :func:`spectral_reflectance`."""
    if f.numel() == 0:  # an empty batch: MKL's FFT refuses empty input, and mu is empty too
        return f.clone()
    coef = filter_coefficients(dct_gain(f.shape[dim], lam, gamma, f))
    return _SpectralSolve.apply(f, coef, dim)
