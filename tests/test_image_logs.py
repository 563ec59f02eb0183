"""The layer's fused front end (grey, log grey, projected log-chromaticity; a fast path) against its references."""

from __future__ import annotations

import pytest
import torch

from illuminv_torch import compiled, log_image, shadow_free
from illuminv_torch.chromaticity._image_logs import image_logs
from illuminv_torch.chromaticity.projection import projection_weights
from illuminv_torch.fusion.mask import brightness_mask


def _inputs(dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
    x = torch.rand(2, 3, 5, 6, dtype=dtype) * 0.9 + 0.05
    x[0, 1, 0, :3] = 0.0  # floored pixels: below the chromaticity eps
    return x, torch.tensor([35.0, 128.0], dtype=dtype)


class TestImageLogs:
    def test_smoke(self, device: torch.device, dtype: torch.dtype) -> None:
        x = torch.rand(2, 3, 7, 9, dtype=dtype, device=device) * 0.9 + 0.05
        angle = torch.tensor([35.0, 128.0], dtype=dtype, device=device)
        outs = image_logs(x, projection_weights(angle, "band_ratio"), 1 / 255, 1e-3)
        for t in outs:
            assert t.shape == (2, 1, 7, 9) and t.dtype == dtype and t.device.type == device.type
        torch.testing.assert_close(outs[1], log_image(x))

    def test_batch_consistency(self) -> None:
        x, angle = _inputs()
        w = projection_weights(angle, "band_ratio")
        full = image_logs(x, w, 1 / 255, 1e-3)
        for b in range(2):
            part = image_logs(x[b : b + 1], w[b : b + 1], 1 / 255, 1e-3)
            for a, p in zip(full, part):
                torch.testing.assert_close(a[b : b + 1], p, rtol=1e-12, atol=1e-12)

    @pytest.mark.parametrize("kind", ["band_ratio", "geometric_mean"])
    def test_equals_the_public_functions(self, kind: str) -> None:
        x, angle = _inputs(torch.float32)
        with compiled.disabled():  # the torch paths (the compiled ones are tested in test_compiled_logs.py)
            grey, f, sf = image_logs(x, projection_weights(angle, kind), 1 / 255, 1e-3)
            torch.testing.assert_close(f, log_image(x), rtol=0, atol=0)  # the same GEMM and log: bit for bit
        torch.testing.assert_close(sf, shadow_free(x, angle, chromaticity=kind), rtol=0, atol=0)
        torch.testing.assert_close(brightness_mask(grey, 0.3), brightness_mask(x, 0.3), rtol=1e-6, atol=1e-6)
        expected_grey = 0.299 * x[:, :1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:]
        torch.testing.assert_close(grey, expected_grey, rtol=1e-6, atol=1e-7)


    def test_gradcheck_every_output_and_subsets(self) -> None:
        x, angle = _inputs()
        x.requires_grad_()
        w = projection_weights(angle, "band_ratio").requires_grad_()

        def run(a, b):
            return image_logs(a, b, 1 / 255, 1e-3)

        assert torch.autograd.gradcheck(run, (x, w))
        assert torch.autograd.gradgradcheck(run, (x, w))
        for keep in (0, 1, 2):  # one output only: the others' gradients are None
            assert torch.autograd.gradcheck(lambda a, b, k=keep: run(a, b)[k], (x, w))


    def test_first_order_backward_equals_autograd_of_the_public_path(self) -> None:
        # the in-place fused backward against autograd through log_image, shadow_free and the mask
        x, angle = _inputs()
        w = projection_weights(angle, "band_ratio")
        gs = [torch.randn(2, 1, 5, 6, dtype=torch.float64) for _ in range(3)]
        xa = x.clone().requires_grad_()
        grey, f, sf = image_logs(xa, w, 1 / 255, 1e-3)
        (ga,) = torch.autograd.grad((grey * gs[0] + f * gs[1] + sf * gs[2]).sum(), xa)
        xb = x.clone().requires_grad_()
        grey_b = 0.299 * xb[:, :1] + 0.587 * xb[:, 1:2] + 0.114 * xb[:, 2:]
        ref = grey_b * gs[0] + log_image(xb) * gs[1] + shadow_free(xb, angle) * gs[2]
        (gb,) = torch.autograd.grad(ref.sum(), xb)
        torch.testing.assert_close(ga, gb, rtol=1e-12, atol=1e-12)
