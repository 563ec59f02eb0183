"""A realistic, seeded image bench for the shadow-free invariant I': what a real camera delivers.

Image formation (Shakeri & Zhang 2016, eq. 8-10, without the narrow-band and Wien shortcuts), in float64
NumPy, independent of the package, on a 400-700 nm grid every 10 nm:

* **sensors** of three families (:data:`SENSOR_FAMILIES`): ``"narrow"`` Gaussians with FWHM 20-40 nm,
  ``"broad"`` Gaussians with FWHM 80-120 nm (peaks R 580-650, G 500-560, B 420-480 nm in both), and
  ``"measured"``: the camera curves colour-science ships (Nikon 5100, Sigma SD Merrill; NPL measurements),
  each shifted by up to +- 8 nm and with random channel gains so that every scene has its own camera;
  each family also as ``"<family>+ccm"`` (:data:`CCM_FAMILIES`): the camera's JPEG engine, which is what a real
  JPEG comes from, white-balances the raw values to D65 (von Kries gains on the raw channels, from the lit
  illuminant) and applies a 3 x 3 colour-correction matrix to linear sRGB primaries, fitted per camera by least
  squares on the ColorChecker under D65 (:func:`colour_correction`); the noise is added to the raw values, so
  the matrix mixes and amplifies it as in a camera (``"measured+ccm"`` uses the Nikon only: the Sigma's Foveon
  layers overlap so much that a 3 x 3 matrix to sRGB amplifies the noise 5-8x);
* **light**: the sun is a CIE daylight (D-series) spectrum at 4500-6500 K or a Planckian at 5000-6500 K, the
  sky a CIE daylight at 9000-20000 K or a Planckian at 9000-20000 K; lit pixels get sun + sky, the shadow sky
  only (its intensity 25-60 % of the lit luminance), the penumbra ``(1 - s) sun + sky``;
* **materials**: six per scene, drawn from the 24 measured ColorChecker reflectances (BabelColor average) and
  random smooth spectra; **texture** of 2-10 % (log-normal albedo texture, spatially correlated, plus a
  third of it as a per-pixel spectral tilt, i.e. chromatic texture); achromatic shading;
* **camera**: exposure 0.5-1.0 of full scale at the brightest pixel (values above 1 clip), shot noise of a
  sensor with a full well of 1500-6000 electrons and read noise of 0.5-1.5 8-bit levels, the sRGB curve,
  8-bit quantisation, and optionally JPEG at quality 75 or 95 with 4:2:0 chroma (OpenCV's encoder).

Ground truth (:func:`true_angle_from_steps`): for broadband sensors there is no single illumination direction,
so the truth is defined on the noise-free image through the same sRGB curve: for each material ``m`` the shadow
step ``delta_m`` = mean band-ratio chromaticity ``chi'`` of its shadowed pixels minus that of its lit pixels;
the true angle is the projection direction ``d(theta)`` minimising ``sum_m |delta_m . d|^2 / |delta_m|^2`` (the
eigenvector of the smallest eigenvalue of ``sum_m delta_m delta_m^T / |delta_m|^2``), i.e. the direction that
removes the known shadow steps of the scene's materials best. For narrow-band sensors under Planckian light it
equals the closed form of :func:`tests.synthetic.true_angle` to a fraction of a degree.

Shadow step (:func:`shadow_steps`): for material ``m``, ``|mean I'(shadow) - mean I'(lit)|`` at an angle,
divided by ``|mean f(shadow) - mean f(lit)|`` with ``f`` the mean of the three channel logs (the
log-intensity step); the acceptance reads it at the 90th percentile of the materials.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache, lru_cache

import cv2
import numpy as np
import torch
from synthetic import _layout

RAW_FAMILIES = ("narrow", "broad", "measured")
"""Raw sensor families: the image is the sensor's own RGB through the sRGB curve (no colour correction)."""
CCM_FAMILIES = tuple(f + "+ccm" for f in RAW_FAMILIES)
"""The same cameras with a JPEG engine: white balance and a colour-correction matrix to sRGB primaries."""
SENSOR_FAMILIES = RAW_FAMILIES + CCM_FAMILIES
JPEG_QUALITIES = (None, 95, 75)
"""``None``: lossless 8-bit (PNG-like); 95 and 75: JPEG with 4:2:0 chroma."""

WAVELENGTHS = np.arange(400.0, 701.0, 10.0)
_C1, _C2 = 3.7418e-16, 1.4388e-2  # Planck's radiation constants (W m^2, m K)


