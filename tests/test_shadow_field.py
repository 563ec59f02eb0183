"""The shadow compensation (illuminv_torch/fusion/shadow_field.py) against rendered scenes with a known shadow, a
scene without one, the labelled real shadow photos, and the layer's own identities.

The rendered scenes are the realistic bench (tests/bench.py: spectral sensors of three families with
and without a JPEG engine, CIE daylight or Planckian sun and sky, textured materials, shot and read noise, sRGB, 8-bit,
JPEG 75 with 4:2:0 chroma); its known lit and shadowed pixels give each material's log-intensity step.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from bench import SENSOR_FAMILIES, make_bench_scene
from test_real_shadows import INPUTS, PAIRS, effect_size

from illuminv_torch import IlluminationInvariant
from illuminv_torch.data import read_image
from illuminv_torch.fusion import FusionSettings, compensate_shadows, shadow_field
from illuminv_torch.wiener import log_image

SAMPLE = Path(__file__).resolve().parents[1] / "illuminv_torch" / "sample_data" / "shadow"


def _steps(f: torch.Tensor, scene) -> np.ndarray:
    """Per material, ``|mean f(lit) - mean f(shadow)|`` over the scene's known lit and shadowed pixels."""
    image = f[0, 0].detach().numpy()
    out = []
    for m in np.unique(scene.labels):
        a, b = (scene.labels == m) & scene.lit, (scene.labels == m) & scene.shadow
        if a.sum() >= 4 and b.sum() >= 4:
            out.append(abs(image[a].mean() - image[b].mean()))
    return np.array(out)


def _compensated(scene) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    f = log_image(scene.image)
    f2, gain = compensate_shadows(f, scene.image, torch.tensor([scene.angle], dtype=torch.float32))
    return f, f2, gain


def _unshadowed_scene(seed: int) -> torch.Tensor:
    """A lawn-like surface in even light (no shadow): one chroma, a 25 % log-normal albedo texture, shading,
    noise of an 8-bit camera, sRGB, 8 bits, JPEG 75 with 4:2:0 chroma."""
    rng = np.random.default_rng(seed)
    h, w = 96, 128
    low = cv2.resize(rng.standard_normal((12, 16)), (w, h), interpolation=cv2.INTER_CUBIC)
    albedo = np.exp(0.25 * low + 0.05 * rng.standard_normal((h, w)))
    colour = rng.uniform(0.15, 0.6, 3)
    linear = np.clip(albedo[..., None] * colour * rng.uniform(0.6, 0.9) + rng.normal(0, 0.004, (h, w, 3)), 0, 1)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    ok, buf = cv2.imencode(
        ".jpg", np.round(srgb * 255).astype(np.uint8)[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 75]
    )
    assert ok
    rgb = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]
    return torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1)))[None].float() / 255.0


