"""Tracking of the invariant angle over video (Shakeri & Zhang 2016, Sec. III-B) and per-camera calibration.

"Since the direction is independent of the illuminant and the surface, in the ideal case the direction
should not change. In this work, for each input image we use entropy minimization but only around the
detected angle from the previous image instead of searching along all possible directions."

:class:`AngleTracker` searches a window around the previous angle, :func:`estimate_camera_angle` pools many
frames of one camera into one angle; both minimise the penalised curve, as
:func:`~illuminv_torch.angle.invariant_angle` does.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple

import torch
from torch import nn

from .._cache import eager_under_compile
from .._checks import check_chromaticity, check_fixed_angle, check_image
from .histogram import (
    ChromaHistogram,
    ChromaPoints,
    achromatic_images,
    chroma_points,
    histogram_from_points,
    sweep_entropy,
)
from .search import AngleEstimate, coarse_sweep, confidence, fine_search, full_sweep_size, hard_argmin, window_grid
from .settings import AngleSearch, Histogram

__all__ = ["TRACKING_MODES", "AngleTracker", "CameraAngle", "estimate_camera_angle"]

TRACKING_MODES = ("streams", "sequence")


class AngleTracker(nn.Module):
    """Invariant angle of a video, searched in a window around the previous frame's angle.

    ``mode="streams"`` (default): batch element ``b`` is stream ``b`` (e.g. B cameras), tracked from element
    ``b`` of the previous call; the batch size is fixed by the first call after construction or :meth:`reset`.
    ``"sequence"``: the batch is one time sequence; frame ``t`` tracks from frame ``t - 1``, the first frame from
    the last one of the previous call. A stream runs the full sweep on its first frame and when the windowed
    minimum lies on the window's edge; achromatic frames return the stream's angle (``fallback_angle`` if none)
    and leave the state unchanged; with ``fixed_angle`` (:meth:`calibrate`) nothing is searched. The state (the
    buffers ``angle``, ``tracked`` and the counters ``angles_evaluated``, ``full_sweeps``, ``frames``) travels
    with ``state_dict``.

    Args:
        mode: ``"streams"`` (default) or ``"sequence"``.
        fixed_angle: a calibrated angle in degrees, or ``None`` (default) to track.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        search: the :class:`~illuminv_torch.angle.AngleSearch` settings (``window``: the tracking window, also
            the half-width of its full sweeps' fine window; a soft angle is stored detached).
        histogram: the :class:`~illuminv_torch.angle.Histogram` settings.

    Shape:
        - input: :math:`(B, 3, H, W)`
        - output: an :class:`~illuminv_torch.angle.AngleEstimate` of each frame's final window, entropy and
          angles :math:`(B, A)` (``A = 0`` with ``fixed_angle``)

    Example:
        >>> tracker = AngleTracker()
        >>> video = torch.rand(4, 3, 32, 32)
        >>> angles = [tracker(frame[None]).angle for frame in video]
    """

    angle: torch.Tensor
    tracked: torch.Tensor

    def __init__(
        self,
        mode: str = "streams",
        fixed_angle: float | None = None,
        chromaticity: str = "band_ratio",
        search: AngleSearch = AngleSearch(),
        histogram: Histogram = Histogram(),
    ) -> None:
        super().__init__()
        if mode not in TRACKING_MODES:
            raise ValueError(f"mode must be one of {TRACKING_MODES}, got {mode!r}")
        check_chromaticity(chromaticity)
        self.mode, self.chromaticity, self.search, self.histogram = mode, chromaticity, search, histogram
        self.fixed_angle = None if fixed_angle is None else check_fixed_angle(fixed_angle)
        self.register_buffer("angle", torch.zeros(0, dtype=torch.float64))
        self.register_buffer("tracked", torch.zeros(0, dtype=torch.bool))
        self.angles_evaluated = 0
        self.full_sweeps = 0
        self.frames = 0

    @property
    def full_sweep_cost(self) -> int:
        """Angles one full sweep of this tracker evaluates (:func:`~illuminv_torch.angle.full_sweep_size`)."""
        return full_sweep_size(self.search, self.search.window)

    def reset(self) -> None:
        """Forget every stream's angle and zero the counters (the next call runs full sweeps)."""
        self.angle = torch.zeros(0, dtype=self.angle.dtype, device=self.angle.device)
        self.tracked = torch.zeros(0, dtype=torch.bool, device=self.tracked.device)
        self.angles_evaluated = self.full_sweeps = self.frames = 0

    def calibrate(self, frames: torch.Tensor) -> float:
        """Set ``fixed_angle`` from many frames of this camera (:func:`estimate_camera_angle`) and return it."""
        angle = estimate_camera_angle(frames, self.chromaticity, self.search, self.histogram).angle
        self.fixed_angle = float(angle)
        return self.fixed_angle

    def get_extra_state(self) -> dict[str, Any]:
        return {
            "fixed_angle": self.fixed_angle,
            "angles_evaluated": self.angles_evaluated,
            "full_sweeps": self.full_sweeps,
            "frames": self.frames,
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.fixed_angle = state["fixed_angle"]
        self.angles_evaluated = int(state["angles_evaluated"])
        self.full_sweeps = int(state["full_sweeps"])
        self.frames = int(state["frames"])

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        for name in ("angle", "tracked"):
            saved = state_dict.get(prefix + name)
            if isinstance(saved, torch.Tensor):
                current = getattr(self, name)
                setattr(self, name, torch.empty(saved.shape, dtype=current.dtype, device=current.device))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    # stateful Python bookkeeping (counters, data-dependent full sweeps): eager under torch.compile, which would
    # otherwise guard on every counter value
    @eager_under_compile
    def forward(self, image: torch.Tensor) -> AngleEstimate:
        """Track the angle of a batch of frames (the class docstring gives the two batch semantics)."""
        image = check_image(image)
        b = image.shape[0]
        if self.fixed_angle is not None:
            self.frames += b
            angle = torch.full((b,), self.fixed_angle, dtype=image.dtype, device=image.device)
            gray = achromatic_images(image, self.histogram)
            conf = (~gray).to(image.dtype)
            return AngleEstimate(angle, image.new_zeros(b, 0), image.new_zeros(b, 0), gray, conf)
        points = chroma_points(image, self.chromaticity, self.histogram, self.histogram.chroma_pool)
        # the "fixed" window search needs the histogram's frame only; _step builds the mass for full sweeps
        hist = histogram_from_points(points, self.histogram, mass=self.histogram.estimator != "fixed")
        streams = 1 if self.mode == "sequence" else b
        if self.angle.numel() == 0:
            self.angle = torch.zeros(streams, dtype=torch.float64, device=image.device)
            self.tracked = torch.zeros(streams, dtype=torch.bool, device=image.device)
        elif self.angle.numel() != streams:
            raise ValueError(
                f"the tracker holds {self.angle.numel()} streams but got a batch of {b} "
                f"(mode={self.mode!r}); call reset() before changing the number of streams"
            )
        if self.angle.device != image.device:
            self.angle, self.tracked = self.angle.to(image.device), self.tracked.to(image.device)
        if self.mode == "streams":
            angle, entropy, grid = self._step(points, hist, torch.arange(b, device=image.device))
        else:
            first = torch.zeros(1, dtype=torch.long, device=image.device)
            parts = [
                self._step(points.select(slice(t, t + 1)), hist.select(slice(t, t + 1)), first) for t in range(b)
            ]
            angle, entropy, grid = (torch.cat(p) for p in zip(*parts))
        self.frames += b
        conf = confidence(entropy, grid, angle, points.achromatic).to(image.dtype)
        return AngleEstimate(angle.to(image.dtype), entropy.to(image.dtype), grid, points.achromatic, conf)

    def _step(
        self, points: ChromaPoints, hist: ChromaHistogram, streams: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One frame per stream: windowed search where tracked, full sweep where needed; update the state."""
        search, histogram, gray = self.search, self.histogram, points.achromatic
        prev = self.angle[streams].to(points.chi.dtype)
        tracked = self.tracked[streams]
        grid = window_grid(prev, search.window, search.step)
        n, a = grid.shape
        angle, entropy, need_full = prev, grid.new_zeros(n, a), ~tracked
        if bool(tracked.any()):
            angle, entropy, index = fine_search(points, hist, grid, search.step, search, histogram, self.chromaticity)
            self.angles_evaluated += n * a
            need_full = need_full | (index == 0) | (index == a - 1)
        full_idx = (need_full & ~gray).nonzero().squeeze(-1)
        if full_idx.numel() > 0:
            sub, frame = points.select(full_idx), hist.select(full_idx)
            if frame.mass is None:
                frame = histogram_from_points(sub, histogram)
            window = coarse_sweep(frame, search, histogram.estimator, self.chromaticity, search.window)[2]
            found = fine_search(sub, frame, window, search.step, search, histogram, self.chromaticity)
            self.angles_evaluated += full_idx.numel() * self.full_sweep_cost
            self.full_sweeps += full_idx.numel()
            angle = angle.index_copy(0, full_idx, found[0])
            entropy = entropy.index_copy(0, full_idx, found[1])
            grid = grid.index_copy(0, full_idx, window)
        current = torch.where(tracked, prev, search.fallback_angle % 180.0)
        angle = torch.where(gray, current, angle)
        self.angle = self.angle.index_copy(0, streams, torch.where(gray, prev, angle.detach()).to(self.angle.dtype))
        self.tracked = self.tracked.index_copy(0, streams, tracked | ~gray)
        return angle, entropy, grid


class CameraAngle(NamedTuple):
    """Result of :func:`estimate_camera_angle`.

    Attributes:
        angle: 0-d, the camera's invariant angle in degrees in ``[0, 180)``.
        confidence: 0-d in ``[0, 1]``, :func:`~illuminv_torch.angle.search.confidence` of the pooled curve.
        frames: the number of chromatic frames that voted.
    """

    angle: torch.Tensor
    confidence: torch.Tensor
    frames: int


def estimate_camera_angle(
    frames: torch.Tensor,
    chromaticity: str = "band_ratio",
    search: AngleSearch = AngleSearch(),
    histogram: Histogram = Histogram(),
) -> CameraAngle:
    """One invariant angle for a camera, from many of its frames: the minimum of the mean entropy.

    The angle is a property of the camera (eq. 12: ``e`` depends on the sensors only): the curves of the
    chromatic frames are averaged, the prior's penalty added once (the frames of one camera share their bias),
    and the coarse-to-fine sweep of :func:`~illuminv_torch.angle.invariant_angle` run on the mean. Use it as
    :class:`AngleTracker`'s ``fixed_angle`` (or as a preset, ``illuminv calibrate``).

    Args:
        frames: frames of one camera in ``[0, 1]``.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        search: the :class:`~illuminv_torch.angle.AngleSearch` settings (``soft``, ``window`` unused).
        histogram: the :class:`~illuminv_torch.angle.Histogram` settings.

    Returns:
        A :class:`CameraAngle` in the dtype of ``frames``; ``fallback_angle`` and confidence 0 when no frame is
        chromatic.

    Shape:
        - frames: :math:`(T, 3, H, W)`; angle, confidence :math:`()`
    """
    frames = check_image(frames, "frames")
    check_chromaticity(chromaticity)
    points = chroma_points(frames, chromaticity, histogram, histogram.chroma_pool)
    hist = histogram_from_points(points, histogram)
    valid = (~points.achromatic).to(points.chi.dtype).unsqueeze(-1)  # (T, 1)
    n_valid = valid.sum()

    def pooled(entropy: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
        # the valid frames' curves summed, plus the prior's penalty once per valid frame
        total = (entropy * valid).sum(dim=0, keepdim=True)
        return total if search.prior is None else total + n_valid * search.prior.penalty(grid, chromaticity)

    coarse, coarse_h = sweep_entropy(hist, search.coarse_step, histogram.estimator)
    coarse_h = pooled(coarse_h, coarse)
    grid = window_grid(hard_argmin(coarse_h, coarse, 180.0 / coarse.numel())[0], search.refine, search.step)
    # the frames' own curves on the shared window, pooled like the coarse ones
    fine = fine_search(points, hist, grid[0], None, replace(search, prior=None, soft=False), histogram, chromaticity)
    angle = hard_argmin(pooled(fine[1], grid[0]), grid, search.step)[0]
    none = points.achromatic.all().reshape(1)
    angle = torch.where(none, search.fallback_angle % 180.0, angle)
    conf = confidence(coarse_h / n_valid.clamp_min(1.0), coarse, angle, none)
    return CameraAngle(angle.reshape(()).to(frames.dtype), conf.reshape(()).to(frames.dtype), int(n_valid.item()))