@dataclass
class BenchScene:
    """One bench image and its ground truth."""

    image: torch.Tensor  # (1, 3, H, W) float32 in [0, 1], as the camera delivers it (sRGB, 8-bit, JPEG)
    clean: np.ndarray  # (H, W, 3) noise-free sRGB-encoded float image (no quantisation), for the truth
    angle: float  # true band-ratio angle (degrees, [0, 180)), see true_angle_from_steps
    family: str
    jpeg: int | None
    shadow: np.ndarray  # (H, W) bool: shadow core (sky only)
    lit: np.ndarray  # (H, W) bool: full sun
    labels: np.ndarray  # (H, W) int material index


def _gaussian(peak: float, fwhm: float) -> np.ndarray:
    sigma = fwhm / (2.0 * math.sqrt(2.0 * math.log(2.0)))
    return np.exp(-0.5 * ((WAVELENGTHS - peak) / sigma) ** 2)


@cache
def _measured_cameras() -> tuple[np.ndarray, ...]:
    import colour

    out = []
    for name in ("Nikon 5100 (NPL)", "Sigma SDMerill (NPL)"):
        msds = colour.MSDS_CAMERA_SENSITIVITIES[name]
        fine = np.arange(380.0, 781.0, 1.0)
        out.append(np.stack([np.interp(fine, msds.wavelengths, msds.values[:, k]) for k in range(3)], 1))
    return tuple(out)


@cache
def _colorchecker() -> np.ndarray:
    import colour

    sds = colour.SDS_COLOURCHECKERS["BabelColor Average"]
    return np.stack([np.interp(WAVELENGTHS, sd.wavelengths, sd.values) for sd in sds.values()])


@lru_cache(maxsize=256)
def _daylight(cct: float) -> np.ndarray:
    import colour

    sd = colour.sd_CIE_illuminant_D_series(colour.temperature.CCT_to_xy_CIE_D(cct))
    return np.interp(WAVELENGTHS, sd.wavelengths, sd.values)


def _planck(t: float) -> np.ndarray:
    lam = WAVELENGTHS * 1e-9
    return _C1 * lam**-5 / np.expm1(_C2 / (lam * t))


@cache
def srgb_sensors() -> np.ndarray:
    """``(31, 3)`` the effective sensors of linear sRGB: the CIE 1931 2-deg colour-matching functions through the
    XYZ -> linear sRGB matrix of IEC 61966-2-1 (primaries and D65 white point of the standard)."""
    import colour

    cmf = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    xyz = np.stack([np.interp(WAVELENGTHS, cmf.wavelengths, cmf.values[:, k]) for k in range(3)], 1)
    return xyz @ colour.models.RGB_COLOURSPACE_sRGB.matrix_XYZ_to_RGB.T


def colour_correction(q: np.ndarray) -> np.ndarray:
    """``(3, 3)`` colour-correction matrix ``A`` of a camera with sensors ``q``: raw RGB (white-balanced to D65)
    ``@ A`` = linear sRGB, least squares over the 24 ColorChecker patches under D65, scaled so that the D65
    white keeps the level of its largest raw channel."""
    cc, d65 = _colorchecker(), _daylight(6500.0)
    a = np.linalg.lstsq((cc * d65) @ q, (cc * d65) @ srgb_sensors(), rcond=None)[0]
    white = d65 @ q
    return a * (white.max() / (white @ a).max())


def sensors(rng: np.random.Generator, family: str) -> np.ndarray:
    """``(31, 3)`` R, G, B sensitivities of a random camera of ``family`` on :data:`WAVELENGTHS` (the raw
    sensors of a ``"+ccm"`` family: the same draws as the raw family, but ``"measured+ccm"`` is always the Nikon
    5100)."""
    ccm = family.endswith("+ccm")
    family = family.removesuffix("+ccm")
    if family == "measured":
        cams = _measured_cameras()
        pick = int(rng.integers(len(cams)))
        # "+ccm": the Bayer camera only; the Foveon layers of the Sigma overlap so much that a 3 x 3 CCM fitted
        # to sRGB amplifies the raw noise 5-8x (the Nikon's: about 2x, as in consumer cameras)
        cam = cams[0 if ccm else pick]
        fine = np.arange(380.0, 781.0, 1.0)
        q = np.stack([np.interp(WAVELENGTHS - rng.uniform(-8.0, 8.0), fine, cam[:, k]) for k in range(3)], 1)
    else:
        lo, hi = (20.0, 40.0) if family == "narrow" else (80.0, 120.0)
        peaks = (rng.uniform(580, 650), rng.uniform(500, 560), rng.uniform(420, 480))
        q = np.stack([_gaussian(p, rng.uniform(lo, hi)) for p in peaks], 1)
    return q / q.sum(axis=0, keepdims=True) * rng.uniform(0.7, 1.3, size=3)


