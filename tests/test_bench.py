"""The realistic image bench (tests/bench.py): its physics, and the angle search on it.

432 scenes (3 raw sensor families and the same with a JPEG engine's colour correction, ``+ccm``, x 3 JPEG
settings x 24 seeds, 64 x 96). The acceptance targets (>= 90 % within 2 deg, step < 10 % at p90) are NOT met; they
are measured and reported by ``benchmarks/shadow_free_bench.py`` (``docs/shadow_free.md``). These tests pin what
holds: the bench's truth is what it claims to be, the search on 2 x 2 chroma blocks is not worse than the
per-pixel search, the sRGB angle prior (the default) beats the plain entropy search on the ``+ccm`` images (what
JPEGs are), and I' at the found angle removes most of the log-intensity step of the raw families' shadows.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from bench import (
    CCM_FAMILIES,
    JPEG_QUALITIES,
    RAW_FAMILIES,
    SENSOR_FAMILIES,
    angle_error,
    camera_frames,
    camera_scenes,
    make_bench_scene,
    pooled_angle,
    sensors,
    shadow_steps,
    srgb_encode,
    true_angle_from_steps,
)
from synthetic import true_angle

from illuminv_torch.angle import AngleSearch, Histogram, invariant_angle

SEEDS = range(20_000, 20_024)  # disjoint from the tuning seeds (< 1000) and the reported ones (10000 on)


@pytest.fixture(scope="module")
def measured() -> dict[tuple[str, int | None], dict[str, np.ndarray]]:
    out = {}
    for family in SENSOR_FAMILIES:
        for jpeg in JPEG_QUALITIES:
            err, plain, old, steps, ratio = [], [], [], [], []
            for seed in SEEDS:
                sc = make_bench_scene(seed, family, jpeg)
                angle = float(invariant_angle(sc.image).angle[0])
                err.append(float(angle_error(angle, sc.angle)))
                plain_angle = invariant_angle(sc.image, search=AngleSearch(prior=None)).angle[0]
                plain.append(float(angle_error(float(plain_angle), sc.angle)))
                per_pixel = Histogram(chroma_pool=1)
                pixels = invariant_angle(sc.image, search=AngleSearch(prior=None), histogram=per_pixel).angle[0]
                old.append(float(angle_error(float(pixels), sc.angle)))
                img = sc.image[0].permute(1, 2, 0).numpy().astype(np.float64)
                steps.append(shadow_steps(img, angle, sc.labels, sc.lit, sc.shadow))
                ratio.append(angle_error(true_angle_from_steps(img, sc.labels, sc.lit, sc.shadow), sc.angle))
            out[family, jpeg] = {
                "err": np.array(err),
                "plain": np.array(plain),
                "old": np.array(old),
                "steps": np.concatenate(steps),
                "oracle": np.array(ratio),
            }
    return out


def test_truth_of_narrow_band_planckian_linear_scenes_is_the_closed_form() -> None:
    """Without the camera (no sRGB, noise, JPEG), Dirac-like narrow bands and Planckian light give parallel
    shadow steps: the truth of :func:`true_angle_from_steps` is the closed form of tests/synthetic.py."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        peaks = np.array([rng.uniform(590, 640), rng.uniform(510, 560), rng.uniform(430, 470)])
        refl = rng.uniform(0.2, 0.9, size=(4, 3))
        t_lit, t_shadow = rng.uniform(5000, 6500), rng.uniform(9000, 20000)

        def wien(t: float, peaks: np.ndarray = peaks) -> np.ndarray:
            return peaks**-5 * np.exp(-1.4388e7 / (t * peaks))

        labels = np.tile(np.arange(4), (16, 1))  # four materials in columns, lit in the top half
        lit = np.zeros(labels.shape, bool)
        lit[:8] = True
        scale = wien(t_lit).max()  # the true_angle_from_steps floor (1e-6) is for values in [0, 1]
        img = refl[labels] * np.where(lit[..., None], wien(t_lit), 0.4 * wien(t_shadow)) / scale
        got = true_angle_from_steps(img, labels, lit, ~lit)
        assert float(angle_error(got, true_angle(peaks))) < 0.01


def test_bench_images_are_8_bit_and_the_truth_removes_the_clean_steps() -> None:
    sc = make_bench_scene(20_100, "broad", 75)
    codes = sc.image * 255.0
    assert torch.equal(codes, codes.round()) and sc.image.shape == (1, 3, 64, 96)
    assert sc.lit.any() and sc.shadow.any() and set(np.unique(sc.labels)) == set(range(6))
    steps = [
        np.mean(shadow_steps(sc.clean, sc.angle + d, sc.labels, sc.lit, sc.shadow) ** 2) for d in (-10, 0, 10)
    ]
    assert steps[1] < min(steps[0], steps[2])
    q = sensors(np.random.default_rng(1), "measured")
    assert q.shape == (31, 3) and (q >= 0).all()
    np.testing.assert_allclose(srgb_encode(np.array([0.0, 0.0031308, 1.0])), [0.0, 0.04045, 1.0], atol=1e-4)


