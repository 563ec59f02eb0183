"""The sRGB angle prior (``illuminv_torch/angle/prior.py``, issue 11): its constant recomputed from colour science,
its penalty in the search (hard, soft, confidence), the tracker, the calibration, the layer and the presets."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from bench import (
    CCM_FAMILIES,
    RAW_FAMILIES,
    _colorchecker,
    angle_error,
    make_bench_scene,
    srgb_invariant_angle,
    srgb_sensors,
)

from illuminv_torch import IlluminationInvariant, layer_from_config
from illuminv_torch.angle import (
    CONFIDENCE_EXCLUSION,
    CONFIDENCE_SCALE,
    DEFAULT_PRIOR,
    SRGB_PRIOR_ANGLE,
    AnglePrior,
    AngleSearch,
    AngleTracker,
    Histogram,
    entropy_curve,
    estimate_camera_angle,
    invariant_angle,
)
from illuminv_torch.config import ConfigError


def _circular_mean(angles: np.ndarray) -> float:
    z = np.exp(2j * np.radians(angles)).mean()
    return float(np.degrees(np.angle(z)) / 2.0 % 180.0)


def test_srgb_sensors_have_the_standards_white_point() -> None:
    """The CMFs through IEC 61966-2-1's matrix give R = G = B for the D65 white (the standard's white point),
    and reproduce the published linear sRGB of a ColorChecker patch to a few percent."""
    import colour

    d65 = colour.SDS_ILLUMINANTS["D65"]
    wl = np.arange(400.0, 701.0, 10.0)
    white = np.interp(wl, d65.wavelengths, d65.values) @ srgb_sensors()
    np.testing.assert_allclose(white / white.max(), 1.0, atol=0.02)
    # a patch (red, index 14) under D65: sRGB of colour-science's own XYZ conversion, same 10 nm sampling
    sd = np.interp(wl, d65.wavelengths, d65.values)
    rgb = (_colorchecker()[14] * sd) @ srgb_sensors() / white[1]
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    xyz = np.stack([np.interp(wl, cmfs.wavelengths, cmfs.values[:, k]) for k in range(3)], 1)
    ref = colour.XYZ_to_RGB((_colorchecker()[14] * sd) @ xyz / (sd @ xyz[:, 1]), "sRGB", apply_cctf_encoding=False)
    np.testing.assert_allclose(rgb, ref, rtol=0.03, atol=0.003)


def test_the_library_constant_is_the_colour_science_angle() -> None:
    """SRGB_PRIOR_ANGLE is the angle that removes the shadow steps of sRGB colours (no image, no estimator), and
    it does not hinge on the recipe's details."""
    assert float(angle_error(srgb_invariant_angle(), SRGB_PRIOR_ANGLE)) < 0.1
    variants = [
        srgb_invariant_angle(white_balance=False),
        srgb_invariant_angle(random_materials=0),
        srgb_invariant_angle(planckian=False),
        srgb_invariant_angle(levels=(0.5, 0.75, 1.0)),
    ]
    assert max(float(angle_error(v, SRGB_PRIOR_ANGLE)) for v in variants) < 2.0


def test_colour_corrected_cameras_centre_on_the_prior_angle() -> None:
    """The bench's cameras with a JPEG engine (white balance, a CCM fitted on the ColorChecker) have their scenes'
    true angles centred on the sRGB angle (the per-scene truth scatters by about 5 deg around it); the same raw
    cameras are farther from it."""
    seeds = range(20_200, 20_216)
    ccm = _circular_mean(np.array([make_bench_scene(s, f).angle for f in CCM_FAMILIES for s in seeds]))
    raw = _circular_mean(np.array([make_bench_scene(s, f).angle for f in RAW_FAMILIES for s in seeds]))
    assert float(angle_error(ccm, SRGB_PRIOR_ANGLE)) < 2.0
    assert float(angle_error(raw, SRGB_PRIOR_ANGLE)) > float(angle_error(ccm, SRGB_PRIOR_ANGLE))


