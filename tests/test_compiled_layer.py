"""The whole layer on the compiled kernels equals the layer on its torch code.

Inputs of ``tests/test_equivalence.py`` (RGB texture, grey, achromatic RGB, the shipped shadow photo and day
frame, a mixed batch, at 60 x 80) and the two photos at 480 x 640, through the default layer, the ``paper``
preset, the tracked layer (three calls), the learnable layer and the ``nu`` and ``shadow_free`` outputs, under
``torch.no_grad`` (where the kernels run). Differences are relative to each output's largest magnitude (at least 1).

* float64: the two paths agree to 1e-12.
* float32: the kernels solve eq. 7 in float64 and round once, where the torch code's blocked GEMMs round at
  every step; the torch float32 output is itself up to a few 1e-6 from the float64 result at 480 x 640. So the
  reference of a float32 output is the float64 torch output of the same (float32) input: the compiled float32
  output is no further from it than the torch float32 output is, plus 1e-6.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import illuminv_torch as il
from illuminv_torch import compiled
from illuminv_torch.data import read_image

SAMPLE_DIR = Path(il.__file__).resolve().parent / "sample_data"

pytestmark = pytest.mark.skipif(not compiled.available(), reason="needs numba (the compiled backend)")

LAYERS = {
    "default": lambda: il.IlluminationInvariant(),
    "paper": lambda: il.IlluminationInvariant.from_config("paper"),
    "tracked": lambda: il.IlluminationInvariant(tracking="streams"),
    "learnable": lambda: il.IlluminationInvariant(learnable=True),
    "nu": lambda: il.IlluminationInvariant(output="nu"),
    "shadow_free": lambda: il.IlluminationInvariant(output="shadow_free"),
}


def _fit(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
    return torch.nn.functional.interpolate(x[None], size=(h, w), mode="area")[0]


def _inputs() -> dict[str, torch.Tensor]:
    day = read_image(min(SAMPLE_DIR.rglob("day_right/*.jpg")))
    shadow = read_image(SAMPLE_DIR / "shadow" / "27.jpg")
    tex = torch.rand(1, 3, 60, 80, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    ins = {
        "rgb": tex,
        "grey": tex.mean(1, keepdim=True),
        "achromatic": tex.mean(1, keepdim=True).expand(1, 3, 60, 80).contiguous(),
        "shadow": _fit(shadow, 60, 80).double()[None],
        "day": _fit(day, 60, 80).double()[None],
        "shadow_480": _fit(shadow, 480, 640).double()[None],
        "day_480": _fit(day, 480, 640).double()[None],
    }
    ins["batch"] = torch.cat([ins["rgb"], ins["achromatic"], ins["shadow"], ins["day"]])
    return ins


def _outputs(make, x: torch.Tensor, calls: int, on: bool) -> list[torch.Tensor]:
    layer = make()
    with torch.no_grad():
        if on:
            return [layer(x) for _ in range(calls)]
        with compiled.disabled():
            return [layer(x) for _ in range(calls)]


def _diff(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max()) / max(1.0, float(b.abs().max())) if b.numel() else 0.0


@pytest.mark.slow
@pytest.mark.parametrize("layer", sorted(LAYERS))
def test_layer_on_the_kernels_equals_the_torch_code(layer: str) -> None:
    make, calls = LAYERS[layer], 3 if layer == "tracked" else 1
    for name, x in _inputs().items():
        ref64 = _outputs(make, x, calls, on=False)
        for got, want in zip(_outputs(make, x, calls, on=True), ref64):
            assert _diff(got, want) <= 1e-12, (name, _diff(got, want))
        x32 = x.float()
        exact = _outputs(make, x32.double(), calls, on=False)
        torch32 = _outputs(make, x32, calls, on=False)
        for got, ref, want in zip(_outputs(make, x32, calls, on=True), torch32, exact):
            assert got.dtype == torch.float32
            error, torch_error = _diff(got.double(), want), _diff(ref.double(), want)
            assert error <= torch_error + 1e-6, (name, error, torch_error)
