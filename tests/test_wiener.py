"""wiener_decompose / WienerReflectance against SciPy oracles, closed forms and real images."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.fft
import scipy.linalg
import torch

from illuminv_torch import WienerReflectance, log_image, wiener_decompose

SOLVERS = ["tridiagonal", "spectral"]


def _neumann_banded(n: int, lam: float) -> np.ndarray:
    """(lam I + D^T D) in LAPACK banded storage, D the (n-1) x n forward difference of eq. 7."""
    ab = np.zeros((3, n))
    ab[0, 1:] = -1.0
    ab[2, :-1] = -1.0
    ab[1, :] = lam + 2.0
    ab[1, 0] = ab[1, -1] = lam + 1.0
    if n == 1:
        ab[1, 0] = lam
    return ab


def _scipy_mu(f: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """mu_x (each row) and mu_y (each column) of one (H, W) log image, by LAPACK banded solves."""
    h, w = f.shape
    mu_x = scipy.linalg.solve_banded((1, 1), _neumann_banded(w, lam), lam * f.T).T
    mu_y = scipy.linalg.solve_banded((1, 1), _neumann_banded(h, lam), lam * f)
    return mu_x, mu_y


def _scipy_mu_symmetric(f: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """The same with the symmetric positive-definite solver (Cholesky, solveh_banded)."""
    h, w = f.shape
    mu_x = scipy.linalg.solveh_banded(_neumann_banded(w, lam)[:2], lam * f.T).T
    mu_y = scipy.linalg.solveh_banded(_neumann_banded(h, lam)[:2], lam * f)
    return mu_x, mu_y


def _dct_mu(f: np.ndarray, lam: float, gamma: float, axis: int) -> np.ndarray:
    """Eq. 4 with SciPy's orthonormal DCT-II: gain lam / (lam + (4 sin^2(pi k / 2n))^(gamma / 2))."""
    n = f.shape[axis]
    omega2 = 4.0 * np.sin(np.pi * np.arange(n) / (2 * n)) ** 2
    gain = lam / (lam + omega2 ** (gamma / 2))
    shape = [1, 1]
    shape[axis] = n
    coeff = scipy.fft.dct(f, type=2, norm="ortho", axis=axis)
    return scipy.fft.idct(coeff * gain.reshape(shape), type=2, norm="ortho", axis=axis)


def _rel_err(a: torch.Tensor, b: np.ndarray) -> float:
    return float(np.abs(a.detach().double().numpy() - b).max() / max(np.abs(b).max(), 1e-30))


def _load_rgb(path: Path, size: tuple[int, int] | None = None) -> torch.Tensor:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None, path
    if size is not None:
        bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return torch.from_numpy(rgb).permute(2, 0, 1).double().div(255.0)[None]