def test_pooled_camera_truth_and_its_oracle() -> None:
    """The camera's truth pools its frames' step scatters: one frame's pooled angle is that frame's truth; the
    camera oracle on images that equal the noise-free ones is the truth itself; ``camera_frames`` delivers the
    frames of ``camera_scenes`` and that truth."""
    shots = camera_scenes(7, "narrow", frames=3)
    assert pooled_angle(shots[:1]) == pytest.approx(shots[0].angle, abs=1e-9)
    clean = [
        dataclasses.replace(s, image=torch.from_numpy(s.clean.transpose(2, 0, 1)[None].astype(np.float32)))
        for s in shots
    ]
    assert float(angle_error(pooled_angle(clean, delivered=True), pooled_angle(shots))) < 0.05  # float32 rounding
    frames, truth = camera_frames(7, "narrow", frames=3)
    assert torch.equal(frames, torch.cat([s.image for s in shots])) and truth == pooled_angle(shots)
    # the delivered images are noisy, 8-bit: the oracle moves, within a few degrees for a lossless raw camera
    assert 0.0 < float(angle_error(pooled_angle(shots, delivered=True), truth)) < 5.0


def test_the_noise_leaves_an_ideal_estimator_close_to_the_truth(measured) -> None:
    """The label oracle (the truth's formula on the delivered image) is within 2 deg in most scenes of the raw
    families, and in a quarter of the ``+ccm`` scenes (the colour correction amplifies the chromatic noise): the
    bench's truth is recoverable from what the camera delivers (shares per row in docs/shadow_free.md)."""
    for (family, jpeg), m in measured.items():
        assert np.mean(m["oracle"] < 2.0) >= (0.4 if family in RAW_FAMILIES else 0.25), (family, jpeg)


def test_block_search_is_not_worse_than_the_per_pixel_search(measured) -> None:
    """Both without the prior, on the raw families."""
    raw = [m for (family, _), m in measured.items() if family in RAW_FAMILIES]
    assert sum(int((m["plain"] < 2.0).sum()) for m in raw) >= sum(int((m["old"] < 2.0).sum()) for m in raw)
    plain, old = (np.median(np.concatenate([m[key] for m in raw])) for key in ("plain", "old"))
    assert plain <= old


def _pooled(measured, families: tuple[str, ...], key: str) -> np.ndarray:
    return np.concatenate([m[key] for (family, _), m in measured.items() if family in families])


def test_the_srgb_prior_beats_the_plain_entropy_search(measured) -> None:
    """On the +ccm images (a JPEG engine's colour correction: what JPEGs are) the default prior cuts the median
    error of the plain entropy search by at least 40 % (measured here: 10.0 -> 5.0 deg) and raises the share within
    2 deg (0.13 -> 0.30); on the raw families it does not lower that share (0.14 -> 0.20)."""
    ccm, plain = _pooled(measured, CCM_FAMILIES, "err"), _pooled(measured, CCM_FAMILIES, "plain")
    print(
        f"\n+ccm rows: within 2 deg {np.mean(ccm < 2):.2f} (prior) / {np.mean(plain < 2):.2f} (none), median "
        f"{np.median(ccm):.1f} / {np.median(plain):.1f} deg"
    )
    assert np.median(ccm) <= 0.6 * np.median(plain)
    assert np.mean(ccm < 2.0) > np.mean(plain < 2.0)
    raw, raw_plain = _pooled(measured, RAW_FAMILIES, "err"), _pooled(measured, RAW_FAMILIES, "plain")
    print(f"raw rows: within 2 deg {np.mean(raw < 2):.2f} / {np.mean(raw_plain < 2):.2f}")
    assert np.mean(raw < 2.0) >= np.mean(raw_plain < 2.0)


def test_shadow_free_at_the_found_angle_removes_most_of_the_shadow(measured) -> None:
    """At the searched angle the I' step of the median material is under a quarter of its log-intensity step in
    every raw row (the acceptance asks < 10 % at the 90th percentile: not met, see docs/shadow_free.md), and
    under half in the ``+ccm`` rows (where colours clipped by the colour correction keep a step at every angle)."""
    for (family, jpeg), m in measured.items():
        assert np.median(m["steps"]) < (0.25 if family in RAW_FAMILIES else 0.5), (family, jpeg)
