"""Tests of illuminv_torch.angle.regions: the calibration's shadow steps of self-labelled regions (issue 11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from bench import angle_error, camera_scenes, pooled_angle
from synthetic import make_sequence

from illuminv_torch.angle import estimate_camera_angle
from illuminv_torch.angle.regions import MIN_REGION_STEPS, frame_steps, region_angle, steps_angle


def _unit(degrees: float) -> np.ndarray:
    t = math.radians(degrees)
    return np.array([math.cos(t), math.sin(t)])


class TestStepsAngle:
    def test_parallel_steps_give_the_orthogonal_angle(self) -> None:
        # closed form: steps along phi (either sign) are removed by the projection direction phi + 90
        angle, consistency = steps_angle([_unit(30.0), -_unit(30.0), _unit(30.0)])
        assert float(angle_error(angle, 120.0)) < 1e-9 and consistency == pytest.approx(1.0)

    def test_each_step_weighs_once(self) -> None:
        # two directions 10 deg apart with one step each: the angle is midway (the unit-step least squares)
        angle, _ = steps_angle([_unit(25.0), _unit(35.0)])
        assert float(angle_error(angle, 120.0)) < 1e-9

    def test_steps_in_every_direction_have_no_consistency(self) -> None:
        _, consistency = steps_angle([_unit(a) for a in (0.0, 45.0, 90.0, 135.0)])
        assert consistency == pytest.approx(0.0, abs=1e-12)


class TestFrameSteps:
    def test_a_shadow_across_one_surface_gives_its_step(self) -> None:
        # one surface, its lower half in shadow: f drops by 0.8 and chi moves along 60 deg by 0.2
        chi = np.zeros((2, 40, 40))
        f = np.zeros((40, 40))
        chi[:, 20:] += 0.2 * _unit(60.0)[:, None, None]
        f[20:] -= 0.8
        rng = np.random.default_rng(0)
        steps = frame_steps(chi + 0.005 * rng.standard_normal(chi.shape), f + 0.005 * rng.standard_normal(f.shape), 150.0)
        assert len(steps) == 1
        assert float(angle_error(math.degrees(math.atan2(steps[0][1], steps[0][0])), 60.0)) < 2.0

    def test_a_frame_without_shadows_gives_no_step(self) -> None:
        # two surfaces of different chromaticity and the same brightness: no region has a lit and a dark part
        chi = np.zeros((2, 40, 40))
        chi[:, :, 20:] += 0.5 * _unit(10.0)[:, None, None]
        assert frame_steps(chi, np.zeros((40, 40)), 100.0) == []


class TestRegionAngle:
    def test_known_angle_of_the_synthetic_sequence(self) -> None:
        # tests/synthetic: Dirac sensors and Wien light, closed-form truth; start 6 deg away from it
        video, truth = make_sequence(3, frames=6)
        found = region_angle(video, truth + 6.0)
        assert found.angle is not None and found.steps >= MIN_REGION_STEPS
        assert float(angle_error(found.angle, truth)) < 1.0 and found.consistency > 0.9

    def test_small_or_empty_input_gives_no_angle(self) -> None:
        assert region_angle(torch.rand(0, 3, 32, 32), 100.0).angle is None
        assert region_angle(torch.rand(2, 3, 3, 64), 100.0).angle is None

    def test_float64_and_noncontiguous_input(self) -> None:
        video, truth = make_sequence(5, frames=4)
        a = region_angle(video, truth)
        b = region_angle(video.double().transpose(-1, -2).transpose(-1, -2), truth)
        assert a.angle is not None and b.angle == pytest.approx(a.angle, abs=1e-3)


class TestCalibrationOnTheBench:
    """The refinement against the bench's pooled truth on cameras of the CI seeds (not the tuning ones)."""

    @pytest.mark.parametrize("family", ["broad", "narrow"])
    def test_regions_bring_the_calibration_closer_to_the_truth(self, family: str) -> None:
        entropy, regions = [], []
        for camera in range(20_000, 20_006):
            shots = camera_scenes(camera, family, 10, None, 64, 96)
            frames, truth = torch.cat([s.image for s in shots]), pooled_angle(shots)
            found = estimate_camera_angle(frames, regions=True)
            assert found.steps >= MIN_REGION_STEPS
            regions.append(float(angle_error(float(found.angle), truth)))
            entropy.append(float(angle_error(float(estimate_camera_angle(frames).angle), truth)))
        assert np.median(regions) < np.median(entropy)
        assert np.median(regions) < 2.5

    def test_frames_without_shadows_keep_the_entropy_angle(self) -> None:
        # two flat surfaces of the same brightness and light noise: no region has a lit and a shadowed part, so
        # the entropy's angle and confidence are returned unchanged
        frames = torch.zeros(4, 3, 48, 64)
        frames[:, :, :, :32] = torch.tensor([0.6, 0.4, 0.3])[:, None, None]
        frames[:, :, :, 32:] = torch.tensor([0.3, 0.5, 0.4])[:, None, None]
        frames = frames + 0.01 * torch.rand(frames.shape, generator=torch.Generator().manual_seed(0))
        refined, plain = estimate_camera_angle(frames, regions=True), estimate_camera_angle(frames)
        assert refined.steps == 0
        torch.testing.assert_close(refined.angle, plain.angle, rtol=0, atol=0)
        torch.testing.assert_close(refined.confidence, plain.confidence, rtol=0, atol=0)