class TestWienerDecompose:
    def test_smoke_fields(self):
        out = wiener_decompose(torch.rand(2, 3, 12, 17))
        assert out._fields == ("f", "mu_x", "mu_y", "nu")
        for t in out:
            assert t.shape == (2, 1, 12, 17) and t.dtype == torch.float32
        assert torch.allclose(out.nu, (out.f - out.mu_x) + (out.f - out.mu_y), atol=1e-6)

    @pytest.mark.parametrize("solver", SOLVERS)
    @pytest.mark.parametrize("dtype,rtol", [(torch.float32, 1e-5), (torch.float64, 1e-10)])
    @pytest.mark.parametrize("hw", [(1, 1), (1, 7), (2, 3), (3, 2), (16, 33), (31, 24)])
    def test_against_scipy_random(self, solver, dtype, rtol, hw):
        img = torch.rand(2, 3, *hw, dtype=dtype)
        out = wiener_decompose(img, solver=solver)
        for b in range(2):
            f = out.f[b, 0].double().numpy()
            mu_x, mu_y = _scipy_mu(f, 0.5)
            assert _rel_err(out.mu_x[b, 0], mu_x) <= rtol
            assert _rel_err(out.mu_y[b, 0], mu_y) <= rtol
            assert _rel_err(out.nu[b, 0], 2 * f - mu_x - mu_y) <= rtol * 10

    def test_against_cholesky_solver(self):
        img = torch.rand(1, 1, 20, 29, dtype=torch.float64)
        out = wiener_decompose(img, lam=0.2)
        mu_x, mu_y = _scipy_mu_symmetric(out.f[0, 0].numpy(), 0.2)
        assert _rel_err(out.mu_x[0, 0], mu_x) <= 1e-10
        assert _rel_err(out.mu_y[0, 0], mu_y) <= 1e-10

    @pytest.mark.data
    @pytest.mark.parametrize("solver", SOLVERS)
    @pytest.mark.parametrize("dtype,rtol", [(torch.float32, 1e-5), (torch.float64, 1e-10)])
    def test_against_scipy_real_images(self, shared_data, solver, dtype, rtol):
        root = shared_data / "gardens_point" / "PR_bench" / "GardensPointWalking"
        paths = [root / "day_right" / "Image050.jpg", root / "night_right" / "Image050.jpg"]
        for path in paths:
            img = _load_rgb(path).to(dtype)
            out = wiener_decompose(img, solver=solver)
            f = out.f[0, 0].double().numpy()
            mu_x, mu_y = _scipy_mu(f, 0.5)
            assert _rel_err(out.mu_x[0, 0], mu_x) <= rtol
            assert _rel_err(out.mu_y[0, 0], mu_y) <= rtol

    @pytest.mark.parametrize("gamma", [1.0, 1.5, 2.0, 3.0])
    def test_spectral_against_scipy_dct(self, gamma):
        img = torch.rand(1, 1, 18, 25, dtype=torch.float64)
        out = wiener_decompose(img, lam=0.7, gamma=gamma, solver="spectral")
        f = out.f[0, 0].numpy()
        assert _rel_err(out.mu_x[0, 0], _dct_mu(f, 0.7, gamma, axis=1)) <= 1e-10
        assert _rel_err(out.mu_y[0, 0], _dct_mu(f, 0.7, gamma, axis=0)) <= 1e-10

    def test_paths_agree(self):
        img = torch.rand(3, 3, 40, 57, dtype=torch.float64)
        a = wiener_decompose(img, solver="tridiagonal")
        b = wiener_decompose(img, solver="spectral")
        for x, y in zip(a, b):
            assert torch.allclose(x, y, rtol=0, atol=1e-12)

    @pytest.mark.parametrize("solver", SOLVERS)
    def test_tensor_lambda_per_image(self, solver):
        img = torch.rand(2, 3, 9, 14, dtype=torch.float64)
        lam = torch.tensor([0.25, 2.0], dtype=torch.float64)
        out = wiener_decompose(img, lam=lam, solver=solver)
        for b in range(2):
            ref = wiener_decompose(img[b : b + 1], lam=float(lam[b]), solver="tridiagonal")
            assert torch.allclose(out.nu[b], ref.nu[0], atol=1e-12)

    @pytest.mark.parametrize("solver", SOLVERS)
    def test_batch_consistency(self, solver):
        img = torch.rand(4, 3, 15, 22)
        out = wiener_decompose(img, solver=solver)
        for b in range(4):
            assert torch.allclose(out.nu[b : b + 1], wiener_decompose(img[b : b + 1], solver=solver).nu, atol=1e-6)

    def test_non_contiguous_and_channels_last(self):
        img = torch.rand(2, 3, 21, 30, dtype=torch.float64)
        ref = wiener_decompose(img).nu
        assert torch.allclose(
            wiener_decompose(img.contiguous(memory_format=torch.channels_last)).nu, ref, atol=1e-12
        )
        flipped = torch.rand(2, 3, 30, 21, dtype=torch.float64).transpose(-1, -2)  # strided view
        f_ref = wiener_decompose(flipped.contiguous()).nu
        assert torch.allclose(wiener_decompose(flipped).nu, f_ref, atol=1e-12)

    @pytest.mark.parametrize("solver", SOLVERS)
    @pytest.mark.parametrize("k", [0.25, 0.5, 3.0])
    def test_global_scale_invariance(self, solver, k):
        # The filter's unit DC gain makes mu(f + c) = mu(f) + c, so nu(k I) = nu(I) exactly when eps << k I.
        img = 0.05 + 0.25 * torch.rand(2, 3, 24, 31, dtype=torch.float64)
        a = wiener_decompose(img, eps=1e-12, solver=solver).nu
        b = wiener_decompose(k * img, eps=1e-12, solver=solver).nu
        assert torch.allclose(a, b, atol=1e-9)

    def test_constant_image_has_zero_reflectance(self):
        out = wiener_decompose(torch.full((1, 3, 8, 11), 0.4, dtype=torch.float64))
        assert torch.allclose(out.nu, torch.zeros_like(out.nu), atol=1e-12)
        assert torch.allclose(out.mu_x, out.f, atol=1e-12)

    def test_grey_equals_rgb_with_equal_channels(self):
        grey = torch.rand(2, 1, 10, 13, dtype=torch.float64)
        a = wiener_decompose(grey).nu
        b = wiener_decompose(grey.expand(2, 3, 10, 13)).nu
        assert torch.allclose(a, b, atol=1e-12)

    def test_linearize_uses_srgb_curve(self):
        img = torch.rand(1, 3, 6, 7, dtype=torch.float64)
        lin = torch.where(img > 0.04045, ((img + 0.055) / 1.055) ** 2.4, img / 12.92)
        grey = 0.299 * lin[:, 0:1] + 0.587 * lin[:, 1:2] + 0.114 * lin[:, 2:3]
        out = wiener_decompose(img, linearize=True, eps=0.01)
        assert torch.allclose(out.f, torch.log(grey + 0.01), atol=1e-12)

    @pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
    def test_half_precision_returns_input_dtype(self, dtype):
        img = torch.rand(1, 3, 16, 16)
        out = wiener_decompose(img.to(dtype))
        ref = wiener_decompose(img.to(dtype).float())
        assert out.nu.dtype == dtype
        assert torch.allclose(out.nu.float(), ref.nu, atol=0.05)

    def test_black_and_white_are_finite(self):
        for value in (0.0, 1.0):
            out = wiener_decompose(torch.full((1, 3, 5, 5), value))
            assert all(torch.isfinite(t).all() for t in out)

    @pytest.mark.parametrize("solver", SOLVERS)
    def test_gradcheck_image_and_lambda(self, solver):
        img = (0.1 + 0.8 * torch.rand(2, 3, 5, 6, dtype=torch.float64)).requires_grad_()
        lam = torch.tensor([0.5, 1.3], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda i, lm: wiener_decompose(i, lam=lm, solver=solver).nu, (img, lam))

    def test_gradcheck_float_lambda_cached_path(self):
        img = (0.1 + 0.8 * torch.rand(1, 3, 6, 4, dtype=torch.float64)).requires_grad_()
        assert torch.autograd.gradcheck(lambda i: wiener_decompose(i, solver="tridiagonal").nu, (img,))
        assert torch.autograd.gradgradcheck(lambda i: wiener_decompose(i, solver="tridiagonal").nu, (img,))

    def test_gradcheck_gamma(self):
        img = 0.1 + 0.8 * torch.rand(2, 1, 5, 7, dtype=torch.float64)
        gamma = torch.tensor([1.7, 2.4], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda g: wiener_decompose(img, gamma=g).nu, (gamma,))

    def test_lambda_gradient_matches_closed_form(self):
        # d mu / d lam = A^{-1} (f - mu) from differentiating (lam I + D^T D) mu = lam f.
        img = torch.rand(1, 1, 1, 9, dtype=torch.float64)
        lam = torch.tensor([0.6], dtype=torch.float64, requires_grad=True)
        out = wiener_decompose(img, lam=lam, solver="tridiagonal")
        out.mu_x.sum().backward()
        f = out.f[0, 0, 0].detach().numpy()
        mu = out.mu_x[0, 0, 0].detach().numpy()
        dmu = scipy.linalg.solve_banded((1, 1), _neumann_banded(9, 0.6), f - mu)
        assert abs(float(lam.grad) - dmu.sum()) < 1e-10

    def test_errors(self):
        img = torch.rand(1, 3, 4, 4)
        with pytest.raises(TypeError, match="image must be a torch.Tensor"):
            wiener_decompose(np.zeros((1, 3, 4, 4)))
        with pytest.raises(ValueError, match=r"image must have shape \(B, C, H, W\)"):
            wiener_decompose(torch.rand(3, 4, 4))
        with pytest.raises(ValueError, match="image must have 1 or 3 channels, got 2"):
            wiener_decompose(torch.rand(1, 2, 4, 4))
        with pytest.raises(ValueError, match="at least 1x1 pixels"):
            wiener_decompose(torch.rand(1, 3, 0, 4))
        with pytest.raises(TypeError, match=r"convert 8-bit images with image.float\(\) / 255"):
            wiener_decompose((img * 255).to(torch.uint8))
        with pytest.raises(ValueError, match=r"values outside \[0, 1\]"):
            wiener_decompose(img + 1.0)
        with pytest.raises(ValueError, match="non-finite"):
            wiener_decompose(torch.full((1, 3, 4, 4), float("nan")))
        with pytest.raises(ValueError, match="lam must be finite and > 0"):
            wiener_decompose(img, lam=0.0)
        with pytest.raises(ValueError, match="lam must be finite and > 0"):
            wiener_decompose(img, lam=torch.tensor([-1.0]))
        with pytest.raises(ValueError, match=r"lam must be a float, a 0-d tensor or a \(1,\) tensor"):
            wiener_decompose(img, lam=torch.ones(3))
        with pytest.raises(ValueError, match="gamma must be finite and > 0"):
            wiener_decompose(img, gamma=float("inf"))
        with pytest.raises(ValueError, match="eps must be finite and > 0"):
            wiener_decompose(img, eps=0.0)
        with pytest.raises(ValueError, match="solver must be 'auto', 'tridiagonal' or 'spectral'"):
            wiener_decompose(img, solver="dense")
        with pytest.raises(ValueError, match="use solver='spectral' for gamma != 2"):
            wiener_decompose(img, gamma=1.5, solver="tridiagonal")
        # the full texts (moved from test_error_messages.py)
        x = torch.rand(2, 3, 6, 6)
        with pytest.raises(
            ValueError,
            match="solver='tridiagonal' solves eq. 7, which is gamma = 2; use solver='spectral' for gamma != 2",
        ):
            wiener_decompose(x, gamma=1.5, solver="tridiagonal")
        with pytest.raises(TypeError, match="lam must be a floating-point tensor, got torch.int64"):
            wiener_decompose(x, lam=torch.tensor(1))
        with pytest.raises(ValueError, match=r"lam must be a float, a 0-d tensor or a \(2,\) tensor, got \(3,\)"):
            wiener_decompose(x, lam=torch.ones(3))

    def test_smoke_device_dtype(self, device, dtype):
        img = torch.rand(2, 3, 12, 40, dtype=dtype, device=device)
        out = wiener_decompose(img)
        for t in out:
            assert t.shape == (2, 1, 12, 40) and t.dtype == dtype and t.device.type == device.type
        # nu = (f - mu_x) + (f - mu_y) (Sec. III-C), whichever solver "auto" picks on this device
        torch.testing.assert_close(out.nu, (out.f - out.mu_x) + (out.f - out.mu_y))

    @pytest.mark.parametrize("shape", [(0, 3, 5, 6), (1, 1, 1, 1), (3, 1, 9, 2), (2, 3, 33, 64)])
    def test_cardinality(self, shape):
        out = wiener_decompose(torch.rand(*shape))
        assert all(t.shape == (shape[0], 1, *shape[2:]) for t in out)


