"""Shadow steps of self-labelled regions: the refinement of the camera calibration (issue 11).

The entropy minimum of a camera's frames is biased the same way in every frame of that camera, so averaging the
curves of more frames does not remove the bias (``docs/shadow_free.md``, "What limits the rows"). This module
measures the invariant direction from the shadows themselves, as the bench's truth is defined (Shakeri & Zhang
2016, eq. 12: a shadow moves a surface's log-chromaticity along the camera's direction ``e``, and the invariant
angle is orthogonal to it):

1. the 2 x 2 block means of each frame (the chroma resolution of 4:2:0 JPEG, as
   :data:`~illuminv_torch.angle.DEFAULT_CHROMA_POOL`), their log-chromaticity ``chi`` and mean channel log
   ``f``;
2. **regions**: ``I'`` of ``chi`` at the current angle, smoothed with a Gaussian of :data:`SEGMENT_SIGMA` blocks;
   the regions are the 4-connected components of the blocks whose ``I'`` gradient (Sobel magnitude) is below its
   :data:`GRADIENT_QUANTILE` quantile, each eroded once, with at least :data:`MIN_REGION_BLOCKS` blocks. At an
   angle near the truth a shadow leaves ``I'`` nearly flat and a material edge does not, so a region is one
   surface across its shadow;
3. **lit and shadowed blocks** of a region: two-means on ``f`` (smoothed with :data:`STEP_SIGMA`); a region
   counts only if the two means differ by at least :data:`MIN_SHADOW_GAP` (the log of a shadow 22 % darker),
   and then gives its **unit shadow step**, the mean ``chi`` (smoothed with :data:`STEP_SIGMA`) of its shadowed
   blocks minus that of its lit blocks, normalised;
4. the angle is the direction ``d`` that minimises ``sum_r (u_r . d)^2`` over the unit steps of all regions of
   all frames (the smallest eigenvector of their scatter, the bench's truth formula with one vote per surface);
   steps 2-4 are run :data:`ROUNDS` times, from the entropy's angle.

The **consistency** of the steps is ``1 - l_min / l_max`` of that scatter's eigenvalues: 1 when every step is
parallel, 0 for steps in every direction. The settings (not in the paper; the paper has no calibration) were
chosen on the bench's tuning seeds (``benchmarks/region_estimator.py``). It runs on the CPU with NumPy and
OpenCV, without gradient (a calibration is computed once per camera).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from ..chromaticity.log_chromaticity import DEFAULT_EPS, log_chromaticity

__all__ = [
    "GRADIENT_QUANTILE",
    "MIN_REGION_BLOCKS",
    "MIN_REGION_STEPS",
    "MIN_SHADOW_GAP",
    "ROUNDS",
    "SEGMENT_SIGMA",
    "STEP_SIGMA",
    "RegionAngle",
    "frame_steps",
    "region_angle",
    "steps_angle",
]

SEGMENT_SIGMA = 2.0
"""Blocks: the Gaussian that smooths ``I'`` before its gradient is taken (step 2)."""
STEP_SIGMA = 1.0
"""Blocks: the Gaussian that smooths ``chi`` and ``f`` for the lit/shadow split and the steps (step 3)."""
GRADIENT_QUANTILE = 0.6
"""A block is inside a region where its ``I'`` gradient is below this quantile of the frame's gradients."""
MIN_REGION_BLOCKS = 20
"""Regions with fewer blocks (after the erosion) give no step."""
MIN_SHADOW_GAP = 0.25
"""Natural-log units: the smallest difference of the lit and shadowed means of ``f`` that makes a region count."""
ROUNDS = 2
"""Segment-and-measure rounds, each from the previous round's angle."""
MIN_REGION_STEPS = 3
"""Fewer unit steps than this over all frames: no angle (the caller keeps its own)."""


class RegionAngle(NamedTuple):
    """Result of :func:`region_angle`.

    Attributes:
        angle: degrees in ``[0, 180)``, or ``None`` when fewer than :data:`MIN_REGION_STEPS` steps were found.
        consistency: ``1 - l_min / l_max`` of the steps' scatter in ``[0, 1]`` (0 without an angle).
        steps: the number of unit steps of the last round.
    """

    angle: float | None
    consistency: float
    steps: int


