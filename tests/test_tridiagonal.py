"""solve_tridiagonal against SciPy's banded LAPACK solver, gradcheck, and error cases."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import torch

from illuminv_torch import solve_tridiagonal


def _random_system(batch, n, dtype, dominant=True, generator=None):
    g = generator or torch.Generator().manual_seed(1)
    lower = torch.randn(*batch, n - 1, dtype=dtype, generator=g)
    upper = torch.randn(*batch, n - 1, dtype=dtype, generator=g)
    diag = torch.randn(*batch, n, dtype=dtype, generator=g)
    if dominant:
        diag = diag.sign() * (diag.abs() + 3.0)
    return lower, diag, upper


def _scipy_solve(lower, diag, upper, rhs):
    """Reference: LAPACK gbsv through scipy.linalg.solve_banded, one system at a time."""
    lower, diag, upper, rhs = (t.detach().double().numpy() for t in (lower, diag, upper, rhs))
    n = diag.shape[-1]
    out = np.empty_like(rhs)
    for idx in np.ndindex(*rhs.shape[:-1]):
        ab = np.zeros((3, n))
        ab[0, 1:] = upper[idx]
        ab[1] = diag[idx]
        ab[2, :-1] = lower[idx]
        out[idx] = scipy.linalg.solve_banded((1, 1), ab, rhs[idx])
    return out


class TestSolveTridiagonal:
    @pytest.mark.parametrize("n", [1, 2, 3, 8, 33])
    @pytest.mark.parametrize("dtype,rtol", [(torch.float32, 1e-5), (torch.float64, 1e-10)])
    def test_against_scipy(self, n, dtype, rtol):
        lower, diag, upper = _random_system((4, 3), n, dtype)
        rhs = torch.randn(4, 3, n, dtype=dtype)
        x = solve_tridiagonal(lower, diag, upper, rhs)
        ref = _scipy_solve(lower, diag, upper, rhs)
        err = np.abs(x.double().numpy() - ref).max() / np.abs(ref).max()
        assert x.shape == (4, 3, n) and x.dtype == dtype
        assert err <= rtol

    def test_broadcast_shared_matrix_many_rhs(self):
        lower, diag, upper = _random_system((), 17, torch.float64)
        rhs = torch.randn(5, 6, 17, dtype=torch.float64)
        x = solve_tridiagonal(lower, diag, upper, rhs)
        ref = _scipy_solve(lower.expand(5, 6, 16), diag.expand(5, 6, 17), upper.expand(5, 6, 16), rhs)
        np.testing.assert_allclose(x.numpy(), ref, rtol=1e-10, atol=1e-12)

    def test_broadcast_per_batch_matrix(self):
        lower, diag, upper = _random_system((3, 1), 9, torch.float64)
        rhs = torch.randn(3, 4, 9, dtype=torch.float64)
        x = solve_tridiagonal(lower, diag, upper, rhs)
        ref = _scipy_solve(lower.expand(3, 4, 8), diag.expand(3, 4, 9), upper.expand(3, 4, 8), rhs)
        np.testing.assert_allclose(x.numpy(), ref, rtol=1e-10, atol=1e-12)

    def test_residual_non_dominant(self):
        # Not diagonally dominant but well conditioned: the residual A x - b must still vanish.
        lower, diag, upper = _random_system((64,), 12, torch.float64, dominant=False)
        diag = diag + 2.5 * diag.sign()
        rhs = torch.randn(64, 12, dtype=torch.float64)
        x = solve_tridiagonal(lower, diag, upper, rhs)
        ax = diag * x
        ax[..., 1:] += lower * x[..., :-1]
        ax[..., :-1] += upper * x[..., 1:]
        assert torch.allclose(ax, rhs, atol=1e-8)

    def test_batch_consistency(self):
        lower, diag, upper = _random_system((5,), 10, torch.float64)
        rhs = torch.randn(5, 10, dtype=torch.float64)
        x = solve_tridiagonal(lower, diag, upper, rhs)
        for i in range(5):
            xi = solve_tridiagonal(lower[i], diag[i], upper[i], rhs[i])
            assert torch.equal(x[i], xi)

    def test_non_contiguous_inputs(self):
        lower, diag, upper = _random_system((6,), 11, torch.float64)
        rhs = torch.randn(11, 6, dtype=torch.float64).t()  # non-contiguous view
        x = solve_tridiagonal(lower, diag, upper, rhs)
        ref = _scipy_solve(lower, diag, upper, rhs.contiguous())
        np.testing.assert_allclose(x.numpy(), ref, rtol=1e-10, atol=1e-12)

    @pytest.mark.parametrize("n", [1, 2, 5])
    def test_gradcheck_all_inputs(self, n):
        lower, diag, upper = _random_system((2,), n, torch.float64)
        rhs = torch.randn(2, n, dtype=torch.float64)
        inputs = tuple(t.clone().requires_grad_() for t in (lower, diag, upper, rhs))
        assert torch.autograd.gradcheck(solve_tridiagonal, inputs)

    def test_gradcheck_broadcast(self):
        lower, diag, upper = _random_system((), 6, torch.float64)
        rhs = torch.randn(3, 6, dtype=torch.float64)
        inputs = tuple(t.clone().requires_grad_() for t in (lower, diag, upper, rhs))
        assert torch.autograd.gradcheck(solve_tridiagonal, inputs)

    def test_gradgradcheck(self):
        lower, diag, upper = _random_system((2,), 4, torch.float64)
        rhs = torch.randn(2, 4, dtype=torch.float64)
        inputs = tuple(t.clone().requires_grad_() for t in (lower, diag, upper, rhs))
        assert torch.autograd.gradgradcheck(solve_tridiagonal, inputs)

    def test_backward_is_adjoint_solve(self):
        # d(sum(w * x))/d(rhs) = A^{-T} w, checked against a dense inverse.
        lower, diag, upper = _random_system((), 7, torch.float64)
        rhs = torch.randn(7, dtype=torch.float64, requires_grad=True)
        w = torch.randn(7, dtype=torch.float64)
        (solve_tridiagonal(lower, diag, upper, rhs) * w).sum().backward()
        dense = torch.diag(diag) + torch.diag(lower, -1) + torch.diag(upper, 1)
        assert torch.allclose(rhs.grad, torch.linalg.solve(dense.T, w), atol=1e-12)

    def test_error_messages(self) -> None:
        # the full text of every message (moved from test_error_messages.py)
        d, b, r = torch.full((4,), 3.0), torch.ones(3), torch.ones(4)
        with pytest.raises(ValueError, match="solve_tridiagonal: lower must have at least one dimension"):
            solve_tridiagonal(torch.tensor(1.0), d, b, r)
        with pytest.raises(
            TypeError,
            match="solve_tridiagonal: all inputs must share one dtype, got lower=torch.float32, diag=torch.float64, "
            "upper=torch.float32, rhs=torch.float32",
        ):
            solve_tridiagonal(b, d.double(), b, r)
        # the "meta" device stands in for a second device on a machine with only a CPU
        with pytest.raises(
            TypeError, match="solve_tridiagonal: all inputs must be on one device, got lower=cpu, diag=meta, upper=cpu"
        ):
            solve_tridiagonal(b, d.to("meta"), b, r)
        with pytest.raises(ValueError, match=r"solve_tridiagonal: diag is empty \(n = 0\)"):
            solve_tridiagonal(torch.ones(0), torch.ones(0), torch.ones(0), torch.ones(0))
        with pytest.raises(
            ValueError,
            match=r"solve_tridiagonal: upper must have n - 1 = 3 entries in its last dimension \(diag has n = 4\), "
            r"got shape \(4,\)",
        ):
            solve_tridiagonal(b, d, torch.ones(4), r)
        with pytest.raises(
            ValueError, match=r"solve_tridiagonal: rhs must have n = 4 entries in its last dimension, got shape \(5,\)"
        ):
            solve_tridiagonal(b, d, b, torch.ones(5))
        with pytest.raises(
            ValueError,
            match=r"solve_tridiagonal: batch dimensions do not broadcast: lower=\(3,\), diag=\(2, 4\), upper=\(3,\), "
            r"rhs=\(3, 4\)",
        ):
            solve_tridiagonal(b, d.expand(2, 4), b, torch.ones(3, 4))
        with pytest.raises(
            ValueError,
            match=r"solve_tridiagonal: the matrix is singular \(a zero or non-finite pivot in elimination\)",
        ):
            solve_tridiagonal(torch.ones(1), torch.zeros(2), torch.ones(1), torch.ones(2))

    def test_errors(self):
        d = torch.full((4,), 3.0)
        b = torch.ones(3)
        r = torch.ones(4)
        with pytest.raises(TypeError, match="lower must be a torch.Tensor"):
            solve_tridiagonal([1.0, 1.0, 1.0], d, b, r)
        with pytest.raises(TypeError, match="diag must be float32 or float64"):
            solve_tridiagonal(b, d.int(), b, r)
        with pytest.raises(TypeError, match="share one dtype"):
            solve_tridiagonal(b, d.double(), b, r)
        with pytest.raises(ValueError, match=r"upper must have n - 1 = 3 entries"):
            solve_tridiagonal(b, d, torch.ones(4), r)
        with pytest.raises(ValueError, match=r"rhs must have n = 4 entries"):
            solve_tridiagonal(b, d, b, torch.ones(5))
        with pytest.raises(ValueError, match="batch dimensions do not broadcast"):
            solve_tridiagonal(b, d.expand(2, 4), b, torch.ones(3, 4))
        with pytest.raises(ValueError, match="rhs contains non-finite"):
            solve_tridiagonal(b, d, b, torch.tensor([1.0, float("nan"), 0.0, 1.0]))
        with pytest.raises(ValueError, match="diag is empty"):
            solve_tridiagonal(torch.ones(0), torch.ones(0), torch.ones(0), torch.ones(0))
        with pytest.raises(ValueError, match="singular"):
            solve_tridiagonal(torch.ones(1), torch.zeros(2), torch.ones(1), torch.ones(2))
        with pytest.raises(ValueError, match="singular"):
            # [[1, 1], [1, 1]]: the second pivot is zero.
            solve_tridiagonal(torch.ones(1), torch.ones(2), torch.ones(1), torch.ones(2))