class TestWienerReflectance:
    def test_module_equals_functional(self):
        img = torch.rand(2, 3, 10, 12)
        module = WienerReflectance(lam=0.8, gamma=1.5)
        torch.testing.assert_close(module(img), wiener_decompose(img, lam=0.8, gamma=1.5).nu)
        assert isinstance(WienerReflectance(return_all=True)(img), tuple)
        assert "lam=0.8" in repr(module)

    def test_auto_method_is_tridiagonal_on_cpu(self):
        img = torch.rand(1, 3, 9, 9, dtype=torch.float64)
        a = WienerReflectance()(img)
        assert torch.equal(a, WienerReflectance(solver="tridiagonal")(img))

    @pytest.mark.parametrize("solver", SOLVERS)
    @pytest.mark.parametrize("dtype,rtol", [(torch.float32, 1e-5), (torch.float64, 1e-10)])
    @pytest.mark.parametrize("hw", [(1, 1), (2, 3), (31, 24), (96, 128), (480, 640)])
    def test_nu_against_scipy(self, solver, dtype, rtol, hw):
        # nu alone (the blocked nu-only map on the CPU) against nu from LAPACK banded solves
        img = torch.rand(2, 3, *hw, dtype=dtype)
        nu = WienerReflectance(solver=solver)(img)
        assert nu.shape == (2, 1, *hw) and nu.dtype == dtype
        f = log_image(img.double())
        for b in range(2):
            mu_x, mu_y = _scipy_mu(f[b, 0].numpy(), 0.5)
            assert _rel_err(nu[b, 0], 2 * f[b, 0].numpy() - mu_x - mu_y) <= rtol

    @pytest.mark.data
    def test_nu_against_scipy_real_image(self, shared_data):
        root = shared_data / "gardens_point" / "PR_bench" / "GardensPointWalking"
        img = _load_rgb(root / "day_right" / "Image050.jpg")
        f = log_image(img.double())[0, 0].numpy()
        mu_x, mu_y = _scipy_mu(f, 0.5)
        assert _rel_err(WienerReflectance()(img)[0, 0], 2 * f - mu_x - mu_y) <= 1e-5

    def test_per_image_lambda_gradcheck_and_batch_consistency(self):
        img = torch.rand(3, 3, 7, 9, dtype=torch.float64, requires_grad=True)
        lam = torch.tensor([0.3, 0.5, 2.0], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda i, l: WienerReflectance(lam=l)(i), (img, lam))
        assert torch.autograd.gradcheck(lambda i: WienerReflectance()(i), (img,))
        full = WienerReflectance()(img.detach())
        for b in range(3):
            torch.testing.assert_close(full[b : b + 1], WienerReflectance()(img.detach()[b : b + 1]))

    @pytest.mark.parametrize("hw", [(7, 9), (64, 96)])
    def test_rgb_backward_equals_the_reference_solve(self, hw):
        # the image gradient through the fast paths (dense / blocked operator) equals autograd through the
        # reference solve of eq. 7 (solve_tridiagonal), and double backward works
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_reference

        img = torch.rand(2, 3, *hw, dtype=torch.float64) * 0.9 + 0.05
        cot = torch.randn(2, 1, *hw, dtype=torch.float64)
        a = img.clone().requires_grad_()
        (ga,) = torch.autograd.grad(WienerReflectance()(a), a, cot)
        b = img.clone().requires_grad_()
        f = log_image(b)
        reference = (f - solve_axis_reference(f, 0.5, -1)) + (f - solve_axis_reference(f, 0.5, -2))
        (gb,) = torch.autograd.grad(reference, b, cot)
        torch.testing.assert_close(ga, gb, rtol=1e-10, atol=1e-12)
        torch.testing.assert_close(WienerReflectance()(a).detach(), reference.detach(), rtol=1e-10, atol=1e-12)
        c = (img[:, :, :7, :9]).clone().requires_grad_()
        assert torch.autograd.gradgradcheck(lambda i: WienerReflectance()(i), (c,))
        d = (torch.rand(1, 3, 40, 48, dtype=torch.float64) * 0.9 + 0.05).requires_grad_()  # blocked both ways
        assert torch.autograd.gradgradcheck(lambda i: WienerReflectance()(i), (d,), fast_mode=True)

    def test_half_precision_and_errors(self):
        img = torch.rand(1, 3, 12, 16)
        out = WienerReflectance()(img.half())
        assert out.dtype == torch.float16
        torch.testing.assert_close(out.float(), WienerReflectance()(img.half().float()), atol=1e-3, rtol=0)
        with pytest.raises(ValueError, match="lam must be finite and > 0"):
            WienerReflectance(lam=0.0)(img)
        with pytest.raises(ValueError, match="image has values outside"):
            WienerReflectance()(img + 1.0)


