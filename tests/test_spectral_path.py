"""The spectral (DCT-domain) path of eq. 4, ``illuminv_torch/wiener/spectral_path.py``: the cosine transform by one
length-n real FFT of Makhoul's reordering, with a written-out backward. References: SciPy's orthonormal DCT-II
(``scipy.fft.dct``), the banded solve of eq. 7 (``scipy.linalg.solve_banded``) at gamma = 2, and finite
differences (gradcheck) for the image, lambda and gamma."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import scipy.linalg
import torch

from illuminv_torch.wiener.spectral_path import solve_axis_spectral, spectral_reflectance

LENGTHS = [1, 2, 3, 8, 9, 33, 64]


def _scipy_dct_mu(f: np.ndarray, lam: float, gamma: float, axis: int) -> np.ndarray:
    """Eq. 4 along ``axis`` of a 2-D array: gain lam / (lam + (2 sin(pi k / 2n))^gamma) on SciPy's DCT-II."""
    n = f.shape[axis]
    omega = 2.0 * np.sin(np.pi * np.arange(n) / (2 * n))
    gain = lam / (lam + omega**gamma)
    shape = [1, 1]
    shape[axis] = n
    coeff = scipy.fft.dct(f, type=2, norm="ortho", axis=axis)
    return scipy.fft.idct(coeff * gain.reshape(shape), type=2, norm="ortho", axis=axis)


def _banded_mu(f: np.ndarray, lam: float) -> np.ndarray:
    """Eq. 7 along the rows of a 2-D array: (lam I + D^T D) mu = lam f by LAPACK's banded solver."""
    n = f.shape[1]
    diag = np.full(n, lam + 2.0)
    diag[0] -= 1.0
    diag[-1] -= 1.0
    if n == 1:
        diag[:] = lam
    bands = np.stack([np.r_[0.0, -np.ones(n - 1)], diag, np.r_[-np.ones(n - 1), 0.0]])
    return scipy.linalg.solve_banded((1, 1), bands, lam * f.T).T


def _max_rel(a: torch.Tensor, b: np.ndarray, scale: float = 0.0) -> float:
    """Max abs difference over max |b| (or ``scale`` where larger: nu of a 1 x 1 image is 0)."""
    return float(np.abs(a.detach().numpy() - b).max() / max(np.abs(b).max(), scale, 1e-30))


@pytest.mark.parametrize("n", LENGTHS)
@pytest.mark.parametrize("gamma", [0.7, 1.5, 2.0, 3.2])
def test_solve_against_scipy_dct_both_axes(n, gamma):
    g = torch.Generator().manual_seed(n)
    f = torch.randn(2, 1, n, n + 3, generator=g, dtype=torch.float64)  # an odd and an even length per n
    for dim, axis in ((-1, 1), (-2, 0)):
        mu = solve_axis_spectral(f, 0.3, gamma, dim)
        assert mu.is_contiguous()
        for b in range(2):
            assert _max_rel(mu[b, 0], _scipy_dct_mu(f[b, 0].numpy(), 0.3, gamma, axis)) <= 1e-10


@pytest.mark.parametrize("n", LENGTHS)
def test_gamma_two_is_eq7_banded_solve(n):
    f = torch.randn(1, 1, 4, n, generator=torch.Generator().manual_seed(7), dtype=torch.float64)
    mu = solve_axis_spectral(f, 0.05, 2.0, -1)
    assert _max_rel(mu[0, 0], _banded_mu(f[0, 0].numpy(), 0.05)) <= 1e-10


def test_per_image_lambda_and_gamma():
    f = torch.randn(3, 1, 10, 13, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    lam = torch.tensor([0.02, 0.5, 3.0], dtype=torch.float64)
    gamma = torch.tensor([1.2, 2.0, 2.9], dtype=torch.float64)
    for dim, axis in ((-1, 1), (-2, 0)):
        mu = solve_axis_spectral(f, lam, gamma, dim)
        for b in range(3):
            ref = _scipy_dct_mu(f[b, 0].numpy(), float(lam[b]), float(gamma[b]), axis)
            assert _max_rel(mu[b, 0], ref) <= 1e-10


@pytest.mark.parametrize("hw", [(1, 1), (2, 5), (9, 8), (16, 33)])
def test_reflectance_against_scipy(hw):
    f = torch.randn(2, 1, *hw, generator=torch.Generator().manual_seed(hw[1]), dtype=torch.float64)
    lam = torch.tensor([0.1, 0.9], dtype=torch.float64)
    nu = spectral_reflectance(f, lam, 1.6)
    for b in range(2):
        x = f[b, 0].numpy()
        ref = 2 * x - _scipy_dct_mu(x, float(lam[b]), 1.6, 1) - _scipy_dct_mu(x, float(lam[b]), 1.6, 0)
        assert _max_rel(nu[b, 0], ref, float(np.abs(x).max())) <= 1e-10


def test_reflectance_of_an_empty_batch():
    assert spectral_reflectance(torch.zeros(0, 1, 4, 6), 0.5, 1.5).shape == (0, 1, 4, 6)


@pytest.mark.parametrize("dim", [-1, -2])
@pytest.mark.parametrize("hw", [(3, 4), (2, 5)])
def test_solve_gradcheck_image_lambda_gamma(dim, hw):
    g = torch.Generator().manual_seed(0)
    f = torch.randn(2, 1, *hw, generator=g, dtype=torch.float64, requires_grad=True)
    lam = torch.tensor([0.3, 1.1], dtype=torch.float64, requires_grad=True)  # per image
    gamma = torch.tensor(1.7, dtype=torch.float64, requires_grad=True)  # shared, as the layer's learnable gamma
    fn = lambda x, lm, gm: solve_axis_spectral(x, lm, gm, dim)
    assert torch.autograd.gradcheck(fn, (f, lam, gamma))
    assert torch.autograd.gradgradcheck(fn, (f, lam, gamma), fast_mode=True)
    shared_lam = torch.tensor(0.4, dtype=torch.float64, requires_grad=True)
    per_image_gamma = torch.tensor([1.3, 2.6], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(fn, (f, shared_lam, per_image_gamma))


@pytest.mark.parametrize("hw", [(3, 4), (2, 5), (1, 3)])
def test_reflectance_gradcheck_image_lambda_gamma(hw):
    g = torch.Generator().manual_seed(1)
    f = torch.randn(2, 1, *hw, generator=g, dtype=torch.float64, requires_grad=True)
    lam = torch.tensor(0.6, dtype=torch.float64, requires_grad=True)
    gamma = torch.tensor([1.4, 2.2], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(spectral_reflectance, (f, lam, gamma))
    assert torch.autograd.gradgradcheck(spectral_reflectance, (f, lam, gamma), fast_mode=True)


def test_lambda_gradient_matches_closed_form_at_gamma_two():
    # (lam I + D^T D) mu = lam f  =>  d mu / d lam = A^{-1} (f - mu), A from eq. 7, by LAPACK
    f = torch.randn(1, 1, 1, 11, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    lam = torch.tensor(0.35, dtype=torch.float64, requires_grad=True)
    mu = solve_axis_spectral(f, lam, 2.0, -1)
    (grad,) = torch.autograd.grad(mu.sum(), lam)
    x = f[0, 0, 0].numpy()
    mu_ref = _banded_mu(x[None], 0.35)[0]
    dmu = _banded_mu((x - mu_ref)[None] / 0.35, 0.35)[0]  # A^{-1} r = (lam A^{-1}) (r / lam)
    assert abs(float(grad) - dmu.sum()) <= 1e-10 * max(1.0, abs(dmu.sum()))