class TestShadowField:
    def test_lifts_the_shadow_of_one_surface(self):
        """One textured surface under a cast shadow (a lawn, a pavement), 4 scenes of each of the 6 sensor
        families: the log-intensity step between its known lit and shadowed pixels falls to a third or less in at least 80 %
        of the 24 scenes, and grows in none."""
        ratios, evidence = {}, []
        for family in SENSOR_FAMILIES:
            for k in range(4):
                scene = make_bench_scene(9100 + k, family, 75, height=96, width=128, materials=1)
                f, f2, gain = _compensated(scene)
                ratios[f"{family}/{k}"] = float(_steps(f2, scene).mean() / _steps(f, scene).mean())
                evidence.append(float(gain))
        values = np.array(list(ratios.values()))
        assert (values <= 1 / 3).mean() >= 0.8, ratios
        assert values.max() <= 1.02, ratios
        assert (np.array(evidence) > 0.5).mean() >= 0.8, evidence

    @pytest.mark.parametrize("family", ["narrow", "broad+ccm", "measured+ccm"])
    def test_never_deepens_a_shadow_among_many_materials(self, family):
        """Six materials (the bench's scenes): the evidence is mostly off there (a limit of the method: materials
        of one shadow-free chroma differ along the light too), and where it is on the steps do not grow."""
        for k in range(4):
            scene = make_bench_scene(9200 + k, family, 75)
            f, f2, gain = _compensated(scene)
            if float(gain) == 0:
                assert torch.equal(f2, f)
            assert _steps(f2, scene).mean() <= 1.02 * _steps(f, scene).mean()

    def test_leaves_an_unshadowed_surface_alone(self):
        """A textured surface in even light, 16 scenes: the sRGB curve's offset and JPEG make its chroma depend a
        little on its brightness (within-surface slopes of -0.16 to 0.15 measured here, at the foot of the
        evidence's ramp, 0.15), so the evidence stays at most 0.05 and the log image moves by at most 0.01; where
        the evidence is 0 the log image is returned exactly."""
        for seed in range(16):
            x = _unshadowed_scene(seed)
            f = log_image(x)
            f2, gain = compensate_shadows(f, x, torch.tensor([120.0]))
            assert float(gain) <= 0.05, seed
            assert float((f2 - f).abs().max()) <= 0.01, seed
            if float(gain) == 0.0:
                assert torch.equal(f2, f)

    @pytest.mark.parametrize("size", [(3, 3), (8, 11), (2, 60)])
    def test_tiny_images_get_no_evidence(self, size):
        """A few pixels per bin fit any slope (random 3 x 3 images measured evidence 1 without the floor)."""
        torch.manual_seed(0)
        x = torch.rand(16, 3, *size)
        assert float(shadow_field(x, torch.full((16,), 120.0)).evidence.max()) == 0.0
        f = log_image(x)
        assert torch.equal(compensate_shadows(f, x, torch.full((16,), 120.0))[0], f)

    def test_field_is_a_brightening_of_the_shadowed_side(self):
        scene = make_bench_scene(9100, "narrow", None, height=96, width=128, materials=1)
        result = shadow_field(scene.image, torch.tensor([scene.angle], dtype=torch.float32))
        field = result.field[0, 0].numpy()
        assert field.max() <= 0.0
        assert field[scene.shadow].mean() < field[scene.lit].mean() - 0.2  # the shadow lacks brightness
        assert 0.0 < float(result.slope) and 0.0 < float(result.r2) <= 1.0

    def test_batch_equals_one_image_at_a_time(self):
        scenes = [make_bench_scene(9100 + k, "broad", 75, height=96, width=128, materials=1) for k in range(2)]
        x = torch.cat([scenes[0].image, _unshadowed_scene(0)[:, :, :96, :128], scenes[1].image])
        angles = torch.tensor([scenes[0].angle, 120.0, scenes[1].angle], dtype=torch.float32)
        f = log_image(x)
        f2, gain = compensate_shadows(f, x, angles, torch.tensor([1.0, 1.0, 0.5]))
        for i, t in enumerate((1.0, 1.0, 0.5)):
            one, g = compensate_shadows(f[i : i + 1], x[i : i + 1], angles[i : i + 1], torch.tensor([t]))
            torch.testing.assert_close(f2[i : i + 1], one, rtol=0, atol=1e-5)
            assert float(gain[i]) == pytest.approx(float(g), abs=1e-6)

    def test_trust_scales_and_zero_trust_is_the_identity(self):
        scene = make_bench_scene(9101, "broad", 75, height=96, width=128, materials=1)
        f, angle = log_image(scene.image), torch.tensor([scene.angle], dtype=torch.float32)
        full, g1 = compensate_shadows(f, scene.image, angle)
        half, g2 = compensate_shadows(f, scene.image, angle, torch.tensor([0.5]))
        assert float(g1) > 0
        torch.testing.assert_close(half - f, 0.5 * (full - f), rtol=1e-5, atol=1e-6)
        assert float(g2) == pytest.approx(0.5 * float(g1))
        none, g0 = compensate_shadows(f, scene.image, angle, torch.zeros(1))
        assert torch.equal(none, f) and float(g0) == 0.0

    def test_gradcheck_float64(self):
        scene = make_bench_scene(9100, "narrow", None, height=24, width=32, materials=1)
        x = scene.image.double().clamp(0.02, 0.97).requires_grad_(True)
        angle = torch.tensor([scene.angle], dtype=torch.float64)
        assert (
            float(shadow_field(x.detach(), angle).evidence) > 0
        )  # the test exercises the field, not a gated-off image
        torch.autograd.gradcheck(lambda t: shadow_field(t, angle).field, (x,), eps=1e-6, atol=1e-5, fast_mode=True)

    def test_errors(self):
        x = torch.rand(2, 3, 16, 16)
        with pytest.raises(ValueError, match=r"angle must be a \(2,\) tensor of degrees"):
            shadow_field(x, 120.0)
        with pytest.raises(ValueError, match="sigma must be finite and > 0"):
            shadow_field(x, torch.zeros(2), sigma=0.0)
        with pytest.raises(ValueError, match="bins must be an integer >= 2, got 1"):
            shadow_field(x, torch.zeros(2), bins=1)
        with pytest.raises(ValueError, match="eps must be finite and > 0"):
            shadow_field(x, torch.zeros(2), eps=-1.0)
        with pytest.raises(ValueError, match="image must have 3 channels"):
            shadow_field(x[:, :1], torch.zeros(2))
        with pytest.raises(ValueError, match=r"f and image must be of one batch and size, got \(2, 1, 8, 16\)"):
            compensate_shadows(torch.zeros(2, 1, 8, 16), x, torch.zeros(2))
        with pytest.raises(ValueError, match=r"trust must be a \(2,\) tensor"):
            compensate_shadows(torch.zeros(2, 1, 16, 16), x, torch.zeros(2), torch.ones(3))


