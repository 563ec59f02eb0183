"""Baselines from their papers, checked against SciPy / OpenCV and their defining invariances; one class per
function (smoke, cardinality, gradcheck, module equals functional, batch consistency, errors)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import ndimage

from illuminv_torch.baselines import (
    CLAHE,
    CIConvW,
    MultiScaleRetinex,
    ciconv_w,
    clahe_kornia,
    clahe_opencv,
    multiscale_retinex,
)


def _smooth_scene(seed: int = 0, h: int = 96, w: int = 128) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    small = torch.rand(1, 3, h // 8, w // 8, generator=g, dtype=torch.float64)
    return 0.1 + 0.8 * torch.nn.functional.interpolate(small, size=(h, w), mode="bilinear", align_corners=False)


class TestMultiScaleRetinex:
    def test_matches_scipy_gaussians(self):
        img = _smooth_scene()
        grey = (0.299 * img[:, 0] + 0.587 * img[:, 1] + 0.114 * img[:, 2])[0].numpy() + 1 / 255
        sigmas = (3.0, 10.0, 30.0)
        expected = np.log(grey) - sum(np.log(ndimage.gaussian_filter(grey, s, mode="reflect")) for s in sigmas) / 3
        out = multiscale_retinex(img, sigmas)[0, 0].numpy()
        assert np.abs(out - expected).max() < 0.03 * np.ptp(expected)

    def test_removes_a_smooth_illumination(self):
        img = _smooth_scene(1)
        x = torch.linspace(0, 1, img.shape[-1], dtype=torch.float64)
        lit = img * (0.2 + 0.8 * x)  # a smooth left-to-right illumination ramp
        change_log = (torch.log(lit.mean(1) + 1 / 255) - torch.log(img.mean(1) + 1 / 255)).std()
        sigmas = (4.0, 8.0, 16.0)  # surrounds small against the ramp's scale (the image is 128 px wide)
        change_msr = (multiscale_retinex(lit, sigmas) - multiscale_retinex(img, sigmas)).std()
        assert change_msr < 0.5 * change_log

    def test_rejects_bad_sigmas(self):
        with pytest.raises(ValueError, match=r"sigmas must be one or more positive numbers, got \(\)"):
            multiscale_retinex(_smooth_scene(), ())

    def test_smoke_device_dtype(self, device, dtype):
        for channels in (1, 3):
            x = torch.rand(2, channels, 20, 24, device=device, dtype=dtype)
            out = multiscale_retinex(x, (2.0, 5.0))
            assert out.shape == (2, 1, 20, 24) and out.dtype == dtype and out.device == x.device

    def test_batch_consistency(self):
        x = torch.rand(3, 3, 20, 24, dtype=torch.float64)
        torch.testing.assert_close(multiscale_retinex(x, (2.0, 5.0))[1:2], multiscale_retinex(x[1:2], (2.0, 5.0)))

    def test_gradcheck(self):
        x = (0.1 + 0.8 * torch.rand(1, 3, 5, 6, dtype=torch.float64)).requires_grad_()
        assert torch.autograd.gradcheck(lambda t: multiscale_retinex(t, (1.0, 2.0)), (x,), fast_mode=True)

    def test_module_equals_functional(self):
        x = torch.rand(2, 3, 20, 24)
        torch.testing.assert_close(
            MultiScaleRetinex((2.0, 5.0))(x), multiscale_retinex(x, (2.0, 5.0)), rtol=0, atol=0
        )

    def test_errors(self):
        with pytest.raises(ValueError, match=r"image must have 1 or 3 channels, got 2"):
            multiscale_retinex(torch.rand(1, 2, 8, 8))


class TestCIConvW:
    def test_w_matches_scipy_and_is_intensity_invariant(self):
        img = _smooth_scene(2)
        rgb = img[0].numpy()
        gcm = np.array([[0.06, 0.63, 0.27], [0.30, 0.04, -0.35], [0.34, -0.60, 0.17]])
        e, el, ell = np.einsum("oc,chw->ohw", gcm, rgb)
        w = 0.0
        for c in (e, el, ell):
            cx = ndimage.gaussian_filter(c, 1.0, order=(0, 1), mode="reflect", truncate=3.5)
            cy = ndimage.gaussian_filter(c, 1.0, order=(1, 0), mode="reflect", truncate=3.5)
            w = w + cx**2 + cy**2
        smooth_e = ndimage.gaussian_filter(e, 1.0, mode="reflect", truncate=3.5)
        logw = np.log(w / (smooth_e + 1e-5) ** 2 + 1e-5)
        expected = (logw - logw.mean()) / logw.std()
        out = ciconv_w(img)[0, 0].numpy()
        assert np.corrcoef(out.ravel(), expected.ravel())[0, 1] > 0.99
        # W is a ratio of derivatives to intensity: a global change of the illuminant's intensity cancels
        assert torch.allclose(ciconv_w(img), ciconv_w(0.3 * img), atol=0.05)

    def test_scale_is_learnable(self):
        layer = CIConvW(scale=0.5)
        layer(_smooth_scene(3).float()).square().mean().backward()
        assert layer.scale.grad is not None and torch.isfinite(layer.scale.grad) and layer.scale.grad != 0

    def test_smoke_device_dtype(self, device, dtype):
        for channels in (1, 3):
            x = torch.rand(2, channels, 16, 20, device=device, dtype=dtype)
            out = ciconv_w(x)
            assert out.shape == (2, 1, 16, 20) and out.dtype == dtype and out.device == x.device

    def test_batch_consistency(self):
        x = torch.rand(3, 3, 16, 20, dtype=torch.float64)
        torch.testing.assert_close(ciconv_w(x)[1:2], ciconv_w(x[1:2]))

    def test_gradcheck_image_and_scale(self):
        x = (0.1 + 0.8 * torch.rand(1, 3, 5, 6, dtype=torch.float64)).requires_grad_()
        scale = torch.tensor(-0.8, dtype=torch.float64, requires_grad=True)  # radius 3, away from a switch
        assert torch.autograd.gradcheck(ciconv_w, (x, scale), fast_mode=True)

    def test_module_equals_functional(self):
        x = torch.rand(2, 3, 16, 20)
        with torch.no_grad():
            torch.testing.assert_close(CIConvW(0.5)(x), ciconv_w(x, 0.5), rtol=0, atol=0)
        assert CIConvW(0.5).sigma == 2.0**0.5

    def test_errors(self):
        with pytest.raises(ValueError, match=r"image must have 1 or 3 channels, got 2"):
            ciconv_w(torch.rand(1, 2, 8, 8))


class TestCLAHE:
    def test_clahe_tracks_opencv(self):
        img = _smooth_scene(4).float() ** 2
        a, b = clahe_kornia(img), clahe_opencv(img)
        assert a.shape == b.shape == (1, 1, 96, 128)
        assert np.corrcoef(a.flatten().numpy(), b.flatten().numpy())[0, 1] > 0.95

    def test_smoke_device_dtype(self, device, dtype):
        x = torch.rand(2, 3, 32, 40, device=device, dtype=dtype)
        out = clahe_kornia(x)
        assert out.shape == (2, 1, 32, 40) and out.dtype == dtype and out.device == x.device
        assert clahe_opencv(x).shape == (2, 1, 32, 40)

    def test_batch_consistency(self):
        x = torch.rand(3, 3, 32, 40)
        torch.testing.assert_close(clahe_kornia(x)[1:2], clahe_kornia(x[1:2]))
        torch.testing.assert_close(clahe_opencv(x)[1:2], clahe_opencv(x[1:2]), rtol=0, atol=0)

    def test_module_equals_functional(self):
        x = torch.rand(2, 1, 32, 40)
        torch.testing.assert_close(CLAHE(3.0, 4)(x), clahe_kornia(x, 3.0, 4), rtol=0, atol=0)

    def test_differentiable(self):
        x = torch.rand(1, 1, 32, 32, requires_grad=True)
        clahe_kornia(x).sum().backward()
        assert x.grad is not None and torch.isfinite(x.grad).all()

    def test_errors(self):
        with pytest.raises(ValueError, match=r"image must have 1 or 3 channels, got 4"):
            clahe_kornia(torch.rand(1, 4, 8, 8))
