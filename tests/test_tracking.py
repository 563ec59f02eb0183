"""Tests of illuminv_torch.angle.tracking: AngleTracker (Sec. III-B) and estimate_camera_angle."""

from __future__ import annotations

import copy
import io
import pickle

import pytest
import torch
from synthetic import make_scene, make_sequence

from illuminv_torch.angle import (
    DEFAULT_FALLBACK_ANGLE,
    AngleSearch,
    AngleTracker,
    Histogram,
    estimate_camera_angle,
    full_sweep_size,
    invariant_angle,
)


@pytest.fixture(scope="module")
def sequence() -> tuple[torch.Tensor, float, torch.Tensor]:
    video, truth = make_sequence(0, frames=20)
    return video, truth, invariant_angle(video).angle


class TestAngleTracker:
    def test_sequence_mode_matches_full_sweep(self, sequence: tuple) -> None:
        # ACCEPTANCE: same angles as the full sweep (within the 0.5 deg resolution), <= 20 % of the angles
        video, truth, full = sequence
        tracker = AngleTracker(mode="sequence")
        out = tracker(video)
        assert out.angle.shape == (20,) and out.entropy.shape == (20, 13) and out.angles.shape == (20, 13)
        assert float((out.angle - full).abs().max()) <= 0.5
        assert float((out.angle - truth).abs().max()) < 2.0
        budget = 20 * full_sweep_size()
        print(
            f"\ntracking evaluated {tracker.angles_evaluated} angles, {tracker.angles_evaluated / budget:.1%} of "
            f"20 full sweeps ({budget}); full sweeps run: {tracker.full_sweeps}"
        )
        assert tracker.angles_evaluated <= 0.2 * budget
        assert tracker.full_sweeps == 1 and tracker.frames == 20

    @pytest.mark.parametrize("estimator", ["fixed", "finlayson"])
    def test_window_and_full_sweeps_need_or_skip_the_2d_mass(self, sequence: tuple, estimator: str) -> None:
        # the "fixed" window search runs on the histogram frame alone (no 2-D mass); "finlayson" needs the mass;
        # a frame far from the tracked angle (a new stream batch) still gets its full sweep
        video, _, _ = sequence
        # per-pixel chroma (chroma_pool=1): with 2 x 2 blocks the "finlayson" curve of frame 6 has two minima
        # 2 deg apart, and a window search from frame 5 rightly keeps the nearer one
        # the plain entropy (prior=None): with the sRGB prior the "finlayson" curve of frame 9 has a second
        # minimum 1.5 deg from the full sweep's, which the window rightly keeps
        plain, per_pixel = AngleSearch(prior=None), Histogram(estimator=estimator, chroma_pool=1)
        full = invariant_angle(video[:6], search=plain, histogram=per_pixel).angle
        tracker = AngleTracker(mode="sequence", search=plain, histogram=per_pixel)
        out = tracker(video[:6])
        assert float((out.angle - full).abs().max()) <= 0.5
        assert 1 <= tracker.full_sweeps <= 6  # the first frame, and any whose minimum reaches the window edge
        other = make_scene(9).image
        found = invariant_angle(other, search=plain, histogram=per_pixel).angle
        assert float((tracker(other).angle - found).abs()) <= 0.5

    def test_streams_mode_frame_by_frame(self, sequence: tuple) -> None:
        video, _, full = sequence
        tracker = AngleTracker()
        angles = torch.cat([tracker(frame[None]).angle for frame in video])
        assert float((angles - full).abs().max()) <= 0.5
        assert tracker.angles_evaluated <= 0.2 * 20 * full_sweep_size()

    def test_independent_streams(self) -> None:
        a, _ = make_sequence(1, frames=3)
        b, _ = make_sequence(2, frames=3)
        tracker = AngleTracker()
        for t in range(3):
            out = tracker(torch.stack([a[t], b[t]]))
        assert tracker.angle.shape == (2,) and bool(tracker.tracked.all())
        solo = AngleTracker()
        for t in range(3):
            ref = solo(b[t : t + 1])
        torch.testing.assert_close(out.angle[1:], ref.angle)
        with pytest.raises(ValueError, match="holds 2 streams but got a batch of 3"):
            tracker(torch.cat([a, b])[:3])

    def test_full_sweep_on_first_frame_reset_and_edge(self) -> None:
        scene = make_scene(7)
        tracker = AngleTracker()
        tracker(scene.image)
        assert tracker.full_sweeps == 1
        tracker(scene.image)
        assert tracker.full_sweeps == 1 and tracker.angles_evaluated == tracker.full_sweep_cost + 13
        tracker.angle.fill_((scene.angle + 30.0) % 180.0)  # far off: the window minimum sits on its edge
        out = tracker(scene.image)
        assert tracker.full_sweeps == 2
        assert abs(float(out.angle) - scene.angle) < 2.0
        tracker.reset()
        assert tracker.angle.numel() == 0 and tracker.angles_evaluated == 0
        tracker(scene.image)
        assert tracker.full_sweeps == 1

    def test_achromatic_frame_keeps_state(self) -> None:
        scene = make_scene(8)
        grey = scene.image.mean(dim=1, keepdim=True).expand(1, 3, *scene.image.shape[-2:])
        tracker = AngleTracker()
        first = tracker(grey)
        assert float(first.angle) == DEFAULT_FALLBACK_ANGLE and not bool(tracker.tracked.any())
        found = tracker(scene.image).angle
        again = tracker(grey).angle
        torch.testing.assert_close(again, found)
        assert torch.isfinite(tracker.angle).all()

    def test_fixed_angle_and_calibration(self, sequence: tuple) -> None:
        video, truth, _ = sequence
        tracker = AngleTracker(fixed_angle=300.0)
        out = tracker(video[:2])
        assert out.angle.tolist() == [120.0, 120.0] and out.entropy.shape == (2, 0)
        assert tracker.angles_evaluated == 0
        angle = tracker.calibrate(video)
        assert abs(angle - truth) < 1.0 and tracker.fixed_angle == angle
        with pytest.raises(ValueError, match="fixed_angle must be a finite number"):
            AngleTracker(fixed_angle=float("inf"))

    def test_soft_is_differentiable(self) -> None:
        scene = make_scene(9)
        x = scene.image.double().requires_grad_()
        tracker = AngleTracker(search=AngleSearch(soft=True))
        tracker(x.detach())
        out = tracker(x)
        out.angle.sum().backward()
        assert x.grad is not None and torch.isfinite(x.grad).all() and float(x.grad.abs().sum()) > 0
        assert not tracker.angle.requires_grad

    def test_state_dict_deepcopy_pickle(self) -> None:
        scene = make_scene(10)
        tracker = AngleTracker(search=AngleSearch(window=4.0))
        tracker(torch.cat([scene.image, make_scene(11).image]))
        state = tracker.state_dict()
        assert set(state) == {"angle", "tracked", "_extra_state"}
        fresh = AngleTracker(search=AngleSearch(window=4.0))
        fresh.load_state_dict(state)
        torch.testing.assert_close(fresh.angle, tracker.angle)
        assert fresh.angles_evaluated == tracker.angles_evaluated and bool(fresh.tracked.all())
        buffer = io.BytesIO()
        torch.save(state, buffer)
        buffer.seek(0)
        reloaded = AngleTracker(search=AngleSearch(window=4.0))
        reloaded.load_state_dict(torch.load(buffer, weights_only=False))
        torch.testing.assert_close(reloaded.angle, tracker.angle)
        for clone in (copy.deepcopy(tracker), pickle.loads(pickle.dumps(tracker))):
            torch.testing.assert_close(clone.angle, tracker.angle)
            assert clone.full_sweeps == tracker.full_sweeps
            clone.reset()
            assert tracker.angle.numel() == 2
        moved = copy.deepcopy(tracker).to(torch.float32)
        assert moved.angle.dtype == torch.float32

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="mode must be one of"):
            AngleTracker(mode="batch")
        with pytest.raises(ValueError, match="window must be a finite number > 0"):
            AngleTracker(search=AngleSearch(window=0.0))
        with pytest.raises(ValueError, match="chromaticity must be one of"):
            AngleTracker(chromaticity="hsv")
        with pytest.raises(ValueError, match="3 channels"):
            AngleTracker()(torch.rand(1, 1, 8, 8))
        tracker = AngleTracker()
        tracker(torch.rand(2, 3, 6, 6))
        with pytest.raises(
            ValueError,
            match=r"the tracker holds 2 streams but got a batch of 3 \(mode='streams'\); "
            r"call reset\(\) before changing the number of streams",
        ):
            tracker(torch.rand(3, 3, 6, 6))

    def test_smoke_device_dtype(self, device: torch.device, dtype: torch.dtype) -> None:
        video, truth = make_sequence(3, frames=3)
        video = video.to(device=device, dtype=dtype)
        tracker = AngleTracker(mode="sequence").to(device)
        out = tracker(video)
        assert out.angle.dtype == dtype and out.angle.device.type == device.type
        assert float((out.angle.double().cpu() - truth).abs().max()) < 2.0
        assert tracker.angle.device.type == device.type and tracker.angle.dtype == torch.float64

    @pytest.mark.parametrize("mode", ["streams", "sequence"])
    def test_cardinality(self, device: torch.device, dtype: torch.dtype, mode: str) -> None:
        x = torch.rand(3, 3, 16, 20, generator=torch.Generator().manual_seed(0), dtype=dtype).to(device)
        tracker = AngleTracker(mode, search=AngleSearch(window=2.0))
        for _ in range(2):
            out = tracker(x)
            assert out.angle.shape == (3,) and out.entropy.shape == (3, 9) and out.angles.shape == (3, 9)
            assert out.achromatic.shape == out.confidence.shape == (3,)
        assert tracker.angle.shape == ((3,) if mode == "streams" else (1,)) and tracker.frames == 6
        fixed = AngleTracker(fixed_angle=10.0)(x)
        assert fixed.entropy.shape == (3, 0) and fixed.angle.tolist() == [10.0] * 3

    def test_batch_consistency(self) -> None:
        # streams are independent: stream 1 of a batch of three is tracked as it is alone
        x = torch.cat([make_scene(s).image for s in (12, 13, 14)])
        batch, solo = AngleTracker(), AngleTracker()
        for _ in range(2):
            both, alone = batch(x), solo(x[1:2])
        torch.testing.assert_close(both.angle[1:2], alone.angle, rtol=0, atol=0)
        torch.testing.assert_close(both.entropy[1:2], alone.entropy, rtol=0, atol=0)


