"""The fusion stage's compiled kernels against its torch code (the reference, under ``compiled.disabled()``).

Float32 results agree within 1e-6 and float64 within 1e-12, relative to ``max(1, |reference|)`` per element, on
the shipped sample photos (a shadow photo where the compensation is active, a day frame), random textures, grey
and R=G=B inputs, at 480x640, 500x700 (area windows of unequal size), 67x95, 37x53, 2x3 and 1x1, batches 0, 1
and 3; inputs that require grad take the torch autograd path; ``ILLUMINV_COMPILED=0`` keeps the kernels out.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from illuminv_torch import IlluminationInvariant, compiled
from illuminv_torch.data import read_image
from illuminv_torch.fusion import brightness_mask, compensate_shadows, trust_fuse

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")

SAMPLE = Path(__file__).resolve().parents[1] / "illuminv_torch" / "sample_data"
TOLERANCE = {torch.float32: 1e-6, torch.float64: 1e-12}
SIZES = [(480, 640), (37, 53), (2, 3), (1, 1)]


def _worst(got: torch.Tensor, ref: torch.Tensor) -> float:
    """The largest difference relative to ``max(1, |ref|)``."""
    assert got.shape == ref.shape and got.dtype == ref.dtype
    if ref.numel() == 0:
        return 0.0
    return float(((got - ref).abs() / ref.abs().clamp_min(1.0)).max())


def _assert_close(got: torch.Tensor, ref: torch.Tensor) -> None:
    worst = _worst(got, ref)
    print(f"{tuple(ref.shape)} {ref.dtype}: {worst:.3g}")
    assert worst <= TOLERANCE[ref.dtype], worst


def _fit(image: torch.Tensor, h: int, w: int) -> torch.Tensor:
    return F.interpolate(image[None], size=(h, w), mode="bilinear", align_corners=False)[0].clamp(0.0, 1.0)


def _images(h: int, w: int, b: int, dtype: torch.dtype) -> torch.Tensor:
    """``b`` RGB images: the shadow photo, a day frame, a random texture, in turn."""
    day = next(iter(sorted(SAMPLE.rglob("day_right/*.jpg"))))
    texture = torch.rand(3, h, w, generator=torch.Generator().manual_seed(h * w), dtype=torch.float64)
    pool = [_fit(read_image(SAMPLE / "shadow" / "27.jpg"), h, w), _fit(read_image(day), h, w), texture]
    return torch.stack([pool[i % 3].to(dtype) for i in range(b)]) if b else torch.zeros(0, 3, h, w, dtype=dtype)


def _stage_inputs(x: torch.Tensor) -> dict[str, torch.Tensor]:
    """The fusion stage's inputs inside the default layer (torch path)."""
    layer = IlluminationInvariant()
    with torch.no_grad(), compiled.disabled():
        x, t = layer._prepare(x, None)
        angle, _, untrusted = layer.angle(x)
        keep = ~untrusted
        grey, f, sf = layer.shadow_free(x, angle, keep)
        f2, t2 = layer.fusion.compensate(f, x, angle, t * keep)
        nu = layer.reflectance(f2)
        mask = layer.fusion.mask(grey, keep=keep)
    return {"x": x, "angle": angle, "keep": keep, "grey": grey, "f": f, "sf": sf, "nu": nu, "mask": mask, "t": t2}


def _twice(fn):
    """``fn()`` compiled and under ``compiled.disabled()``."""
    with torch.no_grad():
        got = fn()
        with compiled.disabled():
            ref = fn()
    return got, ref


@pytest.fixture(scope="module")
def photos() -> dict[tuple[torch.dtype, int, int], dict[str, torch.Tensor]]:
    cache: dict = {}

    def get(dtype: torch.dtype, h: int, w: int, b: int = 3) -> dict[str, torch.Tensor]:
        key = (dtype, h, w, b)
        if key not in cache:
            cache[key] = _stage_inputs(_images(h, w, b, dtype))
        return cache[key]

    return get


