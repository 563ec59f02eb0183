"""IlluminationInvariant end to end: composition, achromatic fallback, learnable parameters, state."""

from __future__ import annotations

import copy
import pickle
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from bench import make_bench_scene
from synthetic import make_scene, make_sequence

import illuminv_torch as il
from illuminv_torch import (
    AngleSearch,
    FusionSettings,
    IlluminationInvariant,
    WienerSettings,
    invariant_angle,
    wiener_decompose,
)
from illuminv_torch._chunks import chunk_sizes
from illuminv_torch.chromaticity import shadow_free
from illuminv_torch.fusion import DEFAULT_SHADOW_FREE_WEIGHT, brightness_mask, fuse, standardize
from illuminv_torch.layer import DEFAULT_CUTOFF


def _gp_night(shared_data, index: int = 50) -> torch.Tensor:
    path = (
        shared_data
        / "gardens_point"
        / "PR_bench"
        / "GardensPointWalking"
        / "night_right"
        / f"Image{index:03d}.jpg"
    )
    rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    rgb = cv2.resize(rgb, (320, 180), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255


class TestIlluminationInvariant:
    @pytest.mark.parametrize("output", ["fused", "nu", "shadow_free"])
    def test_smoke_outputs(self, output):
        out = IlluminationInvariant(output=output)(torch.rand(2, 3, 30, 40))
        assert out.shape == (2, 1, 30, 40) and out.dtype == torch.float32 and torch.isfinite(out).all()

    def test_all_fields_compose_as_eq14(self):
        # the paper preset: lam = 0.5 px, eq. 14 on standardised terms
        img = make_scene(0).image.double()
        res = IlluminationInvariant(wiener=WienerSettings(lam=0.5), output="all", fusion=FusionSettings(normalize=True))(img)
        assert res.chroma.shape == (1, 2, 64, 96) and res.angle.shape == (1,)
        assert torch.allclose(res.nu, 2 * res.f - res.mu_x - res.mu_y, atol=1e-12)
        expected = fuse(res.nu, shadow_free(img, res.angle), brightness_mask(img, 0.1))
        assert torch.allclose(res.fused, expected, atol=1e-10)
        assert not bool(res.achromatic[0])

    def test_default_fields_compose_as_trust_fusion(self):
        # the default: lambda from the cut-off in cycles per image width, I' added in log units, output standardised
        # six materials, no shadow evidence (tests/test_shadow_field.py): nu of the plain log image, no I'
        img = make_scene(0).image.double()
        res = IlluminationInvariant(output="all")(img)
        lam = (2 * np.sin(np.pi * DEFAULT_CUTOFF / img.shape[-1])) ** 2
        assert torch.allclose(res.nu, wiener_decompose(img, lam=lam).nu, atol=1e-10)
        assert float(res.trust[0]) == 0.0
        assert torch.allclose(res.fused, standardize(res.nu), atol=1e-10)
        # one shadowed surface: I' enters with the trust the layer used (1 for the trusted angle, times the evidence)
        img = make_bench_scene(9100, "narrow", 75, height=96, width=128, materials=1).image.double()
        res = IlluminationInvariant(output="all")(img)
        assert float(res.trust[0]) > 0.5
        assert torch.allclose(res.nu, 2 * res.f - res.mu_x - res.mu_y, atol=1e-10)
        sf = shadow_free(img, res.angle)
        mixed = res.nu + DEFAULT_SHADOW_FREE_WEIGHT * res.trust[0] * brightness_mask(img, 0.1) * (sf - sf.mean())
        assert torch.allclose(res.fused, standardize(mixed), atol=1e-8)
        spread = float(mixed.std(unbiased=False))
        assert abs(float(res.fused.mean())) < 1e-9
        assert float(res.fused.std(unbiased=False)) == pytest.approx(spread / np.sqrt(spread**2 + 1e-4))  # floor 0.01

    def test_cutoff_is_scale_free(self):
        # the same scene at two widths: the default nu of the larger, area-averaged down, matches the smaller's
        # nu far better than a fixed lambda in pixels does
        big = torch.nn.functional.interpolate(make_scene(0).image.double(), scale_factor=4, mode="bilinear")
        small = torch.nn.functional.avg_pool2d(big, 4)

        def mismatch(layer):
            down = torch.nn.functional.avg_pool2d(layer(big), 4)
            return float((down - layer(small)).square().mean() / layer(small).square().mean())

        assert mismatch(IlluminationInvariant(output="nu")) < 0.5 * mismatch(
            IlluminationInvariant(wiener=WienerSettings(lam=0.002), output="nu")
        )

    def test_trust_zero_gives_nu_alone(self):
        # one shadowed surface each (shadow evidence on, so I' enters where the trust is 1)
        img = torch.cat(
            [make_bench_scene(9100 + s, "measured+ccm", 75, height=96, width=128, materials=1).image.double() for s in range(2)]
        )
        nu = IlluminationInvariant(output="nu")(img)
        layer = IlluminationInvariant(fusion=FusionSettings(weights=(1.0, 0.25)))
        out = layer(img, trust=torch.tensor([0.0, 1.0], dtype=torch.float64))
        assert torch.allclose(out[:1], standardize(nu[:1]), atol=1e-10)
        assert not torch.allclose(out[1:], standardize(nu[1:]), atol=1e-3)
        assert torch.allclose(out[1:], layer(img[1:]), atol=1e-10)
        # the default weight of I' is 0.25: the default layer is that layer
        default = IlluminationInvariant()(img, trust=torch.tensor([0.0, 1.0], dtype=torch.float64))
        assert torch.allclose(default, out, atol=1e-10)

    def test_fixed_angle_equals_manual_pipeline(self):
        img = torch.rand(2, 3, 24, 36, dtype=torch.float64) * 0.8 + 0.1
        out = IlluminationInvariant(fixed_angle=121.0, wiener=WienerSettings(lam=0.5), fusion=FusionSettings(normalize=True))(img)
        nu = wiener_decompose(img).nu
        expected = fuse(nu, shadow_free(img, 121.0), brightness_mask(img, 0.1))
        assert torch.allclose(out, expected, atol=1e-10)

    def test_shadow_free_output_removes_synthetic_shadow(self):
        scene = make_scene(3)
        sf = IlluminationInvariant(output="shadow_free")(scene.image)[0, 0].numpy()
        f = wiener_decompose(scene.image).f[0, 0].numpy()
        for m in np.unique(scene.labels):
            lit, dark = (scene.labels == m) & ~scene.shadow, (scene.labels == m) & scene.shadow
            step_sf = abs(np.median(sf[lit]) - np.median(sf[dark]))
            step_log = abs(np.median(f[lit]) - np.median(f[dark]))
            assert step_sf < 0.1 * step_log

    def test_achromatic_rgb_equals_nu_path(self):
        grey = torch.rand(2, 1, 20, 30)
        rgb = grey.expand(2, 3, 20, 30)
        nu = IlluminationInvariant(output="nu")(rgb)
        out = IlluminationInvariant()(rgb)
        assert torch.allclose(out, standardize(nu), atol=1e-5)
        res = IlluminationInvariant(output="all")(rgb)
        assert bool(res.achromatic.all()) and torch.equal(res.shadow_free, torch.zeros_like(res.shadow_free))

    def test_achromatic_without_normalisation_is_exactly_nu(self):
        rgb = torch.rand(1, 1, 20, 30).expand(1, 3, 20, 30)
        out = IlluminationInvariant(fusion=FusionSettings(normalize=False))(rgb)
        assert torch.equal(out, IlluminationInvariant(output="nu")(rgb))
        out = IlluminationInvariant(wiener=WienerSettings(lam=0.5), fusion=FusionSettings(normalize=False))(rgb)
        assert torch.equal(out, IlluminationInvariant(output="nu", wiener=WienerSettings(lam=0.5))(rgb))

    def test_grey_input_equals_nu_path(self):
        grey = torch.rand(2, 1, 20, 30, dtype=torch.float64)
        out = IlluminationInvariant(wiener=WienerSettings(lam=0.5))(grey)
        assert torch.allclose(out, standardize(wiener_decompose(grey, lam=0.5).nu), atol=1e-12)
        out = IlluminationInvariant()(grey)
        assert torch.allclose(out, standardize(IlluminationInvariant(output="nu")(grey)), atol=1e-12)

    @pytest.mark.data
    def test_gardens_point_night_is_finite_and_nu_only(self, shared_data):
        night = _gp_night(shared_data)
        assert torch.equal(night[:, 0], night[:, 1])  # the dataset's night frames are grey
        out = IlluminationInvariant()(night)
        assert torch.isfinite(out).all()
        assert torch.allclose(out, standardize(IlluminationInvariant(output="nu")(night)), atol=1e-5)
        paper = IlluminationInvariant(wiener=WienerSettings(lam=0.5), fusion=FusionSettings(normalize=True))(night)
        assert torch.allclose(paper, standardize(wiener_decompose(night).nu), atol=1e-5)

    @pytest.mark.parametrize("value", [0.0, 1.0, 0.5])
    @pytest.mark.parametrize("hw", [(1, 1), (1, 7), (7, 1), (2, 2), (17, 23)])
    def test_degenerate_images_are_finite(self, value, hw):
        img = torch.full((2, 3, *hw), value, requires_grad=True)
        res = IlluminationInvariant(output="all")(img)
        for t in res:
            assert torch.isfinite(t.float()).all()
        res.fused.sum().backward()
        assert torch.isfinite(img.grad).all()

    def test_dtype_follows_input(self):
        img = torch.rand(1, 3, 16, 16)
        assert IlluminationInvariant()(img.double()).dtype == torch.float64
        half = IlluminationInvariant()(img.half())
        assert half.dtype == torch.float16
        assert torch.allclose(half.float(), IlluminationInvariant()(img.half().float()), atol=0.02)

    def test_batch_consistency(self):
        img = torch.cat([make_scene(s).image for s in range(3)])
        out = IlluminationInvariant()(img)
        for b in range(3):
            assert torch.allclose(out[b : b + 1], IlluminationInvariant()(img[b : b + 1]), atol=1e-5)

    @pytest.mark.parametrize("angle,fast", [(121.0, False), (None, True)])
    def test_gradcheck_end_to_end_learnable(self, angle, fast):
        # Fixed angle: full Jacobian check. Searched soft angle: gradcheck's fast mode (a random projection of
        # the Jacobian), since every evaluation runs the whole angle search.
        soft = AngleSearch(soft=True)
        layer = IlluminationInvariant(
            learnable=True, search=soft, fixed_angle=angle, fusion=FusionSettings(mask_sigma=0.2)
        ).double()
        names = [n for n, _ in layer.named_parameters()]
        assert sorted(names) == ["fusion.raw_fusion_weights", "fusion.raw_mask_sigma", "reflectance.raw_cutoff", "reflectance.raw_gamma"]
        img = (0.15 + 0.7 * torch.rand(1, 3, 6, 7, dtype=torch.float64)).requires_grad_()
        params = tuple(p.detach().clone().requires_grad_() for p in layer.parameters())

        def run(image, *raw):
            return torch.func.functional_call(layer, dict(zip(names, raw)), (image,))

        assert torch.autograd.gradcheck(run, (img, *params), atol=1e-6, fast_mode=fast)

    def test_gradients_reach_every_learnable_parameter(self):
        layer = IlluminationInvariant(learnable=True)
        # one shadowed surface: the shadow evidence is on, so I' (and with it M and w_I') enters the output
        layer(make_bench_scene(9100, "narrow", 75, height=96, width=128, materials=1).image).square().mean().backward()
        for name, p in layer.named_parameters():
            assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name

    def test_learnable_values_stay_in_range(self):
        layer = IlluminationInvariant(wiener=WienerSettings(lam=0.5), learnable=["lam", "mask_sigma"])
        with torch.no_grad():
            for p in layer.parameters():
                p.fill_(-1e4)  # as if an optimiser step had pushed them far below zero
        assert float(layer.value("lam").detach()) >= np.float32(1e-4)
        assert float(layer.value("mask_sigma").detach()) >= np.float32(1e-3)
        assert torch.isfinite(layer(torch.rand(1, 3, 16, 16))).all()
        layer = IlluminationInvariant(learnable=["cutoff"])
        with torch.no_grad():
            layer.reflectance.raw_cutoff.fill_(-1e4)
        assert float(layer.value("cutoff").detach()) >= np.float32(0.1)
        assert torch.isfinite(layer(torch.rand(1, 3, 16, 16))).all()

    def test_initial_learnable_values_equal_the_given_ones(self):
        layer = IlluminationInvariant(
            wiener=WienerSettings(lam=0.7, gamma=1.8), learnable=True, fusion=FusionSettings(mask_sigma=0.15, weights=(1.0, 0.5))
        )
        assert abs(float(layer.value("lam").detach()) - 0.7) < 1e-5
        assert abs(float(layer.value("gamma").detach()) - 1.8) < 1e-5
        assert abs(float(layer.value("mask_sigma").detach()) - 0.15) < 1e-5
        assert torch.allclose(layer.value("fusion_weights"), torch.tensor([1.0, 0.5]), atol=1e-5)
        img = torch.rand(1, 3, 20, 20)
        fixed = IlluminationInvariant(
            wiener=WienerSettings(lam=0.7, gamma=1.8), fusion=FusionSettings(mask_sigma=0.15, weights=(1.0, 0.5))
        )
        assert torch.allclose(layer(img), fixed(img), atol=1e-4)

    def test_state_dict_deepcopy_pickle(self):
        layer = IlluminationInvariant(wiener=WienerSettings(lam=0.9), learnable=["lam"])
        img = make_scene(2).image
        ref = layer(img)
        clone = IlluminationInvariant(wiener=WienerSettings(lam=0.5), learnable=["lam"])
        clone.load_state_dict(layer.state_dict())
        assert torch.allclose(clone(img), ref)
        assert torch.allclose(copy.deepcopy(layer)(img), ref)
        assert torch.allclose(pickle.loads(pickle.dumps(layer))(img), ref)

    def test_tracking_streams_follow_full_sweep_and_reset(self):
        video, _ = make_sequence(5, frames=8)
        tracked = IlluminationInvariant(tracking="streams", output="all")
        full = IlluminationInvariant(output="all")
        for frame in video:
            a = tracked(frame[None]).angle
            b = full(frame[None]).angle
            assert abs(float(a) - float(b)) <= 0.5
        tracker = tracked.tracker
        assert tracker.frames == 8 and tracker.angles_evaluated < 0.5 * 8 * tracker.full_sweep_cost
        tracked.reset()
        assert tracker.frames == 0 and tracker.angle.numel() == 0

    def test_tracking_sequence_mode_takes_the_batch_as_time(self):
        video, _ = make_sequence(6, frames=6)
        seq = IlluminationInvariant(tracking="sequence", output="all")
        angles = seq(video).angle
        assert angles.shape == (6,) and seq.tracker.frames == 6
        one_by_one = IlluminationInvariant(tracking="sequence", output="all")
        ref = torch.cat([one_by_one(f[None]).angle for f in video])
        assert torch.allclose(angles, ref, atol=1e-4)

    def test_tracking_state_survives_state_dict_and_deepcopy(self):
        video, _ = make_sequence(7, frames=3)
        layer = IlluminationInvariant(tracking="streams", output="all")
        layer(video[:1])
        clone = IlluminationInvariant(tracking="streams", output="all")
        clone.load_state_dict(layer.state_dict())
        copied = copy.deepcopy(layer)
        assert torch.equal(clone.tracker.angle, layer.tracker.angle)
        nxt = layer(video[1:2]).angle
        assert torch.allclose(clone(video[1:2]).angle, nxt) and torch.allclose(copied(video[1:2]).angle, nxt)

    @pytest.mark.parametrize(
        "kwargs",
        [
            {},
            {"tracking": "sequence"},
            {"tracking": "streams"},
            {"learnable": True},
            {"output": "nu"},
            {"search": AngleSearch(soft=True), "learnable": ["fusion_weights"]},
        ],
    )
    def test_chunked_batch_equals_one_pass(self, kwargs, monkeypatch):
        # a batch larger than CHUNK_BYTES runs in balanced chunks of whole images: same values, same gradients
        import illuminv_torch._chunks as chunks_module

        video, _ = make_sequence(4, frames=5)
        img = video.double()
        one = IlluminationInvariant(**kwargs).double()
        ref = one(img)
        learnable = "learnable" in kwargs
        ref_grads = torch.autograd.grad(ref.sum(), list(one.parameters())) if learnable else ()
        per_image = 3 * img.shape[-2] * img.shape[-1] * 8
        monkeypatch.setattr(chunks_module, "CHUNK_BYTES", 2 * per_image)  # 5 images -> chunks of 2, 2, 1
        chunked = IlluminationInvariant(**kwargs).double()
        stage = "_nu" if kwargs.get("output") == "nu" else "_section_iii"
        sizes, full_resolution = [], getattr(chunked, stage)
        setattr(chunked, stage, lambda **batch: sizes.append(batch["x"].shape[0]) or full_resolution(**batch))
        out = chunked(img)
        assert sizes == [2, 2, 1]
        for a, b in zip(out if isinstance(out, tuple) else (out,), ref if isinstance(ref, tuple) else (ref,)):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-12)
        if not kwargs:  # inference: the chunks write I'' straight into the output
            with torch.no_grad():
                torch.testing.assert_close(IlluminationInvariant().double()(img), ref, rtol=0, atol=1e-12)
        if learnable:
            grads = torch.autograd.grad(out.sum(), list(chunked.parameters()))
            for a, b in zip(grads, ref_grads):
                torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)
        if "tracking" in kwargs:  # the tracker saw the whole batch once, as unchunked
            assert chunked.tracker.frames == 5 and torch.equal(chunked.tracker.angle, one.tracker.angle)
            assert chunked.tracker.angles_evaluated == one.tracker.angles_evaluated

    def test_chunk_sizes(self, monkeypatch):
        import illuminv_torch._chunks as chunks_module

        # 3 x 480 x 640 float32 is 3.7 MB: 32 MiB holds 9 images, so 8 run as one and 32 as 4 x 8
        plane = 3 * 480 * 640
        assert chunk_sizes(8, plane * 4) == [8]
        assert chunk_sizes(32, plane * 4) == [8, 8, 8, 8]
        assert chunk_sizes(3, 3 * 1080 * 1920 * 4) == [1, 1, 1]  # one image is never split
        assert chunk_sizes(8, plane * 8) == [4, 4]
        assert chunk_sizes(0, plane * 4) == [0]
        monkeypatch.setattr(chunks_module, "CHUNK_BYTES", 1)
        assert chunk_sizes(3, 48) == [1, 1, 1]

    def test_achromatic_is_decided_on_the_search_pixels(self):
        from illuminv_torch.chromaticity import is_achromatic

        # grey but for rows and columns 2, 3 (mod 4): the angle search (2 x 2 blocks at every 4th row and
        # column at 512 x 512) sees no chromaticity, so the layer uses nu alone although the full image is not
        # achromatic
        x = torch.rand(1, 1, 512, 512).expand(1, 3, 512, 512).clone()
        for i in (2, 3):
            for j in (2, 3):
                x[0, :, i::4, j::4] = torch.tensor([0.9, 0.3, 0.1]).view(3, 1, 1)
        res = IlluminationInvariant(output="all")(x)
        assert bool(res.achromatic[0]) and not bool(is_achromatic(x)[0])
        assert torch.equal(res.shadow_free, torch.zeros_like(res.shadow_free))
        torch.testing.assert_close(res.fused, standardize(res.nu))
        fixed = IlluminationInvariant(output="all", fixed_angle=120.0)(x)  # the same test with a fixed angle
        assert bool(fixed.achromatic[0])

    def test_errors(self):
        with pytest.raises(ValueError, match="output must be 'fused', 'nu', 'shadow_free' or 'all'"):
            IlluminationInvariant(output="nu_only")
        with pytest.raises(ValueError, match="tracking must be 'off', 'streams' or 'sequence'"):
            IlluminationInvariant(tracking="yes")
        with pytest.raises(ValueError, match="lam must be finite and > 0"):
            IlluminationInvariant(wiener=WienerSettings(lam=-1.0))
        with pytest.raises(ValueError, match="mask_sigma must be finite and > 0"):
            IlluminationInvariant(fusion=FusionSettings(mask_sigma=0.0))
        with pytest.raises(ValueError, match="fusion_weights must be two numbers >= 0"):
            IlluminationInvariant(fusion=FusionSettings(weights=(1.0, -1.0)))
        with pytest.raises(ValueError, match="angle must be a finite number of degrees"):
            IlluminationInvariant(fixed_angle=float("nan"))
        with pytest.raises(ValueError, match=r"^fixed_angle must be a finite number of degrees or None, got True"):
            IlluminationInvariant(fixed_angle=True)
        with pytest.raises(TypeError, match="^search must be an AngleSearch, got dict$"):
            IlluminationInvariant(search={"window": 5.0})  # type: ignore[arg-type]
        with pytest.raises(TypeError, match="^histogram must be a Histogram, got int$"):
            IlluminationInvariant(histogram=64)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match=r"unknown learnable parameter\(s\) \['sigma'\]"):
            IlluminationInvariant(learnable=["sigma"])
        with pytest.raises(ValueError, match=r"chromaticity must be one of \('band_ratio', 'geometric_mean'\), got"):
            IlluminationInvariant(chromaticity="rgb")
        with pytest.raises(ValueError, match="image must have 1 or 3 channels"):
            IlluminationInvariant()(torch.rand(1, 4, 8, 8))