class TestLayerShadowCompensation:
    def test_settings(self):
        assert FusionSettings().resolved_shadow_compensation == 1.0
        assert FusionSettings(normalize=True).resolved_shadow_compensation == 0.0  # the paper preset: none
        assert FusionSettings(normalize=True, shadow_compensation=0.5).resolved_shadow_compensation == 0.5
        with pytest.raises(ValueError, match=r"shadow_compensation must be a number in \[0, 1\] or None, got 2"):
            FusionSettings(shadow_compensation=2)
        with pytest.raises(
            ValueError, match=r"shadow_compensation must be a number in \[0, 1\] or None, got True"
        ):
            FusionSettings(shadow_compensation=True)

    def test_fields_keep_the_wiener_identity_on_a_shadowed_surface(self):
        scene = make_bench_scene(9100, "narrow", 75, height=96, width=128, materials=1)
        layer = IlluminationInvariant(fixed_angle=scene.angle, output="all")
        plain = IlluminationInvariant(
            fixed_angle=scene.angle, output="all", fusion=FusionSettings(shadow_compensation=0)
        )
        r, p = layer(scene.image), plain(scene.image)
        torch.testing.assert_close(r.nu, 2 * r.f - r.mu_x - r.mu_y, rtol=0, atol=1e-5)
        assert float((r.f - p.f).max()) > 0.2  # the shadowed pixels were lifted
        assert _steps(r.f, scene).mean() < 0.4 * _steps(p.f, scene).mean()

    def test_grey_input_and_nu_output_are_untouched(self):
        grey = torch.rand(2, 1, 32, 40).expand(2, 3, 32, 40)
        a = IlluminationInvariant()(grey)
        b = IlluminationInvariant(fusion=FusionSettings(shadow_compensation=0))(grey)
        assert torch.equal(a, b)
        scene = make_bench_scene(9100, "narrow", 75, height=96, width=128, materials=1)
        nu = IlluminationInvariant(output="nu")(scene.image)
        torch.testing.assert_close(
            nu, IlluminationInvariant(output="all", fusion=FusionSettings(shadow_compensation=0))(scene.image).nu
        )

    def test_demo_shadow_photos_lose_their_band(self):
        """The demo's two shadow photos at its 320-px width: the default I'' has no shadow band (effect <= 0.5), where nu
        alone keeps it (> 0.5)."""
        pairs = json.loads(PAIRS.read_text())
        fused, nu = IlluminationInvariant(), IlluminationInvariant(output="nu")
        for path in sorted(SAMPLE.glob("*.jpg")):
            label = pairs[path.stem + ".png"]
            x = read_image(path, 320)[None]
            scale = 320 / read_image(path).shape[-1]
            lit, shadow = ([round(v * scale) for v in label[k]] for k in ("lit", "shadow"))
            assert effect_size(nu(x)[0, 0].numpy(), lit, shadow) > 0.5, path.name
            assert effect_size(fused(x)[0, 0].detach().numpy(), lit, shadow) <= 0.5, path.name

    def test_real_photos_never_get_a_stronger_band(self, shared_data: Path):
        """The 8 labelled DC-ShadowNet photos: the default I'' has a band no stronger than nu's on each (to 0.01),
        and none above 0.5 where the shadow evidence is on."""
        pairs = json.loads(PAIRS.read_text())
        fused, nu = IlluminationInvariant(), IlluminationInvariant(output="nu")
        for name, label in pairs.items():
            x = read_image(shared_data / INPUTS / name)[None]
            e_fused = effect_size(fused(x)[0, 0].detach().numpy(), label["lit"], label["shadow"])
            e_nu = effect_size(nu(x)[0, 0].numpy(), label["lit"], label["shadow"])
            assert e_fused <= e_nu + 0.01, (name, e_fused, e_nu)
            angle = IlluminationInvariant(output="all")(x).angle
            if float(shadow_field(x, angle).evidence) > 0.5:
                assert e_fused <= 0.5, (name, e_fused)