class TestTrustFuse:
    @pytest.mark.parametrize("hw", SIZES + [(500, 700)], ids=str)
    @pytest.mark.parametrize("b", [0, 1, 3])
    def test_equals_torch_on_photos(self, photos, dtype, hw, b):
        d = photos(dtype, *hw, b)
        _assert_close(*_twice(lambda: trust_fuse(d["nu"], d["sf"], d["mask"], d["t"])))

    def test_equals_torch_on_textures_with_tensor_weights(self, dtype):
        g = torch.Generator().manual_seed(1)
        nu, sf = (torch.randn(3, 1, 41, 59, generator=g, dtype=dtype) * 2 + 1 for _ in range(2))
        mask = torch.rand(3, 1, 41, 59, generator=g, dtype=dtype)
        trust = torch.tensor([1.0, 0.3, 0.0], dtype=dtype)
        weights = torch.tensor([0.7, 0.4], dtype=dtype)
        for t in (trust, None):
            _assert_close(*_twice(lambda t=t: trust_fuse(nu, sf, mask, t, weights)))
            _assert_close(*_twice(lambda t=t: trust_fuse(nu, sf, mask, t, (0.7, 0.4))))

    def test_out_receives_the_result(self):
        nu, sf, mask = torch.randn(2, 1, 9, 7), torch.randn(2, 1, 9, 7), torch.rand(2, 1, 9, 7)
        out = torch.empty(2, 1, 9, 7)
        got, ref = _twice(lambda: trust_fuse(nu, sf, mask, out=out).clone())
        _assert_close(out, ref)
        _assert_close(got, ref)

    def test_requires_grad_takes_the_autograd_path(self):
        g = torch.Generator().manual_seed(2)
        inputs = [torch.randn(2, 1, 12, 10, generator=g, dtype=torch.float64) for _ in range(2)]
        mask = torch.rand(2, 1, 12, 10, generator=g, dtype=torch.float64)
        grads = []
        for off in (False, True):
            leaves = [t.clone().requires_grad_(True) for t in inputs]
            with compiled.disabled() if off else torch.enable_grad():
                y = trust_fuse(*leaves, mask, torch.tensor([1.0, 0.5], dtype=torch.float64))
            grads.append(torch.autograd.grad((y * y.detach().sin()).sum(), leaves))
        for a, b in zip(*grads):
            _assert_close(a, b)


class TestBrightnessMask:
    @pytest.mark.parametrize("hw", SIZES + [(500, 700), (67, 95)], ids=str)
    @pytest.mark.parametrize("b", [0, 1, 3])
    def test_equals_torch_on_photos(self, photos, dtype, hw, b):
        d = photos(dtype, *hw, b)
        _assert_close(*_twice(lambda: brightness_mask(d["grey"], 0.1, keep=d["keep"])))
        keep = torch.arange(b) % 2 == 0
        _assert_close(*_twice(lambda: brightness_mask(d["x"], 0.1, keep=keep)))

    @pytest.mark.parametrize("sigma", [0.02, 0.1, torch.tensor(0.13), 0.5])
    def test_equals_torch_on_textures_grey_and_achromatic(self, dtype, sigma):
        x = torch.rand(3, 3, 97, 131, generator=torch.Generator().manual_seed(3), dtype=dtype)
        for image in (x, x.mean(1, keepdim=True), x.mean(1, keepdim=True).expand(3, 3, 97, 131)):
            _assert_close(*_twice(lambda image=image: brightness_mask(image, sigma)))

    def test_requires_grad_takes_the_autograd_path(self):
        x = torch.rand(2, 1, 64, 70, dtype=torch.float64)
        grads = []
        for off in (False, True):
            leaf = x.clone().requires_grad_(True)
            sigma = torch.tensor(0.1, dtype=torch.float64, requires_grad=True)
            with compiled.disabled() if off else torch.enable_grad():
                y = brightness_mask(leaf, sigma)
            weight = torch.linspace(-1, 1, y.numel(), dtype=y.dtype).view_as(y)
            grads.append(torch.autograd.grad((y * weight).sum(), [leaf, sigma]))
        for a, b in zip(*grads):
            _assert_close(a, b)


