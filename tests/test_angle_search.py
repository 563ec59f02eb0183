"""Tests of illuminv_torch.angle.settings, .histogram and .search: the settings, soft entropy curves and the
invariant-angle search."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from synthetic import make_scene

from illuminv_torch.angle import (
    DEFAULT_FALLBACK_ANGLE,
    DEFAULT_PRIOR,
    AngleEstimate,
    AnglePrior,
    AngleSearch,
    Histogram,
    chroma_histogram,
    entropy_curve,
    entropy_from_histogram,
    full_sweep_size,
    invariant_angle,
)
from illuminv_torch.chromaticity import shadow_free

N_SCENES = 60


def _angular_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.abs(np.asarray(a) - np.asarray(b)) % 180.0
    return np.minimum(d, 180.0 - d)


@pytest.fixture(scope="module")
def scenes() -> list:
    return [make_scene(seed) for seed in range(N_SCENES)]


@pytest.fixture(scope="module")
def scene_batch(scenes: list) -> torch.Tensor:
    return torch.cat([s.image for s in scenes])


@pytest.fixture(scope="module")
def found_default(scene_batch: torch.Tensor) -> np.ndarray:
    return invariant_angle(scene_batch).angle.numpy()


def _small(seed: int = 0, b: int = 2, h: int = 5, w: int = 6) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, 3, h, w, generator=g, dtype=torch.float64) * 0.8 + 0.1


class TestHistogram:
    def test_defaults(self) -> None:
        h = Histogram()
        assert (h.bins, h.span, h.fine_bins, h.max_pixels, h.chroma_pool) == (128, 2.0, 512, 16384, 2)
        assert (h.estimator, h.eps, h.dark, h.saturated) == ("fixed", 1e-3, 0.02, 0.98)

    def test_frozen_and_hashable(self) -> None:
        h = Histogram(bins=64)
        with pytest.raises(dataclasses.FrozenInstanceError):
            h.bins = 32  # type: ignore[misc]
        assert h == Histogram(bins=64) and hash(h) == hash(Histogram(bins=64)) and h != Histogram()

    @pytest.mark.parametrize(
        ("field", "value", "message"),
        [
            ("bins", 2, r"bins must be an int >= 4, got 2"),
            ("bins", 8.0, r"bins must be an int >= 4, got 8.0"),
            ("span", 0.0, r"span must be > 0, got 0.0"),
            ("fine_bins", 1, r"fine_bins must be an int >= 4, got 1"),
            ("max_pixels", 0, r"max_pixels must be None or an int >= 1, got 0"),
            ("max_pixels", True, r"max_pixels must be None or an int >= 1, got True"),
            (
                "chroma_pool",
                3,
                r"chroma_pool must be 1 \(every pixel\) or 2 \(2 x 2 blocks, 4:2:0 chroma\), got 3",
            ),
            ("estimator", "scott", r"estimator must be one of \('fixed', 'finlayson'\), got 'scott'"),
            ("eps", 0.0, r"eps must be finite and > 0, got 0.0"),
            ("dark", 0.99, r"need 0 <= dark < saturated <= 1, got dark=0.99, saturated=0.98"),
            ("saturated", 1.5, r"need 0 <= dark < saturated <= 1, got dark=0.02, saturated=1.5"),
        ],
    )
    def test_each_bad_field_names_itself(self, field: str, value: object, message: str) -> None:
        with pytest.raises(ValueError, match=f"^{message}$"):
            Histogram(**{field: value})


class TestAngleSearch:
    def test_defaults(self) -> None:
        s = AngleSearch()
        assert (s.step, s.coarse_step, s.refine, s.window, s.soft, s.temperature) == (
            0.5,
            2.0,
            3.5,
            3.0,
            False,
            0.01,
        )
        assert s.prior is DEFAULT_PRIOR and s.fallback_angle == 120.0
        assert full_sweep_size(s) == 105 and full_sweep_size(AngleSearch(step=1.0, coarse_step=3.0)) == 60 + 7

    def test_frozen_and_soft_is_a_bool(self) -> None:
        s = AngleSearch(soft=1)  # type: ignore[arg-type]
        assert s.soft is True
        with pytest.raises(dataclasses.FrozenInstanceError):
            s.window = 5.0  # type: ignore[misc]
        assert AngleSearch(prior=AnglePrior(100.0, 1.0)).prior == AnglePrior(100.0, 1.0)

    @pytest.mark.parametrize(
        ("fields", "message"),
        [
            ({"step": 0.0}, r"step must be a finite number > 0, got 0.0"),
            ({"coarse_step": float("inf")}, r"coarse_step must be a finite number > 0, got inf"),
            ({"window": 0.0}, r"window must be a finite number > 0, got 0.0"),
            ({"refine": -1.0}, r"refine must be a finite number > 0, got -1.0"),
            ({"temperature": True}, r"temperature must be a finite number > 0, got True"),
            ({"coarse_step": 120.0}, r"coarse_step must be <= 90 degrees, got 120.0"),
            ({"step": 5, "refine": 2}, r"step \(5\) must not exceed refine \(2\)"),
            ({"step": 5.0, "refine": 10.0, "window": 2.0}, r"step \(5.0\) must not exceed window \(2.0\)"),
            ({"fallback_angle": float("nan")}, r"fallback_angle must be a finite number of degrees, got nan"),
        ],
    )
    def test_each_bad_field_names_itself(self, fields: dict, message: str) -> None:
        with pytest.raises(ValueError, match=f"^{message}$"):
            AngleSearch(**fields)

    def test_prior_type(self) -> None:
        with pytest.raises(TypeError, match="^prior must be an AnglePrior or None, got float$"):
            AngleSearch(prior=119.3)  # type: ignore[arg-type]


class TestChromaHistogram:
    def test_shapes_and_mass(self) -> None:
        x = _small(b=3, h=8, w=8).float()
        hist = chroma_histogram(x, histogram=Histogram(bins=16, span=50.0))
        assert hist.mass.shape == (3, 16, 16)
        assert hist.center.shape == (3, 2) and hist.half_width.shape == (3,) and hist.count.shape == (3,)
        torch.testing.assert_close(hist.mass.sum(dim=(1, 2)), torch.full((3,), 64.0))
        torch.testing.assert_close(hist.count, torch.full((3,), 64.0))

    def test_masked_pixels_are_excluded(self) -> None:
        x = _small(b=1, h=4, w=4)
        x[..., :2, :] = 0.0  # half the pixels black
        hist = chroma_histogram(x, histogram=Histogram(bins=8, span=50.0))
        assert float(hist.count) == 8.0
        assert abs(float(hist.mass.sum()) - 8.0) < 1e-9

    def test_subsampling(self) -> None:
        x = _small(b=1, h=40, w=40).float()
        # 1600 pixels: s = 2 keeps at most 1600 / 4 = 400 samples; the size-following step takes s up to 4
        # while at least max_pixels / 4 samples remain
        assert (
            float(chroma_histogram(x, histogram=Histogram(max_pixels=800)).count) == 400.0
        )  # s = 2 (s = 3 would keep 196 < 200)
        assert (
            float(chroma_histogram(x, histogram=Histogram(max_pixels=400)).count) == 100.0
        )  # s = 4: 100 >= 400 / 4
        assert float(chroma_histogram(x, histogram=Histogram(max_pixels=None)).count) == 1600.0

    def test_errors(self) -> None:
        x = _small().float()
        with pytest.raises(ValueError, match="chromaticity must be one of"):
            chroma_histogram(x, "hsv")
        with pytest.raises(ValueError, match="must have shape"):
            chroma_histogram(x[0])


class TestEntropyCurve:
    @pytest.mark.parametrize("method", ["histogram", "pixels"])
    def test_smoke_device_dtype(self, device: torch.device, dtype: torch.dtype, method: str) -> None:
        x = _small(b=2, h=12, w=12).to(device=device, dtype=dtype)
        h = entropy_curve(x, torch.arange(0.0, 180.0, 30.0, device=device), method=method)
        assert h.shape == (2, 6) and h.dtype == dtype and h.device.type == device.type
        assert torch.isfinite(h).all()

    def test_shapes(self) -> None:
        x = _small(b=2).float()
        angles = torch.arange(0.0, 180.0, 30.0)
        assert entropy_curve(x, angles).shape == (2, 6)
        assert entropy_curve(x, angles, method="pixels").shape == (2, 6)
        assert entropy_curve(x, angles, histogram=Histogram(estimator="finlayson")).shape == (2, 6)
        assert entropy_curve(x, torch.rand(2, 4) * 180).shape == (2, 4)
        assert entropy_curve(x, 45.0).shape == (2, 1)

    def test_half_turn_symmetry(self) -> None:
        x = _small(b=1, h=12, w=12)
        a = torch.tensor([10.0, 75.0], dtype=torch.float64)
        for method in ("histogram", "pixels"):
            torch.testing.assert_close(
                entropy_curve(x, a, method=method), entropy_curve(x, a + 180.0, method=method)
            )

    def test_batch_consistency(self) -> None:
        x = _small(b=3, h=10, w=10)
        a = torch.arange(0.0, 180.0, 20.0, dtype=torch.float64)
        for method in ("histogram", "pixels"):
            full = entropy_curve(x, a, method=method)
            torch.testing.assert_close(full[1:2], entropy_curve(x[1:2], a, method=method))

    def test_minimum_at_invariant_angle(self) -> None:
        scene = make_scene(0)
        angles = torch.tensor([scene.angle, scene.angle + 10.0, scene.angle + 45.0, scene.angle + 90.0])
        for method in ("histogram", "pixels"):
            h = entropy_curve(scene.image, angles, method=method)[0]
            assert int(h.argmin()) == 0

    def test_radon_conserves_mass(self) -> None:
        hist = chroma_histogram(_small(b=2, h=10, w=10), histogram=Histogram(bins=16))
        from illuminv_torch.angle.histogram import _project

        proj = _project(hist.mass, torch.arange(0.0, 180.0, 7.0, dtype=torch.float64))
        torch.testing.assert_close(proj.sum(-1), hist.mass.sum(dim=(1, 2)).unsqueeze(1).expand(2, proj.shape[1]))

    def test_empty_mask_is_finite_and_flat(self) -> None:
        x = torch.zeros(1, 3, 6, 6)
        a = torch.arange(0.0, 180.0, 15.0)
        for est in ("fixed", "finlayson"):
            h = entropy_curve(x, a, histogram=Histogram(estimator=est))
            assert torch.isfinite(h).all() and float(h.max() - h.min()) == 0.0

    def test_errors(self) -> None:
        x = _small().float()
        with pytest.raises(ValueError, match="method must be one of"):
            entropy_curve(x, torch.zeros(3), method="fft")
        with pytest.raises(ValueError, match='method="pixels" computes the "fixed" estimator only'):
            entropy_curve(x, torch.zeros(3), method="pixels", histogram=Histogram(estimator="finlayson"))
        with pytest.raises(ValueError, match="angles must have shape"):
            entropy_curve(x, torch.zeros(3, 4))
        with pytest.raises(
            ValueError, match=r"angles must have shape \(A,\) or \(B, A\) with B = 2 and A >= 1, got \(3, 2\)"
        ):
            entropy_curve(x, torch.zeros(3, 2))
        with pytest.raises(ValueError, match="angles contains non-finite"):
            entropy_curve(x, torch.tensor([float("nan")]))
        with pytest.raises(ValueError, match="chromaticity must be one of"):
            entropy_curve(x, torch.zeros(3), chromaticity="hsv")

    @pytest.mark.parametrize("method", ["histogram", "pixels"])
    def test_gradcheck_image_and_angle(self, method: str) -> None:
        x = _small(b=1, h=4, w=4).requires_grad_()
        a = torch.tensor([[20.0, 70.0, 125.0]], dtype=torch.float64, requires_grad=True)
        fn = lambda img, ang: entropy_curve(img, ang, method=method, histogram=Histogram(bins=8, fine_bins=16))
        assert torch.autograd.gradcheck(fn, (x, a), atol=1e-5)

    def test_masked_pixels_never_used(self) -> None:
        # saturated pixels of any colour and black pixels are both excluded: same curves
        x = make_scene(6).image.double()
        saturated, black = x.clone(), x.clone()
        saturated[..., :10, :] = torch.tensor([1.0, 0.99, 0.3], dtype=torch.float64).view(1, 3, 1, 1)
        black[..., :10, :] = 0.0
        a = torch.arange(0.0, 180.0, 5.0, dtype=torch.float64)
        for method in ("histogram", "pixels"):
            torch.testing.assert_close(
                entropy_curve(saturated, a, method=method), entropy_curve(black, a, method=method)
            )

    def test_cached_sparse_sweep_matches_dense(self) -> None:
        from illuminv_torch.angle.histogram import sweep_entropy

        hist = chroma_histogram(_small(b=3, h=12, w=12), histogram=Histogram(bins=32))
        grid, curve = sweep_entropy(hist, 4.0)
        torch.testing.assert_close(grid, torch.arange(45, dtype=torch.float64) * 4.0, rtol=0, atol=0)
        torch.testing.assert_close(curve, entropy_from_histogram(hist, grid))

    @pytest.mark.parametrize("n_angles", [90, 92, 6])
    def test_symmetric_sparse_sweep_matches_dense(self, n_angles: int) -> None:
        # an even grid takes the quarter operator on four views of the histogram (transposed / flipped)
        from illuminv_torch.angle.histogram import sweep_entropy

        hist = chroma_histogram(_small(b=1, h=12, w=12), histogram=Histogram(bins=32))  # batch 1: quarter operator
        grid = torch.arange(n_angles, dtype=torch.float64) * (180.0 / n_angles)
        torch.testing.assert_close(sweep_entropy(hist, 180.0 / n_angles)[1], entropy_from_histogram(hist, grid))
        hist32 = chroma_histogram(_small(b=1, h=16, w=20).float())  # the default 128 bins, float32
        expected = entropy_from_histogram(hist32, grid.float())
        torch.testing.assert_close(sweep_entropy(hist32, 180.0 / n_angles)[1], expected, rtol=1e-5, atol=1e-5)

    def test_entropy_from_histogram_matches_curve(self) -> None:
        x = _small(b=2, h=9, w=9)
        a = torch.arange(0.0, 180.0, 30.0, dtype=torch.float64)
        torch.testing.assert_close(entropy_from_histogram(chroma_histogram(x), a), entropy_curve(x, a))


class TestInvariantAngle:
    def test_smoke_device_dtype(self, device: torch.device, dtype: torch.dtype) -> None:
        scene = make_scene(3)
        x = scene.image.to(device=device, dtype=dtype)
        out = invariant_angle(x)
        assert out.angle.dtype == dtype and out.angle.device.type == device.type
        assert abs(float(out.angle) - scene.angle) < 2.0 and out.confidence.shape == (1,)

    @pytest.mark.parametrize("batch", [0, 1, 3])
    def test_cardinality(self, device: torch.device, dtype: torch.dtype, batch: int) -> None:
        x = torch.rand(batch, 3, 20, 24, generator=torch.Generator().manual_seed(batch), dtype=dtype).to(device)
        full = invariant_angle(x)
        assert full.angle.shape == (batch,) and full.entropy.shape == (batch, 90) and full.angles.shape == (90,)
        window = invariant_angle(x, center=100.0)
        assert window.entropy.shape == (batch, 13) and window.angles.shape == (batch, 13)
        given = invariant_angle(x, angles=torch.arange(0.0, 180.0, 20.0))
        assert given.entropy.shape == (batch, 9) and given.achromatic.shape == (batch,)

    def test_smoke_full_sweep(self) -> None:
        x = torch.cat([make_scene(1).image, make_scene(2).image])
        out = invariant_angle(x)
        assert isinstance(out, AngleEstimate)
        assert out.angle.shape == (2,) and out.angle.dtype == torch.float32
        assert out.entropy.shape == (2, 90) and out.angles.shape == (90,)
        assert bool(((out.angle >= 0) & (out.angle < 180)).all())
        assert full_sweep_size() == 90 + 15

    def test_window_and_given_angles(self) -> None:
        scene = make_scene(4)
        win = invariant_angle(scene.image, center=scene.angle, search=AngleSearch(window=3.0))
        assert win.angles.shape == (1, 13) and win.entropy.shape == (1, 13)
        assert abs(float(win.angle) - scene.angle) < 2.0
        grid = torch.arange(0.0, 180.0, 1.0)
        given = invariant_angle(scene.image, angles=grid)
        assert given.angles.shape == (180,)
        assert float(given.angle) in grid.tolist()

    def test_resolution(self) -> None:
        # the hard estimate is not confined to the 0.5 deg grid: the parabolic fit moves it by < 0.25 deg
        x = torch.cat([make_scene(s).image for s in range(5)])
        out = invariant_angle(x)
        frac = (out.angle * 2).remainder(1.0)
        assert bool(((frac > 1e-3) & (frac < 1 - 1e-3)).any())

    def test_batch_consistency(self) -> None:
        x = torch.cat([make_scene(s).image for s in range(3)])
        torch.testing.assert_close(invariant_angle(x).angle[1:2], invariant_angle(x[1:2]).angle)

    def test_soft_close_to_hard(self, scene_batch: torch.Tensor, found_default: np.ndarray) -> None:
        soft = invariant_angle(scene_batch[:10], search=AngleSearch(soft=True)).angle.numpy()
        assert np.median(_angular_error(soft, found_default[:10])) < 0.5

    def test_soft_wraps_around(self) -> None:
        # a curve with its minimum straddling 0 / 180 deg averages to ~0, not 90
        from illuminv_torch.angle.search import _circular_soft_argmin

        grid = torch.tensor([170.0, 175.0, 179.0, 1.0, 5.0, 10.0])
        entropy = torch.tensor([1.0, 0.5, 0.0, 0.0, 0.5, 1.0])
        angle = float(_circular_soft_argmin(entropy, grid, 0.3))
        assert min(angle, 180.0 - angle) < 1e-3

    def test_soft_gradcheck(self) -> None:
        x = _small(b=1, h=4, w=4).requires_grad_()
        fn = lambda img: (
            invariant_angle(
                img,
                center=100.0,
                search=AngleSearch(step=5.0, refine=5.0, window=20.0, soft=True, temperature=0.05),
                histogram=Histogram(bins=8, fine_bins=16),
            ).angle
        )
        assert torch.autograd.gradcheck(fn, (x,), atol=1e-5)
        a = torch.tensor([30.0, 80.0, 140.0], dtype=torch.float64, requires_grad=True)
        soft = AngleSearch(soft=True, temperature=0.05)
        fn2 = lambda ang: invariant_angle(x.detach(), angles=ang, search=soft, histogram=Histogram(bins=8)).angle
        assert torch.autograd.gradcheck(fn2, (a,), atol=1e-5)

    @pytest.mark.parametrize(
        "image",
        [
            torch.zeros(1, 3, 8, 8),
            torch.ones(1, 3, 8, 8),
            torch.full((1, 3, 8, 8), 0.4),
            torch.rand(1, 1, 8, 8).expand(1, 3, 8, 8),
            torch.tensor([0.6, 0.3, 0.2]).view(1, 3, 1, 1),
        ],
        ids=["black", "white", "constant", "grey", "one-pixel"],
    )
    def test_degenerate_inputs(self, image: torch.Tensor) -> None:
        for soft in (False, True):
            for est in ("fixed", "finlayson"):
                histogram = Histogram(bins=128 if est == "fixed" else 32, estimator=est)
                out = invariant_angle(image, search=AngleSearch(soft=soft), histogram=histogram)
                assert torch.isfinite(out.angle).all() and torch.isfinite(out.entropy).all()
        # images without chromaticity get the documented fallback angle
        if image.numel() > 3:
            assert float(invariant_angle(image).angle) == DEFAULT_FALLBACK_ANGLE
            assert float(invariant_angle(image, search=AngleSearch(fallback_angle=200.0)).angle) == 20.0

    def test_estimate_reports_achromatic_images(self) -> None:
        from illuminv_torch.chromaticity import is_achromatic

        scene = make_scene(2).image  # (1, 3, 64, 96): chromatic
        grey = scene.mean(dim=1, keepdim=True).expand_as(scene)  # R = G = B
        out = invariant_angle(torch.cat([scene, grey]))
        assert out.achromatic.tolist() == [False, True]
        assert float(out.angle[1]) == DEFAULT_FALLBACK_ANGLE and float(out.angle[0]) != DEFAULT_FALLBACK_ANGLE
        # decided on the pixels the search uses: every s-th row and column (s = 2 for 3600 pixels and a budget
        # of 1800, see histogram.subsample_step)
        x = torch.rand(2, 3, 60, 60)
        x[1] = x[1, :1]  # grey ...
        x[1, :, 1::2, 1::2] = torch.tensor([0.9, 0.2, 0.1]).view(3, 1, 1)  # ... but for the odd rows and columns
        found = invariant_angle(x, histogram=Histogram(max_pixels=1800, chroma_pool=1))
        assert found.achromatic.tolist() == is_achromatic(x[:, :, ::2, ::2]).tolist()
        assert float(found.confidence[1]) == 0.0  # achromatic: no confidence
        # with 2 x 2 blocks (the default) the search sees the block means, which are chromatic here
        pooled = torch.nn.functional.avg_pool2d(x, 2)
        assert (
            invariant_angle(x, histogram=Histogram(max_pixels=1800)).achromatic.tolist()
            == is_achromatic(pooled).tolist()
        )
        assert invariant_angle(x, histogram=Histogram(max_pixels=1800, chroma_pool=1)).achromatic.tolist() == [
            False,
            True,
        ]
        every = invariant_angle(x, histogram=Histogram(max_pixels=None)).achromatic.tolist()
        assert every == is_achromatic(x).tolist() == [False, False]

    def test_half_precision(self) -> None:
        x = make_scene(5).image
        out = invariant_angle(x.half())
        assert out.angle.dtype == torch.float16
        assert abs(float(out.angle) - float(invariant_angle(x).angle)) < 1.0

    def test_errors(self) -> None:
        x = _small().float()
        with pytest.raises(ValueError, match=r"give either angles or center \(a window search\), not both"):
            invariant_angle(x, angles=torch.zeros(3), center=10.0)
        with pytest.raises(ValueError, match="center must be a float or a"):
            invariant_angle(x, center=torch.zeros(5))
        with pytest.raises(ValueError, match=r"center must be a float or a \(B,\) tensor, got shape \(3,\)"):
            invariant_angle(x, center=torch.zeros(3))
        with pytest.raises(ValueError, match="center contains non-finite"):
            invariant_angle(x, center=float("nan"))
        with pytest.raises(ValueError, match="chromaticity must be one of"):
            invariant_angle(x, chromaticity="hsv")
        with pytest.raises(ValueError, match="must have shape"):
            invariant_angle(x[0])


class TestAcceptance:
    def test_angle_within_two_degrees(
        self, scenes: list, scene_batch: torch.Tensor, found_default: np.ndarray
    ) -> None:
        truth = np.array([s.angle for s in scenes])
        rows = {
            "fixed (default)": found_default,
            "finlayson": invariant_angle(scene_batch, histogram=Histogram(estimator="finlayson")).angle.numpy(),
        }
        within = {}
        for name, found in rows.items():
            err = _angular_error(found, truth)
            within[name] = float((err <= 2.0).mean())
            print(
                f"\n{name:16s} over {len(scenes)} scenes: median {np.median(err):.2f} deg, "
                f"90th percentile {np.percentile(err, 90):.2f} deg, within 2 deg {within[name]:.0%}, "
                f"max {err.max():.1f} deg"
            )
        assert within["fixed (default)"] >= 0.9
        assert within["fixed (default)"] > within["finlayson"]

    def test_geometric_mean_kind(self, scenes: list, scene_batch: torch.Tensor) -> None:
        truth = np.array([s.angle_geometric_mean for s in scenes])
        # linear Dirac-sensor scenes, not sRGB: the plain entropy search (prior=None, the documented setting for
        # linear input; with the default sRGB prior 85 % of these 60 scenes are within 2 deg, those with angles far
        # from 119.3 deg are pulled towards it)
        found = invariant_angle(scene_batch, chromaticity="geometric_mean", search=AngleSearch(prior=None)).angle
        err = _angular_error(found.numpy(), truth)
        print(f"\ngeometric_mean, fixed: median {np.median(err):.2f} deg, within 2 deg {(err <= 2).mean():.0%}")
        assert (err <= 2.0).mean() >= 0.9

    def test_shadow_step_removed(self, scenes: list, found_default: np.ndarray) -> None:
        # I' at the found angle: lit/shadow step of every material < 10 % of its step in log intensity
        worst = 0.0
        for scene, angle in zip(scenes[:20], found_default[:20]):
            x = scene.image.double()
            inv = shadow_free(x, float(angle))[0, 0].numpy()
            log_int = x.clamp_min(1e-3).log().mean(dim=1)[0].numpy()
            for m in np.unique(scene.labels):
                lit, shade = (scene.labels == m) & scene.lit, (scene.labels == m) & scene.shadow
                step_inv = abs(inv[lit].mean() - inv[shade].mean())
                step_int = abs(log_int[lit].mean() - log_int[shade].mean())
                worst = max(worst, step_inv / step_int)
        print(f"\nworst material's invariant step / log-intensity step over 20 scenes: {worst:.3f}")
        assert worst < 0.1


def test_large_batches_run_the_fine_stage_in_chunks(monkeypatch) -> None:
    # the per-pixel stage splits the batch so that its (B, A, N) index tensor stays within _FINE_CHUNK_BYTES:
    # same angles and curves as in one pass
    import illuminv_torch.angle.histogram as histogram_module

    x = torch.cat([make_scene(s).image for s in range(5)])
    ref = invariant_angle(x)
    window_search = AngleSearch(window=2.0)
    ref_window = invariant_angle(x, center=ref.angle, search=window_search)
    monkeypatch.setattr(histogram_module, "_FINE_CHUNK_BYTES", 1)  # one image per chunk
    assert histogram_module.chunk_sizes(5, 13 * 100, histogram_module._FINE_CHUNK_BYTES) == [1] * 5
    out = invariant_angle(x)
    torch.testing.assert_close(out.angle, ref.angle, rtol=0, atol=0)
    torch.testing.assert_close(out.entropy, ref.entropy, rtol=0, atol=0)
    window = invariant_angle(x, center=ref.angle, search=window_search)
    # the window's per-pixel stage is bit-identical on some CPUs only: its batched products may take other kernels
    # for another batch size (seen on an AVX2 AMD EPYC: 4.8e-7 on entropies of ~5 nats), so a float32 rounding
    # tolerance; a chunk mixing up images or angles would differ by >= 2.4e-3 (the closest neighbouring values of
    # these curves, across angles; 1.1e-2 across images)
    torch.testing.assert_close(window.entropy, ref_window.entropy, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(window.angle, ref_window.angle, rtol=0, atol=1e-4)


def test_pixel_entropy_matches_a_numpy_reference() -> None:
    # the per-pixel "fixed" entropy against its definition written out in NumPy: every used point (weight 1,
    # inside the histogram's square) votes 1 - t and t into the 1-D bins floor(u), floor(u) + 1 of
    # u = half + (cos, sin) . (chi - centre) / width; points of weight 0 or outside the square are dropped
    import math

    from illuminv_torch.angle.histogram import ChromaHistogram, ChromaPoints, pixel_entropy

    g = torch.Generator().manual_seed(3)
    b, n, bins = 2, 300, 16
    chi = torch.randn(b, 2, n, generator=g, dtype=torch.float64) * 0.3
    weight = (torch.rand(b, 1, n, generator=g) > 0.3).to(torch.float64)
    center = torch.tensor([[0.05, -0.02], [0.0, 0.1]], dtype=torch.float64)
    half_width = torch.tensor([0.5, 0.7], dtype=torch.float64)  # some points lie outside the square
    grid = torch.tensor([[10.0, 47.5, 133.0], [0.0, 90.0, 171.25]], dtype=torch.float64)
    hist = ChromaHistogram(None, center, half_width, weight.sum(dim=(1, 2)))  # type: ignore[arg-type]
    got = pixel_entropy(ChromaPoints(chi, weight, torch.zeros(b, dtype=torch.bool)), hist, grid, bins)
    half = math.ceil(bins / math.sqrt(2.0)) + 1
    for i in range(b):
        width = 2.0 * float(half_width[i]) / bins
        dev = chi[i].numpy().T - center[i].numpy()
        used = (weight[i, 0].numpy() > 0) & (np.abs(dev) <= float(half_width[i])).all(axis=1)
        for j, theta in enumerate(np.deg2rad(grid[i].numpy())):
            u = half + dev[used] @ np.array([np.cos(theta), np.sin(theta)]) / width
            votes = np.zeros(2 * half + 2)
            np.add.at(votes, np.floor(u).astype(int), 1.0 - (u - np.floor(u)))
            np.add.at(votes, np.floor(u).astype(int) + 1, u - np.floor(u))
            p = votes[votes > 0] / votes.sum()
            assert abs(float(got[i, j]) - (-(p * np.log(p)).sum() + np.log(width))) < 1e-9


def test_refine_center_is_the_coarse_parabola() -> None:
    # the fine window of a full sweep is centred on the vertex of the parabola through the coarse minimum and
    # its neighbours: exact for a parabolic curve; the grid minimum itself at the first or last coarse angle
    from illuminv_torch.angle.search import hard_argmin, window_grid

    coarse = torch.arange(90, dtype=torch.float64) * 2.0
    curve = torch.stack([(coarse - 37.3) ** 2, (coarse - 121.9) ** 2, (coarse - 0.4) ** 2])
    center = hard_argmin(curve, coarse, 2.0)[0]
    torch.testing.assert_close(center, torch.tensor([37.3, 121.9, 0.0], dtype=torch.float64))
    grid = window_grid(center, 3.0, 0.5)
    assert grid.shape == (3, 13)
    torch.testing.assert_close(grid[:, 6], torch.tensor([37.5, 122.0, 0.0], dtype=torch.float64))
