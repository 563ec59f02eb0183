"""Tests of illuminv_torch.chromaticity: log-chromaticity (eq. 11-12), its mask, and the projection (eq. 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from synthetic import make_scene, true_angle

from illuminv_torch.baselines import (
    invariant_angle_from_wavelengths,
    maddern_alpha,
    maddern_angle,
    maddern_invariant,
)
from illuminv_torch.chromaticity import (
    GEOMETRIC_MEAN_BASIS,
    chromatic_pixels,
    chromaticity_mask,
    is_achromatic,
    log_chromaticity,
    mask_and_achromatic,
    projection_weights,
    shadow_free,
)


def _rand(*shape: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    return torch.rand(*shape, dtype=dtype) * 0.9 + 0.05


class TestLogChromaticity:
    def test_smoke_band_ratio(self) -> None:
        x = _rand(2, 3, 4, 5)
        chi = log_chromaticity(x)
        assert chi.shape == (2, 2, 4, 5)
        torch.testing.assert_close(chi[:, 0], torch.log(x[:, 0] / x[:, 2]))
        torch.testing.assert_close(chi[:, 1], torch.log(x[:, 1] / x[:, 2]))

    def test_geometric_mean_basis(self) -> None:
        x = _rand(1, 3, 3, 3, dtype=torch.float64)
        chi = log_chromaticity(x, chromaticity="geometric_mean")
        r = x.log() - x.log().mean(dim=1, keepdim=True)  # log over geometric mean
        expected = torch.einsum("kc,bchw->bkhw", GEOMETRIC_MEAN_BASIS, r)
        torch.testing.assert_close(chi, expected)
        u = GEOMETRIC_MEAN_BASIS
        torch.testing.assert_close(u @ u.T, torch.eye(2, dtype=torch.float64))
        torch.testing.assert_close(u @ torch.ones(3, dtype=torch.float64), torch.zeros(2, dtype=torch.float64))

    def test_intensity_and_shading_invariance(self) -> None:
        x = _rand(2, 3, 6, 6, dtype=torch.float64) * 0.5
        for kind in ("band_ratio", "geometric_mean"):
            torch.testing.assert_close(log_chromaticity(x, kind), log_chromaticity(1.7 * x, kind))

    def test_black_is_finite_zero(self) -> None:
        chi = log_chromaticity(torch.zeros(1, 3, 2, 2))
        assert torch.equal(chi, torch.zeros(1, 2, 2, 2))

    @pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
    def test_half_precision_cast_back(self, dtype: torch.dtype) -> None:
        x = _rand(1, 3, 4, 4)
        chi = log_chromaticity(x.to(dtype))
        assert chi.dtype == dtype
        torch.testing.assert_close(chi.float(), log_chromaticity(x.to(dtype).float()), atol=2e-2, rtol=2e-2)

    def test_batch_consistency(self) -> None:
        x = _rand(3, 3, 5, 5)
        torch.testing.assert_close(log_chromaticity(x)[1:2], log_chromaticity(x[1:2]))

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="3 channels"):
            log_chromaticity(torch.rand(1, 1, 4, 4))
        with pytest.raises(ValueError, match="chromaticity must be one of"):
            log_chromaticity(torch.rand(1, 3, 4, 4), chromaticity="rgb")
        with pytest.raises(ValueError, match="eps must be finite and > 0"):
            log_chromaticity(torch.rand(1, 3, 4, 4), eps=0.0)
        with pytest.raises(ValueError, match="outside"):
            log_chromaticity(torch.rand(1, 3, 4, 4) + 1.5)
        with pytest.raises(TypeError, match="floating-point"):
            log_chromaticity(torch.ones(1, 3, 4, 4, dtype=torch.uint8))

    @pytest.mark.parametrize("kind", ["band_ratio", "geometric_mean"])
    def test_gradcheck(self, kind: str) -> None:
        x = _rand(1, 3, 3, 4, dtype=torch.float64).requires_grad_()
        assert torch.autograd.gradcheck(lambda t: log_chromaticity(t, kind), (x,))


class TestChromaticityMask:
    def test_thresholds(self) -> None:
        x = torch.tensor([0.5, 0.01, 0.5, 0.99, 0.3]).view(1, 1, 1, 5).expand(1, 3, 1, 5).clone()
        x[0, 0, 0, 4] = 0.6
        mask = chromaticity_mask(x)
        assert mask.shape == (1, 1, 1, 5) and mask.dtype == x.dtype
        assert mask.flatten().tolist() == [1.0, 0.0, 1.0, 0.0, 1.0]
        assert chromaticity_mask(x, dark=0.0, saturated=1.0).sum() == 5

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="need 0 <= dark < saturated <= 1, got dark=0.5, saturated=0.4"):
            chromaticity_mask(torch.rand(1, 3, 2, 2), dark=0.5, saturated=0.4)


class TestIsAchromatic:
    def test_detects_grey_black_white_constant(self) -> None:
        grey = torch.rand(1, 1, 8, 8).expand(1, 3, 8, 8)
        const = torch.full((1, 3, 8, 8), 0.4)
        color = _rand(1, 3, 8, 8)
        batch = torch.cat([grey, torch.zeros(1, 3, 8, 8), torch.ones(1, 3, 8, 8), const, color])
        assert is_achromatic(batch).tolist() == [True, True, True, True, False]

    def test_one_pixel_and_mostly_dark(self) -> None:
        assert is_achromatic(torch.tensor([0.6, 0.3, 0.2]).view(1, 3, 1, 1)).tolist() == [False]
        x = torch.zeros(1, 3, 100, 100)
        x[..., :1, :50] = torch.tensor([0.6, 0.3, 0.2]).view(3, 1, 1)  # 0.5 % chromatic pixels
        assert is_achromatic(x).tolist() == [True]
        assert is_achromatic(x, min_fraction=0.001).tolist() == [False]

    def test_gardens_point_night_frame(self, shared_data) -> None:
        import cv2

        folder = shared_data / "gardens_point" / "PR_bench" / "GardensPointWalking"
        frames = []
        for sub in ("night_right", "day_right"):
            bgr = cv2.imread(str(folder / sub / "Image000.jpg"))
            assert bgr is not None, f"cannot read {folder / sub}"
            frames.append(torch.from_numpy(bgr[..., ::-1].copy()).permute(2, 0, 1).float()[None] / 255)
        assert is_achromatic(frames[0]).tolist() == [True]
        assert is_achromatic(frames[1]).tolist() == [False]

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="tol must be >= 0"):
            is_achromatic(torch.rand(1, 3, 2, 2), tol=-1.0)
        with pytest.raises(ValueError, match="min_fraction"):
            is_achromatic(torch.rand(1, 3, 2, 2), min_fraction=0.0)
        with pytest.raises(ValueError, match=r"min_fraction must be in \(0, 1\], got 0"):
            is_achromatic(torch.rand(2, 3, 6, 6), min_fraction=0)


class TestShadowFree:
    def test_smoke_and_formula(self) -> None:
        x = _rand(2, 3, 4, 4, dtype=torch.float64)
        chi = log_chromaticity(x)
        out = shadow_free(x, 30.0)
        assert out.shape == (2, 1, 4, 4)
        c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
        torch.testing.assert_close(out[:, 0], c * chi[:, 0] + s * chi[:, 1])
        torch.testing.assert_close(shadow_free(chi, 30.0), out)

    @pytest.mark.parametrize("kind", ["band_ratio", "geometric_mean"])
    def test_image_path_matches_numpy_in_float32(self, kind: str) -> None:
        # an RGB input is projected straight from the channel logs (one GEMM, no 2-channel chi); compare with
        # eq. 11-13 written out in float64 NumPy, including floored (black) pixels and a channels_last input
        x = torch.rand(2, 3, 17, 23)
        x[0, :, :3] = 0.0
        angles = torch.tensor([37.0, 124.5])
        log_rho = np.log(np.maximum(x.double().numpy(), 1e-3))
        if kind == "band_ratio":
            chi = log_rho[:, :2] - log_rho[:, 2:3]
        else:
            chi = np.einsum("kc,bchw->bkhw", GEOMETRIC_MEAN_BASIS.numpy(), log_rho)
        t = np.radians(angles.double().numpy()).reshape(2, 1, 1)
        expected = (np.cos(t) * chi[:, 0] + np.sin(t) * chi[:, 1])[:, None]
        for image in (x, x.contiguous(memory_format=torch.channels_last)):
            out = shadow_free(image, angles, chromaticity=kind)
            assert out.dtype == torch.float32
            np.testing.assert_allclose(out.double().numpy(), expected, rtol=1e-5, atol=2e-6)

    def test_per_image_angle_and_batch_consistency(self) -> None:
        x = _rand(3, 3, 4, 4)
        angles = torch.tensor([10.0, 95.0, 170.0])
        out = shadow_free(x, angles)
        for i in range(3):
            torch.testing.assert_close(out[i : i + 1], shadow_free(x[i : i + 1], float(angles[i])))

    def test_half_turn_flips_sign(self) -> None:
        x = _rand(1, 3, 4, 4, dtype=torch.float64)
        torch.testing.assert_close(shadow_free(x, 200.0), -shadow_free(x, 20.0))

    @pytest.mark.parametrize("kind", ["band_ratio", "geometric_mean"])
    def test_convention_on_synthetic_scene(self, kind: str) -> None:
        # At the closed-form angle the lit and shadowed pixels of each material project to the same value;
        # at theta + 90 (the illumination direction e) the step is the full illumination change.
        scene = make_scene(3)
        angle = scene.angle if kind == "band_ratio" else scene.angle_geometric_mean
        for theta, small in ((angle, True), (angle + 90.0, False)):
            img = shadow_free(scene.image.double(), theta, chromaticity=kind)[0, 0].numpy()
            for m in np.unique(scene.labels):
                lit = img[(scene.labels == m) & scene.lit].mean()
                shade = img[(scene.labels == m) & scene.shadow].mean()
                assert (abs(lit - shade) < 0.01) == small

    def test_errors(self) -> None:
        x = _rand(2, 3, 4, 4)
        with pytest.raises(ValueError, match="angle must be a float or a tensor of shape"):
            shadow_free(x, torch.zeros(3))
        with pytest.raises(ValueError, match=r"angle must be finite, got nan"):
            shadow_free(x, float("nan"))
        with pytest.raises(TypeError, match="angle must be a float"):
            shadow_free(x, "30")
        with pytest.raises(ValueError, match="2 or 3 channels"):
            shadow_free(torch.rand(1, 1, 4, 4), 30.0)

    def test_gradcheck_image_and_angle(self) -> None:
        x = _rand(2, 3, 3, 3, dtype=torch.float64).requires_grad_()
        theta = torch.tensor([20.0, 130.0], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda a, t: shadow_free(a, t), (x, theta))
        assert torch.autograd.gradcheck(lambda a, t: shadow_free(a, t, chromaticity="geometric_mean"), (x, theta))


class TestWavelengths:
    def test_closed_form_matches_synthetic_truth(self) -> None:
        rng = np.random.default_rng(0)
        for _ in range(20):
            peaks = np.array([rng.uniform(580, 650), rng.uniform(500, 560), rng.uniform(420, 480)])
            for kind in ("band_ratio", "geometric_mean"):
                got = float(invariant_angle_from_wavelengths(peaks.tolist(), kind))
                assert abs(got - true_angle(peaks, kind)) < 1e-9
        batch = torch.tensor([[610.0, 540.0, 450.0], [600.0, 530.0, 460.0]], dtype=torch.float64)
        assert invariant_angle_from_wavelengths(batch).shape == (2,)
        assert 90.0 < float(invariant_angle_from_wavelengths([610.0, 540.0, 450.0])) < 180.0

    def test_maddern_is_the_same_projection(self) -> None:
        peaks = [600.0, 540.0, 470.0]
        alpha = maddern_alpha(peaks)
        assert abs(float(alpha) - 470 * (600 - 540) / (540 * (600 - 470))) < 1e-12
        assert abs(float(maddern_angle(alpha)) - float(invariant_angle_from_wavelengths(peaks))) < 1e-9
        x = _rand(2, 3, 4, 4, dtype=torch.float64)
        a = float(alpha)
        ref = 0.5 + x[:, 1:2].log() - a * x[:, 2:3].log() - (1 - a) * x[:, 0:1].log()
        torch.testing.assert_close(maddern_invariant(x, a), ref)
        scale = math.sqrt(1 + (1 - a) ** 2)
        torch.testing.assert_close(maddern_invariant(x, a), 0.5 + scale * shadow_free(x, float(maddern_angle(a))))

    def test_maddern_gradcheck(self) -> None:
        x = _rand(2, 3, 3, 3, dtype=torch.float64).requires_grad_()
        alpha = torch.tensor([0.4, 0.5], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(maddern_invariant, (x, alpha))

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="ordered"):
            maddern_alpha([450.0, 540.0, 610.0])
        with pytest.raises(
            ValueError, match=r"peak wavelengths must have a last dimension of 3 \(R, G, B\), got \(2,\)"
        ):
            invariant_angle_from_wavelengths([610.0, 540.0])
        with pytest.raises(ValueError, match=r"peak wavelengths must be positive \(nanometres\)"):
            invariant_angle_from_wavelengths([610.0, -540.0, 450.0])
        with pytest.raises(ValueError, match="peak wavelengths must be ordered lambda_R > lambda_G > lambda_B"):
            invariant_angle_from_wavelengths([450.0, 540.0, 610.0])
        with pytest.raises(ValueError, match="positive"):
            maddern_alpha([610.0, 540.0, -450.0])
        with pytest.raises(ValueError, match="chromaticity must be one of"):
            invariant_angle_from_wavelengths([610.0, 540.0, 450.0], chromaticity="xyz")


class TestChromaticPixels:
    def test_equals_the_mask_and_the_achromatic_rule(self) -> None:
        x = torch.rand(4, 3, 9, 11)
        x[1] = x[1, :1]  # grey
        x[2] *= 0.01  # too dark
        kept, chromatic = chromatic_pixels(x, dark=0.05, saturated=0.95)
        assert kept.shape == chromatic.shape == (4, 9, 11) and kept.dtype == chromatic.dtype == torch.bool
        torch.testing.assert_close(kept.float(), chromaticity_mask(x, 0.05, 0.95)[:, 0], rtol=0, atol=0)
        spread = x.amax(dim=1) - x.amin(dim=1)
        assert torch.equal(chromatic, kept & (spread > 0.01))
        assert not chromatic[1].any() and not chromatic[2].any()
        achromatic = chromatic.flatten(1).float().mean(dim=1) < 0.01
        assert (
            achromatic.tolist()
            == is_achromatic(x, dark=0.05, saturated=0.95).tolist()
            == [False, True, True, False]
        )

    def test_mask_and_achromatic_in_one_pass(self) -> None:
        # the angle search's one-pass pair: the mask and the achromatic rule, also for NaN / Inf pixels (rejected)
        x = torch.rand(5, 3, 8, 10)
        x[1] = x[1, :1]  # grey
        x[2] *= 0.01  # too dark
        x[3, :, :, :9] = 0.5  # all but 8 of 80 pixels grey: 10 % chromatic
        x[4, 0, 0, :3] = torch.tensor([float("nan"), float("inf"), -float("inf")])
        from illuminv_torch._checks import checks_disabled

        with checks_disabled():  # NaN / Inf reach these functions only with the value checks off
            kept, achromatic = mask_and_achromatic(x, 0.05, 0.95)
            assert torch.equal(kept, chromaticity_mask(x, 0.05, 0.95)[:, 0] > 0) and not kept[4, 0, :3].any()
            assert achromatic.tolist() == is_achromatic(x, dark=0.05, saturated=0.95).tolist()
        assert achromatic.tolist() == [False, True, True, False, False]

    def test_smoke_device_dtype(self, device, dtype) -> None:
        kept, chromatic = chromatic_pixels(torch.rand(2, 3, 5, 6, device=device, dtype=dtype))
        assert kept.device == chromatic.device == torch.device(device)
        assert kept.shape == chromatic.shape == (2, 5, 6)

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="need 0 <= dark < saturated <= 1, got dark=0.9, saturated=0.1"):
            chromatic_pixels(torch.rand(1, 3, 2, 2), dark=0.9, saturated=0.1)
        with pytest.raises(ValueError, match="tol must be >= 0, got -1"):
            chromatic_pixels(torch.rand(1, 3, 2, 2), tol=-1)
        with pytest.raises(ValueError, match="3 channels"):
            chromatic_pixels(torch.rand(1, 2, 2, 2))


class TestProjectionWeights:
    def test_closed_form(self) -> None:
        angle = torch.tensor([0.0, 90.0, 45.0], dtype=torch.float64)
        r = math.sqrt(0.5)
        expected = torch.tensor([[1.0, 0.0, -1.0], [0.0, 1.0, -1.0], [r, r, -2 * r]], dtype=torch.float64)
        torch.testing.assert_close(projection_weights(angle), expected)
        d = torch.stack([torch.deg2rad(angle).cos(), torch.deg2rad(angle).sin()], -1)
        torch.testing.assert_close(projection_weights(angle, "geometric_mean"), d @ GEOMETRIC_MEAN_BASIS)
        keep = torch.tensor([True, False, True])
        assert torch.equal(projection_weights(angle, keep=keep)[1], torch.zeros(3, dtype=torch.float64))

    @pytest.mark.parametrize("kind", ["band_ratio", "geometric_mean"])
    def test_fast_image_path_equals_the_reference_projection(self, kind: str) -> None:
        # shadow_free of an image (weights on the channel logs) == eq. 13 on log_chromaticity, values and gradients
        x = _rand(2, 3, 5, 6, dtype=torch.float64).requires_grad_()
        angle = torch.tensor([33.0, 121.0], dtype=torch.float64, requires_grad=True)
        fast = shadow_free(x, angle, kind)
        ref = shadow_free(log_chromaticity(x, kind), angle)
        torch.testing.assert_close(fast, ref, rtol=0, atol=1e-14)
        g = torch.randn_like(fast)
        grads_fast = torch.autograd.grad((fast * g).sum(), (x, angle))
        grads_ref = torch.autograd.grad((ref * g).sum(), (x, angle))
        for a, b in zip(grads_fast, grads_ref):
            torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)

    def test_errors(self) -> None:
        with pytest.raises(
            ValueError, match=r"chromaticity must be one of \('band_ratio', 'geometric_mean'\), got 'x'"
        ):
            projection_weights(torch.zeros(1), "x")


class TestDeviceDtype:
    """Smoke and cardinality of every chromaticity function on each device and dtype."""

    def test_smoke(self, device, dtype) -> None:
        x = torch.rand(2, 3, 5, 6, device=device, dtype=dtype) * 0.9 + 0.05
        angle = torch.tensor([30.0, 120.0], device=device, dtype=dtype)
        for out, channels in (
            (log_chromaticity(x), 2),
            (chromaticity_mask(x), 1),
            (shadow_free(x, angle), 1),
            (shadow_free(log_chromaticity(x), angle), 1),
            (maddern_invariant(x, 0.45), 1),
        ):
            assert out.shape == (2, channels, 5, 6) and out.dtype == dtype and out.device == x.device
        assert is_achromatic(x).shape == (2,)