def _lights(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    if rng.random() < 0.5:
        sun, sky = _daylight(round(rng.uniform(4500, 6500), -1)), _daylight(round(rng.uniform(9000, 20000), -2))
    else:
        sun, sky = _planck(rng.uniform(5000, 6500)), _planck(rng.uniform(9000, 20000))
    return sun / sun.mean(), sky / sky.mean()


def _materials(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, 31)`` reflectances: ColorChecker patches (not the greys) and random smooth spectra."""
    cc = _colorchecker()[:18]
    out = []
    for _ in range(n):
        if rng.random() < 0.6:
            out.append(cc[int(rng.integers(len(cc)))])
        else:
            centres = rng.uniform(380, 720, size=3)
            r = sum(
                rng.uniform(0.0, 0.6) * np.exp(-0.5 * ((WAVELENGTHS - c) / rng.uniform(30, 90)) ** 2)
                for c in centres
            )
            out.append(np.clip(0.05 + r, 0.03, 0.95))
    return np.stack(out)


def _smooth_noise(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Unit-variance Gaussian texture, correlated over about a pixel (a blur of sigma 0.8 px)."""
    n = cv2.GaussianBlur(rng.standard_normal((h, w)), (0, 0), 0.8)
    return n / n.std()


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) of linear values in [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def _jpeg(img8: np.ndarray, quality: int) -> np.ndarray:
    params = [
        cv2.IMWRITE_JPEG_QUALITY,
        quality,
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420,
    ]
    ok, buf = cv2.imencode(".jpg", img8[..., ::-1], params)
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]


def lit_and_shadowed(
    labels: np.ndarray, lit: np.ndarray, shadow: np.ndarray
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``(lit pixels, shadowed pixels)`` boolean masks of each material with at least 4 of both, in label order."""
    for m in np.unique(labels):
        a, b = (labels == m) & lit, (labels == m) & shadow
        if a.sum() >= 4 and b.sum() >= 4:
            yield a, b


def material_steps(clean: np.ndarray, labels: np.ndarray, lit: np.ndarray, shadow: np.ndarray) -> np.ndarray:
    """``(M, 2)``: per material with at least 4 lit and 4 shadowed pixels, its shadow step ``delta_m`` in
    ``chi'`` (mean of the shadowed pixels minus mean of the lit ones; module docstring)."""
    logs = np.log(np.clip(clean, 1e-6, None))
    chi = np.stack([logs[..., 0] - logs[..., 2], logs[..., 1] - logs[..., 2]], -1)
    steps = []
    for a, b in lit_and_shadowed(labels, lit, shadow):
        steps.append(chi[b].mean(0) - chi[a].mean(0))
    return np.array(steps).reshape(-1, 2)


def _step_scatter(clean: np.ndarray, labels: np.ndarray, lit: np.ndarray, shadow: np.ndarray) -> np.ndarray:
    """``sum_m delta_m delta_m^T / |delta_m|^2`` of the materials' shadow steps in ``chi'`` (module docstring)."""
    d = material_steps(clean, labels, lit, shadow)
    unit = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-6)
    return unit.T @ unit


def _smallest_direction(scatter: np.ndarray) -> float:
    vecs = np.linalg.eigh(scatter)[1]
    v = vecs[:, 0]
    return float(math.degrees(math.atan2(v[1], v[0])) % 180.0)


def true_angle_from_steps(clean: np.ndarray, labels: np.ndarray, lit: np.ndarray, shadow: np.ndarray) -> float:
    """The ground-truth band-ratio angle: the direction that minimises the scene's known shadow steps.

    See the module docstring: ``argmin_theta sum_m (delta_m . d(theta))^2 / |delta_m|^2`` over the materials
    with lit and shadowed pixels, in closed form (smallest eigenvector), degrees in ``[0, 180)``.
    """
    return _smallest_direction(_step_scatter(clean, labels, lit, shadow))


def camera_scenes(
    camera_seed: int, family: str, frames: int = 10, jpeg: int | None = None, height: int = 64, width: int = 96
) -> list[BenchScene]:
    """``frames`` scenes (lights, materials, layout, noise all differ) taken by ONE camera of ``family``."""
    return [
        make_bench_scene(1_000_003 * (camera_seed + 1) + t, family, jpeg, height, width, camera_seed=camera_seed)
        for t in range(frames)
    ]


