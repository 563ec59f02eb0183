"""The compiled angle kernels (illuminv_torch.compiled.angle) give the torch path's values and angles.

The reference is the same function run under ``compiled.disabled()`` (the torch code). Values must agree to
1e-6 (float32) and 1e-12 (float64) relative to ``max(1, |reference|)``; the angle searches must return the same
angles, curves, confidences and achromatic flags. Inputs: random textures, the shipped sample photos (and the
inputs of tests/test_equivalence.py), real Gardens Point and TILDE frames resized to 480 x 640, grey and R = G = B
images, odd sizes, batches of 0, 1 and 3, and the tracked frames of a short sequence.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from illuminv_torch import compiled
from illuminv_torch.angle import AngleTracker, InvariantAngle, invariant_angle
from illuminv_torch.angle import histogram as H
from illuminv_torch.angle.search import window_grid
from illuminv_torch.angle.settings import AngleSearch, Histogram
from illuminv_torch.data import read_image

pytest.importorskip("numba")

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "illuminv_torch" / "sample_data"
TOL = {torch.float32: 1e-6, torch.float64: 1e-12}
MAX_DIFF: dict[str, float] = {}


def _fit(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
    return torch.nn.functional.interpolate(x[None], size=(h, w), mode="area")[0]


def _diff(got: torch.Tensor, ref: torch.Tensor) -> float:
    if ref.numel() == 0:
        return 0.0
    ref64, got64 = ref.double(), got.double()
    return float(((got64 - ref64).abs() / ref64.abs().clamp_min(1.0)).max())


def assert_equal(got, ref, what: str, name: str = "") -> None:
    """``got`` equals ``ref`` (tensors or tuples of them): bools exactly, floats to TOL; records the largest gap
    per ``what`` (the function and field) and dtype; ``name`` (the input) goes into the failure message."""
    if isinstance(ref, (tuple, list)):
        assert len(got) == len(ref)
        for i, (g, r) in enumerate(zip(got, ref)):
            assert_equal(g, r, f"{what}[{i}]", name)
        return
    if ref is None:
        assert got is None, (what, name)
        return
    assert got.shape == ref.shape and got.dtype == ref.dtype, (
        what,
        name,
        got.shape,
        ref.shape,
        got.dtype,
        ref.dtype,
    )
    if not ref.is_floating_point():
        assert torch.equal(got, ref), (what, name)
        return
    gap = _diff(got, ref)
    key = f"{what} {ref.dtype}"
    MAX_DIFF[key] = max(MAX_DIFF.get(key, 0.0), gap)
    assert gap <= TOL[ref.dtype], f"{what} on {name}: relative difference {gap:.3g}"


def reference(fn, *args, **kwargs):
    with compiled.disabled():
        return fn(*args, **kwargs)


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    for key, gap in sorted(MAX_DIFF.items()):
        print(f"max relative difference {key}: {gap:.3g}")


def _texture(b: int, h: int, w: int, dtype: torch.dtype, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    coarse = torch.rand(b, 3, max(1, h // 8), max(1, w // 8), generator=g, dtype=torch.float64)
    x = torch.nn.functional.interpolate(coarse, size=(h, w), mode="bilinear", align_corners=False)
    return (0.7 * x + 0.3 * torch.rand(b, 3, h, w, generator=g, dtype=torch.float64)).to(dtype)


def _equivalence_inputs() -> dict[str, torch.Tensor]:
    """The inputs of tests/test_equivalence.py (float64, 60 x 80)."""
    g = torch.Generator().manual_seed(0)
    tex = torch.rand(1, 3, 60, 80, generator=g, dtype=torch.float64)
    day = read_image(next(iter(sorted(SAMPLE.rglob("day_right/*.jpg")))))
    ins = {
        "rgb": tex,
        "achromatic": tex.mean(1, keepdim=True).expand(1, 3, 60, 80).contiguous(),
        "shadow": _fit(read_image(SAMPLE / "shadow" / "27.jpg"), 60, 80).double()[None],
        "day": _fit(day, 60, 80).double()[None],
    }
    ins["batch"] = torch.cat([ins["rgb"], ins["achromatic"], ins["shadow"], ins["day"]])
    return ins


def _sample_batch() -> torch.Tensor:
    """Every shipped sample photo at 480 x 640 (float32)."""
    return torch.stack([_fit(read_image(p), 480, 640) for p in sorted(SAMPLE.rglob("*.jpg"))])


def _inputs(dtype: torch.dtype, large: bool = True) -> dict[str, torch.Tensor]:
    """The test inputs; ``large``: with the 480 x 640 textures and sample photos."""
    grey = _texture(3, 37, 53, dtype).mean(1, keepdim=True)
    ins = {
        "texture_37x53": _texture(3, 37, 53, dtype, seed=1),
        "texture_2x3": _texture(3, 2, 3, dtype, seed=2),
        "texture_1x1": _texture(1, 1, 1, dtype, seed=3),
        "batch_0": _texture(0, 37, 53, dtype),
        "rgb_equal": grey.expand(3, 3, 37, 53).contiguous(),
        "constant_grey": torch.full((1, 3, 41, 43), 0.5, dtype=dtype),
        "non_contiguous": _texture(3, 64, 96, dtype).permute(0, 1, 3, 2),
    }
    if large:
        ins.update(texture_480x640=_texture(3, 480, 640, dtype), samples_480x640=_sample_batch().to(dtype))
    ins.update({f"equivalence_{k}": v.to(dtype) for k, v in _equivalence_inputs().items()})
    return ins


SETTINGS = {
    "default": Histogram(),
    "pixels": Histogram(chroma_pool=1),
    "dense": Histogram(max_pixels=None, bins=64, fine_bins=128, dark=0.0),
}


class TestChromaPoints:
    @pytest.mark.parametrize("chromaticity", ["band_ratio", "geometric_mean"])
    @pytest.mark.parametrize("setting", list(SETTINGS))
    def test_equals_torch(self, dtype, chromaticity, setting) -> None:
        histogram = SETTINGS[setting]
        for name, x in _inputs(dtype, setting == "default").items():
            for pool in (1, 2):
                got = H.chroma_points(x, chromaticity, histogram, pool)
                assert_equal(
                    got, reference(H.chroma_points, x, chromaticity, histogram, pool), "chroma_points", name
                )


class TestHistogramFromPoints:
    @pytest.mark.parametrize("setting", list(SETTINGS))
    def test_equals_torch(self, dtype, setting) -> None:
        histogram = SETTINGS[setting]
        for name, x in _inputs(dtype, setting == "default").items():
            points = reference(H.chroma_points, x, "band_ratio", histogram, 2)
            for mass in (True, False):
                got = H.histogram_from_points(points, histogram, mass)
                assert_equal(
                    got, reference(H.histogram_from_points, points, histogram, mass), "histogram_from_points", name
                )

    def test_chroma_histogram_equals_torch(self, dtype) -> None:
        x = _texture(3, 37, 53, dtype)
        assert_equal(H.chroma_histogram(x), reference(H.chroma_histogram, x), "chroma_histogram")


class TestPixelEntropy:
    @pytest.mark.parametrize("setting", list(SETTINGS))
    def test_equals_torch(self, dtype, setting) -> None:
        histogram = SETTINGS[setting]
        for name, x in _inputs(dtype, setting == "default").items():
            points = reference(H.chroma_points, x, "band_ratio", histogram, 2)
            hist = reference(H.histogram_from_points, points, histogram, False)
            b = x.shape[0]
            per_image = window_grid(torch.linspace(0.0, 179.0, max(b, 1), dtype=dtype)[:b], 3.0, 0.5)
            shared = torch.arange(0.0, 180.0, 7.5, dtype=dtype)
            for grid in (per_image, shared):
                got = H.pixel_entropy(points, hist, grid, histogram.fine_bins)
                ref = reference(H.pixel_entropy, points, hist, grid, histogram.fine_bins)
                assert_equal(got, ref, "pixel_entropy", name)

    def test_entropy_curve_pixels_equals_torch(self, dtype) -> None:
        x = _texture(3, 37, 53, dtype)
        angles = torch.arange(0.0, 180.0, 3.0, dtype=dtype)
        got = H.entropy_curve(x, angles, method="pixels")
        assert_equal(got, reference(H.entropy_curve, x, angles, method="pixels"), "entropy_curve")


def _assert_same_estimate(got, ref, what: str) -> None:
    for field in ("achromatic", "angle", "entropy", "angles", "confidence"):
        assert_equal(getattr(got, field), getattr(ref, field), f"{what.split()[0]}.{field}", what)


class TestInvariantAngle:
    def test_full_search_equals_torch(self, dtype) -> None:
        for name, x in _inputs(dtype).items():
            _assert_same_estimate(invariant_angle(x), reference(invariant_angle, x), f"invariant_angle {name}")

    @pytest.mark.parametrize("chromaticity", ["band_ratio", "geometric_mean"])
    def test_settings_equal_torch(self, chromaticity) -> None:
        x = _texture(3, 96, 128, torch.float32)
        for search in (AngleSearch(), AngleSearch(prior=None), AngleSearch(coarse_step=3.0, soft=True)):
            for histogram in SETTINGS.values():
                got = invariant_angle(x, chromaticity=chromaticity, search=search, histogram=histogram)
                ref = reference(invariant_angle, x, chromaticity=chromaticity, search=search, histogram=histogram)
                _assert_same_estimate(got, ref, f"settings {search} {histogram} {chromaticity}")

    def test_window_and_angles_equal_torch(self, dtype) -> None:
        x = _texture(3, 64, 80, dtype)
        for kwargs in ({"center": 118.0}, {"center": torch.tensor([10.0, 95.5, 179.0])},
                       {"angles": torch.arange(0.0, 180.0, 5.0, dtype=dtype)}):  # fmt: skip
            _assert_same_estimate(
                invariant_angle(x, **kwargs), reference(invariant_angle, x, **kwargs), f"window {kwargs}"
            )

    def test_module_equals_torch(self, dtype) -> None:
        x = _sample_batch().to(dtype)
        module = InvariantAngle()
        assert_equal(module(x), reference(module, x), "InvariantAngle")

    def test_real_frames_equal_torch(self, shared_data) -> None:
        gardens = shared_data / "gardens_point" / "PR_bench" / "GardensPointWalking"
        tilde = shared_data / "webcam_tilde" / "data" / "webcam"
        paths = [
            gardens / folder / f"Image{i:03d}.jpg" for folder in ("day_left", "day_right") for i in (0, 50, 100)
        ]
        paths += [gardens / "night_right" / "Image050.jpg"]  # R = G = B
        paths += [
            p for seq in ("chamonix", "courbevoie", "frankfurt") for p in sorted((tilde / seq).glob("*.png"))[:4]
        ]
        x = torch.stack([_fit(read_image(p), 480, 640) for p in paths])
        for dtype in (torch.float32, torch.float64):
            xx = x.to(dtype)
            _assert_same_estimate(invariant_angle(xx), reference(invariant_angle, xx), "real_frames")
            module = InvariantAngle()
            assert_equal(module(xx), reference(module, xx), "real_frames_module")


class TestTracking:
    @staticmethod
    def _sequence(dtype: torch.dtype) -> torch.Tensor:
        """Frames of one fixed camera (the shipped TILDE frankfurt view), drifting in brightness."""
        frames = [_fit(read_image(p), 240, 320) for p in sorted((SAMPLE / "tilde" / "frankfurt").glob("*.jpg"))]
        return torch.stack(frames).to(dtype)

    @pytest.mark.parametrize("mode", ["streams", "sequence"])
    def test_tracked_frames_equal_torch(self, dtype, mode) -> None:
        frames = self._sequence(dtype)
        got_tracker, ref_tracker = AngleTracker(mode), AngleTracker(mode)
        batches = [frames[i : i + 2] for i in range(0, frames.shape[0] - 1, 2)] if mode == "streams" else [frames]
        for step in range(3):  # the first call sweeps, the next ones track
            for batch in batches if mode == "sequence" else batches[:1]:
                x = (batch * (1.0 - 0.05 * step)).clamp(0.0, 1.0)
                _assert_same_estimate(got_tracker(x), reference(ref_tracker, x), f"tracked {mode} step {step}")
        assert got_tracker.full_sweeps == ref_tracker.full_sweeps
        assert_equal(got_tracker.angle, ref_tracker.angle, "tracker_state")


class TestAutogradAndSwitch:
    def test_requires_grad_takes_the_torch_path(self) -> None:
        x = _texture(2, 37, 53, torch.float64).requires_grad_(True)
        search = AngleSearch(soft=True)

        def grad_of(fn):
            y = fn(invariant_angle, x, search=search).angle
            return y, torch.autograd.grad(y.sum(), x)[0]

        got, got_grad = grad_of(lambda f, *a, **k: f(*a, **k))
        ref, ref_grad = grad_of(reference)
        assert got.grad_fn is not None
        assert_equal(got.detach(), ref.detach(), "soft_angle")
        assert_equal(got_grad, ref_grad, "soft_angle_gradient")
        assert got_grad.abs().sum() > 0

    def test_no_grad_with_requires_grad_input_equals_torch(self) -> None:
        x = _texture(2, 37, 53, torch.float32).requires_grad_(True)
        with torch.no_grad():
            _assert_same_estimate(invariant_angle(x), reference(invariant_angle, x), "no_grad")

    def test_switch_off_gives_the_torch_path(self) -> None:
        code = (
            "import torch\n"
            "from illuminv_torch import compiled\n"
            "import illuminv_torch.compiled.angle as kernels\n"
            "def fail(*a, **k): raise AssertionError('compiled kernel called')\n"
            "kernels.chroma_points = kernels.cell_mass = kernels.window_histograms = fail\n"
            "from illuminv_torch.angle import invariant_angle\n"
            "invariant_angle(torch.rand(2, 3, 37, 53))\n"
            "print(compiled.enabled())\n"
        )
        env = dict(os.environ, ILLUMINV_COMPILED="0", PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert out.stdout.strip() == "False"

    def test_switch_on_calls_the_kernels(self, monkeypatch) -> None:
        import illuminv_torch.compiled.angle as kernels

        calls = []
        for name in ("chroma_points", "cell_mass", "window_histograms"):
            original = getattr(kernels, name)
            monkeypatch.setattr(
                kernels, name, lambda *a, _f=original, _n=name, **k: calls.append(_n) or _f(*a, **k)
            )
        invariant_angle(_texture(1, 37, 53, torch.float32))
        assert sorted(set(calls)) == ["cell_mass", "chroma_points", "window_histograms"]