def _blur(plane: np.ndarray, sigma: float) -> np.ndarray:
    # scipy.ndimage.gaussian_filter's kernel (radius 4 sigma) and border ('reflect')
    return cv2.GaussianBlur(plane, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


def _two_means_split(values: np.ndarray) -> float | None:
    """The threshold of a two-means split of ``values`` (10 iterations from the mid-range); ``None`` if a side
    empties."""
    threshold = 0.5 * (float(values.min()) + float(values.max()))
    for _ in range(10):
        high, low = values[values >= threshold], values[values < threshold]
        if high.size == 0 or low.size == 0:
            return None
        threshold = 0.5 * (float(high.mean()) + float(low.mean()))
    return threshold


def _unit_step(chi: np.ndarray, f: np.ndarray, region: np.ndarray) -> np.ndarray | None:
    """Step 3 of the module docstring for one region: its unit shadow step ``(2,)``, or ``None``."""
    threshold = _two_means_split(f[region])
    if threshold is None:
        return None
    lit, dark = region & (f >= threshold), region & (f < threshold)
    if lit.sum() < 4 or dark.sum() < 4 or f[lit].mean() - f[dark].mean() < MIN_SHADOW_GAP:
        return None
    step = chi[:, dark].mean(axis=1) - chi[:, lit].mean(axis=1)
    norm = float(np.linalg.norm(step))
    return step / norm if norm > 0.0 else None


def frame_steps(chi: np.ndarray, f: np.ndarray, angle: float) -> list[np.ndarray]:
    """Steps 2-3 of the module docstring on one frame's blocks.

    Args:
        chi: ``(2, h, w)`` float64 log-chromaticity of the 2 x 2 blocks.
        f: ``(h, w)`` float64 mean channel log of the blocks.
        angle: degrees, the projection direction of ``I'`` that the regions are segmented on.

    Returns:
        The unit shadow steps ``(2,)`` of the regions that have a lit and a shadowed part.
    """
    t = np.deg2rad(angle)
    ip = _blur(np.cos(t) * chi[0] + np.sin(t) * chi[1], SEGMENT_SIGMA)
    border = cv2.BORDER_REFLECT
    grad = np.hypot(
        cv2.Sobel(ip, cv2.CV_64F, 1, 0, borderType=border), cv2.Sobel(ip, cv2.CV_64F, 0, 1, borderType=border)
    )
    inside = (grad < np.quantile(grad, GRADIENT_QUANTILE)).astype(np.uint8)
    n, labels = cv2.connectedComponents(inside, connectivity=4)
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    chi_s = np.stack([_blur(c, STEP_SIGMA) for c in chi])
    f_s = _blur(f, STEP_SIGMA)
    steps = []
    for k in range(1, n):
        region = cv2.erode((labels == k).astype(np.uint8), cross, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        region = region.astype(bool)
        if region.sum() >= MIN_REGION_BLOCKS and (u := _unit_step(chi_s, f_s, region)) is not None:
            steps.append(u)
    return steps


def steps_angle(steps: list[np.ndarray]) -> tuple[float, float]:
    """``(angle in [0, 180), consistency)`` of unit steps: step 4 of the module docstring."""
    units = np.stack(steps)
    values, vectors = np.linalg.eigh(units.T @ units)
    v = vectors[:, 0]
    consistency = 1.0 - float(values[0]) / float(values[1]) if values[1] > 0 else 0.0
    return float(np.rad2deg(np.arctan2(v[1], v[0])) % 180.0), min(max(consistency, 0.0), 1.0)


def _block_logs(frames: torch.Tensor, chromaticity: str) -> tuple[np.ndarray, np.ndarray]:
    """``(chi (T, 2, h, w), f (T, h, w))`` float64 NumPy arrays of the frames' 2 x 2 block means."""
    blocks = F.avg_pool2d(frames.detach().to("cpu", torch.float64), 2)
    chi = log_chromaticity(blocks, chromaticity, DEFAULT_EPS)
    f = blocks.clamp_min(DEFAULT_EPS).log().mean(dim=1)
    return chi.numpy(), f.numpy()


def region_angle(frames: torch.Tensor, start: float, chromaticity: str = "band_ratio") -> RegionAngle:
    """The invariant angle of a camera from the shadow steps of self-labelled regions of its frames.

    See the module docstring for the method. The frames should be chromatic (the caller leaves achromatic ones
    out). Frames under 4 pixels on a side, or no frames, give no angle; small frames have few regions of
    :data:`MIN_REGION_BLOCKS` blocks.

    Args:
        frames: ``(T, 3, H, W)`` RGB frames of one camera in ``[0, 1]``, already checked (any device, dtype).
        start: degrees, the angle the first round segments on (the entropy's minimum).
        chromaticity: ``"band_ratio"`` or ``"geometric_mean"`` (the angle's convention).

    Returns:
        A :class:`RegionAngle`.

    Shape:
        - frames: :math:`(T, 3, H, W)`
    """
    if frames.shape[0] == 0 or min(frames.shape[-2:]) < 4:
        return RegionAngle(None, 0.0, 0)
    chi, f = _block_logs(frames, chromaticity)
    angle, consistency, count = start, 0.0, 0
    for _ in range(ROUNDS):
        steps = [u for t in range(chi.shape[0]) for u in frame_steps(chi[t], f[t], angle)]
        count = len(steps)
        if count < MIN_REGION_STEPS:
            return RegionAngle(None, 0.0, count)
        angle, consistency = steps_angle(steps)
    return RegionAngle(angle, consistency, count)
