"""illuminv_torch.to_uint8: the 8-bit output stage (robust min-max, optional local CLAHE), one class."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import illuminv_torch
from illuminv_torch import IlluminationInvariant, to_uint8
from illuminv_torch.evaluation import to_uint8 as to_uint8_array


class TestToUint8:
    def test_plain_matches_numpy_percentile_min_max(self):
        x = torch.randn(3, 1, 40, 50, dtype=torch.float64) * 7 - 2
        out = to_uint8(x, local=False)
        assert out.dtype == torch.uint8 and out.shape == (3, 1, 40, 50)
        for b in range(3):
            a = x[b, 0].numpy()
            lo, hi = np.percentile(a, [0.5, 99.5])
            expected = np.clip((a - lo) * 255.0 / (hi - lo) + 0.5, 0, 255).astype(np.uint8)
            assert np.abs(out[b, 0].numpy().astype(int) - expected.astype(int)).max() <= 1
        # invariant to the scale and offset of the representation
        assert torch.equal(to_uint8(3 * x + 5), to_uint8(x))
        assert (to_uint8(torch.zeros(2, 1, 4, 4)) == 0).all()
        assert np.array_equal(to_uint8_array(x[0]), out[0, 0].numpy())  # the evaluation's numpy view

    def test_local_normalisation_lifts_contrast_in_a_dark_region(self):
        # a texture of equal log contrast in a bright and a dim half: the global stretch leaves the dim half at a few
        # grey levels, the local normalisation spreads both halves
        g = torch.Generator().manual_seed(1)
        texture = torch.rand(1, 1, 128, 128, generator=g)
        illum = torch.ones(1, 1, 128, 128)
        illum[..., 64:] = 0.05
        image = texture * illum
        dark = slice(64, None)
        plain = to_uint8(image, local=False)[..., dark].float().std()
        local = to_uint8(image, highpass=None)[..., dark].float().std()
        assert local > 3 * plain

    def test_layer_output_round_trip_is_uint8_and_public(self):
        x = torch.rand(2, 3, 48, 64)
        out = illuminv_torch.to_uint8(IlluminationInvariant()(x))
        assert out.dtype == torch.uint8 and out.shape == (2, 1, 48, 64) and int(out.max()) > 200

    def test_errors(self):
        with pytest.raises(ValueError, match=r"need 0 <= low < high <= 100, got low=50, high=10"):
            to_uint8(torch.rand(1, 1, 4, 4), low=50, high=10)
        with pytest.raises(ValueError, match="clip must be > 0, got 0"):
            to_uint8(torch.rand(1, 1, 4, 4), clip=0)
        with pytest.raises(ValueError, match="highpass must be > 0 or None, got -1"):
            to_uint8(torch.rand(1, 1, 4, 4), highpass=-1)

    def test_highpass_removes_a_smooth_illumination_before_the_8_bits(self):
        # a strong smooth ramp plus a fine texture: after the high-pass the 8-bit image follows the texture
        g = torch.Generator().manual_seed(2)
        texture = torch.rand(1, 1, 96, 128, generator=g, dtype=torch.float64)
        ramp = torch.linspace(0, 20, 128, dtype=torch.float64).expand(1, 1, 96, 128)
        image = ramp + texture

        def corr(out):
            a, b = out.double().flatten(), texture.flatten()
            return float(torch.corrcoef(torch.stack([a, b]))[0, 1])

        assert corr(to_uint8(image, local=False)) < 0.2
        assert corr(to_uint8(image)) > 0.6  # default high-pass, 40 cycles per width

    def test_smoke_device_dtype(self, device, dtype):
        x = torch.randn(2, 1, 32, 40, device=device, dtype=dtype)
        for local in (True, False):
            out = to_uint8(x, local=local)
            assert out.shape == (2, 1, 32, 40) and out.dtype == torch.uint8 and out.device == x.device

    def test_batch_consistency(self):
        x = torch.randn(3, 1, 32, 40)
        for local in (True, False):
            assert torch.equal(to_uint8(x, local=local)[1:2], to_uint8(x[1:2], local=local))

    def test_channel_error(self):
        with pytest.raises(ValueError, match=r"image must have 1 channels, got 3"):
            to_uint8(torch.rand(1, 3, 8, 8))
