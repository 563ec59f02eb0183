"""Property-based tests (hypothesis): finiteness, batch consistency, exact invariances, determinism.

Every example is cheap (images of at most 8 x 8 pixels, a fixed angle or a coarse search where the search is not
under test) so that the whole file generates several thousand cases in well under a minute. The example counts
come from ``_BUDGET`` (scaled by the ``ILLUMINV_HYPOTHESIS_SCALE`` environment variable, default 1); runs are
derandomised (same examples every run, so CI is reproducible) and have no deadline. The number of cases run is
counted per test and, when ``ILLUMINV_CASE_LOG`` names a file, appended to it (``pytest
--hypothesis-show-statistics`` shows the same counts).
"""

from __future__ import annotations

import pytest
import torch
from case_budget import CaseCounter, budget, report_at_module_end
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import illuminv_torch as iv
from illuminv_torch import IlluminationInvariant

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
DTYPES = (torch.float32, torch.float64, torch.float16, torch.bfloat16)
CASES = CaseCounter("test_properties")


def _settings(n: int) -> settings:
    return budget(n, HealthCheck.filter_too_much)


_report_cases = report_at_module_end(CASES)


# ------------------------------------------------------------------ strategies


@st.composite
def images(
    draw: st.DrawFn,
    channels: tuple[int, ...] = (3,),
    max_side: int = 8,
    max_batch: int = 3,
    lo: float = 0.0,
    hi: float = 1.0,
) -> torch.Tensor:
    """A float64 image batch with contents from uniform noise, extremes, constants, one colour or dark."""
    b = draw(st.integers(1, max_batch))
    c = draw(st.sampled_from(channels))
    h = draw(st.integers(1, max_side))
    w = draw(st.integers(1, max_side))
    seed = draw(st.integers(0, 2**31 - 1))
    kind = draw(st.sampled_from(["uniform", "extremes", "constant", "colour", "dark", "mixed", "channel0"]))
    g = torch.Generator().manual_seed(seed)
    shape = (b, c, h, w)
    if kind == "uniform":
        x = torch.rand(shape, generator=g, dtype=torch.float64)
    elif kind == "extremes":
        x = torch.randint(0, 2, shape, generator=g).to(torch.float64)
    elif kind == "constant":
        x = torch.full(shape, draw(st.floats(0.0, 1.0)), dtype=torch.float64)
    elif kind == "colour":
        x = torch.rand(1, c, 1, 1, generator=g, dtype=torch.float64).expand(shape).clone()
    elif kind == "dark":
        x = torch.rand(shape, generator=g, dtype=torch.float64) * draw(st.sampled_from([1e-6, 1e-3, 0.02]))
    elif kind == "channel0":
        x = torch.rand(shape, generator=g, dtype=torch.float64)
        x[:, draw(st.integers(0, c - 1))] = 0.0
    else:
        x = torch.rand(shape, generator=g, dtype=torch.float64)
        pick = torch.rand(shape, generator=g)
        x = torch.where(pick < 0.2, 0.0, torch.where(pick > 0.8, 1.0, x))
    return lo + (hi - lo) * x


def _cast(x: torch.Tensor, dtype: torch.dtype, device: str) -> torch.Tensor:
    return x.to(device=device, dtype=dtype)


def _finite_tree(out: object) -> bool:
    parts = out if isinstance(out, tuple) else (out,)
    return all(
        bool(torch.isfinite(p).all()) for p in parts if isinstance(p, torch.Tensor) and p.is_floating_point()
    )


def _loss(out: object) -> torch.Tensor:
    parts = out if isinstance(out, tuple) else (out,)
    total = torch.zeros(())
    for p in parts:
        if isinstance(p, torch.Tensor) and p.is_floating_point() and p.requires_grad:
            total = (
                total + (p.float() * torch.linspace(-1, 1, p.numel(), device=p.device).view(p.shape)).sum().cpu()
            )
    return total


# ------------------------------------------------------------------ finiteness (outputs and gradients)