class TestDefaultLayerArguments:
    def test_errors(self):
        with pytest.raises(ValueError, match=r"learnable 'lam' needs lam given in pixels \(lam=\.\.\.\)"):
            IlluminationInvariant(learnable=["lam"])
        with pytest.raises(ValueError, match=r"learnable 'cutoff' needs lam=None \(lam in pixels overrides"):
            IlluminationInvariant(wiener=WienerSettings(lam=0.5), learnable=["cutoff"])
        with pytest.raises(ValueError, match=r"normalize must be 'output', True or False, got 'inputs'"):
            IlluminationInvariant(fusion=FusionSettings(normalize="inputs"))
        with pytest.raises(ValueError, match=r"cutoff must be finite and > 0, got -1"):
            IlluminationInvariant(wiener=WienerSettings(cutoff=-1))
        x = torch.rand(2, 3, 16, 16)
        with pytest.raises(ValueError, match=r"trust must be a \(2,\) tensor, got torch.Size\(\[3\]\)"):
            IlluminationInvariant()(x, trust=torch.ones(3))
        with pytest.raises(ValueError, match=r"trust is used by the trust fusion \(normalize='output'\) only"):
            IlluminationInvariant(wiener=WienerSettings(lam=0.5), fusion=FusionSettings(normalize=True))(x, trust=torch.ones(2))
        with pytest.raises(ValueError, match=r"trust must lie in \[0, 1\]"):
            IlluminationInvariant()(x, trust=torch.tensor([0.5, -0.1]))

    def test_trust_is_sliced_with_the_chunks(self, monkeypatch):
        import illuminv_torch._chunks as chunks_module

        img = torch.cat([make_scene(s).image for s in range(3)])
        trust = torch.tensor([1.0, 0.0, 0.5])
        whole = IlluminationInvariant()(img, trust=trust)
        monkeypatch.setattr(chunks_module, "chunk_sizes", lambda b, per: [1] * b)
        chunked = IlluminationInvariant()(img, trust=trust)
        assert torch.allclose(chunked, whole, atol=1e-5)


