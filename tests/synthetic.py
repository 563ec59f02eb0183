"""Synthetic Planckian scenes with a closed-form invariant angle, for the chromaticity and angle tests.

Image formation follows the paper's model exactly (Shakeri & Zhang 2016, eq. 8-10): narrow-band sensors
(Dirac sensitivities at three peak wavelengths with gains ``q_k``), Lambertian textured materials, and light
following Wien's approximation of Planck's law, ``E(lambda, T) = I c1 lambda^-5 exp(-c2 / (T lambda))``.
The lit part of the scene is lit by the sun (5500-6500 K), a shadow band by skylight only (8000-20000 K) at
25-60 % of the sun's intensity, with Planckian penumbrae in between (see :func:`render`). Everything is
computed in float64 NumPy, independently of the package, and the ground-truth invariant angle is computed here
in closed form, in the package's convention: ``theta`` is the projection direction that removes illumination
(``e`` at ``theta - 90``), in degrees in ``[0, 180)``.

Defaults: a 0.5 % per-channel (chromatic) texture and additive sensor noise of 0.0005 (an eighth of an 8-bit
level, a 12-bit-like sensor). With 8-bit-like noise (0.001) or a 2 % chromatic texture, noise anisotropy in the
dark shadow pixels biases every entropy estimator by a few degrees (measured while choosing these values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

C2_NM_K = 1.4388e7  # second radiation constant c2 = h c / k_B in nm K

_BASIS = np.array([[1.0, -1.0, 0.0], [1.0, 1.0, -2.0]]) / np.array([[math.sqrt(2.0)], [math.sqrt(6.0)]])


@dataclass
class Camera:
    """A narrow-band camera: peak wavelengths (R, G, B) in nm and per-channel gains."""

    peaks: np.ndarray
    gains: np.ndarray


@dataclass
class Scene:
    """One synthetic image and its ground truth."""

    image: torch.Tensor  # (1, 3, H, W) float32 in [0, 1]
    peaks: np.ndarray  # (3,) nm, R > G > B
    angle: float  # true invariant angle for kind="band_ratio", degrees in [0, 180)
    angle_geometric_mean: float  # true invariant angle for kind="geometric_mean"
    shadow: np.ndarray  # (H, W) bool, True in the core of the shadow (skylight only)
    lit: np.ndarray  # (H, W) bool, True in full sun (the penumbrae are neither)
    labels: np.ndarray  # (H, W) int, material index
    t_sun: float
    t_sky: float


def true_angle(peaks: np.ndarray, kind: str = "band_ratio") -> float:
    """Closed-form invariant angle of narrow-band sensors at ``peaks`` (Wien, eq. 10-12), degrees in [0, 180).

    ``log rho_k = const_k - c2 / (T lambda_k)``: band ratios move along ``(1/l_B - 1/l_R, 1/l_B - 1/l_G)``;
    geometric-mean chromaticities along ``-U (1/l_R, 1/l_G, 1/l_B)``. The invariant direction is 90 deg away.
    """
    inv = 1.0 / np.asarray(peaks, dtype=np.float64)
    if kind == "band_ratio":
        e = np.array([inv[2] - inv[0], inv[2] - inv[1]])
    else:
        e = -_BASIS @ inv
    return float((math.degrees(math.atan2(e[1], e[0])) + 90.0) % 180.0)


def random_camera(rng: np.random.Generator) -> Camera:
    """Peaks uniform in R 580-650, G 500-560, B 420-480 nm; gains uniform in [0.7, 1.3]."""
    peaks = np.array([rng.uniform(580, 650), rng.uniform(500, 560), rng.uniform(420, 480)])
    return Camera(peaks=peaks, gains=rng.uniform(0.7, 1.3, size=3))


def planck_wien(peaks: np.ndarray, temperature: float) -> np.ndarray:
    """Wien's approximation at the three peaks, normalised to 1 at 560 nm (the intensity ``I`` is separate)."""
    lam = np.asarray(peaks, dtype=np.float64)
    ref = 560.0**-5 * math.exp(-C2_NM_K / (temperature * 560.0))
    return lam**-5 * np.exp(-C2_NM_K / (temperature * lam)) / ref


def _layout(
    rng: np.random.Generator,
    height: int,
    width: int,
    n_materials: int,
    shadow_offset: float,
    penumbra: float = 0.2,
):
    """Wavy vertical material stripes, a wavy horizontal shadow band with soft edges, achromatic shading.

    Returns ``(labels, s, shading)``: ``s`` in [0, 1] is the shadow weight, 1 in the core of the band (skylight
    only), 0 in the sun, a smoothstep across penumbrae ``penumbra`` of the height wide (default 20 %).
    """
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    xw = xx + 0.06 * width * np.sin(2 * np.pi * yy / height * rng.uniform(0.5, 2.0) + rng.uniform(0, 2 * np.pi))
    labels = np.clip((xw / width * n_materials).astype(int), 0, n_materials - 1)
    y0 = (rng.uniform(0.15, 0.3) + shadow_offset) * height
    band = rng.uniform(0.4, 0.5) * height
    wave_f, wave_p = rng.uniform(0.5, 2.0), rng.uniform(0, 2 * np.pi)
    yw = yy + 0.06 * height * np.sin(2 * np.pi * xx / width * wave_f + wave_p)
    pen = penumbra * height
    t = np.clip(np.minimum(yw - y0, y0 + band - yw) / pen, 0.0, 1.0)
    s = t * t * (3.0 - 2.0 * t)
    shading = 0.8 + 0.2 * np.sin(
        2 * np.pi * (xx / width * rng.uniform(0.3, 1.5) + yy / height * rng.uniform(0.3, 1.5))
    )
    return labels, s, shading


