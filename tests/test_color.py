"""The per-image channel combination every grey conversion and projection uses, against explicit sums."""

from __future__ import annotations

import pytest
import torch

from illuminv_torch._color import GREY_WEIGHTS, channel_mix, to_grey


@pytest.mark.parametrize("per_image", [False, True])
@pytest.mark.parametrize("layout", ["contiguous", "channels_last", "sliced"])
def test_equals_the_explicit_sum(per_image: bool, layout: str) -> None:
    x = torch.rand(3, 3, 9, 11, dtype=torch.float64)
    if layout == "channels_last":
        x = x.contiguous(memory_format=torch.channels_last)
    elif layout == "sliced":
        x = torch.rand(3, 3, 9, 22, dtype=torch.float64)[..., ::2]
    w = torch.randn(3, 3, dtype=torch.float64) if per_image else torch.randn(3, dtype=torch.float64)
    wb = w if per_image else w.expand(3, 3)
    expected = sum(wb[:, c].view(3, 1, 1, 1) * x[:, c : c + 1] for c in range(3)) + 0.25
    out = channel_mix(x, w, 0.25)
    assert out.shape == (3, 1, 9, 11)
    torch.testing.assert_close(out, expected, rtol=1e-12, atol=1e-12)


def test_grey_weights_are_rec601() -> None:
    x = torch.rand(2, 3, 5, 4)
    torch.testing.assert_close(channel_mix(x, torch.tensor(GREY_WEIGHTS)), to_grey(x))


@pytest.mark.parametrize("per_image", [False, True])
def test_gradcheck_and_gradgradcheck(per_image: bool) -> None:
    x = torch.rand(2, 3, 3, 4, dtype=torch.float64, requires_grad=True)
    w = torch.randn(*((2, 3) if per_image else (3,)), dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: channel_mix(a, b, 0.5), (x, w))
    assert torch.autograd.gradgradcheck(lambda a, b: channel_mix(a, b, 0.5), (x, w))


def test_constant_weights_need_no_saved_input() -> None:
    x = torch.rand(2, 3, 4, 4, requires_grad=True)
    out = channel_mix(x, torch.tensor(GREY_WEIGHTS))
    (g,) = torch.autograd.grad(out.sum(), x)
    torch.testing.assert_close(g, torch.tensor(GREY_WEIGHTS).view(1, 3, 1, 1).expand(2, 3, 4, 4))