class TestLogImage:
    def test_matches_closed_form(self):
        img = torch.rand(2, 3, 5, 6, dtype=torch.float64)
        grey = 0.299 * img[:, 0:1] + 0.587 * img[:, 1:2] + 0.114 * img[:, 2:3]
        assert torch.allclose(log_image(img), torch.log(grey + 1 / 255), atol=1e-12)

    def test_errors(self):
        with pytest.raises(TypeError, match="image must be a torch.Tensor, got list"):
            log_image([0.5])
        with pytest.raises(ValueError, match="image must have 1 or 3 channels, got 4"):
            log_image(torch.rand(1, 4, 3, 3))
        with pytest.raises(TypeError, match="image must be a floating-point tensor"):
            log_image(torch.zeros(1, 3, 3, 3, dtype=torch.uint8))
        with pytest.raises(ValueError, match="image contains non-finite values"):
            log_image(torch.full((1, 3, 3, 3), float("nan")))
        with pytest.raises(ValueError, match="eps must be finite and > 0"):
            log_image(torch.rand(1, 3, 3, 3), eps=-1.0)


@pytest.mark.parametrize("hw", [(480, 640), (1080, 1920), (479, 641)])
def test_blocked_path_at_camera_sizes_against_scipy(hw):
    # The cached banded path cuts each axis into blocks; check it where the blocks are many.
    img = torch.rand(1, 1, *hw, dtype=torch.float64)
    out = wiener_decompose(img, solver="tridiagonal")
    mu_x, mu_y = _scipy_mu(out.f[0, 0].numpy(), 0.5)
    assert _rel_err(out.mu_x[0, 0], mu_x) <= 1e-10
    assert _rel_err(out.mu_y[0, 0], mu_y) <= 1e-10
    out32 = wiener_decompose(img.float(), solver="tridiagonal")
    assert _rel_err(out32.mu_x[0, 0], mu_x) <= 1e-5
    assert _rel_err(out32.mu_y[0, 0], mu_y) <= 1e-5


