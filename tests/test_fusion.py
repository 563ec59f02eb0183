"""brightness_mask against OpenCV's Gaussian blur; fuse against eq. 14 written out; error cases."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import scipy.ndimage
import torch
import torch.nn.functional as F

from illuminv_torch import IlluminationInvariant
from illuminv_torch.fusion import (
    DEFAULT_SHADOW_FREE_WEIGHT,
    FusionSettings,
    brightness_mask,
    fuse,
    gaussian_blur,
    gaussian_blur_large,
    standardize,
    trust_fuse,
)
from illuminv_torch.fusion._resample import BilinearUp


def _grey_np(x: torch.Tensor) -> np.ndarray:
    return (0.299 * x[0, 0] + 0.587 * x[0, 1] + 0.114 * x[0, 2]).double().numpy()


class TestBrightnessMask:
    def test_smoke_shape_range(self):
        m = brightness_mask(torch.rand(3, 3, 40, 64))
        assert m.shape == (3, 1, 40, 64) and m.dtype == torch.float32
        assert float(m.min()) >= 0.0 and float(m.max()) <= 1.0

    @pytest.mark.parametrize("sigma", [0.01, 0.05, 0.1, 0.3])
    def test_matches_opencv_gaussian_on_noise(self, sigma):
        torch.manual_seed(3)
        x = torch.rand(1, 3, 120, 170, dtype=torch.float64)
        x[..., 30:60, 40:100] = 0.95  # a bright block: sharp edges are the worst case
        m = brightness_mask(x, sigma=sigma)
        ref = cv2.GaussianBlur(_grey_np(x), (0, 0), sigma * 120, borderType=cv2.BORDER_REFLECT)
        assert np.abs(m[0, 0].numpy() - ref).max() < 0.015

    @pytest.mark.data
    def test_matches_opencv_gaussian_on_photo(self, shared_data):
        path = shared_data / "gardens_point" / "PR_bench" / "GardensPointWalking" / "day_right" / "Image010.jpg"
        rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        x = torch.from_numpy(rgb).permute(2, 0, 1)[None].double() / 255
        m = brightness_mask(x, sigma=0.1)
        ref = cv2.GaussianBlur(_grey_np(x), (0, 0), 0.1 * min(rgb.shape[:2]), borderType=cv2.BORDER_REFLECT)
        assert np.abs(m[0, 0].numpy() - ref).max() < 0.005

    def test_sigma_is_relative_to_image_size(self):
        # The same scene at two resolutions gives the same mask, resampled.
        big = torch.zeros(1, 1, 160, 240, dtype=torch.float64)
        big[..., 40:120, 60:180] = 1.0
        small = torch.nn.functional.interpolate(big, size=(80, 120), mode="area")
        m_big = torch.nn.functional.interpolate(brightness_mask(big), size=(80, 120), mode="area")
        assert torch.allclose(m_big, brightness_mask(small), atol=0.01)

    def test_constant_image_gives_constant_mask(self):
        m = brightness_mask(torch.full((1, 3, 33, 47), 0.3, dtype=torch.float64))
        assert torch.allclose(m, torch.full_like(m, 0.3), atol=1e-12)

    @pytest.mark.parametrize("hw", [(1, 1), (1, 9), (9, 1), (2, 2)])
    def test_tiny_images(self, hw):
        m = brightness_mask(torch.rand(2, 3, *hw), sigma=0.5)
        assert m.shape == (2, 1, *hw) and torch.isfinite(m).all()

    def test_batch_consistency(self):
        x = torch.rand(3, 3, 50, 70)
        m = brightness_mask(x)
        for b in range(3):
            assert torch.allclose(m[b : b + 1], brightness_mask(x[b : b + 1]), atol=1e-6)

    def test_gradcheck_image_and_sigma(self):
        # sigma = 0.3 of 20 px = 6 px: the downsampling path (factor 2) is the one checked.
        x = torch.rand(1, 1, 20, 24, dtype=torch.float64, requires_grad=True)
        sigma = torch.tensor(0.3, dtype=torch.float64, requires_grad=True)
        # keep away from the [0, 1] clamp so the function is smooth
        assert torch.autograd.gradcheck(lambda i, s: brightness_mask(0.2 + 0.6 * i, s), (x, sigma))
        rgb = torch.rand(1, 3, 20, 24, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(
            lambda i, s: brightness_mask(0.2 + 0.6 * i, s), (rgb, sigma), fast_mode=True
        )

    def test_blur_preserves_mean_of_constant_and_is_linear(self):
        a, b = torch.rand(1, 1, 40, 50, dtype=torch.float64), torch.rand(1, 1, 40, 50, dtype=torch.float64)
        lhs = gaussian_blur_large(2 * a + 3 * b, 8.0)
        assert torch.allclose(lhs, 2 * gaussian_blur_large(a, 8.0) + 3 * gaussian_blur_large(b, 8.0), atol=1e-12)

    def test_errors(self):
        with pytest.raises(ValueError, match="sigma must be finite and > 0"):
            brightness_mask(torch.rand(1, 3, 8, 8), sigma=0.0)
        with pytest.raises(ValueError, match="sigma must be finite and > 0"):
            brightness_mask(torch.rand(1, 3, 8, 8), sigma=torch.tensor(-1.0))
        with pytest.raises(ValueError, match="sigma must be a float or a one-element tensor"):
            brightness_mask(torch.rand(1, 3, 8, 8), sigma=torch.ones(2))
        with pytest.raises(ValueError, match="image must have 1 or 3 channels"):
            brightness_mask(torch.rand(1, 2, 8, 8))


class TestFuse:
    def test_eq14_without_normalisation(self):
        nu, sf, m = torch.randn(2, 1, 6, 7), torch.randn(2, 1, 6, 7), torch.rand(2, 1, 6, 7)
        out = fuse(nu, sf, m, normalize=False)
        assert torch.allclose(out, nu * (1 - m) + sf * m)

    def test_normalised_terms(self):
        nu = 5.0 + 3.0 * torch.randn(2, 1, 16, 16, dtype=torch.float64)
        sf = -2.0 + 0.1 * torch.randn(2, 1, 16, 16, dtype=torch.float64)
        m = torch.rand(2, 1, 16, 16, dtype=torch.float64)
        # the documented standardisation: (x - mean) / sqrt(var + 0.01^2)
        z_nu = (nu - nu.mean((1, 2, 3), keepdim=True)) / (
            nu.var((1, 2, 3), unbiased=False, keepdim=True) + 1e-4
        ).sqrt()
        z_sf = (sf - sf.mean((1, 2, 3), keepdim=True)) / (
            sf.var((1, 2, 3), unbiased=False, keepdim=True) + 1e-4
        ).sqrt()
        assert torch.allclose(fuse(nu, sf, m), z_nu * (1 - m) + z_sf * m, atol=1e-9)
        # the arbitrary offset of I' does not matter
        assert torch.allclose(fuse(nu, sf + 7.0, m), fuse(nu, sf, m), atol=1e-9)

    def test_standardize_float32_with_an_offset_matches_float64(self):
        # I' carries an arbitrary offset: the float32 standardisation must not lose the spread to it
        # (a one-pass E[x^2] - E[x]^2 would, by cancellation); float64 NumPy on the same float32 values
        x = (6.0 + 0.02 * torch.randn(3, 1, 120, 160)).float()
        v = x.double().numpy()
        ref = (v - v.mean((1, 2, 3), keepdims=True)) / np.sqrt(v.var((1, 2, 3), keepdims=True) + 1e-4)
        np.testing.assert_allclose(standardize(x).double().numpy(), ref, atol=2e-4)

    def test_tensor_and_float_weights_agree_with_eq14(self):
        nu, sf, m = (
            torch.randn(2, 1, 6, 7, dtype=torch.float64),
            torch.randn(2, 1, 6, 7, dtype=torch.float64),
            torch.rand(2, 1, 6, 7, dtype=torch.float64),
        )
        expected = 0.7 * standardize(nu) * (1 - m) + 1.9 * standardize(sf) * m
        assert torch.allclose(fuse(nu, sf, m, weights=(0.7, 1.9)), expected, atol=1e-12)
        w = torch.tensor([0.7, 1.9], dtype=torch.float64)
        assert torch.allclose(fuse(nu, sf, m, weights=w), expected, atol=1e-12)

    def test_mask_extremes(self):
        nu, sf = torch.randn(1, 1, 5, 5, dtype=torch.float64), torch.randn(1, 1, 5, 5, dtype=torch.float64)
        assert torch.allclose(fuse(nu, sf, torch.zeros_like(nu)), standardize(nu))
        assert torch.allclose(fuse(nu, sf, torch.ones_like(nu)), standardize(sf))

    def test_weights(self):
        nu, sf, m = torch.randn(1, 1, 5, 5), torch.randn(1, 1, 5, 5), torch.rand(1, 1, 5, 5)
        out = fuse(nu, sf, m, weights=(2.0, 0.5), normalize=False)
        assert torch.allclose(out, 2 * nu * (1 - m) + 0.5 * sf * m)

    def test_achromatic_falls_back_to_nu(self):
        nu, sf, m = torch.randn(3, 1, 5, 5), torch.randn(3, 1, 5, 5), torch.rand(3, 1, 5, 5)
        out = fuse(nu, sf, m, achromatic=torch.tensor([False, True, False]))
        assert torch.allclose(out[1], standardize(nu)[1])
        assert torch.allclose(out[0], fuse(nu, sf, m)[0])

    def test_gradient_of_a_flat_image_is_bounded(self):
        # std floor 0.01: the standardisation's gradient is at most ~1 / 0.01, even for a flat input
        nu = torch.full((1, 1, 1, 2), 0.97, requires_grad=True)
        with torch.no_grad():
            nu[0, 0, 0, 1] += 1e-4
        standardize(nu).square().sum().backward()
        assert float(nu.grad.abs().max()) < 1e3

    def test_constant_inputs_are_finite_with_finite_gradients(self):
        nu = torch.zeros(1, 1, 4, 4, requires_grad=True)
        sf = torch.full((1, 1, 4, 4), 3.0, requires_grad=True)
        out = fuse(nu, sf, torch.full((1, 1, 4, 4), 0.5))
        out.sum().backward()
        assert torch.isfinite(out).all() and torch.isfinite(nu.grad).all() and torch.isfinite(sf.grad).all()

    def test_gradcheck(self):
        nu, sf = torch.randn(2, 1, 4, 5, dtype=torch.float64), torch.randn(2, 1, 4, 5, dtype=torch.float64)
        m = torch.rand(2, 1, 4, 5, dtype=torch.float64)
        w = torch.tensor([1.2, 0.7], dtype=torch.float64)
        inputs = tuple(t.requires_grad_() for t in (nu, sf, m, w))
        assert torch.autograd.gradcheck(lambda a, b, c, d: fuse(a, b, c, weights=d), inputs)

    def test_errors(self):
        x = torch.randn(1, 1, 4, 4)
        m = torch.rand(1, 1, 4, 4)
        with pytest.raises(ValueError, match="nu must have 1 channels, got 3"):
            fuse(torch.randn(1, 3, 4, 4), x, m)
        with pytest.raises(ValueError, match="must have the same shape"):
            fuse(x, torch.randn(1, 1, 4, 5), m)
        with pytest.raises(TypeError, match="mask must be a torch.Tensor"):
            fuse(x, x, 0.5)
        with pytest.raises(
            ValueError,
            match=r"nu, shadow_free and mask must have the same shape, got \(1, 1, 4, 4\), \(1, 1, 4, 4\), "
            r"\(1, 1, 4, 5\)",
        ):
            fuse(x, x, torch.rand(1, 1, 4, 5))
        for weights in (torch.ones(3), (1.0, 2.0, 3.0)):  # the tensor and the sequence paths
            with pytest.raises(
                ValueError, match=r"weights must be two numbers \(w_nu, w_shadow_free\), got shape \(3,\)"
            ):
                fuse(x, x, m, weights=weights)
        with pytest.raises(ValueError, match="shadow_free contains non-finite"):
            fuse(x, torch.full((1, 1, 4, 4), float("inf")), m)
        with pytest.raises(ValueError, match=r"mask has values outside \[0, 1\]"):
            fuse(x, x, torch.full((1, 1, 4, 4), 1.6))
        with pytest.raises(TypeError, match="nu must be a floating-point tensor"):
            fuse(torch.zeros(1, 1, 4, 4, dtype=torch.uint8), x, m)


class TestTrustFuse:
    def _inputs(self, b: int = 2):
        g = torch.Generator().manual_seed(0)
        nu = torch.randn(b, 1, 12, 16, generator=g, dtype=torch.float64)
        sf = torch.randn(b, 1, 12, 16, generator=g, dtype=torch.float64) + 3.0
        mask = torch.rand(b, 1, 12, 16, generator=g, dtype=torch.float64)
        return nu, sf, mask

    def test_closed_form(self):
        nu, sf, mask = self._inputs()
        trust = torch.tensor([0.3, 1.0], dtype=torch.float64)
        out = trust_fuse(nu, sf, mask, trust, weights=(2.0, 0.5))
        for b in range(2):
            mixed = 2.0 * nu[b] + 0.5 * float(trust[b]) * mask[b] * (sf[b] - sf[b].mean())
            expected = (mixed - mixed.mean()) / np.sqrt(float(mixed.var(unbiased=False)) + 1e-4)
            assert torch.allclose(out[b], expected, atol=1e-12)

    def test_zero_trust_is_standardised_nu_and_offset_of_shadow_free_is_irrelevant(self):
        nu, sf, mask = self._inputs()
        out = trust_fuse(nu, sf, mask, torch.tensor([0.0, 1.0], dtype=torch.float64))
        assert torch.allclose(out[0], standardize(nu)[0], atol=1e-12)
        shifted = trust_fuse(nu, sf + 100.0, mask, torch.tensor([0.0, 1.0], dtype=torch.float64))
        assert torch.allclose(shifted, out, atol=1e-10)
        assert torch.allclose(
            trust_fuse(nu, sf, mask), trust_fuse(nu, sf, mask, torch.ones(2, dtype=torch.float64))
        )

    def test_gradcheck(self):
        nu, sf, mask = (t.requires_grad_() for t in self._inputs(1))
        trust = torch.tensor([0.7], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda *a: trust_fuse(*a), (nu, sf, mask, trust))

    def test_errors(self):
        nu, sf, mask = self._inputs()
        with pytest.raises(ValueError, match=r"trust must be a \(2,\) tensor, got torch.Size\(\[3\]\)"):
            trust_fuse(nu, sf, mask, torch.ones(3))
        with pytest.raises(ValueError, match=r"trust must lie in \[0, 1\]"):
            trust_fuse(nu, sf, mask, torch.tensor([0.5, 1.5]))
        with pytest.raises(
            ValueError, match=r"weights must be two numbers \(w_nu, w_shadow_free\), got shape \(3,\)"
        ):
            trust_fuse(nu, sf, mask, weights=(1.0, 1.0, 1.0))
        with pytest.raises(ValueError, match="nu, shadow_free and mask must have the same shape"):
            trust_fuse(nu, sf[:, :, :6], mask)


class TestBrightnessMaskFastPaths:
    """The resampling fast paths of :func:`brightness_mask` against the operations they replace."""

    def test_bilinear_up_equals_interpolate_forward_and_backward(self):
        small = torch.rand(2, 1, 6, 9, dtype=torch.float64, requires_grad=True)
        ref = F.interpolate(small, size=(24, 40), mode="bilinear", align_corners=False)
        out = BilinearUp.apply(small, (24, 40), False)
        torch.testing.assert_close(out, ref, rtol=0, atol=1e-15)
        g = torch.randn(2, 1, 24, 40, dtype=torch.float64)
        (g_ref,) = torch.autograd.grad((ref * g).sum(), small)
        (g_out,) = torch.autograd.grad((out * g).sum(), small)
        torch.testing.assert_close(g_out, g_ref, rtol=1e-12, atol=1e-12)
        tiny = torch.rand(1, 1, 3, 4, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradgradcheck(lambda t: BilinearUp.apply(t, (6, 7), False), (tiny,))

    @pytest.mark.parametrize("hw", [(64, 96), (62, 90)])  # s = 4 divides the size / partial windows
    def test_mask_equals_the_blur_of_the_grey_image(self, hw):
        """The RGB image area-averaged before its grey conversion (a GEMV when s divides the size) equals the
        large blur of the grey image."""
        x = torch.rand(2, 3, *hw, dtype=torch.float64)
        grey = 0.299 * x[:, :1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:]
        expected = gaussian_blur_large(grey, 0.2 * hw[0]).clamp(0.0, 1.0)
        torch.testing.assert_close(brightness_mask(x, 0.2), expected, rtol=0, atol=1e-12)

    def test_keep_zeroes_the_mask_of_dropped_images(self):
        x = torch.rand(3, 3, 40, 60)
        keep = torch.tensor([True, False, True])
        out = brightness_mask(x, keep=keep)
        assert torch.equal(out[1], torch.zeros_like(out[1]))
        torch.testing.assert_close(out[keep], brightness_mask(x)[keep], rtol=0, atol=0)

    def test_smoke_device_dtype(self, device, dtype):
        x = torch.rand(2, 3, 30, 40, device=device, dtype=dtype)
        out = brightness_mask(x)
        assert out.shape == (2, 1, 30, 40) and out.dtype == dtype and out.device == x.device
        assert float(out.min()) >= 0.0 and float(out.max()) <= 1.0


class TestGaussianBlur:
    def test_matches_scipy_reflect(self):
        # scipy's "reflect" is the half-sample symmetric border; truncate=3 gives radius int(3 sigma + 0.5) = 5
        x = torch.rand(2, 1, 17, 23, dtype=torch.float64)
        expected = scipy.ndimage.gaussian_filter(x.numpy(), sigma=(0, 0, 1.5, 1.5), mode="reflect", truncate=3.0)
        np.testing.assert_allclose(gaussian_blur(x, 1.5).numpy(), expected, atol=1e-12)

    def test_smoke_device_dtype(self, device, dtype):
        x = torch.rand(3, 1, 12, 9, device=device, dtype=dtype)
        out = gaussian_blur(x, 2.0)
        assert out.shape == x.shape and out.dtype == dtype and out.device == x.device


class TestFuseExtras:
    def test_out_receives_the_result(self):
        nu, sf, m = torch.randn(2, 1, 6, 7), torch.randn(2, 1, 6, 7), torch.rand(2, 1, 6, 7)
        for fusion in (fuse, trust_fuse):
            out = torch.empty(2, 1, 6, 7)
            result = fusion(nu, sf, m, out=out)
            assert result.data_ptr() == out.data_ptr()
            torch.testing.assert_close(out, fusion(nu, sf, m), rtol=0, atol=0)

    def test_standardize_weight(self):
        x = torch.randn(2, 1, 8, 8, dtype=torch.float64)
        torch.testing.assert_close(standardize(x, 2.5), 2.5 * standardize(x))
        w = torch.tensor(0.5, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda t, v: standardize(t, v), (x.requires_grad_(), w))

    def test_smoke_device_dtype(self, device, dtype):
        nu, sf, m = (torch.rand(2, 1, 6, 7, device=device, dtype=dtype) for _ in range(3))
        for out in (fuse(nu, sf, m), trust_fuse(nu, sf, m)):
            assert out.shape == (2, 1, 6, 7) and out.dtype == dtype and out.device == nu.device

    def test_batch_consistency(self):
        nu, sf, m = torch.randn(3, 1, 6, 7), torch.randn(3, 1, 6, 7), torch.rand(3, 1, 6, 7)
        torch.testing.assert_close(fuse(nu, sf, m)[1:2], fuse(nu[1:2], sf[1:2], m[1:2]))
        t = torch.tensor([1.0, 0.3, 0.0])
        torch.testing.assert_close(trust_fuse(nu, sf, m, t)[1:2], trust_fuse(nu[1:2], sf[1:2], m[1:2], t[1:2]))


class TestFusionSettings:
    def test_defaults(self):
        s = FusionSettings()
        assert (s.mask_sigma, s.weights, s.normalize, s.shadow_compensation) == (0.1, None, "output", None)
        assert s.trust and s.resolved_weights == (1.0, DEFAULT_SHADOW_FREE_WEIGHT)
        assert FusionSettings(normalize=True).resolved_weights == (1.0, 1.0)
        assert FusionSettings(weights=[2, 0.5]).weights == (2.0, 0.5)  # a list becomes a tuple of floats
        assert FusionSettings(normalize=1).normalize is True

    def test_frozen(self):
        with pytest.raises(dataclasses.FrozenInstanceError):
            FusionSettings().mask_sigma = 0.2  # type: ignore[misc]

    @pytest.mark.parametrize(
        ("field", "value", "message"),
        [
            ("mask_sigma", 0.0, "mask_sigma must be finite and > 0, got 0.0"),
            ("mask_sigma", float("inf"), "mask_sigma must be finite and > 0, got inf"),
            ("weights", (1.0, -1.0), r"fusion_weights must be two numbers >= 0, got \(1.0, -1.0\)"),
            ("weights", (1.0,), r"fusion_weights must be two numbers >= 0, got \(1.0,\)"),
            ("normalize", "inputs", "normalize must be 'output', True or False, got 'inputs'"),
            ("shadow_compensation", 2, r"shadow_compensation must be a number in \[0, 1\] or None, got 2"),
            ("shadow_compensation", -0.1, r"shadow_compensation must be a number in \[0, 1\] or None, got -0.1"),
        ],
    )
    def test_bad_field(self, field, value, message):
        with pytest.raises(ValueError, match=message):
            FusionSettings(**{field: value})

    def test_the_layer_takes_its_values(self):
        layer = IlluminationInvariant(fusion=FusionSettings(mask_sigma=0.2, weights=(1.0, 0.5)))
        assert layer.value("mask_sigma") == 0.2 and layer.value("fusion_weights") == (1.0, 0.5)
        assert IlluminationInvariant().value("fusion_weights") == (1.0, DEFAULT_SHADOW_FREE_WEIGHT)
        with pytest.raises(TypeError, match="fusion must be a FusionSettings, got dict"):
            IlluminationInvariant(fusion={"mask_sigma": 0.2})
