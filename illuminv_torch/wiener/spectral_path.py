r"""The Wiener filter of eq. 4 applied exactly in the cosine (DCT-II) basis along one image axis.

The Neumann second difference :math:`D^\top D` of eq. 7 is diagonalised by the DCT-II, with eigenvalues
:math:`\omega_k^2 = 4 \sin^2(\pi k / 2n)`, :math:`k = 0, \dots, n-1`. Solving eq. 7 is therefore multiplying
each cosine coefficient by :math:`\lambda / (\lambda + \omega_k^2)`, which is eq. 4 with :math:`\gamma = 2`; a
general :math:`\gamma` gives eq. 4's power-law filter :math:`\lambda / (\lambda + \omega_k^\gamma)`, whose
:math:`k = 0` gain is exactly 1 (so a constant added to :math:`f` passes unchanged into :math:`\mu`).

The DCT is computed as a real FFT of the half-sample symmetric extension ``[f, flip(f)]`` of length
:math:`2n`: the Neumann problem is the :math:`2n`-periodic problem on that extension, whose DFT eigenvalues at
bins :math:`0 \dots n` are the :math:`\omega_k^2` above. ``torch.fft`` gives gradients with respect to the
image, :math:`\lambda` and :math:`\gamma`.
"""

from __future__ import annotations

import math

import torch

__all__ = ["solve_axis_spectral", "wiener_gain"]


def wiener_gain(n: int, lam: torch.Tensor | float, gamma: torch.Tensor | float, like: torch.Tensor) -> torch.Tensor:
    r"""Gain :math:`\lambda / (\lambda + \omega_k^\gamma)` on the :math:`n + 1` real-FFT bins of length :math:`2n`.

    Args:
        n: signal length.
        lam: :math:`\lambda`, a float or a tensor of shape :math:`(B,)`.
        gamma: :math:`\gamma`, a float or a tensor of shape :math:`(B,)`.
        like: a tensor whose dtype and device the gain takes.

    Returns:
        The gain, shape :math:`(n + 1,)` for floats or :math:`(B, 1, 1, n + 1)` for per-image tensors.
    """
    k = torch.arange(1, n + 1, dtype=like.dtype, device=like.device)
    log_omega = torch.log(2.0 * torch.sin(k * (math.pi / (2 * n))))  # omega_k > 0 for k >= 1
    if isinstance(lam, torch.Tensor):
        lam = lam.to(like.dtype).reshape(-1, 1, 1, 1)
    if isinstance(gamma, torch.Tensor):
        gamma = gamma.to(like.dtype).reshape(-1, 1, 1, 1)
    power = torch.exp(gamma * log_omega)  # omega^gamma, written so that d/dgamma stays finite
    gain = lam / (lam + power)
    one = torch.ones_like(gain[..., :1])  # k = 0: omega = 0, gain 1 (unit DC gain)
    return torch.cat([one, gain], dim=-1)


def solve_axis_spectral(
    f: torch.Tensor, lam: torch.Tensor | float, gamma: torch.Tensor | float, dim: int
) -> torch.Tensor:
    r"""Apply eq. 4 along ``dim`` (``-1``: rows, :math:`\mu_x`; ``-2``: columns, :math:`\mu_y`).

    Args:
        f: log image, shape :math:`(B, 1, H, W)`.
        lam: :math:`\lambda > 0`, a float or a :math:`(B,)` tensor.
        gamma: :math:`\gamma > 0`, a float or a :math:`(B,)` tensor.
        dim: ``-1`` or ``-2``.

    Returns:
        :math:`\mu`, shape :math:`(B, 1, H, W)`.
    """
    if f.numel() == 0:  # an empty batch: MKL's FFT refuses empty input, and mu is empty too
        return f.clone()
    x = f if dim == -1 else f.transpose(-1, -2)
    n = x.shape[-1]
    spectrum = torch.fft.rfft(torch.cat([x, x.flip(-1)], dim=-1), dim=-1)
    mu = torch.fft.irfft(spectrum * wiener_gain(n, lam, gamma, x), n=2 * n, dim=-1)[..., :n]
    return mu if dim == -1 else mu.transpose(-1, -2)
