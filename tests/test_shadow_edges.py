"""Gradient-domain shadow removal (fusion/shadow_edges.py) and its Poisson reintegration (fusion/poisson.py).

Independent references: the least-squares solution of the sparse difference system by SciPy's LSQR; the exact
inverse of the forward differences; a rendered Planckian scene (tests/synthetic.py) with a hard shadow step and
a material edge at a closed-form invariant angle; a labelled real shadow photo (tests/data/shadow_pairs.json).
"""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import torch
import torch.nn.functional as F
from synthetic import Camera, render, true_angle
from test_real_shadows import INPUTS, PAIRS, effect_size

from illuminv_torch import FusionSettings, IlluminationInvariant, shadow_free
from illuminv_torch.data import read_image
from illuminv_torch.fusion import (
    forward_differences,
    gaussian_blur,
    reintegrate,
    remove_shadow_edges,
    shadow_edge_weight,
)
from illuminv_torch.fusion.mask import gaussian_blur_gemm
from illuminv_torch.wiener import lambda_for_cutoff, log_image
from illuminv_torch.wiener.decompose import reflectance_log

# the removal on its own (the default shadow compensation off), and the layer with neither
REMOVAL = FusionSettings(shadow_removal=1.0, shadow_compensation=0.0)
PLAIN = FusionSettings(shadow_compensation=0.0)


def _lsqr_reference(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    h, w = gx.shape

    def diff(n: int) -> sp.spmatrix:
        return sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))

    a = sp.vstack([sp.kron(sp.eye(h), diff(w)), sp.kron(diff(h), sp.eye(w))]).tocsr()
    b = np.concatenate([gx[:, :-1].ravel(), gy[:-1, :].ravel()])
    u = spla.lsqr(a, b, atol=1e-14, btol=1e-14, iter_lim=20000)[0]
    return (u - u.mean()).reshape(h, w)


