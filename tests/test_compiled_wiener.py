"""The compiled Wiener reflectance against the torch path, SciPy's banded solver and the Cholesky pivots."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from test_wiener import _scipy_mu

pytest.importorskip("numba")

import illuminv_torch as il
from illuminv_torch import compiled, log_image
from illuminv_torch.compiled import wiener as compiled_wiener
from illuminv_torch.data import read_image
from illuminv_torch.wiener import Reflectance, WienerSettings, lambda_for_cutoff
from illuminv_torch.wiener.decompose import reflectance_log
from illuminv_torch.wiener.operator import wiener_matrix

SAMPLE = Path(il.__file__).parent / "sample_data"
TOL = {torch.float32: 1e-6, torch.float64: 1e-12}
SIZES = [(37, 53), (1, 1), (2, 3), (1, 7), (11, 1), (8, 9), (17, 16), (480, 640)]
DEFAULT_LAM = lambda_for_cutoff(WienerSettings().cutoff, 640)  # the default stage's lambda at 640 pixels wide


def _torch_nu(f: torch.Tensor, lam: float) -> torch.Tensor:
    with compiled.disabled(), torch.no_grad():
        return reflectance_log(f, lam)


def _rel(a: torch.Tensor, ref: torch.Tensor) -> float:
    """max |a - ref| / max(1, |ref|), elementwise, in float64."""
    a, ref = a.double(), ref.double()
    return float(((a - ref).abs() / ref.abs().clamp(min=1.0)).max()) if ref.numel() else 0.0


def _textures(b: int, h: int, w: int, dtype: torch.dtype) -> dict[str, torch.Tensor]:
    """Log images f of a random RGB texture, a grey one and an R = G = B one, each (b, 1, h, w)."""
    g = torch.Generator().manual_seed(h * 1000 + w)
    rgb = torch.rand(b, 3, h, w, generator=g, dtype=torch.float64)
    grey = rgb.mean(1, keepdim=True)
    return {
        "rgb": log_image(rgb).to(dtype),
        "grey": log_image(grey).to(dtype),
        "achromatic": log_image(grey.expand(b, 3, h, w).contiguous()).to(dtype),
    }


def _samples(dtype: torch.dtype) -> dict[str, torch.Tensor]:
    """Log images of the shipped sample's first day frame and shadow photo (the inputs of test_equivalence)."""
    day = read_image(next(iter(sorted(SAMPLE.rglob("day_right/*.jpg")))))
    shadow = read_image(SAMPLE / "shadow" / "27.jpg")
    return {"day": log_image(day[None]).to(dtype), "shadow": log_image(shadow[None]).to(dtype)}


@pytest.fixture(params=[1, 2], ids=["1thread", "2threads"])
def threads(request: pytest.FixtureRequest) -> Iterator[int]:
    """One and two threads (the images split over the threads)."""
    old = torch.get_num_threads()
    torch.set_num_threads(request.param)
    yield request.param
    torch.set_num_threads(old)


class TestReciprocalPivots:
    @pytest.mark.parametrize("n", [1, 2, 3, 10, 257])
    @pytest.mark.parametrize("lam", [5e-4, 0.5, 3.0])
    def test_equal_the_squared_cholesky_diagonal(self, n: int, lam: float) -> None:
        # A = L D L^T has the pivots D; Cholesky A = C C^T has diag(C)^2 = D
        chol = np.linalg.cholesky(wiener_matrix(n, lam).numpy())
        np.testing.assert_allclose(1.0 / compiled_wiener.reciprocal_pivots(n, lam), np.diag(chol) ** 2, rtol=1e-12)