class TestAutocast:
    """bf16 autocast on the CPU (a network after the layer) does not reach the layer's numerics."""

    def test_layer_under_bf16_autocast_equals_float32(self):
        torch.manual_seed(0)
        x = torch.rand(2, 3, 48, 64)
        layer = IlluminationInvariant(output="all")
        reference = layer(x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            under = layer(x)
        for name in ("nu", "shadow_free", "fused", "angle"):
            got, want = getattr(under, name), getattr(reference, name)
            assert got.dtype == want.dtype == torch.float32 and torch.equal(got, want), name

    def test_angle_search_under_bf16_autocast(self):
        torch.manual_seed(1)
        x = torch.rand(2, 3, 48, 64)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            under = invariant_angle(x)
        assert torch.equal(under.angle, invariant_angle(x).angle)


class TestStageModules:
    def test_learnable_layer_gives_every_parameter_a_finite_nonzero_gradient(self):
        # the fusion's mask sigma and weights act where the shadow compensation finds shadow evidence: a real
        # shadow photo (the shipped sample) beside a shadow-free texture
        from illuminv_torch.data import read_image

        photo = read_image(Path(il.__file__).parent / "sample_data" / "shadow" / "27.jpg")
        photo = torch.nn.functional.interpolate(photo[None], size=(120, 160), mode="area")
        x = torch.cat([photo, torch.rand(1, 3, 120, 160)]).double()
        layer = IlluminationInvariant(learnable=True).double()
        y = layer(x)
        weight = torch.linspace(-1, 1, y.numel(), dtype=y.dtype).view_as(y)
        names = [n for n, _ in layer.named_parameters()]
        grads = torch.autograd.grad((y * weight).sum(), list(layer.parameters()))
        assert names == [
            "reflectance.raw_cutoff",
            "reflectance.raw_gamma",
            "fusion.raw_mask_sigma",
            "fusion.raw_fusion_weights",
        ]
        for name, grad in zip(names, grads):
            assert torch.isfinite(grad).all(), name
            assert float(grad.abs().min()) > 0, name

    @pytest.mark.parametrize(
        "keyword,value,fix",
        [
            ("lam", 0.5, "wiener=WienerSettings(lam=0.5)"),
            ("mask_sigma", 0.2, "fusion=FusionSettings(mask_sigma=0.2)"),
            ("window", 5.0, "search=AngleSearch(window=5.0)"),
            ("estimator", "fixed", "histogram=Histogram(estimator='fixed')"),
        ],
    )
    def test_a_settings_keyword_names_its_settings_object(self, keyword, value, fix):
        start = "IlluminationInvariant() takes stage settings as settings objects: pass "
        with pytest.raises(TypeError, match=re.escape(start + fix)):
            IlluminationInvariant(**{keyword: value})

    def test_an_unknown_keyword_is_a_plain_type_error(self):
        with pytest.raises(TypeError, match=re.escape("IlluminationInvariant() got unexpected keyword argument(s) lamda")):
            IlluminationInvariant(lamda=0.5)

    def test_forward_all_equals_the_single_outputs(self):
        x = torch.cat([make_scene(s).image for s in range(2)]).double()
        res = IlluminationInvariant().double().forward_all(x)
        torch.testing.assert_close(res.fused, IlluminationInvariant().double()(x), rtol=0, atol=1e-12)
        torch.testing.assert_close(
            res.shadow_free, IlluminationInvariant(output="shadow_free").double()(x), rtol=0, atol=1e-12
        )
        torch.testing.assert_close(res.nu, res.f * 2 - res.mu_x - res.mu_y, rtol=0, atol=1e-12)
