"""A plain NumPy / SciPy / OpenCV implementation of the same method, one image at a time.

This is the reference a user would naturally write without the library (it is *not* deliberately slow):

* Wiener reflectance (eq. 7): ``f = log(grey + 1/255)``; all rows of the image are solved by ONE
  ``scipy.linalg.solve_banded`` call with ``H`` right-hand sides (the ``(W, H)`` matrix ``f.T``), all columns
  by one call with ``W`` right-hand sides; ``nu = (f - mu_x) + (f - mu_y)``.
* Shadow-free invariant: band-ratio log-chromaticity ``(log R/B, log G/B)`` of the pixels whose channels are
  in ``[0.02, 0.98]``; for every angle of 0..180 deg in 0.5 deg steps (360 angles) the projection
  ``chi_1 cos(theta) + chi_2 sin(theta)`` is histogrammed with ``np.histogram`` (one bin width for all angles:
  the library's default ``"fixed"`` estimator, 64 bins over ``+-3`` total standard deviations) and its entropy
  ``-sum p log p`` computed; the argmin is the invariant angle and ``I'`` the projection at that angle.
* Fusion (eq. 14): ``M = cv2.GaussianBlur(grey, sigma = 0.1 min(H, W), BORDER_REFLECT)`` and
  ``I'' = z(nu) (1 - M) + z(I') M`` with ``z`` the per-image standardisation.

Everything runs in the dtype it is given (float32 or float64), single-threaded as NumPy is for these calls.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.linalg import solve_banded

GREY = (0.299, 0.587, 0.114)
EPS_LOG = 1.0 / 255.0
EPS_CHROMA = 1e-3
DARK, SATURATED = 0.02, 0.98
ANGLES = np.arange(0.0, 180.0, 0.5)  # 360 angles, the full sweep at 0.5 deg
BINS, SPAN = 64, 3.0
SIGMA_FRACTION = 0.1

_BANDED_CACHE: dict[tuple[int, float, str], np.ndarray] = {}


def _banded(n: int, lam: float, dtype: np.dtype) -> np.ndarray:
    """The (3, n) LAPACK band storage of lam I + D^T D (Neumann ends), cached per (n, lam, dtype)."""
    key = (n, lam, np.dtype(dtype).str)
    ab = _BANDED_CACHE.get(key)
    if ab is None:
        ab = np.empty((3, n), dtype=dtype)
        ab[0, :] = -1.0
        ab[2, :] = -1.0
        ab[1, :] = lam + 2.0
        ab[1, 0] = ab[1, -1] = lam + 1.0
        if n == 1:
            ab[1, 0] = lam
        _BANDED_CACHE[key] = ab
    return ab


def grey(image: np.ndarray) -> np.ndarray:
    """``(3, H, W)`` RGB -> ``(H, W)`` Rec. 601 grey."""
    return GREY[0] * image[0] + GREY[1] * image[1] + GREY[2] * image[2]


def wiener(image: np.ndarray, lam: float = 0.5) -> dict[str, np.ndarray]:
    """Eq. 7 along rows and columns with ``solve_banded``; returns f, mu_x, mu_y, nu as ``(H, W)`` arrays."""
    f = np.log(grey(image) + EPS_LOG)
    h, w = f.shape
    # rows: one call, the W x W system with H right-hand sides (columns of f.T)
    mu_x = solve_banded((1, 1), _banded(w, lam, f.dtype), lam * f.T, check_finite=False).T
    # columns: one call, the H x H system with W right-hand sides
    mu_y = solve_banded((1, 1), _banded(h, lam, f.dtype), lam * f, check_finite=False)
    nu = (f - mu_x) + (f - mu_y)
    return {"f": f, "mu_x": mu_x, "mu_y": mu_y, "nu": nu}


def chromaticity(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Band-ratio log-chromaticity ``(2, N)`` of the valid pixels and their boolean mask ``(H, W)``."""
    mask = (image.min(axis=0) >= DARK) & (image.max(axis=0) <= SATURATED)
    log_rho = np.log(np.maximum(image[:, mask], EPS_CHROMA))
    chi = np.stack([log_rho[0] - log_rho[2], log_rho[1] - log_rho[2]])
    return chi, mask


def entropy_sweep(chi: np.ndarray, angles: np.ndarray = ANGLES) -> np.ndarray:
    """Entropy of the projected chromaticity for each angle, one ``np.histogram`` per angle."""
    if chi.shape[1] == 0:
        return np.zeros(len(angles))
    centred = chi - chi.mean(axis=1, keepdims=True)
    half = SPAN * math.sqrt(float(centred.var(axis=1).sum()) + (1e-3 / SPAN) ** 2)
    width = 2.0 * half / BINS  # one bin width for every angle (the "fixed" estimator)
    # the projection of the +-half square onto any direction fits in +-half * sqrt 2
    n_bins = math.ceil(2.0 * half * math.sqrt(2.0) / width)
    edges_range = (-n_bins * width / 2.0, n_bins * width / 2.0)
    out = np.empty(len(angles))
    for k, theta in enumerate(np.deg2rad(angles)):
        proj = centred[0] * math.cos(theta) + centred[1] * math.sin(theta)
        hist, _ = np.histogram(proj, bins=n_bins, range=edges_range)
        p = hist[hist > 0] / proj.size
        out[k] = -(p * np.log(p)).sum() + math.log(width)
    return out


def invariant(image: np.ndarray, angles: np.ndarray = ANGLES) -> tuple[np.ndarray, float]:
    """The shadow-free invariant ``I'`` ``(H, W)`` at the entropy-minimising angle, and the angle (deg)."""
    chi, _ = chromaticity(image)
    theta = float(angles[int(np.argmin(entropy_sweep(chi, angles)))])
    log_rho = np.log(np.maximum(image, EPS_CHROMA))
    t = math.radians(theta)
    i_prime = (log_rho[0] - log_rho[2]) * math.cos(t) + (log_rho[1] - log_rho[2]) * math.sin(t)
    return i_prime.astype(image.dtype, copy=False), theta


def _standardize(x: np.ndarray) -> np.ndarray:
    c = x - x.mean()
    return c / np.sqrt((c * c).mean() + 1e-12)


def fusion(image: np.ndarray, nu: np.ndarray, i_prime: np.ndarray) -> np.ndarray:
    """Eq. 14 with a full-resolution ``cv2.GaussianBlur`` brightness mask."""
    g = grey(image)
    sigma = SIGMA_FRACTION * min(g.shape)
    mask = np.clip(cv2.GaussianBlur(g, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT), 0, 1)
    return _standardize(nu) * (1.0 - mask) + _standardize(i_prime) * mask


def pipeline(image: np.ndarray) -> np.ndarray:
    """The whole method on one ``(3, H, W)`` image: Wiener nu, entropy-minimising I', fusion."""
    nu = wiener(image)["nu"]
    i_prime, _ = invariant(image)
    return fusion(image, nu, i_prime)