class TestReflectance:
    @pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
    @pytest.mark.parametrize("batch", [0, 1, 3])
    @pytest.mark.parametrize("lam", [DEFAULT_LAM, 0.5], ids=["default", "paper"])
    def test_float64_equals_torch_path(self, size: tuple[int, int], batch: int, lam: float, threads: int) -> None:
        for name, f in _textures(batch, *size, torch.float64).items():
            nu = compiled_wiener.reflectance(f, lam)
            assert nu.shape == f.shape and nu.dtype == f.dtype
            err = _rel(nu, _torch_nu(f, lam))
            print(f"float64 {name} {size} batch {batch} lam {lam:.3g}: {err:.2e}")
            assert err <= TOL[torch.float64], name

    @pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
    @pytest.mark.parametrize("batch", [1, 3])
    @pytest.mark.parametrize("lam", [DEFAULT_LAM, 0.5], ids=["default", "paper"])
    def test_float32_equals_the_exact_solution(
        self, size: tuple[int, int], batch: int, lam: float, threads: int
    ) -> None:
        # the reference is the torch path in float64 on the same float32 values: the solution the float32 result
        # rounds; the torch path's own float32 result is further from it at small lambda (its GEMMs round)
        for name, f in _textures(batch, *size, torch.float32).items():
            exact = _torch_nu(f.double(), lam)
            err = _rel(compiled_wiener.reflectance(f, lam), exact)
            torch_err = _rel(_torch_nu(f, lam), exact)
            print(
                f"float32 {name} {size} batch {batch} lam {lam:.3g}: {err:.2e} (torch float32 path {torch_err:.2e})"
            )
            assert err <= TOL[torch.float32], name

    @pytest.mark.parametrize("size", [(37, 53), (480, 640)], ids=lambda s: f"{s[0]}x{s[1]}")
    def test_float32_equals_torch_path_at_the_paper_lambda(self, size: tuple[int, int], threads: int) -> None:
        # at lambda = 0.5 the torch float32 path is itself within 1e-6 of the exact solution
        for name, f in _textures(2, *size, torch.float32).items():
            err = _rel(compiled_wiener.reflectance(f, 0.5), _torch_nu(f, 0.5))
            print(f"float32 {name} {size} lam 0.5 against the torch float32 path: {err:.2e}")
            assert err <= TOL[torch.float32], name

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_sample_images(self, dtype: torch.dtype, threads: int) -> None:
        for name, f in _samples(dtype).items():
            lam = lambda_for_cutoff(WienerSettings().cutoff, f.shape[-1])
            exact = _torch_nu(f.double(), lam)
            err = _rel(compiled_wiener.reflectance(f, lam), exact)
            print(f"{dtype} {name} {tuple(f.shape)}: {err:.2e}")
            assert err <= TOL[dtype], name

    @pytest.mark.parametrize(
        "size", [(37, 53), (1, 1), (2, 3), (61, 1), (120, 160)], ids=lambda s: f"{s[0]}x{s[1]}"
    )
    @pytest.mark.parametrize("lam", [DEFAULT_LAM, 0.5, 4.0])
    def test_scipy_banded_solver(self, size: tuple[int, int], lam: float) -> None:
        f = _textures(2, *size, torch.float64)["rgb"]
        nu = compiled_wiener.reflectance(f, lam)
        for b in range(2):
            fb = f[b, 0].numpy()
            mu_x, mu_y = _scipy_mu(fb, lam)
            ref = torch.from_numpy(2.0 * fb - mu_x - mu_y)
            assert _rel(nu[b, 0], ref) <= TOL[torch.float64]

    @pytest.mark.parametrize("lam", [DEFAULT_LAM, 0.5])
    def test_constant_image_has_zero_reflectance(self, lam: float) -> None:
        # unit DC gain: mu = f for a constant f (A 1 = lam 1 with the Neumann ends), so nu = 0 up to rounding,
        # amplified by the condition number (lam + 4) / lam of A
        f = torch.full((1, 1, 30, 41), -2.5, dtype=torch.float64)
        bound = 1e-15 * (lam + 4.0) / lam * 2.5
        assert float(compiled_wiener.reflectance(f, lam).abs().max()) <= bound

    def test_batch_consistency(self, threads: int) -> None:
        f = _textures(3, 37, 53, torch.float64)["rgb"]
        whole = compiled_wiener.reflectance(f, 0.5)
        for b in range(3):
            assert torch.equal(whole[b : b + 1], compiled_wiener.reflectance(f[b : b + 1], 0.5))

    @pytest.mark.parametrize("lam", [0.0, -0.5, float("nan"), float("inf")])
    def test_bad_lambda(self, lam: float) -> None:
        with pytest.raises(ValueError, match="lam must be a finite number > 0"):
            compiled_wiener.reflectance(torch.zeros(1, 1, 4, 4), lam)

    def test_bad_shape(self) -> None:
        with pytest.raises(ValueError, match=r"f must have shape \(\.\.\., H, W\)"):
            compiled_wiener.reflectance(torch.zeros(5), 0.5)

    def test_non_contiguous_input(self) -> None:
        f = _textures(2, 53, 37, torch.float64)["rgb"].transpose(-1, -2)
        assert _rel(compiled_wiener.reflectance(f, 0.5), _torch_nu(f.contiguous(), 0.5)) <= TOL[torch.float64]