@pytest.mark.parametrize("device", DEVICES)
@_settings(1400)
@given(
    x=images(channels=(1, 3)),
    dtype=st.sampled_from(DTYPES),
    output=st.sampled_from(["nu", "shadow_free", "fused"]),
)
def test_layer_outputs_and_gradients_are_finite(
    device: str, x: torch.Tensor, dtype: torch.dtype, output: str
) -> None:
    CASES.count("finite_layer_outputs")
    xx = _cast(x, dtype, device).requires_grad_(True)
    out = IlluminationInvariant(output=output, fixed_angle=120.0)(xx)
    assert out.dtype == dtype and out.shape == (x.shape[0], 1, *x.shape[2:])
    assert _finite_tree(out)
    loss = _loss(out)
    if loss.requires_grad:
        (grad,) = torch.autograd.grad(loss, xx, allow_unused=True)
        assert grad is None or bool(torch.isfinite(grad).all())


@pytest.mark.parametrize("device", DEVICES)
@_settings(150)
@given(x=images(channels=(1, 3), max_side=6, max_batch=2), dtype=st.sampled_from(DTYPES), learn=st.booleans())
def test_layer_all_outputs_and_gradients_are_finite(
    device: str, x: torch.Tensor, dtype: torch.dtype, learn: bool
) -> None:
    CASES.count("finite_layer_all")
    layer = IlluminationInvariant(output="all", fixed_angle=37.0, learnable=learn).to(device)
    xx = _cast(x, dtype, device).requires_grad_(True)
    out = layer(xx)
    assert _finite_tree(out)
    # every field, fused included: the standardisation's std floor (0.01) bounds its gradient for flat images
    grads = torch.autograd.grad(_loss(tuple(out)), [xx, *layer.parameters()], allow_unused=True)
    assert all(g is None or bool(torch.isfinite(g).all()) for g in grads)


@pytest.mark.parametrize("device", DEVICES)
@_settings(1200)
@given(x=images(channels=(1, 3)), dtype=st.sampled_from(DTYPES), lam=st.sampled_from([1e-3, 0.5, 50.0]))
def test_wiener_outputs_and_gradients_are_finite(
    device: str, x: torch.Tensor, dtype: torch.dtype, lam: float
) -> None:
    CASES.count("finite_wiener")
    xx = _cast(x, dtype, device).requires_grad_(True)
    res = iv.wiener_decompose(xx, lam=lam)
    assert all(t.dtype == dtype for t in res)
    assert _finite_tree(tuple(res))
    (grad,) = torch.autograd.grad(_loss(tuple(res)), xx)
    assert bool(torch.isfinite(grad).all())
    nu = iv.WienerReflectance(lam=lam)(xx)  # the nu-only map
    assert nu.dtype == dtype and _finite_tree(nu)
    (grad,) = torch.autograd.grad(_loss(nu), xx)
    assert bool(torch.isfinite(grad).all())


@pytest.mark.parametrize("device", DEVICES)
@_settings(1500)
@given(
    x=images(),
    dtype=st.sampled_from(DTYPES),
    angle=st.floats(-720.0, 720.0),
    kind=st.sampled_from(["band_ratio", "geometric_mean"]),
)
def test_chromaticity_and_shadow_free_are_finite(
    device: str, x: torch.Tensor, dtype: torch.dtype, angle: float, kind: str
) -> None:
    CASES.count("finite_chromaticity")
    xx = _cast(x, dtype, device).requires_grad_(True)
    chi = iv.log_chromaticity(xx, chromaticity=kind)
    sf = iv.shadow_free(xx, angle, chromaticity=kind)
    assert chi.dtype == dtype and sf.dtype == dtype
    assert _finite_tree((chi, sf))
    (grad,) = torch.autograd.grad(_loss((chi, sf)), xx)
    assert bool(torch.isfinite(grad).all())