def pooled_angle(scenes: list[BenchScene], delivered: bool = False) -> float:
    """The angle that removes the shadow steps of all ``scenes``' materials best (the scatters of
    :func:`true_angle_from_steps` summed over the scenes), degrees in ``[0, 180)``.

    ``delivered=False``: on the noise-free images, the camera's truth. ``delivered=True``: the same formula on
    the images as delivered (noise, 8 bits, JPEG), i.e. what an ideal calibration that knows every frame's lit
    and shadowed pixels gets (the bench's camera label oracle).
    """
    images = [s.image[0].permute(1, 2, 0).numpy().astype(np.float64) if delivered else s.clean for s in scenes]
    return _smallest_direction(sum(_step_scatter(i, s.labels, s.lit, s.shadow) for i, s in zip(images, scenes)))


def camera_frames(
    camera_seed: int, family: str, frames: int = 10, jpeg: int | None = None, height: int = 64, width: int = 96
) -> tuple[torch.Tensor, float]:
    """The images of :func:`camera_scenes` and the camera's truth.

    Returns:
        ``(frames (T, 3, H, W), true camera angle)``: the truth pools the shadow steps of every frame's
        materials (:func:`pooled_angle`).
    """
    scenes = camera_scenes(camera_seed, family, frames, jpeg, height, width)
    return torch.cat([s.image for s in scenes]), pooled_angle(scenes)


def shadow_steps(
    image: np.ndarray, angle: float, labels: np.ndarray, lit: np.ndarray, shadow: np.ndarray
) -> np.ndarray:
    """Per material, ``|I' shadow step| / |log-intensity step|`` at ``angle`` (degrees) on an ``(H, W, 3)`` image."""
    logs = np.log(np.clip(image, 1e-3, None))
    t = math.radians(angle)
    ip = math.cos(t) * (logs[..., 0] - logs[..., 2]) + math.sin(t) * (logs[..., 1] - logs[..., 2])
    f = logs.mean(-1)
    out = []
    for a, b in lit_and_shadowed(labels, lit, shadow):
        out.append(abs(ip[b].mean() - ip[a].mean()) / max(abs(f[b].mean() - f[a].mean()), 1e-6))
    return np.array(out)


def make_bench_scene(
    seed: int,
    family: str,
    jpeg: int | None = None,
    height: int = 64,
    width: int = 96,
    texture: float | None = None,
    camera_seed: int | None = None,
    materials: int = 6,
) -> BenchScene:
    """One bench scene: stripes of six materials crossed by a wavy shadow band (layout of tests.synthetic).

    Args:
        seed: the scene (camera, lights, materials, layout, noise); the same seed gives the same camera and scene
            for every ``jpeg`` setting, so rows differ by the compression alone.
        family: one of :data:`SENSOR_FAMILIES`.
        jpeg: ``None`` (8-bit, lossless), or a JPEG quality (4:2:0 chroma).
        height: image height in pixels.
        width: image width in pixels.
        texture: albedo texture in log units (default: uniform in 2-10 % per scene).
        camera_seed: draw the camera from this seed instead of ``seed`` (frames of one camera).
        materials: the number of material stripes (default 6; 1-2 for a lawn or a pavement).
    """
    rng = np.random.default_rng(seed)
    q = sensors(rng, family)
    if camera_seed is not None:
        q = sensors(np.random.default_rng(camera_seed), family)
    sun, sky = _lights(rng)
    refl = _materials(rng, materials)
    labels, s, shading = _layout(rng, height, width, materials, 0.0, 0.2)
    tex = rng.uniform(0.02, 0.10) if texture is None else texture
    sky_lum = rng.uniform(0.25, 0.6)
    # sky scaled so that shadow / lit luminance (green channel of a flat grey) is sky_lum
    g_sun, g_sky = float(sun @ q[:, 1]), float(sky @ q[:, 1])
    k_sky = sky_lum * g_sun / (g_sky * (1.0 - sky_lum))
    light = (1.0 - s)[..., None, None] * sun + k_sky * sky  # (H, W, 31) through broadcasting below
    tilt = rng.standard_normal(3)
    albedo = np.exp(tex * _smooth_noise(rng, height, width))
    chroma_tex = np.exp(
        (tex / 3.0)
        * np.stack([_smooth_noise(rng, height, width) for _ in range(3)], -1)
        * tilt
        / np.linalg.norm(tilt)
    )
    # rho_k = sum_lambda E(lambda) S(lambda) Q_k(lambda) per pixel: light is (H, W, 1, 31) x material (31, 3)
    per_material = refl[:, :, None] * q[None]  # (6, 31, 3)
    rho = np.einsum("hwl,hwlk->hwk", light.reshape(height, width, -1), per_material[labels])
    rho = rho * (shading * albedo)[..., None] * chroma_tex
    # JPEG engine of a "+ccm" camera: raw -> von Kries white balance to D65 -> colour correction to sRGB
    ccm = np.eye(3)
    if family.endswith("+ccm"):
        gains = _daylight(6500.0) @ q / ((sun + k_sky * sky) @ q)
        ccm = np.diag(gains / gains.min()) @ colour_correction(q)  # gains >= 1, as a camera's
    rho = rho / (rho @ ccm).max() * rng.uniform(0.5, 1.0)
    clean = srgb_encode(rho @ ccm)
    full_well = rng.uniform(1500, 6000)
    read = rng.uniform(0.5, 1.5) / 255.0
    noisy = rho + np.sqrt(np.clip(rho, 0, None) / full_well) * rng.standard_normal(rho.shape)
    noisy = noisy + read * rng.standard_normal(rho.shape)
    img8 = np.clip(np.round(srgb_encode(noisy @ ccm) * 255.0), 0, 255).astype(np.uint8)
    if jpeg is not None:
        img8 = _jpeg(np.ascontiguousarray(img8), jpeg)
    image = torch.from_numpy(np.ascontiguousarray(img8.transpose(2, 0, 1))[None].astype(np.float32) / 255.0)
    lit, shadow = s <= 0.0, s >= 1.0
    return BenchScene(
        image=image,
        clean=clean,
        angle=true_angle_from_steps(clean, labels, lit, shadow),
        family=family,
        jpeg=jpeg,
        shadow=shadow,
        lit=lit,
        labels=labels,
    )