def test_prior_checks_its_values_and_is_frozen() -> None:
    with pytest.raises(ValueError, match="AnglePrior.angle must be a finite number"):
        AnglePrior(float("nan"))
    with pytest.raises(ValueError, match="AnglePrior.strength must be a finite number"):
        AnglePrior(strength=True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="AnglePrior.strength must be >= 0 nats"):
        AnglePrior(strength=-0.1)
    assert AnglePrior(300.0, 1).angle == 120.0 and isinstance(AnglePrior(0.0, 1).strength, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_PRIOR.strength = 0.0  # type: ignore[misc]
    x = torch.rand(1, 3, 8, 8)
    for call in (
        lambda: invariant_angle(x, search=AngleSearch(prior=0.5)),  # type: ignore[arg-type]
        lambda: AngleTracker(search=AngleSearch(prior="srgb")),  # type: ignore[arg-type]
        lambda: estimate_camera_angle(x, search=AngleSearch(prior=(120.0, 1.0))),  # type: ignore[arg-type]
        lambda: IlluminationInvariant(search=AngleSearch(prior=120.0)),  # type: ignore[arg-type]
    ):
        with pytest.raises(TypeError, match="prior must be an AnglePrior or None"):
            call()


def test_penalty_is_strength_times_sin_squared() -> None:
    p = AnglePrior(30.0, 0.7)
    got = p.penalty(torch.tensor([30.0, 120.0, 75.0, 210.0, -60.0], dtype=torch.float64))
    np.testing.assert_allclose(got.numpy(), [0.0, 0.7, 0.35, 0.0, 0.7], atol=1e-12)


def test_given_angles_minimise_entropy_plus_penalty_and_confidence_reads_that_curve() -> None:
    """Searched on given angles (no refinement), the angle is the argmin of H + strength sin^2 computed here from
    entropy_curve and NumPy, and the confidence is that curve's margin over its rival (AngleEstimate)."""
    image = make_bench_scene(20_300, "measured+ccm", 95).image.double()
    grid = torch.arange(0.0, 180.0, 1.0, dtype=torch.float64)
    h = entropy_curve(image, grid, method="pixels")[0].numpy()
    for prior in (None, AnglePrior(SRGB_PRIOR_ANGLE, 1.0), AnglePrior(60.0, 0.3)):
        curve = h if prior is None else h + prior.strength * np.sin(np.radians(grid.numpy() - prior.angle)) ** 2
        per_pixel = Histogram(chroma_pool=1)
        found = invariant_angle(image, angles=grid, search=AngleSearch(prior=prior), histogram=per_pixel)
        best = int(np.argmin(curve))
        assert float(found.angle[0]) == float(grid[best])
        np.testing.assert_allclose(found.entropy[0].numpy(), curve, rtol=1e-10, atol=1e-10)
        d = np.abs(grid.numpy() - grid[best].item()) % 180.0
        rival = curve[np.minimum(d, 180.0 - d) >= CONFIDENCE_EXCLUSION].min()
        expected = min(max((rival - curve[best]) / CONFIDENCE_SCALE, 0.0), 1.0)
        assert float(found.confidence[0]) == pytest.approx(expected, abs=1e-9)


def test_zero_strength_is_no_prior() -> None:
    image = make_bench_scene(20_301, "broad+ccm").image
    for soft, kwargs in ((False, {}), (True, {}), (False, {"center": 120.0})):
        a = invariant_angle(image, search=AngleSearch(soft=soft, prior=None), **kwargs)
        zero = AnglePrior(SRGB_PRIOR_ANGLE, 0.0)
        b = invariant_angle(image, search=AngleSearch(soft=soft, prior=zero), **kwargs)
        for u, v in zip(a, b):
            assert torch.equal(u, v)


def test_a_strong_prior_wins_over_the_entropy_and_is_trusted() -> None:
    """On a JPEG-engine image whose entropy minimum is far from the sRGB angle, a prior of a few nats moves the
    full-sweep angle next to it; the penalised curve then has a clear minimum (confidence 1)."""
    image = make_bench_scene(20_308, "measured+ccm", 95).image
    plain = invariant_angle(image, search=AngleSearch(prior=None))
    strong = invariant_angle(image, search=AngleSearch(prior=AnglePrior(SRGB_PRIOR_ANGLE, 20.0)))
    assert float(angle_error(float(plain.angle[0]), SRGB_PRIOR_ANGLE)) > 10.0
    assert float(angle_error(float(strong.angle[0]), SRGB_PRIOR_ANGLE)) < 3.0
    assert float(strong.confidence[0]) == 1.0


def test_soft_angle_with_prior_gradcheck() -> None:
    g = torch.Generator().manual_seed(0)
    x = (torch.rand(1, 3, 4, 4, generator=g, dtype=torch.float64) * 0.8 + 0.1).requires_grad_()
    prior = AnglePrior(110.0, 0.5)
    search = AngleSearch(step=5.0, refine=5.0, window=20.0, soft=True, temperature=0.05, prior=prior)
    fn = lambda img: invariant_angle(
        img, center=100.0, search=search, histogram=Histogram(bins=8, fine_bins=16)
    ).angle
    assert torch.autograd.gradcheck(fn, (x,), atol=1e-5)
    a = torch.tensor([30.0, 80.0, 140.0], dtype=torch.float64, requires_grad=True)
    soft = AngleSearch(soft=True, temperature=0.05, prior=prior)
    fn2 = lambda ang: invariant_angle(x.detach(), angles=ang, search=soft, histogram=Histogram(bins=8)).angle
    assert torch.autograd.gradcheck(fn2, (a,), atol=1e-5)


def test_tracker_window_and_calibration_use_the_prior() -> None:
    prior = AnglePrior(SRGB_PRIOR_ANGLE, 1.0)
    frames = torch.cat([make_bench_scene(20_310 + t, "measured+ccm", camera_seed=20_310).image for t in range(2)])
    search = AngleSearch(prior=prior)
    tracker = AngleTracker(search=search)
    first = float(tracker(frames[:1]).angle[0])
    second = tracker(frames[1:])
    window = invariant_angle(frames[1:], center=first, search=search)
    assert tracker.full_sweeps == 1 and torch.equal(second.angle, window.angle)
    # the penalty is added once to the MEAN curve: T copies of a frame calibrate to that frame's own angle
    copies = frames[:1].expand(4, -1, -1, -1)
    cam = estimate_camera_angle(copies, search=search)
    assert float(cam.angle) == pytest.approx(float(invariant_angle(frames[:1], search=search).angle[0]), abs=1e-4)
    assert tracker.calibrate(copies) == pytest.approx(float(cam.angle), abs=1e-6)


def test_layer_and_presets_pass_the_prior() -> None:
    image = make_bench_scene(20_320, "narrow+ccm").image
    assert torch.equal(IlluminationInvariant(output="all")(image).angle, invariant_angle(image).angle)
    plain = IlluminationInvariant(output="all", search=AngleSearch(prior=None))(image).angle
    assert torch.equal(plain, invariant_angle(image, search=AngleSearch(prior=None)).angle)
    assert layer_from_config("paper").angle.search.prior is None  # the paper's plain entropy search
    assert layer_from_config({"layer": {"prior": "srgb"}}).angle.search.prior == DEFAULT_PRIOR
    weak = layer_from_config({"layer": {"prior": {"strength": 2}}})
    assert weak.angle.search.prior == AnglePrior(SRGB_PRIOR_ANGLE, 2.0)
    tracked = layer_from_config({"layer": {"tracking": "streams", "prior": {"angle": 100, "strength": 1}}})
    assert tracked.tracker is not None and tracked.tracker.search.prior == AnglePrior(100.0, 1.0)
    with pytest.raises(ConfigError, match="layer.prior must be null, 'srgb' or a mapping with angle and strength"):
        layer_from_config({"layer": {"prior": 3}})
    with pytest.raises(ConfigError, match="unknown key 'angel' in layer.prior"):
        layer_from_config({"layer": {"prior": {"angel": 100}}})
    with pytest.raises(ConfigError, match=r"layer.prior.strength must be >= 0"):
        layer_from_config({"layer": {"prior": {"strength": -1}}})
    assert math.isclose(DEFAULT_PRIOR.angle, SRGB_PRIOR_ANGLE)