@pytest.mark.parametrize("device", DEVICES)
@_settings(700)
@given(
    x=images(max_side=6, max_batch=2),
    dtype=st.sampled_from(DTYPES),
    estimator=st.sampled_from(["fixed", "finlayson"]),
    method=st.sampled_from(["histogram", "pixels"]),
)
def test_entropy_curve_and_gradients_are_finite(
    device: str, x: torch.Tensor, dtype: torch.dtype, estimator: str, method: str
) -> None:
    CASES.count("finite_entropy")
    if method == "pixels":
        estimator = "fixed"
    xx = _cast(x, dtype, device).requires_grad_(True)
    angles = torch.tensor([0.0, 45.0, 120.0, 179.5], device=device)
    histogram = iv.Histogram(bins=8, fine_bins=16, estimator=estimator)
    h = iv.entropy_curve(xx, angles, method=method, histogram=histogram)
    assert h.shape == (x.shape[0], 4) and h.dtype == dtype
    assert _finite_tree(h)
    (grad,) = torch.autograd.grad(_loss(h), xx, allow_unused=True)
    assert grad is None or bool(torch.isfinite(grad).all())


@pytest.mark.parametrize("device", DEVICES)
@_settings(500)
@given(x=images(max_side=6, max_batch=2), dtype=st.sampled_from(DTYPES), soft=st.booleans())
def test_invariant_angle_is_finite_and_in_range(
    device: str, x: torch.Tensor, dtype: torch.dtype, soft: bool
) -> None:
    CASES.count("finite_angle")
    xx = _cast(x, dtype, device).requires_grad_(soft)
    search = iv.AngleSearch(step=3.0, coarse_step=15.0, refine=6.0, soft=soft)
    found = iv.invariant_angle(xx, search=search, histogram=iv.Histogram(bins=8, fine_bins=16))
    angle = found.angle.double()
    assert found.angle.dtype == dtype and _finite_tree(tuple(found))
    assert bool(((angle >= 0) & (angle <= 180)).all())  # 180 only by rounding of a low-precision dtype
    achromatic = iv.is_achromatic(xx.detach())
    assert torch.equal(
        found.angle[achromatic].double(), torch.full_like(angle[achromatic], iv.angle.DEFAULT_FALLBACK_ANGLE)
    ) or dtype in (torch.float16, torch.bfloat16)
    if soft and found.angle.requires_grad:
        (grad,) = torch.autograd.grad(found.angle.float().sum(), xx, allow_unused=True)
        assert grad is None or bool(torch.isfinite(grad).all())


@_settings(200)
@given(x=images(channels=(1, 3), max_side=6, max_batch=2), sigma=st.sampled_from([1e-3, 0.1, 5.0]))
def test_brightness_mask_and_fuse_are_finite(x: torch.Tensor, sigma: float) -> None:
    CASES.count("finite_mask_fuse")
    xx = x.float().requires_grad_(True)
    m = iv.brightness_mask(xx, sigma)
    assert bool(((m >= 0) & (m <= 1)).all())
    nu = xx.mean(dim=1, keepdim=True)
    out = iv.fuse(nu, 1.0 - nu, m)
    assert _finite_tree((m, out))
    (grad,) = torch.autograd.grad(_loss((m, out)), xx)
    assert bool(torch.isfinite(grad).all())


# ------------------------------------------------------------------ batch consistency and determinism


@_settings(300)
@given(x=images(channels=(1, 3), max_side=6), output=st.sampled_from(["nu", "shadow_free", "fused"]))
def test_batch_consistency(x: torch.Tensor, output: str) -> None:
    CASES.count("batch_consistency")
    layer = IlluminationInvariant(output=output, fixed_angle=120.0)
    whole = layer(x)
    for i in range(x.shape[0]):
        torch.testing.assert_close(whole[i : i + 1], layer(x[i : i + 1]), rtol=1e-9, atol=1e-9)


@_settings(200)
@given(x=images(max_side=6))
def test_angle_search_batch_consistency(x: torch.Tensor) -> None:
    CASES.count("angle_batch_consistency")
    kw = {
        "search": iv.AngleSearch(step=3.0, coarse_step=15.0, refine=6.0),
        "histogram": iv.Histogram(bins=8, fine_bins=16),
    }
    whole = iv.invariant_angle(x, **kw).angle
    single = torch.cat([iv.invariant_angle(x[i : i + 1], **kw).angle for i in range(x.shape[0])])
    torch.testing.assert_close(whole, single, rtol=0, atol=1e-7)


