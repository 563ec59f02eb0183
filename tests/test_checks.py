"""The shared input contract: messages, the value-check switches, and their thread semantics."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import torch

import illuminv_torch as il
from illuminv_torch._checks import VALUE_TOLERANCE, check_finite, check_image
from illuminv_torch.cli import check_representations
from illuminv_torch.evaluation.checks import check_representation_batch, check_similarity, check_u8
from illuminv_torch.transform.inputs import check_collisions


class TestValueCheckSwitches:
    def test_set_checks_global(self):
        bad = torch.full((1, 3, 4, 4), 2.0)
        il.set_checks(False)
        try:
            assert not il.checks_enabled()
            check_image(bad)  # accepted: no value read
        finally:
            il.set_checks(True)
        with pytest.raises(ValueError, match=r"values outside \[0, 1\] \(min 2, max 2\)"):
            check_image(bad)

    def test_layer_checks_once_and_rejects_bad_values(self):
        layer = il.IlluminationInvariant(fixed_angle=120.0)
        with pytest.raises(ValueError, match="image contains non-finite values"):
            layer(torch.full((1, 3, 8, 8), float("inf")))
        with pytest.raises(ValueError, match=r"image has values outside \[0, 1\]"):
            layer(torch.full((1, 3, 8, 8), -0.6))
        assert il.checks_enabled()  # the layer's internal block restored the state


class TestChecksDisabled:
    def test_checks_disabled_is_scoped_and_thread_local(self):
        seen = {}

        def other_thread():
            seen["other"] = il.checks_enabled()

        with il.checks_disabled():
            with il.checks_disabled():
                assert not il.checks_enabled()
            assert not il.checks_enabled()
            t = threading.Thread(target=other_thread)
            t.start()
            t.join()
        assert seen["other"] and il.checks_enabled()

    def test_shape_and_dtype_checks_always_run(self):
        with il.checks_disabled():
            with pytest.raises(ValueError, match="must have 3 channels"):
                check_image(torch.rand(1, 4, 2, 2))
            with pytest.raises(TypeError, match="floating-point"):
                check_image(torch.zeros(1, 3, 2, 2, dtype=torch.int32))


class TestCheckImage:
    def test_messages_name_the_argument(self):
        with pytest.raises(TypeError, match="frames must be a torch.Tensor, got list"):
            check_image([1, 2], "frames")
        with pytest.raises(ValueError, match=r"frames must have shape \(B, C, H, W\), got \(3, 4\)"):
            check_image(torch.rand(3, 4), "frames")

    def test_messages_in_full(self):
        """The messages, whole (``test_robustness.py`` asserts their key part for every entry point)."""
        with pytest.raises(
            ValueError,
            match=r"image must have shape \(B, C, H, W\), got \(3, 6, 6\) \(3-D\); "
            r"add a batch dimension with image.unsqueeze\(0\)",
        ):
            check_image(torch.rand(3, 6, 6))
        with pytest.raises(ValueError, match=r"image must have 3 channels, got 4 \(shape \(1, 4, 6, 6\)\)"):
            check_image(torch.rand(1, 4, 6, 6))
        with pytest.raises(ValueError, match=r"image must be at least 1x1 pixels \(H x W\), got 0x6"):
            check_image(torch.rand(1, 3, 0, 6))
        with pytest.raises(
            TypeError,
            match=r"image must be a floating-point tensor with values in \[0, 1\], got dtype torch.uint8; "
            r"convert 8-bit images with image.float\(\) / 255",
        ):
            check_image(torch.zeros(1, 3, 6, 6, dtype=torch.uint8))
        with pytest.raises(
            ValueError,
            match=r"image has values outside \[0, 1\] \(min 2, max 2\) by more than the resampling tolerance 0.5; "
            r"they look like 8-bit values: divide by 255 \(image / 255\)$",
        ):
            check_image(torch.full((1, 3, 6, 6), 2.0))
        with pytest.raises(
            ValueError,
            match=r"image has values outside \[0, 1\] \(min -3, max 0.5\) by more than the resampling tolerance "
            r"0.5; scale it to \[0, 1\]$",
        ):
            check_image(torch.full((1, 3, 6, 6), 0.5).index_fill_(2, torch.tensor([0]), -3.0))
        with pytest.raises(
            TypeError,
            match=r"image must be a torch.Tensor, got a NumPy array; convert it with torch.from_numpy\(array\) "
            r"\(an H x W x 3 uint8 photo: torch.from_numpy\(array\).permute\(2, 0, 1\)\[None\].float\(\) / 255\)",
        ):
            check_image(np.zeros((6, 6, 3), np.uint8))
        with pytest.raises(
            ValueError,
            match=r"image must have 3 channels, got 6 \(shape \(2, 6, 8, 3\)\); it looks channels-last "
            r"\(B, H, W, C\): use image.permute\(0, 3, 1, 2\)$",
        ):
            check_image(torch.rand(2, 6, 8, 3))
        with pytest.raises(
            ValueError,
            match=r"image must have shape \(B, C, H, W\), got \(6, 8, 3\) \(3-D\); an H x W x C image becomes "
            r"\(1, C, H, W\) with image.permute\(2, 0, 1\).unsqueeze\(0\)$",
        ):
            check_image(torch.rand(6, 8, 3))

    def test_other_scales_nan_and_inf_are_refused(self):
        with pytest.raises(ValueError, match=r"by more than the resampling tolerance 0.5; they look like 8-bit"):
            check_image(torch.full((1, 3, 4, 4), 1.0 + VALUE_TOLERANCE + 1e-3))
        with pytest.raises(ValueError, match=r"divide by 255 \(image / 255\)"):
            check_image(torch.rand(1, 3, 4, 4) * 255)
        with pytest.raises(ValueError, match=r"min -0.6.*scale it to \[0, 1\]"):
            check_image(torch.full((1, 3, 4, 4), -0.6))
        for bad in (float("nan"), float("inf"), float("-inf")):
            with pytest.raises(ValueError, match=r"non-finite values \(NaN or Inf\)"):
                check_image(torch.full((1, 3, 4, 4), bad))

    def test_on_each_device_and_dtype(self, device, dtype):
        x = torch.rand(2, 3, 4, 4, device=device, dtype=dtype)
        assert check_image(x) is x
        over = x.clone()
        over[0, 0, 0, 0] = 1.25  # within the resampling tolerance: a clamped copy on the same device, same dtype
        out = check_image(over)
        assert (out.device, out.dtype) == (x.device, dtype)
        assert float(out.max()) == 1.0 and float(over.max()) == 1.25
        with pytest.raises(ValueError, match=r"divide by 255 \(image / 255\)"):
            check_image(x * 255)
        x[1, 2, 3, 3] = float("nan")
        with pytest.raises(
            ValueError,
            match=r"^image contains non-finite values \(NaN or Inf\): 1 of 96, the first at \(b, c, y, x\) = \(1, 2, 3, 3\)$",
        ):
            check_image(x)

    def test_non_finite_values_are_counted_and_the_first_one_located(self):
        x = torch.rand(2, 3, 5, 7)
        for index, value in (((1, 0, 4, 6), float("inf")), ((0, 2, 3, 1), float("nan")), ((1, 1, 0, 0), -float("inf"))):
            x[index] = value
        # first in row-major (b, c, y, x) order: batch 0 before batch 1, whatever the kind or the order of writing
        with pytest.raises(ValueError, match=r": 3 of 210, the first at \(b, c, y, x\) = \(0, 2, 3, 1\)$"):
            check_image(x, "frames")
        with pytest.raises(ValueError, match=r"^frames contains non-finite values \(NaN or Inf\)"):
            check_image(x, "frames")

    def test_rgba_names_the_alpha_channel_and_the_fix(self):
        rgba = torch.rand(2, 4, 6, 6)
        with pytest.raises(ValueError, match=r"got 4 \(shape \(2, 4, 6, 6\)\); a 4th channel is usually alpha \(RGBA\): "):
            check_image(rgba)
        with pytest.raises(ValueError, match=r"drop it with image\[:, :3\]$"):
            il.IlluminationInvariant()(rgba)
        assert check_image(rgba[:, :3]).shape == (2, 3, 6, 6)  # the fix it names is accepted


class TestCheckFinite:
    def test_names_the_argument_on_each_device_and_dtype(self, device, dtype):
        good = torch.linspace(-3.0, 3.0, 7, device=device, dtype=dtype)
        check_finite(good, "lam")  # any finite value passes: no range
        for bad in (float("nan"), float("inf"), float("-inf")):
            with pytest.raises(ValueError, match=r"^lam contains non-finite values \(NaN or Inf\)$"):
                check_finite(torch.cat([good, good.new_tensor([bad])]), "lam")

    def test_skipped_when_checks_are_off_and_for_empty_tensors(self):
        check_finite(torch.empty(0), "lam")
        with il.checks_disabled():
            check_finite(torch.tensor([float("nan")]), "lam")


# ---------------------------------------------------------------- resampling tolerance and empty batches


class TestResamplingTolerance:
    """Values that resampling a [0, 1] image produces are accepted and clamped; other scales are refused."""

    def test_float32_rounding_above_one_is_clamped(self):
        x = torch.full((1, 3, 4, 4), 0.5)
        x[0, :, 0, 0] = torch.nextafter(torch.tensor(1.0), torch.tensor(2.0))  # 1.0000001
        out = check_image(x)
        assert float(out.max()) == 1.0 and float(x.max()) > 1.0  # a clamped copy; the input is untouched

    def test_in_range_input_is_returned_as_is(self):
        x = torch.rand(2, 3, 4, 4)
        assert check_image(x) is x

    def test_bicubic_and_lanczos_resizes_of_a_real_photo_are_accepted(self, shared_data):
        import cv2

        path = min((shared_data / "webcam_tilde" / "data" / "webcam" / "frankfurt").rglob("*.png"))
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1].astype(np.float32) / 255.0
        img = np.ascontiguousarray(img[:240, :320])
        t = torch.from_numpy(img).permute(2, 0, 1)[None]
        resized = {
            "torch bicubic x2": torch.nn.functional.interpolate(t, scale_factor=2, mode="bicubic"),
            "cv2 lanczos4 x2": torch.from_numpy(
                cv2.resize(img, (640, 480), interpolation=cv2.INTER_LANCZOS4)
            ).permute(2, 0, 1)[None],
        }
        layer = il.IlluminationInvariant(fixed_angle=120.0)
        for name, x in resized.items():
            overshoot = max(float(x.max()) - 1.0, -float(x.min()))
            assert 0.0 < overshoot <= VALUE_TOLERANCE, name  # the photo does ring past [0, 1]
            out = layer(x)  # accepted
            torch.testing.assert_close(out, layer(x.clamp(0, 1)), msg=name)  # and computed on the clamped copy

    def test_tolerance_edges(self):
        lo, hi = torch.full((1, 3, 2, 2), -VALUE_TOLERANCE), torch.full((1, 3, 2, 2), 1.0 + VALUE_TOLERANCE)
        assert float(check_image(lo).min()) == 0.0 and float(check_image(hi).max()) == 1.0

    def test_unbounded_inputs_are_not_clamped(self):
        x = torch.full((1, 1, 2, 2), -7.0)
        assert check_image(x, channels=(1,), value_range=None) is x


EMPTY_CALLS = {
    # name: (call on an empty RGB batch, expected shape per the documented Shape sections)
    "IlluminationInvariant fused": (lambda e: il.IlluminationInvariant()(e), (0, 1, 16, 20)),
    "IlluminationInvariant nu": (lambda e: il.IlluminationInvariant(output="nu")(e), (0, 1, 16, 20)),
    "IlluminationInvariant shadow_free": (
        lambda e: il.IlluminationInvariant(output="shadow_free")(e),
        (0, 1, 16, 20),
    ),
    "IlluminationInvariant all": (lambda e: il.IlluminationInvariant(output="all")(e).angle, (0,)),
    "IlluminationInvariant fixed angle": (lambda e: il.IlluminationInvariant(fixed_angle=40.0)(e), (0, 1, 16, 20)),
    "IlluminationInvariant streams": (lambda e: il.IlluminationInvariant(tracking="streams")(e), (0, 1, 16, 20)),
    "IlluminationInvariant learnable": (
        lambda e: il.IlluminationInvariant(learnable=True, search=il.AngleSearch(soft=True))(e),
        (0, 1, 16, 20),
    ),
    "IlluminationInvariant grey input": (lambda e: il.IlluminationInvariant()(e[:, :1]), (0, 1, 16, 20)),
    "WienerReflectance": (lambda e: il.WienerReflectance()(e), (0, 1, 16, 20)),
    "WienerReflectance spectral": (lambda e: il.WienerReflectance(gamma=1.5)(e), (0, 1, 16, 20)),
    "wiener_decompose": (lambda e: il.wiener_decompose(e).mu_y, (0, 1, 16, 20)),
    "log_image": (lambda e: il.log_image(e), (0, 1, 16, 20)),
    "log_chromaticity": (lambda e: il.log_chromaticity(e), (0, 2, 16, 20)),
    "chromaticity_mask": (lambda e: il.chromaticity_mask(e), (0, 1, 16, 20)),
    "is_achromatic": (lambda e: il.is_achromatic(e), (0,)),
    "shadow_free": (lambda e: il.shadow_free(e, 40.0), (0, 1, 16, 20)),
    "maddern_invariant": (lambda e: il.maddern_invariant(e, 0.5), (0, 1, 16, 20)),
    "entropy_curve": (lambda e: il.entropy_curve(e, torch.arange(0.0, 180.0, 10.0)), (0, 18)),
    "invariant_angle": (lambda e: il.invariant_angle(e).angle, (0,)),
    "invariant_angle soft": (lambda e: il.invariant_angle(e, search=il.AngleSearch(soft=True)).angle, (0,)),
    "AngleTracker": (lambda e: il.AngleTracker()(e).angle, (0,)),
    "brightness_mask": (lambda e: il.brightness_mask(e), (0, 1, 16, 20)),
    "fuse": (lambda e: il.fuse(e[:, :1], e[:, :1], e[:, :1]), (0, 1, 16, 20)),
}


@pytest.mark.parametrize("name", list(EMPTY_CALLS))
def test_an_empty_batch_gives_an_empty_batch(name):
    call, shape = EMPTY_CALLS[name]
    out = call(torch.rand(0, 3, 16, 20))
    assert isinstance(out, torch.Tensor) and tuple(out.shape) == shape


def test_an_empty_batch_keeps_the_graph():
    x = torch.rand(0, 3, 16, 20, requires_grad=True)
    layer = il.IlluminationInvariant(learnable=True, search=il.AngleSearch(soft=True))
    layer(x).sum().backward()
    assert x.grad is not None and x.grad.shape == x.shape


# ---------------------------------------------------------------- the applications' validators


class TestCheckRepresentationBatch:
    def test_rejects_other_shapes_and_gives_float32(self):
        for bad in (torch.rand(3, 8, 8), torch.rand(1, 2, 8, 8)):
            with pytest.raises(
                ValueError, match=r"^a representation takes a \(B, 3, H, W\) or \(B, 1, H, W\) batch, got \("
            ):
                check_representation_batch(bad)
        assert check_representation_batch(torch.rand(2, 1, 4, 4, dtype=torch.float64)).dtype == torch.float32


class TestCheckSimilarity:
    def test_rejects_mismatched_or_not_2d(self):
        with pytest.raises(
            ValueError, match=r"^similarity \(2, 3\) and positives \(2, 2\) must be the same 2-D shape$"
        ):
            check_similarity(torch.zeros(2, 3), torch.zeros(2, 2, dtype=torch.bool))
        with pytest.raises(
            ValueError, match=r"^similarity \(4,\) and positives \(4,\) must be the same 2-D shape$"
        ):
            check_similarity(torch.zeros(4), torch.zeros(4, dtype=torch.bool))
        check_similarity(torch.zeros(2, 3), torch.zeros(2, 3, dtype=torch.bool))


class TestCheckU8:
    def test_rejects_anything_but_a_2d_uint8_array(self):
        check_u8(np.zeros((4, 5), np.uint8), "detect")
        with pytest.raises(
            ValueError, match=r"^detect must be a 2-D uint8 array \(convert with to_uint8\), got float32$"
        ):
            check_u8(np.zeros((4, 5), np.float32), "detect")
        with pytest.raises(ValueError, match=r"^describe must be a 2-D uint8 array .*, got uint8$"):
            check_u8(np.zeros((4, 5, 3), np.uint8), "describe")
        with pytest.raises(ValueError, match=r"got <class 'list'>$"):
            check_u8([[0]], "detect")


class TestCheckCollisions:
    def test_two_inputs_that_would_write_one_file(self, tmp_path):
        from illuminv_torch.data import DatasetError
        from illuminv_torch.transform.inputs import FrameSequence, ImageInput

        a, b = ImageInput(tmp_path / "a.png", Path("x.png")), ImageInput(tmp_path / "a.jpg", Path("x.png"))
        with pytest.raises(
            DatasetError, match=r"^two inputs would write the same output x.png: .*a.png and .*a.jpg$"
        ):
            check_collisions([a, b], [])
        v, w = FrameSequence(tmp_path / "v.mp4", Path("v")), FrameSequence(tmp_path / "v.avi", Path("v"))
        with pytest.raises(DatasetError, match=r"^two inputs would write the same output v/000000.png: "):
            check_collisions([], [v, w])
        frame_like = ImageInput(tmp_path / "000003.jpg", Path("v/000003.png"))
        with pytest.raises(
            DatasetError, match=r"^two inputs would write the same output folder v: the frames of "
        ):
            check_collisions([frame_like], [v])
        check_collisions([a, ImageInput(tmp_path / "b.png", Path("v/b.png"))], [v])  # distinct outputs pass


class TestCheckRepresentations:
    def test_an_unknown_or_unusable_spec_fails_before_any_work(self):
        from illuminv_torch.cli import CommandError

        check_representations(["raw", "raw+nu"])  # a matching spec: each part is probed
        with pytest.raises(
            CommandError,
            match=r"^representation 'bogus' is not usable: unknown representation 'bogus'; choose from ",
        ):
            check_representations(["raw+bogus"])
        with pytest.raises(CommandError, match=r"^representation 'nu:lamda=1' is not usable: .* has no argument"):
            check_representations(["nu:lamda=1"])