@pytest.mark.parametrize("hw", [(480, 640), (64, 96), (33, 40)])
def test_decompose_log_against_scipy(hw):
    # The layer's nu (decompose_log, and reflectance_log: the blocked nu-only fast path that materialises no
    # mu) of its log image against nu from LAPACK banded solves.
    from illuminv_torch.wiener.decompose import decompose_log, reflectance_log

    img = torch.rand(2, 1, *hw, dtype=torch.float64) * 0.9 + 0.05
    f = torch.log(img + 1 / 255)
    _, _, nu = decompose_log(f, 0.5, 2.0, "tridiagonal")
    nu_fast = reflectance_log(f, 0.5, 2.0, "tridiagonal")
    for b in range(2):
        sx, sy = _scipy_mu(f[b, 0].numpy(), 0.5)
        expected = 2 * f[b, 0].numpy() - sx - sy
        assert _rel_err(nu[b, 0], expected) <= 1e-10
        assert _rel_err(nu_fast[b, 0], expected) <= 1e-10
        _, _, nu32 = decompose_log(f.float(), 0.5, 2.0, "tridiagonal")
        assert _rel_err(nu32[b, 0], expected) <= 1e-5


def test_reflectance_log_gradcheck_and_gradgradcheck():
    from illuminv_torch.wiener.decompose import reflectance_log

    f = torch.randn(1, 1, 40, 48, dtype=torch.float64, requires_grad=True)  # blocked along both axes

    def nu(x):
        return reflectance_log(x, 0.5, 2.0, "tridiagonal")

    assert torch.autograd.gradcheck(nu, (f,), fast_mode=True)
    assert torch.autograd.gradgradcheck(nu, (f,), fast_mode=True)