@_settings(200)
@given(x=images(channels=(1, 3), max_side=6), dtype=st.sampled_from(DTYPES))
def test_determinism_bit_for_bit(x: torch.Tensor, dtype: torch.dtype) -> None:
    CASES.count("determinism")
    xx = x.to(dtype)
    layer = IlluminationInvariant(output="all", fixed_angle=75.0)
    a, b = layer(xx), layer(xx.clone())
    for u, v in zip(a, b, strict=True):
        assert torch.equal(u, v)


# ------------------------------------------------------------------ exact invariances


@_settings(500)
@given(
    x=images(channels=(1, 3), lo=0.05, hi=0.45),
    k=st.floats(0.2, 2.0),
    solver=st.sampled_from(["tridiagonal", "spectral"]),
)
def test_global_scale_leaves_nu_unchanged(x: torch.Tensor, k: float, solver: str) -> None:
    """nu = (f - mu_x) + (f - mu_y) with f = log(grey + eps): a scale k adds log k to f and to both mu."""
    CASES.count("scale_nu")
    if solver == "spectral" and max(x.shape[-2:]) > 4:
        solver = "tridiagonal"  # the spectral path is slower; its invariance is the same
    a = iv.wiener_decompose(x, eps=1e-12, solver=solver).nu
    b = iv.wiener_decompose(x * k, eps=1e-12, solver=solver).nu
    torch.testing.assert_close(a, b, rtol=0, atol=1e-7)


@_settings(1000)
@given(
    x=images(lo=0.01, hi=0.45),
    k=st.floats(0.2, 2.0),
    angle=st.floats(0.0, 180.0),
    kind=st.sampled_from(["band_ratio", "geometric_mean"]),
)
def test_global_scale_leaves_shadow_free_unchanged(x: torch.Tensor, k: float, angle: float, kind: str) -> None:
    """Log-chromaticity ratios are scale-free (away from the eps floor of 1e-3 and from saturation)."""
    CASES.count("scale_shadow_free")
    torch.testing.assert_close(
        iv.shadow_free(x, angle, chromaticity=kind), iv.shadow_free(x * k, angle, chromaticity=kind), rtol=0, atol=1e-9
    )


@_settings(1000)
@given(
    x=images(lo=0.01, hi=0.3, max_batch=2),
    gains=st.lists(st.floats(0.3, 3.0), min_size=3, max_size=3),
    angle=st.floats(0.0, 180.0),
    kind=st.sampled_from(["band_ratio", "geometric_mean"]),
)
def test_channel_gain_shifts_shadow_free_by_a_constant(
    x: torch.Tensor, gains: list[float], angle: float, kind: str
) -> None:
    """A per-channel gain (a change of illuminant colour) adds a constant to the log-chromaticity, hence to I'."""
    CASES.count("gain_shadow_free")
    g = torch.tensor(gains, dtype=x.dtype).view(1, 3, 1, 1)
    diff = iv.shadow_free(x * g, angle, chromaticity=kind) - iv.shadow_free(x, angle, chromaticity=kind)
    spread = diff.flatten(1).amax(dim=1) - diff.flatten(1).amin(dim=1)
    assert float(spread.max()) < 1e-9


@_settings(500)
@given(
    x=images(channels=(1, 3)), lam=st.sampled_from([0.05, 0.5, 5.0]), gamma=st.sampled_from([2.0, 2.0, 2.0, 1.0])
)
def test_transposing_the_image_transposes_nu(x: torch.Tensor, lam: float, gamma: float) -> None:
    CASES.count("transpose_nu")
    a = iv.wiener_decompose(x, lam=lam, gamma=gamma).nu
    b = iv.wiener_decompose(x.transpose(-1, -2).contiguous(), lam=lam, gamma=gamma).nu
    torch.testing.assert_close(b, a.transpose(-1, -2), rtol=1e-9, atol=1e-9)