class TestCompensateShadows:
    @pytest.mark.parametrize("hw", SIZES + [(500, 700), (67, 95)], ids=str)
    @pytest.mark.parametrize("b", [0, 1, 3])
    def test_equals_torch_on_photos(self, photos, dtype, hw, b):
        d = photos(dtype, *hw, b)
        for trust in (torch.ones(b, dtype=dtype), None, torch.arange(b, dtype=dtype) % 2):
            (f, g), (f0, g0) = _twice(lambda t=trust: compensate_shadows(d["f"], d["x"], d["angle"], t))
            _assert_close(f, f0)
            _assert_close(g, g0)

    def test_the_shadow_photo_is_compensated(self, photos, dtype):
        # the photo with cast shadows has evidence at 480 x 640: the kernel, not only the copy, is compared
        d = photos(dtype, 480, 640, 1)
        (f, _), (f0, g0) = _twice(lambda: compensate_shadows(d["f"], d["x"], d["angle"]))
        assert float(g0[0]) > 0.5
        assert float((f0 - d["f"]).abs().max()) > 0.1
        _assert_close(f, f0)

    def test_requires_grad_takes_the_autograd_path(self, photos):
        d = photos(torch.float64, 67, 95, 1)
        grads = []
        for off in (False, True):
            leaf = d["f"].clone().requires_grad_(True)
            with compiled.disabled() if off else torch.enable_grad():
                f, _ = compensate_shadows(leaf, d["x"], d["angle"])
            grads.append(torch.autograd.grad((f * f.detach()).sum(), leaf)[0])
        _assert_close(*grads)


class TestLayer:
    """The whole layer: float64 equal to the torch code; float32 no further from the float64 result than the torch
    float32 output, plus 1e-6 (the compiled Wiener solve rounds once, the torch GEMMs at every step)."""

    @staticmethod
    def _assert_layer_close(layer, image: torch.Tensor) -> None:
        got, ref = _twice(lambda: layer(image))
        exact = None
        if image.dtype == torch.float32:
            with torch.no_grad(), compiled.disabled():
                exact = layer(image.double())
        if isinstance(got, torch.Tensor):
            fields = [(got, ref, exact)]
        else:
            fields = list(zip(got, ref, exact if exact is not None else [None] * len(got)))
        for g, r, e in fields:
            if not g.is_floating_point():
                torch.testing.assert_close(g, r)
            elif e is None:
                _assert_close(g, r)
            else:
                error, torch_error = _worst(g.double(), e.double()), _worst(r.double(), e.double())
                print(f"{tuple(r.shape)}: {error:.3g} (torch float32 {torch_error:.3g})")
                assert error <= torch_error + 1e-6, (error, torch_error)

    @pytest.mark.parametrize("hw", SIZES, ids=str)
    @pytest.mark.parametrize("b", [0, 1, 3])
    def test_layer_equals_torch(self, dtype, hw, b):
        x = _images(*hw, b, dtype)
        layer = IlluminationInvariant()
        for image in (x, x.mean(1, keepdim=True), x.mean(1, keepdim=True).expand(-1, 3, -1, -1)):
            self._assert_layer_close(layer, image)

    def test_every_output_of_forward_all(self, dtype):
        self._assert_layer_close(IlluminationInvariant(output="all"), _images(120, 160, 3, dtype))

    def test_switched_off_by_the_environment(self):
        code = (
            "import sys, torch; import illuminv_torch as il; from illuminv_torch import compiled\n"
            "with torch.no_grad(): il.IlluminationInvariant()(torch.rand(2, 3, 64, 80))\n"
            "assert not compiled.available() and 'illuminv_torch.compiled.fusion' not in sys.modules\n"
        )
        env = dict(os.environ, ILLUMINV_COMPILED="0", OMP_NUM_THREADS="1")
        subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=Path(__file__).resolve().parents[1])