class TestReintegrate:
    @pytest.mark.parametrize("hw", [(1, 1), (1, 7), (6, 1), (2, 2), (9, 13)])
    def test_inverts_forward_differences(self, hw):
        f = torch.rand(2, 1, *hw, dtype=torch.float64)
        u = reintegrate(*forward_differences(f))
        torch.testing.assert_close(u, f - f.mean(dim=(-2, -1), keepdim=True), atol=1e-12, rtol=0)

    def test_matches_scipy_least_squares_of_a_non_integrable_field(self):
        torch.manual_seed(0)
        gx, gy = torch.randn(2, 1, 7, 11, dtype=torch.float64), torch.randn(2, 1, 7, 11, dtype=torch.float64)
        u = reintegrate(gx, gy)
        for b in range(2):
            ref = _lsqr_reference(gx[b, 0].numpy(), gy[b, 0].numpy())
            assert np.abs(u[b, 0].numpy() - ref).max() < 1e-9

    def test_batch_consistency_and_float32(self):
        gx, gy = torch.randn(3, 1, 10, 12), torch.randn(3, 1, 10, 12)
        u = reintegrate(gx, gy)
        for b in range(3):
            torch.testing.assert_close(u[b : b + 1], reintegrate(gx[b : b + 1], gy[b : b + 1]))
        ref = reintegrate(gx.double(), gy.double())
        assert u.dtype == torch.float32 and float((u.double() - ref).abs().max()) < 1e-4

    def test_gradcheck(self):
        gx = torch.randn(1, 1, 4, 5, dtype=torch.float64, requires_grad=True)
        gy = torch.randn(1, 1, 4, 5, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(reintegrate, (gx, gy))

    def test_errors(self):
        with pytest.raises(ValueError, match=r"grad_x and grad_y must have the same shape, got \(1, 1, 4, 5\)"):
            reintegrate(torch.zeros(1, 1, 4, 5), torch.zeros(1, 1, 5, 4))
        with pytest.raises(ValueError, match="grad_x must have 1 channels"):
            reintegrate(torch.zeros(1, 2, 4, 5), torch.zeros(1, 2, 4, 5))
        with pytest.raises(ValueError, match="grad_y contains non-finite values"):
            reintegrate(torch.zeros(1, 1, 4, 5), torch.full((1, 1, 4, 5), float("nan")))


def _step_scene() -> tuple[torch.Tensor, float, np.ndarray, np.ndarray]:
    """Two materials (left, right) of clearly different chromaticity; the top half in a hard shadow (skylight
    only, about 0.29 of the sunlit grey level); returns ``(image, true angle, labels, shadow)``."""
    rng = np.random.default_rng(5)
    h, w = 48, 64
    camera = Camera(peaks=np.array([610.0, 540.0, 450.0]), gains=np.ones(3))
    labels = (np.arange(w)[None, :] >= w // 2).astype(int).repeat(h, 0)
    shadow = np.zeros((h, w), dtype=bool)
    shadow[: h // 2] = True
    reflectance = np.array([[0.85, 0.35, 0.1], [0.15, 0.35, 0.8]])
    image = render(
        rng,
        camera,
        reflectance,
        labels,
        shadow.astype(float),
        np.ones((h, w)),
        6000.0,
        12000.0,
        0.04,
        0.005,
        0.0005,
    )
    return image.double(), true_angle(camera.peaks), labels, shadow


def _median(u: np.ndarray, where: np.ndarray) -> float:
    return float(np.median(u[where]))


class TestShadowEdges:
    def test_removes_a_shadow_step_and_keeps_the_material_edge(self):
        image, angle, labels, shadow = _step_scene()
        f = log_image(image)
        removed = remove_shadow_edges(f, shadow_free(image, angle), shadow_free(image, angle - 90))[0, 0].numpy()
        f = f[0, 0].numpy()
        rows = np.arange(f.shape[0])[:, None].repeat(f.shape[1], 1)
        cols = np.arange(f.shape[1])[None, :].repeat(f.shape[0], 0)
        away = (np.abs(rows - f.shape[0] // 2) > 4) & (np.abs(cols - f.shape[1] // 2) > 4)  # off both edges
        for m in (0, 1):
            lit, dark = away & (labels == m) & ~shadow, away & (labels == m) & shadow
            step_f = _median(f, lit) - _median(f, dark)
            assert step_f > 0.5  # the scene really has a shadow step (0.77 and 1.25 in log units)
            assert abs(_median(removed, lit) - _median(removed, dark)) < 0.15 * step_f
        lit = away & ~shadow
        edge_f = _median(f, lit & (labels == 0)) - _median(f, lit & (labels == 1))
        edge = _median(removed, lit & (labels == 0)) - _median(removed, lit & (labels == 1))
        # the material edge stays (same sign, at least 80 %); it may grow: the two materials' shadow steps differ
        # (0.77 vs 1.25, the sky is blue), and the least-squares reintegration spreads that between the halves
        assert abs(edge_f) > 0.1 and edge * edge_f > 0 and abs(edge) > 0.8 * abs(edge_f)
        assert abs(removed.mean() - f.mean()) < 1e-9  # the mean of f is kept

    def test_weight_marks_the_shadow_edge_not_the_material_edge(self):
        image, angle, _, _ = _step_scene()
        s = shadow_edge_weight(log_image(image), shadow_free(image, angle), shadow_free(image, angle - 90))[
            0, 0
        ].numpy()
        h, w = s.shape
        assert s[h // 2 - 2 : h // 2 + 1, 4:-4].min() > 0.5  # along the shadow boundary (rows 23 / 24)
        assert s[h // 2 + 6 :, w // 2 - 1 : w // 2 + 1].max() < 0.1  # along the lit part of the material edge
        assert float(s.min()) >= 0 and float(s.max()) <= 1

    def test_zero_trust_returns_f_and_batches_agree(self):
        torch.manual_seed(1)
        f, sf = (
            torch.randn(3, 1, 12, 14, dtype=torch.float64),
            0.1 * torch.randn(3, 1, 12, 14, dtype=torch.float64),
        )
        light = 0.7 * f + 0.05 * torch.randn(3, 1, 12, 14, dtype=torch.float64)  # chroma moving with f
        assert torch.equal(remove_shadow_edges(f, sf, light, torch.zeros(3, dtype=torch.float64)), f)
        trust = torch.tensor([1.0, 0.0, 0.5], dtype=torch.float64)
        out = remove_shadow_edges(f, sf, light, trust)
        for b in range(3):
            one = remove_shadow_edges(f[b : b + 1], sf[b : b + 1], light[b : b + 1], trust[b : b + 1])
            torch.testing.assert_close(out[b : b + 1], one)
        full = remove_shadow_edges(f, sf, light)
        torch.testing.assert_close(full, remove_shadow_edges(f, sf, light, torch.ones(3).double()))
        assert not torch.allclose(out[2], full[2])  # trust scales the removal

    def test_the_sign_of_the_light_change_decides(self):
        # the same edges with the chroma moving against f (darker side warmer: a material, not a shadow)
        torch.manual_seed(4)
        f, sf = (
            torch.randn(1, 1, 12, 14, dtype=torch.float64),
            0.05 * torch.randn(1, 1, 12, 14, dtype=torch.float64),
        )
        assert float(shadow_edge_weight(f, sf, 0.7 * f).max()) > 0.5
        assert float(shadow_edge_weight(f, sf, -0.7 * f).max()) == 0.0

    def test_gradcheck(self):
        torch.manual_seed(2)
        f = torch.randn(1, 1, 7, 8, dtype=torch.float64, requires_grad=True)
        sf = (0.1 * torch.randn(1, 1, 7, 8, dtype=torch.float64)).requires_grad_()
        light = (0.5 * f.detach() + 0.1 * torch.randn(1, 1, 7, 8, dtype=torch.float64)).requires_grad_()
        assert torch.autograd.gradcheck(lambda a, b, c: remove_shadow_edges(a, b, c, sigma=0.05), (f, sf, light))

    def test_flat_input_is_finite_with_finite_gradients(self):
        f, sf, light = (torch.zeros(2, 1, 9, 9, dtype=torch.float64, requires_grad=True) for _ in range(3))
        out = remove_shadow_edges(f, sf, light)
        out.square().sum().backward()
        assert torch.isfinite(out).all() and all(torch.isfinite(t.grad).all() for t in (f, sf, light))

    def test_errors(self):
        f = torch.zeros(2, 1, 6, 6)
        with pytest.raises(ValueError, match=r"f, shadow_free and light must have the same shape"):
            remove_shadow_edges(f, f, torch.zeros(2, 1, 6, 7))
        with pytest.raises(ValueError, match="f must be at least 2x2 pixels"):
            shadow_edge_weight(torch.zeros(1, 1, 1, 6), torch.zeros(1, 1, 1, 6), torch.zeros(1, 1, 1, 6))
        with pytest.raises(ValueError, match="light must have 1 channels"):
            shadow_edge_weight(f, f, torch.zeros(2, 2, 6, 6))
        for name in ("sigma", "threshold", "ratio", "along"):
            with pytest.raises(ValueError, match=f"{name} must be finite and > 0, got 0"):
                remove_shadow_edges(f, f, f, **{name: 0})
        with pytest.raises(ValueError, match=r"trust must be a \(2,\) tensor, got torch.Size\(\[3\]\)"):
            remove_shadow_edges(f, f, f, torch.ones(3))
        with pytest.raises(ValueError, match=r"trust must lie in \[0, 1\]"):
            remove_shadow_edges(f, f, f, torch.tensor([0.5, 1.5]))


class TestLayerShadowRemoval:
    def test_module_equals_functional_pipeline(self):
        image, angle, _, _ = _step_scene()
        res = IlluminationInvariant(output="all", fixed_angle=angle, fusion=REMOVAL)(image)
        f = remove_shadow_edges(log_image(image), res.shadow_free, shadow_free(image, angle - 90))
        torch.testing.assert_close(res.f, f, atol=1e-12, rtol=0)  # the fields hold the f the Wiener stage ran on
        nu = reflectance_log(f, lambda_for_cutoff(2.3, image.shape[-1], 2.0), 2.0, "auto")
        torch.testing.assert_close(res.nu, nu, atol=1e-10, rtol=0)
        torch.testing.assert_close(
            IlluminationInvariant(fixed_angle=angle, fusion=REMOVAL)(image), res.fused
        )
        plain = IlluminationInvariant(output="all", fixed_angle=angle, fusion=PLAIN)(image)  # removal: off by default
        torch.testing.assert_close(plain.nu, IlluminationInvariant(output="nu")(image))

    def test_achromatic_images_are_untouched(self):
        grey = torch.rand(2, 1, 20, 30).expand(2, 3, 20, 30)
        torch.testing.assert_close(
            IlluminationInvariant(fusion=REMOVAL)(grey), IlluminationInvariant()(grey)
        )

    @pytest.mark.parametrize("value", [0.0, 0.5, 1.0])
    @pytest.mark.parametrize("hw", [(1, 1), (1, 7), (2, 2), (9, 11)])
    def test_degenerate_images_are_finite(self, value, hw):
        x = torch.full((1, 3, *hw), value, dtype=torch.float64)
        x[..., 0] = x[..., 0] * 0.5  # a colour edge where the image is wide enough
        x.requires_grad_()
        out = IlluminationInvariant(fixed_angle=120.0, fusion=REMOVAL)(x)
        out.sum().backward()
        assert torch.isfinite(out).all() and torch.isfinite(x.grad).all()

    def test_gradcheck_through_the_layer(self):
        image, angle, _, _ = _step_scene()
        x = image[..., 20:28, 28:36].clone().requires_grad_()  # the shadow and the material edge cross here
        layer = IlluminationInvariant(fixed_angle=angle, fusion=REMOVAL)
        with torch.no_grad():
            plain = IlluminationInvariant(fixed_angle=angle)(x)
            assert float((layer(x) - plain).abs().max()) > 0.5  # the removal acts
        assert torch.autograd.gradcheck(layer, (x,), atol=1e-5)

    def test_error(self):
        with pytest.raises(ValueError, match=r"shadow_removal must be a number in \[0, 1\], got 2"):
            IlluminationInvariant(fusion=FusionSettings(shadow_removal=2))


@pytest.mark.data
def test_real_photo_shadow_band_is_removed(shared_data):
    # 88.png: labelled before any output was looked at; not used to choose the constants (module doc)
    pair = json.loads(PAIRS.read_text())["88.png"]
    x = read_image(shared_data / INPUTS / "88.png")[None]
    plain = IlluminationInvariant(fixed_angle=120.0, fusion=PLAIN)(x)[0, 0].numpy()
    removed = IlluminationInvariant(fixed_angle=120.0, fusion=REMOVAL)(x)[0, 0].numpy()
    assert effect_size(plain, pair["lit"], pair["shadow"]) > 0.55
    assert effect_size(removed, pair["lit"], pair["shadow"]) < 0.35


class TestShadowEdgeFastPaths:
    """The GEMM blur and the shifted-maxima dilation of :mod:`~illuminv_torch.fusion.shadow_edges` against the
    operations they replace."""

    edges = importlib.import_module("illuminv_torch.fusion.shadow_edges")

    @pytest.mark.parametrize("sigma", [0.7, 2.6])
    def test_gemm_blur_equals_the_separable_convolution(self, sigma):
        maps = torch.randn(2, 3, 13, 17, dtype=torch.float64)
        ref = gaussian_blur(maps.reshape(6, 1, 13, 17), sigma).reshape(2, 3, 13, 17)
        torch.testing.assert_close(gaussian_blur_gemm(maps, sigma), ref, rtol=0, atol=1e-13)

    @pytest.mark.parametrize("radius", [1, 4, 20])  # 20: wider than the 9 x 12 image
    def test_dilation_equals_max_pool(self, radius):
        x = torch.rand(2, 1, 9, 12, dtype=torch.float64)
        if radius <= 4:  # max_pool2d pads with -inf: the window is clipped at the borders
            ref = F.max_pool2d(x, 2 * radius + 1, stride=1, padding=radius)
            torch.testing.assert_close(self.edges._dilate(x, radius), ref, rtol=0, atol=0)
        else:  # a window wider than the image: the maximum of the whole image everywhere
            assert torch.equal(self.edges._dilate(x, radius), x.amax(dim=(-2, -1), keepdim=True).expand_as(x))

    def test_smoke_device_dtype(self, device, dtype):
        f, sf, light = (torch.randn(2, 1, 12, 14, device=device, dtype=dtype) for _ in range(3))
        for out in (shadow_edge_weight(f, sf, light), remove_shadow_edges(f, sf, light), reintegrate(f, sf)):
            assert out.shape == (2, 1, 12, 14) and out.dtype == dtype and out.device == f.device