@pytest.fixture
def kernel_calls(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, ...]]:
    """The shapes the compiled kernel is called with (it still computes)."""
    calls: list[tuple[int, ...]] = []
    kernel = compiled_wiener.reflectance

    def spy(f: torch.Tensor, lam: float) -> torch.Tensor:
        calls.append(tuple(f.shape))
        return kernel(f, lam)

    monkeypatch.setattr(compiled_wiener, "reflectance", spy)
    return calls


class TestDispatch:
    def test_default_layer_takes_the_kernel(self, kernel_calls: list[tuple[int, ...]]) -> None:
        x = torch.rand(1, 3, 480, 640)
        layer = il.IlluminationInvariant()
        with torch.no_grad():
            y = layer(x)
        assert kernel_calls == [(1, 1, 480, 640)]
        with torch.no_grad(), compiled.disabled():
            y_torch = layer(x)
        assert torch.isfinite(y).all() and y.shape == y_torch.shape

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_stage_takes_the_kernel(self, dtype: torch.dtype, kernel_calls: list[tuple[int, ...]]) -> None:
        f = _textures(2, 48, 64, dtype)["rgb"]
        stage = Reflectance()
        with torch.no_grad():
            nu = stage(f)
        assert kernel_calls == [(2, 1, 48, 64)]
        lam = lambda_for_cutoff(WienerSettings().cutoff, 64)
        assert _rel(nu, _torch_nu(f.double(), lam)) <= TOL[dtype]

    def test_learnable_cutoff_without_grad_takes_the_kernel(self, kernel_calls: list[tuple[int, ...]]) -> None:
        f = _textures(2, 48, 64, torch.float64)["rgb"]
        stage = Reflectance(learnable=("cutoff",))
        with torch.no_grad():
            nu = stage(f)
            with compiled.disabled():
                ref = stage(f)
        assert kernel_calls == [(2, 1, 48, 64)]
        assert _rel(nu, ref) <= TOL[torch.float64]

    def test_one_element_lambda_tensor_takes_the_kernel(self, kernel_calls: list[tuple[int, ...]]) -> None:
        f = _textures(1, 20, 30, torch.float64)["rgb"]
        nu = reflectance_log(f, torch.tensor([0.5], dtype=torch.float64))
        assert kernel_calls == [(1, 1, 20, 30)]
        assert _rel(nu, _torch_nu(f, 0.5)) <= TOL[torch.float64]

    def test_torch_path_where_the_kernel_does_not_apply(self, kernel_calls: list[tuple[int, ...]]) -> None:
        f = _textures(2, 20, 30, torch.float64)["rgb"]
        reflectance_log(f, 0.5, gamma=1.5)  # gamma != 2: the spectral path
        reflectance_log(f, 0.5, solver="spectral")
        reflectance_log(f, torch.tensor([0.5, 0.7], dtype=torch.float64))  # per-image lambda
        with compiled.disabled():
            reflectance_log(f, 0.5)
        assert kernel_calls == []

    def test_inputs_with_grad_get_the_autograd_path(self, kernel_calls: list[tuple[int, ...]]) -> None:
        f = _textures(2, 24, 40, torch.float64)["rgb"]
        for learnable in ((), ("cutoff",)):
            stage = Reflectance(learnable=learnable)
            x = f.clone().requires_grad_(True)
            weight = torch.linspace(-1.0, 1.0, f.numel(), dtype=f.dtype).view_as(f)
            grads = torch.autograd.grad((stage(x) * weight).sum(), [x, *stage.parameters()])
            with compiled.disabled():
                x_ref = f.clone().requires_grad_(True)
                ref = torch.autograd.grad((stage(x_ref) * weight).sum(), [x_ref, *stage.parameters()])
            assert len(grads) == len(ref) == 1 + len(learnable)
            for g, r in zip(grads, ref):
                assert torch.equal(g, r)
        assert kernel_calls == []

    def test_environment_switch_gives_the_torch_path(self) -> None:
        child = (
            "import torch\n"
            "from illuminv_torch import compiled\n"
            "from illuminv_torch.compiled import wiener\n"
            "from illuminv_torch.wiener import Reflectance\n"
            "def refuse(f, lam):\n"
            "    raise AssertionError('compiled kernel called')\n"
            "wiener.reflectance = refuse\n"
            "with torch.no_grad():\n"
            "    nu = Reflectance()(torch.rand(1, 1, 16, 24))\n"
            "print(compiled.usable(nu), nu.shape)\n"
        )
        root = Path(__file__).resolve().parents[1]
        env = dict(os.environ, ILLUMINV_COMPILED="0", PYTHONPATH=str(root), OMP_NUM_THREADS="1")
        out = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True, text=True, check=True)
        assert out.stdout.split("\n")[0] == "False torch.Size([1, 1, 16, 24])"
