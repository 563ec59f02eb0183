"""The shared input contract: messages, the value-check switches, and their thread semantics."""

from __future__ import annotations

import threading

import pytest
import torch

import illuminv_torch as il
from illuminv_torch._checks import check_image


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

    def test_layer_checks_once_and_rejects_bad_values(self):
        layer = il.IlluminationInvariant(angle=120.0)
        with pytest.raises(ValueError, match="image contains non-finite values"):
            layer(torch.full((1, 3, 8, 8), float("inf")))
        with pytest.raises(ValueError, match=r"image has values outside \[0, 1\]"):
            layer(torch.full((1, 3, 8, 8), -0.5))
        assert il.checks_enabled()  # the layer's internal block restored the state

    def test_messages_name_the_argument(self):
        with pytest.raises(TypeError, match="frames must be a torch.Tensor, got list"):
            check_image([1, 2], "frames")
        with pytest.raises(ValueError, match=r"frames must have shape \(B, C, H, W\), got \(3, 4\)"):
            check_image(torch.rand(3, 4), "frames")