class TestCutoff:
    @pytest.mark.parametrize("cycles,width", [(2.3, 320), (6.0, 160), (20.0, 640)])
    def test_filter_halves_a_sinusoid_at_the_cutoff(self, cycles, width):
        # independent of the closed form: run the row solve of eq. 7 on a cosine of `cycles` per image width and
        # read its gain in the middle of the row (away from the borders)
        from illuminv_torch.wiener.cutoff import lambda_for_cutoff
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_tridiagonal

        n = 4 * width
        x = torch.arange(n, dtype=torch.float64)
        f = torch.cos(2 * np.pi * cycles * x / width).view(1, 1, 1, n)
        mu = solve_axis_tridiagonal(f, lambda_for_cutoff(cycles, width), dim=-1)
        mid = slice(n // 4, 3 * n // 4)
        gain = float((mu[..., mid] * f[..., mid]).sum() / (f[..., mid] ** 2).sum())
        assert gain == pytest.approx(0.5, abs=0.02)

    def test_inverse_of_wiener_cutoff_and_tensor_form(self):
        from illuminv_torch.wiener.cutoff import lambda_for_cutoff, wiener_cutoff

        for lam in (1e-4, 0.002, 0.5):
            assert lambda_for_cutoff(wiener_cutoff(lam) * 500, 500) == pytest.approx(lam, rel=1e-9)
        c = torch.tensor(3.0, dtype=torch.float64, requires_grad=True)
        lam = lambda_for_cutoff(c, 200)
        assert float(lam.detach()) == pytest.approx(lambda_for_cutoff(3.0, 200))
        lam.backward()
        assert float(c.grad) > 0
        assert lambda_for_cutoff(1000.0, 100) == pytest.approx(4.0)  # beyond Nyquist: clamped at 0.5 cycles/px

    def test_errors(self):
        from illuminv_torch.wiener.cutoff import lambda_for_cutoff

        with pytest.raises(ValueError, match="width must be positive, got 0"):
            lambda_for_cutoff(2.0, 0)
        with pytest.raises(ValueError, match="cutoff and gamma must be positive, got -1.0, 2.0"):
            lambda_for_cutoff(-1.0, 10)


class TestBlockedTensorLambda:
    """A one-element tensor lambda (the layer's learnable cut-off) takes the blocked exact solve, not Thomas."""

    # 64 columns and 48 rows have block sizes (blocked, not dense); lambda = 5e-4 is the default cut-off's
    # lambda at 640 px, where the coupling matrix is least well conditioned
    @pytest.mark.parametrize("lam_value", [5e-4, 0.5])
    def test_matches_scipy_and_closed_form_gradient(self, lam_value):
        from illuminv_torch.wiener._blocked import _BlockedLambdaSolve, blocked_operator

        assert blocked_operator(64, lam_value, torch.float64, torch.device("cpu"), -1).block < 64
        g = torch.Generator().manual_seed(3)
        img = (0.05 + 0.9 * torch.rand(2, 3, 48, 64, generator=g, dtype=torch.float64)).requires_grad_()
        lam = torch.tensor(lam_value, dtype=torch.float64, requires_grad=True)
        calls = []
        original = _BlockedLambdaSolve.forward
        try:
            _BlockedLambdaSolve.forward = staticmethod(lambda *a: calls.append(1) or original(*a))
            out = wiener_decompose(img, lam=lam, solver="tridiagonal")
        finally:
            _BlockedLambdaSolve.forward = staticmethod(original)
        assert len(calls) == 2  # rows and columns both went through the blocked tensor-lambda solve
        f = out.f.detach().numpy()
        # a random cotangent: with a constant one the gradient is ~0 (unit DC gain) and all cancellation
        cx, cy = torch.rand(2, *out.mu_x.shape, generator=g, dtype=torch.float64)
        grads = torch.autograd.grad((out.mu_x * cx).sum() + (out.mu_y * cy).sum(), lam)[0]
        cx, cy = cx.numpy(), cy.numpy()
        expected = 0.0
        for b in range(2):
            mu_x, mu_y = _scipy_mu(f[b, 0], lam_value)
            assert _rel_err(out.mu_x[b, 0], mu_x) <= 1e-10
            assert _rel_err(out.mu_y[b, 0], mu_y) <= 1e-10
            assert _rel_err(out.nu[b, 0], 2 * f[b, 0] - mu_x - mu_y) <= 1e-10
            # d mu / d lam = A^{-1} (f - mu) (differentiating (lam I + D^T D) mu = lam f), by LAPACK
            h, w = f.shape[-2:]
            dmu_x = scipy.linalg.solve_banded((1, 1), _neumann_banded(w, lam_value), (f[b, 0] - mu_x).T).T
            dmu_y = scipy.linalg.solve_banded((1, 1), _neumann_banded(h, lam_value), f[b, 0] - mu_y)
            expected += (cx[b, 0] * dmu_x).sum() + (cy[b, 0] * dmu_y).sum()
        # the lambda gradient is lambda^-1 <M g, f - mu>: mu's rounding (~1e-13 relative) is amplified by
        # 1 / lambda through the large, cancelling terms of the product-sum (measured 4.5e-8 at lambda = 5e-4,
        # 1e-13 at 0.5); gradcheck's tolerances are 1e-3 relative
        assert abs(float(grads) - expected) <= (1e-6 if lam_value < 0.01 else 1e-10) * abs(expected)

    def test_gradcheck_and_gradgradcheck(self):
        g = torch.Generator().manual_seed(4)
        img = (0.1 + 0.8 * torch.rand(1, 1, 16, 40, generator=g, dtype=torch.float64)).requires_grad_()
        lam = torch.tensor([0.3], dtype=torch.float64, requires_grad=True)

        def nu(i, lm):
            return wiener_decompose(i, lam=lm, solver="tridiagonal").nu

        assert torch.autograd.gradcheck(nu, (img, lam), fast_mode=True)
        assert torch.autograd.gradgradcheck(nu, (img, lam), fast_mode=True)

    def test_layer_learnable_cutoff_equals_float_cutoff(self):
        from illuminv_torch import IlluminationInvariant, WienerSettings

        x = 0.05 + 0.9 * torch.rand(2, 3, 48, 64, generator=torch.Generator().manual_seed(5))
        learn = IlluminationInvariant(learnable=["cutoff"], output="nu")
        fixed = IlluminationInvariant(WienerSettings(cutoff=float(learn.value("cutoff").detach())), output="nu")
        torch.testing.assert_close(learn(x), fixed(x), rtol=1e-5, atol=1e-5)
        learn(x).square().mean().backward()
        assert learn.reflectance.raw_cutoff.grad is not None and torch.isfinite(learn.reflectance.raw_cutoff.grad).all()
        assert float(learn.reflectance.raw_cutoff.grad.abs()) > 0


class TestWienerSettings:
    def test_defaults(self):
        from illuminv_torch.layer import DEFAULT_CUTOFF as LAYER_CUTOFF
        from illuminv_torch.wiener import DEFAULT_CUTOFF, WienerSettings

        s = WienerSettings()
        assert (s.lam, s.cutoff, s.gamma, s.eps, s.linearize, s.solver) == (None, 2.3, 2.0, 1 / 255, False, "auto")
        assert DEFAULT_CUTOFF == LAYER_CUTOFF == 2.3
        assert WienerSettings(lam=0.5, cutoff=-1.0).lam == 0.5  # lam in pixels overrides the cut-off

    def test_frozen(self):
        import dataclasses

        from illuminv_torch.wiener import WienerSettings

        with pytest.raises(dataclasses.FrozenInstanceError):
            WienerSettings().lam = 0.5  # type: ignore[misc]

    @pytest.mark.parametrize(
        "kwargs,error,message",
        [
            ({"lam": -1.0}, ValueError, r"^lam must be finite and > 0, got -1.0$"),
            ({"lam": float("inf")}, ValueError, r"^lam must be finite and > 0, got inf$"),
            ({"cutoff": 0}, ValueError, r"^cutoff must be finite and > 0, got 0$"),
            ({"gamma": float("nan")}, ValueError, r"^gamma must be finite and > 0, got nan$"),
            ({"eps": -0.1}, ValueError, r"^eps must be finite and > 0, got -0.1$"),
            ({"eps": "1/255"}, ValueError, r"^eps must be finite and > 0, got '1/255'$"),
            ({"linearize": "yes"}, TypeError, r"^linearize must be True or False, got 'yes'$"),
            ({"solver": "dense"}, ValueError, r"^solver must be 'auto', 'tridiagonal' or 'spectral', got 'dense'$"),
            ({"solver": "tridiagonal", "gamma": 1.5}, ValueError, r"^solver='tridiagonal' solves eq. 7"),
        ],
    )
    def test_each_bad_field(self, kwargs, error, message):
        from illuminv_torch.wiener import WienerSettings

        with pytest.raises(error, match=message):
            WienerSettings(**kwargs)

    def test_flat_keys(self):
        from illuminv_torch.config import nest_settings
        from illuminv_torch.wiener import WienerSettings

        out = nest_settings({"lam": 0.5, "solver": "spectral", "output": "nu"})
        assert out == {"output": "nu", "wiener": WienerSettings(lam=0.5, solver="spectral")}
        assert nest_settings({"output": "nu"}) == {"output": "nu"}

    def test_the_layer_takes_it(self):
        from illuminv_torch import IlluminationInvariant, WienerSettings

        layer = IlluminationInvariant(WienerSettings(lam=0.5, gamma=1.5))
        assert layer.value("lam") == 0.5 and layer.value("gamma") == 1.5
        img = torch.rand(2, 3, 16, 20, dtype=torch.float64)
        nu = IlluminationInvariant(WienerSettings(lam=0.5, solver="spectral"), output="nu")(img)
        torch.testing.assert_close(nu, WienerReflectance(lam=0.5, solver="tridiagonal")(img))
        with pytest.raises(TypeError, match="^wiener must be a WienerSettings, got dict$"):
            IlluminationInvariant(wiener={"lam": 0.5})  # type: ignore[arg-type]


class TestFastPaths:
    """Each fast path of eq. 7 equals its reference (solve_tridiagonal) and LAPACK's banded solver, in float64."""

    @staticmethod
    def _scipy(f: torch.Tensor, lam: float, dim: int) -> np.ndarray:
        x = f[0, 0].numpy()
        return _scipy_mu(x, lam)[0 if dim == -1 else 1]

    @pytest.mark.parametrize("n", [1, 2, 5, 31, 40, 64, 96])
    @pytest.mark.parametrize("dim", [-1, -2])
    def test_reference_against_scipy(self, n, dim):
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_reference

        shape = (1, 1, 3, n) if dim == -1 else (1, 1, n, 3)
        f = torch.randn(*shape, dtype=torch.float64)
        assert _rel_err(solve_axis_reference(f, 0.3, dim)[0, 0], self._scipy(f, 0.3, dim)) <= 1e-10

    @pytest.mark.parametrize("n", [7, 32, 48, 640])
    @pytest.mark.parametrize("dim", [-1, -2])
    @pytest.mark.parametrize("lam", [5e-4, 0.5])
    def test_blocked_against_scipy_and_reference(self, n, dim, lam):
        from illuminv_torch.wiener._blocked import solve_blocked
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_reference

        shape = (1, 1, 5, n) if dim == -1 else (1, 1, n, 5)
        f = torch.randn(*shape, dtype=torch.float64, requires_grad=True)
        mu = solve_blocked(f, lam, dim)
        assert mu is not None
        assert _rel_err(mu[0, 0], self._scipy(f.detach(), lam, dim)) <= 1e-10
        cot = torch.randn(shape, dtype=torch.float64)
        (g_fast,) = torch.autograd.grad(mu, f, cot)
        (g_ref,) = torch.autograd.grad(solve_axis_reference(f, lam, dim), f, cot)
        torch.testing.assert_close(g_fast, g_ref, rtol=1e-9, atol=1e-12)

    def test_blocked_has_no_form_for_prime_lengths_and_per_image_lambda(self):
        from illuminv_torch.wiener._blocked import solve_blocked

        f = torch.randn(2, 1, 4, 641, dtype=torch.float64)
        assert solve_blocked(f, 0.5, -1) is None  # 641 is prime: no block size in [8, 64]
        assert solve_blocked(f[..., :64], torch.tensor([0.5, 0.3], dtype=torch.float64), -1) is None

    @pytest.mark.parametrize("n,dim", [(641, -1), (479, -2), (37, -1)])
    def test_lengths_without_a_blocked_form_against_scipy(self, n, dim):
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_tridiagonal

        shape = (1, 1, 3, n) if dim == -1 else (1, 1, n, 3)
        f = torch.randn(*shape, dtype=torch.float64)
        mu = solve_axis_tridiagonal(f, 0.002, dim)
        assert _rel_err(mu[0, 0], self._scipy(f, 0.002, dim)) <= 1e-10

    def test_blocked_lambda_gradient_equals_reference(self):
        from illuminv_torch.wiener._blocked import solve_blocked
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_reference

        f = torch.randn(2, 1, 48, 64, dtype=torch.float64)
        cot = torch.randn(2, 1, 48, 64, dtype=torch.float64)
        grads = []
        for solve in (solve_blocked, solve_axis_reference):
            lam = torch.tensor(0.05, dtype=torch.float64, requires_grad=True)
            grads.append(torch.autograd.grad((solve(f, lam, -2) * cot).sum(), lam)[0])
        torch.testing.assert_close(grads[0], grads[1], rtol=1e-9, atol=0)

    def test_blocked_reflectance_equals_reference_with_gradients(self):
        from illuminv_torch.wiener._blocked import blocked_reflectance
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_reference

        f = torch.randn(2, 1, 48, 40, dtype=torch.float64, requires_grad=True)
        cot = torch.randn(2, 1, 48, 40, dtype=torch.float64)
        nu = blocked_reflectance(f, 0.05)
        reference = (f - solve_axis_reference(f, 0.05, -1)) + (f - solve_axis_reference(f, 0.05, -2))
        torch.testing.assert_close(nu, reference, rtol=1e-10, atol=1e-12)
        grads = [torch.autograd.grad(out, f, cot)[0] for out in (nu, reference)]
        torch.testing.assert_close(grads[0], grads[1], rtol=1e-10, atol=1e-12)
        assert blocked_reflectance(f[..., :37], 0.05) is None  # 37 is prime: no blocked form
        lam = torch.tensor(0.05, dtype=torch.float64, requires_grad=True)
        assert blocked_reflectance(f, lam) is None  # a lambda that needs its gradient takes solve_blocked

    def test_dispatch_equals_reference_for_every_lambda_kind(self):
        from illuminv_torch.wiener.tridiagonal_path import solve_axis_reference, solve_axis_tridiagonal

        f = torch.randn(2, 1, 37, 64, dtype=torch.float64)
        for lam in (0.3, torch.tensor(0.3, dtype=torch.float64), torch.tensor([0.3, 0.7], dtype=torch.float64)):
            for dim in (-1, -2):
                torch.testing.assert_close(
                    solve_axis_tridiagonal(f, lam, dim), solve_axis_reference(f, lam, dim), rtol=1e-10, atol=1e-12
                )
