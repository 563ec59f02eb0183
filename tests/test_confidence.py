"""AngleEstimate.confidence, the 2 x 2 chroma blocks of the search, and the layer's trust rule (issue 11)."""

from __future__ import annotations

import math

import pytest
import torch
from synthetic import make_scene

from illuminv_torch import IlluminationInvariant
from illuminv_torch.angle import (
    CONFIDENCE_EXCLUSION,
    CONFIDENCE_SCALE,
    DEFAULT_PRIOR,
    TRUSTED_CONFIDENCE,
    AngleSearch,
    AngleTracker,
    Histogram,
    invariant_angle,
)
from illuminv_torch.fusion import standardize

PLAIN = AngleSearch(prior=None)  # the entropy alone


def _isotropic(h: int = 64, w: int = 96) -> torch.Tensor:
    """An image whose log-chromaticities lie evenly on a circle: every projection has the same spread, so
    no direction is better than another (the entropy curve is flat up to binning)."""
    phi = torch.rand(h * w, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * 2 * math.pi
    r = 0.5 * torch.rand(h * w, generator=torch.Generator().manual_seed(1), dtype=torch.float64).sqrt()
    b = torch.full_like(phi, 0.25)
    img = torch.stack([b * (r * phi.cos()).exp(), b * (r * phi.sin()).exp(), b]).view(1, 3, h, w)
    return img.float().clamp(0, 1)


def _rival_margin(found, i: int) -> float:
    """The definition of the confidence, from the returned curve (independent of the implementation)."""
    h, grid = found.entropy[i].double(), found.angles.double()
    grid = grid if grid.ndim == 1 else grid[i]
    d = torch.remainder(grid - float(found.angle[i]), 180.0)
    d = torch.minimum(d, 180.0 - d)
    far = d >= CONFIDENCE_EXCLUSION
    rival = h[far].min() if bool(far.any()) else torch.minimum(h[0], h[-1])
    return float(((rival - h.min()) / CONFIDENCE_SCALE).clamp(0, 1))


def test_confidence_follows_its_definition_and_separates_clear_from_flat_curves() -> None:
    x = torch.cat([make_scene(1).image, _isotropic()])
    found = invariant_angle(x, search=PLAIN)  # the entropy alone (the default sRGB prior: see the next test)
    assert found.confidence.shape == (2,) and found.confidence.dtype == x.dtype
    for i in range(2):
        assert float(found.confidence[i]) == pytest.approx(_rival_margin(found, i), abs=1e-5)
    assert float(found.confidence[0]) == 1.0  # an easy Planckian scene: one clear minimum
    assert float(found.confidence[1]) < TRUSTED_CONFIDENCE  # no preferred direction
    window = invariant_angle(x[:1], center=float(found.angle[0]), search=PLAIN)
    assert float(window.confidence[0]) == pytest.approx(_rival_margin(window, 0), abs=1e-5)


def test_with_the_prior_a_flat_curve_is_decided_by_the_prior() -> None:
    """The confidence reads the penalised curve: on an image without a preferred direction the default prior's
    minimum is clear (the prior's angle, trusted), by the same definition."""
    found = invariant_angle(_isotropic())
    assert float(found.confidence[0]) == pytest.approx(_rival_margin(found, 0), abs=1e-5)
    assert float(found.confidence[0]) >= TRUSTED_CONFIDENCE
    assert abs(float(found.angle[0]) - DEFAULT_PRIOR.angle) < 2.0


def test_confidence_is_zero_for_achromatic_and_one_for_a_fixed_angle() -> None:
    grey = torch.full((1, 3, 16, 16), 0.4)
    x = torch.cat([make_scene(2).image[..., :16, :16], grey])
    assert invariant_angle(x).confidence[1] == 0.0
    fixed = AngleTracker(fixed_angle=120.0)(x)
    assert fixed.confidence.tolist() == [1.0, 0.0]
    tracked = AngleTracker()(x)
    assert float(tracked.confidence[1]) == 0.0 and 0.0 <= float(tracked.confidence[0]) <= 1.0


def test_layer_treats_an_untrusted_angle_like_achromatic() -> None:
    x = torch.cat([make_scene(3).image, _isotropic()])
    res = IlluminationInvariant(output="all", search=PLAIN)(x)
    assert res.achromatic.tolist() == [False, True]
    assert torch.equal(res.shadow_free[1], torch.zeros_like(res.shadow_free[1]))
    torch.testing.assert_close(res.fused[1:], standardize(res.nu[1:]))
    fused = IlluminationInvariant(search=PLAIN)(x)
    torch.testing.assert_close(fused, res.fused)
    # the trusted image is unchanged by the rule: a fixed angle (always trusted) at its angle gives the same I''
    fixed = IlluminationInvariant(output="all", fixed_angle=float(res.angle[0]), search=PLAIN)(x[:1])
    torch.testing.assert_close(fixed.fused, res.fused[:1], rtol=1e-4, atol=1e-4)


def test_chroma_blocks_are_the_2x2_means() -> None:
    # the search on 2 x 2 blocks equals the per-pixel search on the 2 x 2 average-pooled image
    x = make_scene(4).image
    pooled = torch.nn.functional.avg_pool2d(x, 2)
    a, b = invariant_angle(x), invariant_angle(pooled, histogram=Histogram(chroma_pool=1))
    torch.testing.assert_close(a.angle, b.angle)
    torch.testing.assert_close(a.entropy, b.entropy)
    # with subsampling (s = 4 at 128 x 128 and 1024 pixels) the block at each sampled pixel
    y = 0.05 + 0.9 * torch.rand(1, 3, 128, 128, generator=torch.Generator().manual_seed(5))
    blocks = torch.nn.functional.avg_pool2d(y, 2)[:, :, ::2, ::2]
    torch.testing.assert_close(
        invariant_angle(y, histogram=Histogram(max_pixels=1024)).entropy,
        invariant_angle(blocks, histogram=Histogram(chroma_pool=1, max_pixels=None)).entropy,
    )
    # a block with a clipped (or too dark) pixel is dropped, as that pixel is: every block of this image has
    # one, so the search sees no chromaticity although the block means are coloured
    z = 0.05 + 0.9 * torch.rand(1, 3, 16, 16, generator=torch.Generator().manual_seed(6))
    z[:, :, ::2, ::2] = 1.0
    per_pixel = Histogram(chroma_pool=1)
    assert bool(invariant_angle(z).achromatic[0])
    assert not bool(invariant_angle(z, histogram=per_pixel).achromatic[0])


def test_chroma_pool_errors() -> None:
    for bad in (0, 3, True, 2.0):
        with pytest.raises(ValueError, match=r"chroma_pool must be 1 \(every pixel\) or 2 \(2 x 2 blocks"):
            Histogram(chroma_pool=bad)
    with pytest.raises(ValueError, match="chroma_pool must be 1"):
        AngleTracker(histogram=Histogram(chroma_pool=4))