class TestEstimateCameraAngle:
    def test_pools_frames(self, sequence: tuple) -> None:
        video, truth, _ = sequence
        found = estimate_camera_angle(video)
        angle = found.angle
        assert angle.shape == () and angle.dtype == video.dtype
        assert abs(float(angle) - truth) < 1.0
        assert found.frames == video.shape[0] and 0.5 <= float(found.confidence) <= 1.0

    def test_achromatic_frames_are_ignored(self, sequence: tuple) -> None:
        video, _, _ = sequence
        grey = video[:3].mean(dim=1, keepdim=True).expand(3, 3, *video.shape[-2:])
        mixed, clean = estimate_camera_angle(torch.cat([video[:5], grey])), estimate_camera_angle(video[:5])
        torch.testing.assert_close(mixed.angle, clean.angle)
        torch.testing.assert_close(mixed.confidence, clean.confidence)
        assert mixed.frames == clean.frames == 5
        none = estimate_camera_angle(grey)
        assert float(none.angle) == DEFAULT_FALLBACK_ANGLE and float(none.confidence) == 0.0 and none.frames == 0

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="frames must have shape"):
            estimate_camera_angle(torch.rand(3, 8, 8))
        with pytest.raises(ValueError, match="chromaticity must be one of"):
            estimate_camera_angle(torch.rand(2, 3, 8, 8), chromaticity="hsv")

    def test_smoke_device_dtype(self, device: torch.device, dtype: torch.dtype, sequence: tuple) -> None:
        video, truth, _ = sequence
        found = estimate_camera_angle(video[:6].to(device=device, dtype=dtype))
        assert found.angle.shape == found.confidence.shape == () and found.angle.dtype == dtype
        assert found.angle.device.type == device.type and found.frames == 6
        assert abs(float(found.angle) - truth) < 1.0

    def test_no_frames_is_the_fallback(self) -> None:
        # no frame carries chromaticity, as when every frame is achromatic: the documented fallback angle
        found = estimate_camera_angle(torch.rand(0, 3, 8, 8))
        assert float(found.angle) == 120.0 and float(found.confidence) == 0.0 and found.frames == 0
        other = estimate_camera_angle(torch.rand(0, 3, 8, 8), search=AngleSearch(fallback_angle=190.0))
        assert float(other.angle) == 10.0

    def test_plain_search_and_settings(self, sequence: tuple) -> None:
        # the prior moves the pooled angle only a little on these linear scenes; the settings reach the search
        video, truth, _ = sequence
        plain = estimate_camera_angle(video[:6], search=AngleSearch(prior=None, step=1.0))
        assert abs(float(plain.angle) - truth) < 1.5
        coarse = estimate_camera_angle(video[:6], histogram=Histogram(bins=32, estimator="finlayson"))
        assert abs(float(coarse.angle) - truth) < 3.0
