"""illuminv_torch.to_uint8: the 8-bit keypoint output (high-pass, robust min-max, histogram equalisation)."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from scipy.ndimage import correlate1d

import illuminv_torch
from illuminv_torch import IlluminationInvariant, keypoint_image, to_uint8
from illuminv_torch.evaluation import detect_features, match_features
from illuminv_torch.evaluation import to_uint8 as to_uint8_array

ROOT = Path(__file__).resolve().parents[1]


def _texture(h: int, w: int, seed: int, channels: int = 1) -> torch.Tensor:
    """A smooth random texture in (0, 1): noise at 1/4 resolution, bilinearly upsampled."""
    g = torch.Generator().manual_seed(seed)
    small = torch.rand(1, channels, h // 4, w // 4, generator=g, dtype=torch.float64)
    return F.interpolate(small, size=(h, w), mode="bilinear", align_corners=False)


def _torch_path(x: torch.Tensor, **kwargs) -> torch.Tensor:
    """The torch path (the one CUDA tensors take): a tensor that requires grad never takes the OpenCV path."""
    return to_uint8(x.clone().requires_grad_(True), **kwargs)


class TestToUint8:
    def test_plain_matches_numpy_percentile_min_max(self):
        x = torch.randn(3, 1, 40, 50, dtype=torch.float64) * 7 - 2
        out = to_uint8(x, equalize=False, smooth=None)
        assert out.dtype == torch.uint8 and out.shape == (3, 1, 40, 50)
        for b in range(3):
            a = x[b, 0].numpy()
            lo, hi = np.percentile(a, [0.5, 99.5])
            expected = np.clip(np.rint((a - lo) * 255.0 / (hi - lo)), 0, 255)
            assert np.abs(out[b, 0].numpy().astype(int) - expected.astype(int)).max() <= 1
        # invariant to the scale and offset of the representation (up to float rounding at a half code)
        assert (to_uint8(3 * x + 5, equalize=False, smooth=None).int() - out.int()).abs().max() <= 1
        assert (to_uint8(torch.zeros(2, 1, 4, 4), smooth=None) == 0).all()
        assert np.array_equal(to_uint8_array(x[0]), out[0, 0].numpy())  # the evaluation's NumPy view

    def test_equalisation_of_known_histograms(self):
        # codes 0..255 in equal counts (low=0, high=100 keeps them): the cumulative histogram is linear, so the
        # equalisation is the identity; two levels go to 0 and 255; three levels in counts 1:2:1 go to 0, 170, 255
        full = {"low": 0, "high": 100, "clip": None}
        ramp = torch.arange(256, dtype=torch.float64).repeat(8).view(1, 1, 16, 128)
        assert torch.equal(to_uint8(ramp, **full, smooth=None), ramp.to(torch.uint8))
        assert torch.equal(
            to_uint8(ramp, low=0, high=100, clip=3, smooth=None), ramp.to(torch.uint8)
        )  # nothing to clip
        two = torch.zeros(1, 1, 10, 10, dtype=torch.float64)
        two[..., 5:, :] = 1.0
        assert set(to_uint8(two, **full, smooth=None).unique().tolist()) == {0, 255}
        three = torch.tensor([0.0, 1.0, 1.0, 2.0], dtype=torch.float64).repeat(25).view(1, 1, 10, 10)
        # equalizeHist: level v -> round(255 (C(v) - C(v0)) / (N - C(v0))), C(v0) = 25, N = 100
        assert to_uint8(three, **full, smooth=None).unique().tolist() == [0, round(255 * 50 / 75), 255]
        codes = to_uint8(ramp.pow(3), equalize=False, low=0, high=100, smooth=None)
        assert np.array_equal(
            to_uint8(ramp.pow(3), **full, smooth=None)[0, 0].numpy(), cv2.equalizeHist(codes[0, 0].numpy())
        )

    def test_contrast_limited_equalisation_closed_form(self):
        # codes 0 / 128 / 255 in shares 60 % / 1 % / 39 %; the full equalisation puts 128 at 255 * 0.01 / 0.4 = 6;
        # with clip 4 the bins are cut at 4 / 256 = 1/64 of the pixels (the 1 % bin is under it), the excess
        # e = (0.6 + 0.39 - 2/64) / 256 goes to every bin, C(0) = 1/64 + e, C(128) = C(0) + 127 e + 0.01 + e
        x = torch.zeros(1, 1, 100, 100, dtype=torch.float64)
        x.view(-1)[6000:6100] = 128 / 255
        x.view(-1)[6100:] = 1.0
        e = (0.6 + 0.39 - 2 / 64) / 256
        c0 = 1 / 64 + e
        c128 = c0 + 128 * e + 0.01
        assert to_uint8(x, low=0, high=100, clip=None, smooth=None).unique().tolist() == [0, 6, 255]
        expected = [0, round(255 * (c128 - c0) / (1 - c0)), 255]
        assert expected == [0, 127, 255]
        assert to_uint8(x, low=0, high=100, clip=4, smooth=None).unique().tolist() == expected
        assert _torch_path(x, low=0, high=100, clip=4, smooth=None).unique().tolist() == expected

    def test_equalised_output_hardly_depends_on_an_increasing_map_of_the_input(self):
        # exactly the same under an affine map; under a nonlinear increasing map the same up to the binning into
        # 256 codes before the equalisation, while the plain min-max moves by tens of codes
        x = _texture(64, 80, 3)
        ref, plain = to_uint8(x, low=0, high=100, clip=None), to_uint8(x, equalize=False, low=0, high=100)
        assert torch.equal(to_uint8(5 * x - 2, low=0, high=100, clip=None), ref)
        for f in (torch.exp, lambda v: v.pow(0.4)):
            diff = (to_uint8(f(x), low=0, high=100, clip=None).float() - ref.float()).abs()
            assert diff.mean() < 1.0 and diff.max() <= 4
            assert (to_uint8(f(x), equalize=False, low=0, high=100).float() - plain.float()).abs().mean() > 10

    def test_equalisation_lifts_contrast_in_a_dark_region(self):
        # a texture in a bright and a dim half: the plain min-max leaves the dim half at a few grey levels, the
        # equalisation gives it half of the codes
        texture = torch.rand(1, 1, 128, 128, generator=torch.Generator().manual_seed(1))
        illum = torch.ones(1, 1, 128, 128)
        illum[..., 64:] = 0.05
        image = texture * illum
        dark = slice(64, None)
        plain = to_uint8(image, equalize=False, smooth=None)[..., dark].float().std()
        equalised = to_uint8(image, smooth=None)[..., dark].float().std()
        assert equalised > 3 * plain

    def test_highpass_removes_a_smooth_illumination_before_the_8_bits(self):
        texture = torch.rand(1, 1, 96, 128, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
        ramp = torch.linspace(0, 20, 128, dtype=torch.float64).expand(1, 1, 96, 128)
        image = ramp + texture

        def corr(out):
            a, b = out.double().flatten(), texture.flatten()
            return float(torch.corrcoef(torch.stack([a, b]))[0, 1])

        assert corr(to_uint8(image, equalize=False)) < 0.2
        assert corr(to_uint8(image, equalize=False, highpass=40)) > 0.6

    @pytest.mark.parametrize("highpass", [None, 20.0, 40.0])
    @pytest.mark.parametrize(("equalize", "clip"), [(False, None), (True, None), (True, 3.0)])
    def test_opencv_path_equals_torch_path(self, highpass, equalize, clip):
        # CPU tensors without grad take OpenCV; codes may differ where a x + b is within rounding of a half code
        x = (_texture(480, 640, 4) + 0.02 * torch.randn(1, 1, 480, 640, dtype=torch.float64)).float()
        x = torch.cat([x, x.flip(-1) ** 2])
        fast = to_uint8(x, equalize=equalize, clip=clip, highpass=highpass)
        ref = _torch_path(x, equalize=equalize, clip=clip, highpass=highpass)
        diff = (fast.int() - ref.int()).abs()
        assert (diff > 0).float().mean() <= 1e-4 and int(diff.max()) <= 2

    def test_equalisation_counts_the_percentile_subsample(self):
        # 200 x 200 = 40000 pixels: every 3rd pixel in raster order is the subsample. Those pixels hold a ramp of
        # 256 levels in skewed counts, the others one level: the equalised codes of the subsample pixels are
        # OpenCV's equalizeHist of the subsample alone (the other pixels do not count)
        g = torch.Generator().manual_seed(4)
        flat = torch.full((40000,), 100.0, dtype=torch.float64)
        flat[::3] = (torch.rand(flat[::3].shape, generator=g, dtype=torch.float64) ** 2 * 255).round()
        x = flat.view(1, 1, 200, 200)
        options = {"low": 0, "high": 100, "clip": None, "smooth": None}
        codes = to_uint8(x, equalize=False, low=0, high=100, smooth=None)[0, 0].flatten().numpy()
        expected = cv2.equalizeHist(np.ascontiguousarray(codes[::3])[None])[0]
        for out in (to_uint8(x, **options), _torch_path(x, **options)):
            assert np.array_equal(out[0, 0].flatten().numpy()[::3], expected)

    def test_subsample_equalisation_is_close_to_the_whole_image_one(self):
        # a 480 x 640 texture with noise (every 19th pixel counted): OpenCV's equalizeHist of all the codes differs
        # from the subsample's equalisation by at most 3 codes, by less than one on average
        x = _texture(480, 640, 12) + 0.02 * torch.randn(1, 1, 480, 640, generator=torch.Generator().manual_seed(5))
        codes = to_uint8(x, equalize=False, smooth=None)[0, 0].numpy()
        ours = to_uint8(x, clip=None, smooth=None)[0, 0].numpy().astype(int)
        diff = np.abs(ours - cv2.equalizeHist(codes).astype(int))
        assert int(diff.max()) <= 3 and float(diff.mean()) < 1.0

    @pytest.mark.parametrize(("smooth", "weights"), [(3, [1, 2, 1]), (5, [1, 4, 6, 4, 1])])
    @pytest.mark.parametrize("shape", [(48, 64), (7, 9), (2, 2), (1, 5), (3, 1), (1, 1)])
    def test_smooth_is_the_binomial_filter_of_the_codes(self, smooth, weights, shape):
        # SciPy's correlation in integers, mirrored without repeating the edge ('mirror'), rounded half up; both
        # paths, and images smaller than the kernel (mirrored again)
        x = torch.randn((2, 1, *shape), generator=torch.Generator().manual_seed(3))
        codes = to_uint8(x, smooth=None).numpy().astype(np.int64)
        total = sum(weights) ** 2
        rows = correlate1d(codes, weights, axis=-1, mode="mirror")
        expected = (correlate1d(rows, weights, axis=-2, mode="mirror") + total // 2) // total
        assert np.array_equal(to_uint8(x, smooth=smooth).numpy(), expected)
        assert np.array_equal(_torch_path(x, smooth=smooth).numpy(), expected)

    def test_smooth_keeps_constant_and_linear_codes(self):
        # a binomial kernel is symmetric and sums to one: flat and linear code images pass unchanged (inside the
        # borders for the ramp, whose mirror folds it back)
        ramp = torch.arange(64, dtype=torch.float64).repeat(16).view(1, 1, 16, 64)
        plain = {"equalize": False, "low": 0, "high": 100}
        for smooth in (3, 5):
            out = to_uint8(ramp, smooth=smooth, **plain)
            assert torch.equal(out[..., 2:-2], to_uint8(ramp, **plain)[..., 2:-2])
            assert (to_uint8(torch.full((1, 1, 9, 9), 0.3), smooth=smooth) == 0).all()

    def test_smooth_removes_code_scale_noise(self):
        # the equalised codes of a smooth texture with pixel noise, against those of the noiseless texture through
        # the same smoothing: white noise keeps sum(w^2) of its variance per axis, (6/16)^2 = 0.141 for the
        # binomial 3 and (70/256)^2 = 0.075 for the binomial 5 (rounding to codes adds a little)
        clean = _texture(96, 128, 8)
        noise = 0.01 * torch.randn(clean.shape, generator=torch.Generator().manual_seed(9), dtype=clean.dtype)

        def error(smooth):
            return float(
                (to_uint8(clean + noise, smooth=smooth).double() - to_uint8(clean, smooth=smooth)).pow(2).mean()
            )

        plain = error(None)
        assert plain > 4.0  # the noise is several codes, as equalised night frames show it
        assert 0.10 < error(3) / plain < 0.20 and 0.05 < error(5) / plain < 0.12

    @pytest.mark.parametrize("output", ["keypoint_image", "to_uint8"])
    def test_keypoint_output_is_invariant_to_exposure_gain_and_gamma(self, output):
        # one textured scene rendered at two exposures (gain 0.25 and gamma 1.6), 8-bit quantised with noise: the
        # keypoint output of the layer matches across the two far better than the 8-bit grey images do
        scene = 0.05 + 0.9 * _texture(240, 320, 5, channels=3)
        g = torch.Generator().manual_seed(6)

        def render(gain, gamma):
            linear = gain * scene**gamma + 0.004 * torch.randn(scene.shape, generator=g, dtype=torch.float64)
            return (linear.clamp(0, 1) * 255).round().float() / 255

        a, b = render(1.0, 1.0), render(0.25, 1.6)
        make = keypoint_image if output == "keypoint_image" else lambda v: to_uint8(IlluminationInvariant()(v))
        ua, ub = (make(v) for v in (a, b))
        grey = [(v.mean(1, keepdim=True) * 255).round() for v in (a, b)]
        assert (ua.float() - ub.float()).abs().mean() < 0.25 * (grey[0] - grey[1]).abs().mean()
        fa, fb = (detect_features(u[0, 0].numpy(), None, "orb", 2000) for u in (ua, ub))
        m = match_features(fa, fb)
        assert (np.linalg.norm(m.points_a - m.points_b, axis=1) < 4).sum() > 100

    def test_layer_output_round_trip_is_uint8_and_public(self):
        x = torch.rand(2, 3, 48, 64)
        out = illuminv_torch.to_uint8(IlluminationInvariant()(x))
        assert out.dtype == torch.uint8 and out.shape == (2, 1, 48, 64) and int(out.max()) > 200

    def test_smoke_device_dtype(self, device, dtype):
        x = torch.randn(2, 1, 32, 40, device=device, dtype=dtype)
        for equalize in (True, False):
            out = to_uint8(x, equalize=equalize, highpass=40)
            assert out.shape == (2, 1, 32, 40) and out.dtype == torch.uint8 and out.device == x.device

    def test_batch_consistency(self):
        x = torch.randn(3, 1, 32, 40)
        for equalize in (True, False):
            assert torch.equal(to_uint8(x, equalize=equalize)[1:2], to_uint8(x[1:2], equalize=equalize))
        assert to_uint8(torch.zeros(0, 1, 8, 8)).shape == (0, 1, 8, 8)


class TestKeypointImage:
    def test_is_the_8_bit_nu_at_the_keypoint_cutoff(self):
        x = torch.rand(2, 3, 48, 64, generator=torch.Generator().manual_seed(7))
        out = keypoint_image(x)
        assert out.dtype == torch.uint8 and out.shape == (2, 1, 48, 64)
        nu = IlluminationInvariant(illuminv_torch.WienerSettings(cutoff=8.0), output="nu")(x)
        assert illuminv_torch.output.KEYPOINT_CUTOFF == 8.0 and illuminv_torch.output.DEFAULT_SMOOTH == 3
        assert torch.equal(out, to_uint8(nu)) and torch.equal(out, to_uint8(nu, smooth=3))
        assert torch.equal(keypoint_image(x, smooth=None), to_uint8(nu, smooth=None))
        assert torch.equal(keypoint_image(x)[1:], keypoint_image(x[1:]))  # batch consistency

    def test_smoke_device_dtype(self, device, dtype):
        out = keypoint_image(torch.rand(1, 3, 32, 40, device=device, dtype=dtype))
        assert out.shape == (1, 1, 32, 40) and out.dtype == torch.uint8 and out.device.type == device.type

    def test_errors(self):
        with pytest.raises(ValueError, match=r"image must have 1 or 3 channels, got 2"):
            keypoint_image(torch.rand(1, 2, 8, 8))
        with pytest.raises(ValueError, match=r"outside \[0, 1\]"):
            keypoint_image(torch.full((1, 3, 8, 8), 2.0))
        with pytest.raises(TypeError, match="must be a floating-point tensor"):
            keypoint_image(torch.zeros(1, 3, 8, 8, dtype=torch.uint8))
        x = torch.rand(1, 3, 8, 8)
        x[0, 1, 2, 2] = float("inf")
        with pytest.raises(ValueError, match=r"contains non-finite values"):
            keypoint_image(x)
        with pytest.raises(ValueError, match=re.escape("smooth must be 3, 5 or None, got 7")):
            keypoint_image(torch.rand(1, 3, 8, 8), smooth=7)


class TestToUint8Errors:
    def test_multi_channel_names_the_conversion(self):
        message = (
            "to_uint8 takes one channel (B, 1, H, W); got 3 channels (shape (1, 3, 8, 8)): "
            "convert first, e.g. IlluminationInvariant()(x) or kornia.color.rgb_to_grayscale(x)"
        )
        with pytest.raises(ValueError, match=re.escape(message)):
            to_uint8(torch.rand(1, 3, 8, 8))

    def test_shape(self):
        with pytest.raises(ValueError, match=r"must have shape \(B, C, H, W\), got \(8, 8\)"):
            to_uint8(torch.rand(8, 8))

    def test_dtype(self):
        with pytest.raises(TypeError, match="must be a floating-point tensor"):
            to_uint8(torch.zeros(1, 1, 8, 8, dtype=torch.uint8))
        with pytest.raises(TypeError, match="must be a torch.Tensor, got a NumPy array"):
            to_uint8(np.zeros((1, 1, 8, 8), np.float32))

    def test_non_finite(self):
        x = torch.rand(1, 1, 8, 8)
        x[0, 0, 3, 3] = float("nan")
        with pytest.raises(ValueError, match=r"contains non-finite values \(NaN or Inf\)"):
            to_uint8(x)

    def test_percentiles_and_highpass(self):
        with pytest.raises(ValueError, match=r"need 0 <= low < high <= 100, got low=50, high=10"):
            to_uint8(torch.rand(1, 1, 4, 4), low=50, high=10)
        with pytest.raises(ValueError, match="highpass must be > 0 or None, got -1"):
            to_uint8(torch.rand(1, 1, 4, 4), highpass=-1)
        with pytest.raises(ValueError, match="clip must be >= 1 or None, got 0.5"):
            to_uint8(torch.rand(1, 1, 4, 4), clip=0.5)
        for bad in (4, True, 2.5, "5"):
            with pytest.raises(ValueError, match=re.escape(f"smooth must be 3, 5 or None, got {bad!r}")):
                to_uint8(torch.rand(1, 1, 4, 4), smooth=bad)


class TestKeypointOutputOnTilde:
    # two pairs of real frames at 640 px where the keypoint image gets more correct matches (< 4 px, fixed camera)
    # than OpenCV CLAHE on the grey image, for SIFT and ORB (docs/keypoints_loco.json): courbevoie's night frame
    # (street lamps) against its evening frame (133 vs 30 SIFT, 100 vs 25 ORB), and chamonix at 13:15 against 15:20,
    # two sunlit frames with moved shadows, where the unsmoothed keypoint image lost to CLAHE for SIFT (now 459 vs
    # 366 SIFT, 148 vs 121 ORB)
    @pytest.mark.parametrize(
        ("camera", "pair"),
        [
            ("courbevoie", ("20140604_025707", "20140609_185705")),
            ("chamonix", ("20130607_131500", "20130704_152000")),
        ],
    )
    def test_more_correct_sift_and_orb_matches_than_clahe(self, camera, pair, shared_data, one_thread):
        from illuminv_torch.data import read_image

        folder = shared_data / "webcam_tilde" / "data" / "webcam" / camera
        rgb = torch.stack([read_image(folder / f"{stem}.png", 640) for stem in pair])
        ours = keypoint_image(rgb)[:, 0].numpy()
        grey = (rgb.mul(torch.tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1)).sum(1) * 255 + 0.5).to(torch.uint8)
        clahe = [cv2.createCLAHE(2.0, (8, 8)).apply(g) for g in grey.numpy()]

        def correct(images, detector, keep):
            fa, fb = (detect_features(u, None, detector, keep) for u in images)
            m = match_features(fa, fb, 0.8)
            return int((np.linalg.norm(m.points_a - m.points_b, axis=1) < 4).sum())

        for detector, keep in (("sift", 4000), ("orb", 2000)):
            assert correct(ours, detector, keep) > correct(clahe, detector, keep), detector


class TestKeypointBenchmark:
    """``benchmarks/keypoints_loco.py`` at a small width: it runs on the current API, and the default it chose (in
    ``docs/keypoints_loco.json``) is the image :func:`keypoint_image` computes."""

    @pytest.fixture(scope="class")
    def loco(self):
        spec = importlib.util.spec_from_file_location("keypoints_loco", ROOT / "benchmarks" / "keypoints_loco.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    def test_scores_a_camera_and_its_default_is_keypoint_image(self, loco, shared_data, one_thread):
        stems, stack = loco.load_camera(shared_data, "courbevoie", 160)
        assert len(stems) == loco.FRAMES == 8 and stack["grey_u8"].shape[0] == 8
        default = json.loads((ROOT / "docs" / "keypoints_loco.json").read_text())["default"]
        names = ["clahe", default, "clahe_s3"]
        cands = {n: {**loco.BASELINES, **loco.CANDIDATES, **loco.SMOOTHED_CLAHE}[n] for n in names}
        scores = loco.score_camera(stack, cands)
        for name in names:
            for det in loco.DETECTORS:
                assert len(scores[name][det]) == 28 and all(
                    isinstance(v, int) and v >= 0 for v in scores[name][det]
                )
        rgb = loco.tilde_cameras(shared_data / "webcam_tilde", ["courbevoie"])["courbevoie"]
        rgb = rgb.subset(loco.pick_frames(list(rgb.stems))).load(160)
        ours = keypoint_image(rgb)[:, 0].numpy()
        frame = {k: v[3] for k, v in stack.items()}
        assert all(np.array_equal(u, ours[3]) for u in cands[default](frame))