def angle_error(a: float | np.ndarray, b: float | np.ndarray) -> np.ndarray:
    """Distance between angles on the half-circle (180-periodic), degrees in ``[0, 90]``."""
    d = np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)) % 180.0
    return np.minimum(d, 180.0 - d)


def srgb_invariant_angle(
    white_balance: bool = True,
    random_materials: int = 200,
    planckian: bool = True,
    levels: tuple[float, ...] = (0.1, 0.2, 0.4, 0.7, 0.95),
) -> float:
    """The invariant band-ratio angle of sRGB images, from colour science alone (no image, no estimator).

    Sensors: :func:`srgb_sensors`. Materials: the 18 chromatic ColorChecker patches and ``random_materials``
    random smooth spectra of the bench (seed 1). Lights: suns CIE D 4500-6500 K (and Planckian 5000-6500 K),
    skies CIE D (and Planckian) 9000-20000 K; shadow = sky alone at 25, 40 and 60 % of the lit luminance. With
    ``white_balance`` the lit light is balanced to D65 (von Kries gains). Each lit colour is scaled so that the
    brightest material sits at each of ``levels`` of full scale, and both colours go through the sRGB curve.
    The angle is the direction that removes all shadow steps best, the smallest eigenvector of the summed
    normalised step scatter (:func:`true_angle_from_steps`' criterion).

    Returns:
        Degrees in ``[0, 180)``.
    """
    q = srgb_sensors()
    refl = _colorchecker()[:18]
    if random_materials:
        refl = np.concatenate([refl, _materials(np.random.default_rng(1), random_materials)])
    suns = [_daylight(t) for t in (4500.0, 5000.0, 5500.0, 6000.0, 6500.0)]
    skies = [_daylight(t) for t in (9000.0, 12000.0, 15000.0, 20000.0)]
    pairs = [(a, b) for a in suns for b in skies]
    if planckian:
        pairs += [(_planck(a), _planck(b)) for a in (5000.0, 5750.0, 6500.0) for b in (9000.0, 12000.0, 20000.0)]
    d65 = _daylight(6500.0) @ q
    scatter = np.zeros((2, 2))
    for sun, sky in pairs:
        sun, sky = sun / sun.mean(), sky / sky.mean()
        for ratio in (0.25, 0.4, 0.6):
            k = ratio * float(sun @ q[:, 1]) / (float(sky @ q[:, 1]) * (1.0 - ratio))
            gain = d65 / ((sun + k * sky) @ q) if white_balance else np.ones(3)
            lit, shadow = (refl * (sun + k * sky)) @ q * gain, (refl * (k * sky)) @ q * gain
            for level in levels:
                a, b = (np.log(np.clip(srgb_encode(c * level / lit.max()), 1e-6, None)) for c in (lit, shadow))
                d = (b[:, :2] - b[:, 2:]) - (a[:, :2] - a[:, 2:])
                scatter += np.einsum("mi,mj->ij", d, d / (d * d).sum(1, keepdims=True))
    return _smallest_direction(scatter)
