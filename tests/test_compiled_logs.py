"""The compiled front end (grey, log grey, projected log-chromaticity) and its vectorised log, against the
torch path (``compiled.disabled()``) and NumPy's float64 logarithm."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
import torch

from illuminv_torch import compiled
from illuminv_torch.chromaticity import _image_logs
from illuminv_torch.chromaticity.log_chromaticity import DEFAULT_EPS
from illuminv_torch.chromaticity.projection import projection_weights
from illuminv_torch.chromaticity.stage import ShadowFree
from illuminv_torch.compiled import logs
from illuminv_torch.compiled._math import vector_log as log
from illuminv_torch.data import read_image
from illuminv_torch.wiener import log_image

SAMPLE = Path(__file__).resolve().parents[1] / "illuminv_torch" / "sample_data"
EPS = 1.0 / 255.0
TOLERANCE = {torch.float32: 1e-6, torch.float64: 1e-12}


@numba.njit(cache=False)
def _log_all(values, out):
    for i in range(values.size):
        out[i] = log(values[i])


def _log(values: np.ndarray) -> np.ndarray:
    out = np.empty_like(values)
    _log_all(values, out)
    return out


def _ulp_error(values: np.ndarray) -> np.ndarray:
    """|compiled log - log| in units of the float32 spacing at the exact value (NumPy's float64 log)."""
    exact = np.log(values.astype(np.float64))
    return np.abs(_log(values).astype(np.float64) - exact) / np.spacing(np.abs(exact).astype(np.float32))


def _float32(bits: np.ndarray) -> np.ndarray:
    return bits.astype(np.uint32).view(np.float32)


class TestLog:
    def test_float32_under_one_ulp_over_every_positive_float(self) -> None:
        rng = np.random.default_rng(0)
        cases = {
            # uniform over the bit patterns: every binade equally, subnormals (bits < 2**23) included
            "all positive floats": _float32(rng.integers(1, 0x7F800000, 1_000_000)),
            "subnormals": _float32(rng.integers(1, 0x00800000, 100_000)),
            # the kernels' domain: channels floored at DEFAULT_EPS, grey + 1/255, at most 1 + 1/255
            "[1e-3, 1.01]": rng.uniform(1e-3, 1.01, 1_000_000).astype(np.float32),
            "8-bit values": np.maximum(np.arange(256, dtype=np.float32) / np.float32(255.0), np.float32(1e-3)),
            "powers of two": np.ldexp(np.float32(1.0), np.arange(-149, 128)).astype(np.float32),
            "near 1": _float32(np.float32(1.0).view(np.uint32).astype(np.int64) + np.arange(-50_000, 50_000)),
            "near sqrt(1/2)": _float32(np.float32(np.sqrt(0.5)).view(np.uint32).astype(np.int64) + np.arange(-5000, 5000)),
        }  # fmt: skip
        worst = {name: float(_ulp_error(values).max()) for name, values in cases.items()}
        print("max ulp error of the float32 log:", worst)
        assert all(error < 1.0 for error in worst.values()), worst

    def test_float32_exact_where_the_log_is_exact(self) -> None:
        assert _log(np.array([1.0], np.float32))[0] == 0.0
        powers = np.ldexp(np.float32(1.0), np.arange(-149, 128)).astype(np.float32)
        expected = (np.arange(-149, 128) * np.log(2.0)).astype(np.float32)  # correctly rounded k log 2
        np.testing.assert_array_equal(_log(powers), expected)

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_special_values_as_torch(self, dtype: type) -> None:
        values = np.array([0.0, -0.0, -1.0, -np.inf, np.inf, np.nan, 5e-324, 1e-45], dtype)
        expected = torch.from_numpy(values).log().numpy()
        np.testing.assert_array_equal(_log(values), expected)

    def test_float64_equals_torch(self) -> None:
        values = np.exp(np.random.default_rng(1).uniform(np.log(1e-300), np.log(1e300), 1_000_000))
        reference = torch.from_numpy(values).log().numpy()
        difference = np.max(np.abs(_log(values) - reference) / np.maximum(1.0, np.abs(reference)))
        print("float64 log, max difference to torch.log:", difference)
        assert difference <= 1e-15

    def test_float32_agrees_with_torch_within_one_ulp(self) -> None:
        values = np.random.default_rng(2).uniform(1e-3, 1.01, 1_000_000).astype(np.float32)
        reference = torch.from_numpy(values).log().numpy()
        steps = np.abs(_log(values).view(np.int32).astype(np.int64) - reference.view(np.int32))
        print(
            "float32 log: share unequal to torch.log", float(np.mean(steps > 0)), "max ulp steps", int(steps.max())
        )
        assert steps.max() <= 1


def _images() -> torch.Tensor:
    """The shipped shadow photo and a day frame (the inputs of test_equivalence), cropped to one size."""
    shadow = read_image(SAMPLE / "shadow" / "27.jpg")
    day = read_image(next(iter(sorted(SAMPLE.rglob("day_right/*.jpg")))))
    h, w = min(shadow.shape[1], day.shape[1]), min(shadow.shape[2], day.shape[2])
    return torch.stack([shadow[:, :h, :w], day[:, :h, :w]])


def _inputs(kind: str, b: int, h: int, w: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(b * 1000 + h * 10 + w)
    if kind == "texture":
        return torch.rand(b, 3, h, w, generator=g, dtype=torch.float64)
    if kind == "grey":  # R = G = B
        return torch.rand(b, 1, h, w, generator=g, dtype=torch.float64).expand(b, 3, h, w).contiguous()
    if kind == "floors":  # values at, around and below both floors, zeros and ones
        levels = torch.tensor([0.0, 1.0, DEFAULT_EPS, DEFAULT_EPS * (1 - 1e-7), DEFAULT_EPS * (1 + 1e-7), DEFAULT_EPS / 2,
                               EPS, EPS / 2, 1e-40, 0.5], dtype=torch.float64)  # fmt: skip
        return levels[torch.randint(len(levels), (b, 3, h, w), generator=g)]
    raise ValueError(kind)


def _weights(b: int, dtype: torch.dtype, chromaticity: str = "band_ratio") -> torch.Tensor:
    angle = torch.linspace(0.0, 179.0, max(b, 1), dtype=dtype)[:b]
    keep = torch.arange(b) != 1  # the second image has no trusted angle: zero weights
    return projection_weights(angle, chromaticity, keep=keep)


def _assert_close(out: tuple[torch.Tensor, ...], reference: tuple[torch.Tensor, ...], label: str) -> None:
    """Equal within the contract: 1e-6 (float32) / 1e-12 (float64) relative to max(1, |reference|), NaN where NaN."""
    for i, (a, r) in enumerate(zip(out, reference, strict=True)):
        assert a.shape == r.shape and a.dtype == r.dtype, (label, i)
        if r.numel():
            difference = ((a - r).abs() / r.abs().clamp_min(1.0)).nan_to_num(0.0).max().item()
            print(f"{label} {r.dtype} {tuple(r.shape)} output {i}: max difference {difference:.3g}")
            assert difference <= TOLERANCE[r.dtype], (label, i, difference)
            assert torch.equal(a.isnan(), r.isnan())


def _assert_equal_to_torch(x: torch.Tensor, weights: torch.Tensor, label: str) -> None:
    out = logs.image_logs(x, weights, EPS, DEFAULT_EPS)
    with compiled.disabled():
        reference = _image_logs.image_logs(x, weights, EPS, DEFAULT_EPS)
    _assert_close(out, reference, label)


class TestImageLogs:
    @pytest.mark.parametrize("kind", ["texture", "grey", "floors"])
    @pytest.mark.parametrize("shape", [(3, 37, 53), (1, 1, 1), (3, 2, 3), (3, 480, 640), (0, 5, 7)], ids=str)
    def test_equals_the_torch_path(self, dtype: torch.dtype, kind: str, shape: tuple[int, int, int]) -> None:
        x = _inputs(kind, *shape).to(dtype)
        _assert_equal_to_torch(x, _weights(shape[0], dtype), kind)

    @pytest.mark.parametrize("chromaticity", ["band_ratio", "geometric_mean"])
    def test_equals_the_torch_path_on_the_sample_images(self, dtype: torch.dtype, chromaticity: str) -> None:
        x = _images().to(dtype)
        _assert_equal_to_torch(
            x, projection_weights(torch.tensor([35.0, 128.0], dtype=dtype), chromaticity), "sample"
        )

    def test_non_contiguous_input_and_float64_weights(self) -> None:
        x = torch.rand(2, 40, 30, 3).permute(0, 3, 2, 1)  # (2, 3, 30, 40), channels last in memory
        _assert_equal_to_torch(x, _weights(2, torch.float64), "strided")

    def test_non_finite_and_negative_values_as_torch(self, dtype: torch.dtype) -> None:
        x = torch.rand(1, 3, 4, 5, dtype=dtype)
        x[0, 0, 0, :4] = torch.tensor([float("nan"), float("inf"), -0.5, -1.0])
        x[0, :, 1, 0] = -2.0  # a negative grey: f is NaN
        _assert_equal_to_torch(x, _weights(1, dtype), "non-finite")

    def test_independent_of_the_thread_count(self) -> None:
        x, weights = torch.rand(3, 3, 200, 70), _weights(3, torch.float32)
        previous = torch.get_num_threads()
        try:
            torch.set_num_threads(1)
            one = logs.image_logs(x, weights, EPS, DEFAULT_EPS)
            torch.set_num_threads(2)
            two = logs.image_logs(x, weights, EPS, DEFAULT_EPS)
        finally:
            torch.set_num_threads(previous)
        assert all(torch.equal(a, b) for a, b in zip(one, two))

    def test_batch_consistency(self) -> None:
        x, weights = torch.rand(3, 3, 9, 11), _weights(3, torch.float32)
        full = logs.image_logs(x, weights, EPS, DEFAULT_EPS)
        for b in range(3):
            part = logs.image_logs(x[b : b + 1], weights[b : b + 1], EPS, DEFAULT_EPS)
            assert all(torch.equal(a[b : b + 1], p) for a, p in zip(full, part))


    def test_shape_errors(self) -> None:
        with pytest.raises(ValueError, match="B, 3, H, W"):
            logs.image_logs(torch.rand(2, 1, 4, 4), torch.rand(2, 3), EPS, DEFAULT_EPS)
        with pytest.raises(ValueError, match="weights"):
            logs.image_logs(torch.rand(2, 3, 4, 4), torch.rand(1, 3), EPS, DEFAULT_EPS)
        with pytest.raises(ValueError, match="B, 1, H, W"):
            logs.log_image(torch.rand(2, 2, 4, 4), EPS)


class TestLogImage:
    @pytest.mark.parametrize("channels", [1, 3])
    @pytest.mark.parametrize("kind", ["texture", "floors"])
    @pytest.mark.parametrize("shape", [(3, 37, 53), (1, 1, 1), (3, 2, 3), (3, 480, 640), (0, 5, 7)], ids=str)
    def test_equals_the_torch_path(
        self, dtype: torch.dtype, channels: int, kind: str, shape: tuple[int, int, int]
    ) -> None:
        x = _inputs(kind, *shape)[:, :channels].contiguous().to(dtype)
        with compiled.disabled():
            reference = log_image(x)
        _assert_close((log_image(x),), (reference,), f"log_image {kind}")

    def test_equals_the_torch_path_on_the_sample_images_and_linearized(self, dtype: torch.dtype) -> None:
        x = _images().to(dtype)
        for linearize in (False, True):
            with compiled.disabled():
                reference = log_image(x, linearize=linearize)
            _assert_close((log_image(x, linearize=linearize),), (reference,), f"log_image linearize={linearize}")

    def test_the_same_f_as_image_logs(self, dtype: torch.dtype) -> None:
        # the layer's "nu" output (log_image) and its fused path (image_logs) read the same f, bit for bit
        x = torch.cat([_inputs("texture", 2, 31, 47), _inputs("floors", 1, 31, 47)]).to(dtype)
        f = logs.image_logs(x, _weights(3, dtype), EPS, DEFAULT_EPS)[1]
        assert torch.equal(logs.log_image(x, EPS), f)


class TestDispatch:
    def test_no_grad_cpu_takes_the_kernel(self, monkeypatch: pytest.MonkeyPatch) -> None:
        calls = []
        kernel = logs.image_logs
        monkeypatch.setattr(logs, "image_logs", lambda *args: calls.append(args) or kernel(*args))
        x = torch.rand(2, 3, 6, 7)
        weights = _weights(2, torch.float32).requires_grad_()
        with torch.no_grad():
            out = _image_logs.image_logs(x, weights, EPS, DEFAULT_EPS)
        on = int(compiled.available())  # 0 in a run with ILLUMINV_COMPILED=0
        assert len(calls) == on
        with compiled.disabled():
            _image_logs.image_logs(x, weights, EPS, DEFAULT_EPS)
        assert len(calls) == on  # the torch path inside disabled()
        with compiled.disabled(), torch.no_grad():
            reference = ShadowFree()(x, torch.tensor([0.0, 179.0]), torch.tensor([True, False]))
        with torch.no_grad():
            stage = ShadowFree()(x, torch.tensor([0.0, 179.0]), torch.tensor([True, False]))
        assert len(calls) == 2 * on  # the stage goes through the dispatch
        for a, r in zip(stage, reference):
            torch.testing.assert_close(a, r, rtol=1e-6, atol=1e-6)
        assert out[0].shape == (2, 1, 6, 7)

    def test_log_image_takes_the_kernel_without_a_graph(self, monkeypatch: pytest.MonkeyPatch) -> None:
        calls = []
        kernel = logs.log_image
        monkeypatch.setattr(logs, "log_image", lambda *args: calls.append(args) or kernel(*args))
        x = torch.rand(2, 3, 6, 7, dtype=torch.float64)
        log_image(x)
        on = int(compiled.available())  # 0 in a run with ILLUMINV_COMPILED=0
        assert len(calls) == on
        xx = x.clone().requires_grad_()
        (grad,) = torch.autograd.grad(log_image(xx).sum(), xx)  # the torch path: differentiable
        assert len(calls) == on
        expected = torch.tensor([0.299, 0.587, 0.114], dtype=torch.float64).view(1, 3, 1, 1) / (
            (0.299 * x[:, :1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:]) + EPS
        )
        torch.testing.assert_close(grad, expected, rtol=1e-12, atol=1e-12)

    def test_requires_grad_takes_the_autograd_path(self, monkeypatch: pytest.MonkeyPatch) -> None:
        monkeypatch.setattr(logs, "image_logs", lambda *args: pytest.fail("the kernel ran on a graph"))
        x = torch.rand(2, 3, 5, 6, dtype=torch.float64) * 0.9 + 0.05
        weights = _weights(2, torch.float64)
        grads = []
        for disable in (False, True):
            xx, ww = x.clone().requires_grad_(), weights.clone().requires_grad_()
            if disable:
                with compiled.disabled():
                    outs = _image_logs.image_logs(xx, ww, EPS, DEFAULT_EPS)
            else:
                outs = _image_logs.image_logs(xx, ww, EPS, DEFAULT_EPS)
            total = sum((o * (i + 1)).sum() for i, o in enumerate(outs))
            grads.append(torch.autograd.grad(total, (xx, ww)))
        for a, r in zip(*grads):
            torch.testing.assert_close(a, r, rtol=1e-12, atol=1e-12)

    def test_switched_off_by_the_environment(self) -> None:
        child = (
            "import sys, torch\n"
            "from illuminv_torch import compiled\n"
            "from illuminv_torch.chromaticity.stage import ShadowFree\n"
            "x = torch.rand(1, 3, 8, 8)\n"
            "with torch.no_grad():\n"
            "    ShadowFree()(x, torch.tensor([30.0]), torch.tensor([True]))\n"
            "assert not compiled.usable(x)\n"
            "from illuminv_torch.wiener import log_image\n"
            "log_image(x)\n"
            "assert 'illuminv_torch.compiled.logs' not in sys.modules and 'numba' not in sys.modules\n"
        )
        root = Path(__file__).resolve().parents[1]
        env = dict(os.environ, ILLUMINV_COMPILED="0", PYTHONPATH=str(root), OMP_NUM_THREADS="1")
        run = subprocess.run([sys.executable, "-c", child], env=env, capture_output=True, text=True, check=False)
        assert run.returncode == 0, run.stderr


class TestShapeErrors:
    def test_image_logs_names_the_shapes(self) -> None:
        with pytest.raises(ValueError, match=r"expected x \(B, 3, H, W\) and weights \(B, 3\), got \(1, 1, 2, 2\)"):
            logs.image_logs(torch.zeros(1, 1, 2, 2), torch.zeros(1, 3), 1 / 255, 1e-3)
        with pytest.raises(ValueError, match=r"expected x \(B, 3, H, W\) and weights \(B, 3\)"):
            logs.image_logs(torch.zeros(2, 3, 2, 2), torch.zeros(1, 3), 1 / 255, 1e-3)

    def test_log_image_names_the_shape(self) -> None:
        with pytest.raises(ValueError, match=r"expected x \(B, 1, H, W\) or \(B, 3, H, W\), got \(1, 2, 2, 2\)"):
            logs.log_image(torch.zeros(1, 2, 2, 2), 1 / 255)