def render(
    rng: np.random.Generator,
    camera: Camera,
    reflectance: np.ndarray,
    labels: np.ndarray,
    s: np.ndarray,
    shading: np.ndarray,
    t_sun: float,
    t_sky: float,
    sky_ratio: float,
    texture: float,
    noise: float,
) -> torch.Tensor:
    """Eq. 8-9 with Dirac sensors: ``rho_k = sigma I E(lambda_k, T) S_k q_k``; scaled so the max is 0.9.

    Every pixel is lit by one Planckian: its inverse temperature and intensity interpolate between sun
    (``s = 0``) and sky (``s = 1``) with the shadow weight ``s``; across the image the sun varies by
    +- 500 K and the sky by +- 25 % (left to right), so each material spans a segment of the illumination line.
    """
    height, width = labels.shape
    ramp = np.linspace(-1.0, 1.0, width)[None, :]
    inv_sun = 1.0 / (t_sun + 500.0 * ramp)
    inv_sky = 1.0 / (t_sky * (1.0 + 0.25 * ramp))
    inv_t = (1.0 - s) * inv_sun + s * inv_sky
    intensity = (1.0 - s) + s * sky_ratio
    lam = camera.peaks.reshape(1, 1, 3)
    light = intensity[..., None] * lam**-5 * np.exp(-C2_NM_K * inv_t[..., None] / lam)
    light = light / (560.0**-5 * np.exp(-C2_NM_K / (t_sun * 560.0)))
    tex = np.exp(texture * rng.standard_normal((height, width, 3)))
    rho = shading[..., None] * light * reflectance[labels] * tex * camera.gains
    rho = 0.9 * rho / rho.max()
    rho = rho + noise * rng.standard_normal(rho.shape)
    img = np.clip(rho, 0.0, 1.0).transpose(2, 0, 1)[None]
    return torch.from_numpy(np.ascontiguousarray(img)).to(torch.float32)


def make_scene(
    seed: int,
    height: int = 64,
    width: int = 96,
    n_materials: int = 6,
    texture: float = 0.005,
    noise: float = 0.0005,
) -> Scene:
    """A random scene: ``n_materials`` wavy vertical stripes crossed by a wavy horizontal shadow band.

    Every material has lit and shadowed pixels. Reflectances at the three peaks are uniform in [0.2, 0.9]
    independently per channel; ``texture`` is the per-pixel, per-channel log-normal spectral texture;
    achromatic shading in [0.6, 1.0]; additive Gaussian sensor noise of standard deviation ``noise``.
    """
    rng = np.random.default_rng(seed)
    camera = random_camera(rng)
    reflectance = rng.uniform(0.2, 0.9, size=(n_materials, 3))
    labels, s, shading = _layout(rng, height, width, n_materials, 0.0)
    t_sun, t_sky = rng.uniform(5500, 6500), rng.uniform(8000, 20000)
    image = render(
        rng, camera, reflectance, labels, s, shading, t_sun, t_sky, rng.uniform(0.25, 0.6), texture, noise
    )
    return Scene(
        image=image,
        peaks=camera.peaks,
        angle=true_angle(camera.peaks),
        angle_geometric_mean=true_angle(camera.peaks, "geometric_mean"),
        shadow=s >= 1.0,
        lit=s <= 0.0,
        labels=labels,
        t_sun=t_sun,
        t_sky=t_sky,
    )


def make_sequence(
    seed: int, frames: int = 20, height: int = 48, width: int = 64, n_materials: int = 6
) -> tuple[torch.Tensor, float]:
    """A fixed camera and scene over ``frames`` frames: the shadow band moves and both lights vary.

    Returns:
        ``(video (frames, 3, H, W) float32, true band-ratio angle)``.
    """
    rng = np.random.default_rng(seed)
    camera = random_camera(rng)
    reflectance = rng.uniform(0.2, 0.9, size=(n_materials, 3))
    layout_seed = int(rng.integers(1 << 30))
    out = []
    for t in range(frames):
        labels, s, shading = _layout(np.random.default_rng(layout_seed), height, width, n_materials, 0.02 * t)
        t_sun, t_sky = rng.uniform(5500, 6500), rng.uniform(8000, 20000)
        out.append(
            render(
                rng, camera, reflectance, labels, s, shading, t_sun, t_sky, rng.uniform(0.25, 0.6), 0.005, 0.0005
            )
        )
    return torch.cat(out), true_angle(camera.peaks)
