"""Tracking of the invariant angle over video (Shakeri & Zhang 2016, Sec. III-B) and per-camera calibration.

"Since the direction is independent of the illuminant and the surface, in the ideal case the direction
should not change. In this work, for each input image we use entropy minimization but only around the
detected angle from the previous image instead of searching along all possible directions."

:class:`AngleTracker` implements this with a window of ``+- window`` degrees (default 3, i.e. 13 angles at
0.5 deg, against 103 for its full sweep) and falls back to the full sweep on the first frame, after
:meth:`AngleTracker.reset`, and whenever the windowed minimum sits on the window's edge (the true minimum may
lie outside). :func:`estimate_camera_angle` pools many frames of one camera into one angle, for a
``fixed_angle`` tracker (a calibrated camera). Both add the ``prior``'s penalty
(:class:`~illuminv_torch.angle.prior.AnglePrior`, default the sRGB prior) to every curve they minimise, as
:func:`~illuminv_torch.angle.invariant_angle` does.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch
from torch import nn

from .._checks import check_image
from ..chromaticity.log_chromaticity import DEFAULT_DARK, DEFAULT_EPS, DEFAULT_SATURATED
from .entropy import (
    DEFAULT_BINS,
    DEFAULT_CHROMA_POOL,
    DEFAULT_ESTIMATOR,
    DEFAULT_FINE_BINS,
    DEFAULT_MAX_PIXELS,
    DEFAULT_SPAN,
    ChromaHistogram,
    _achromatic,
    _check_histogram_args,
    _check_method,
    _chroma_points,
    _histogram,
    _subsample,
)
from .prior import DEFAULT_PRIOR, AnglePrior, prior_for_kind
from .search import (
    DEFAULT_COARSE_STEP,
    DEFAULT_FALLBACK_ANGLE,
    DEFAULT_REFINE,
    DEFAULT_STEP,
    DEFAULT_TEMPERATURE,
    DEFAULT_WINDOW,
    AngleEstimate,
    _check_chroma_pool,
    _check_prior,
    _check_search_args,
    _coarse_grid,
    _coarse_sweep,
    _confidence,
    _fallback,
    _fine_entropy,
    _full,
    _hard_argmin,
    _offsets,
    _Options,
    _window,
)

__all__ = ["TRACKING_MODES", "AngleTracker", "CameraAngle", "estimate_camera_angle"]

TRACKING_MODES = ("streams", "sequence")


def _slice(hist: ChromaHistogram, index: torch.Tensor | slice) -> ChromaHistogram:
    return ChromaHistogram(*(None if t is None else t[index] for t in hist))


class AngleTracker(nn.Module):
    """Invariant angle of a video, searched in a window around the previous frame's angle.

    Two batch semantics (``mode``):

    * ``"streams"`` (default): each batch element is its own stream (e.g. B cameras); call ``i`` tracks element
      ``b`` from element ``b`` of call ``i - 1``. The batch size is fixed by the first call after construction or
      :meth:`reset`.
    * ``"sequence"``: the batch is ONE time sequence, frames in order; frame ``t`` tracks from frame ``t - 1``
      and the first frame from the last frame of the previous call.

    A stream runs the full sweep (coarse sweep, then a fine window of ``+- window`` around its minimum) on its
    first frame, after :meth:`reset`, and when the windowed minimum lies on the window's first or last angle.
    Achromatic frames (:func:`~illuminv_torch.chromaticity.is_achromatic`) return the stream's current angle
    (``fallback_angle`` if it has none) and leave the state unchanged. With ``fixed_angle`` (a calibrated camera,
    see :meth:`calibrate`) nothing is searched and that angle is returned for every frame.

    State: the buffers ``angle`` (S,) and ``tracked`` (S,) bool (so ``state_dict``, ``deepcopy``, pickling and
    ``.to(device)`` carry them; loading resizes them), and the counters ``angles_evaluated`` (angles whose
    entropy was computed since construction or :meth:`reset`), ``full_sweeps`` and ``frames`` (kept in the
    ``state_dict`` as extra state with ``fixed_angle``). Deciding which streams need a full sweep reads one
    boolean per call back to the host.

    Args:
        window: half-width of the tracking window in degrees (default :data:`DEFAULT_WINDOW` = 3).
        mode: ``"streams"`` (default) or ``"sequence"``.
        fixed_angle: a calibrated angle in degrees, or ``None`` (default) to track.
        soft: return the differentiable soft argmin of the window's curve (the state stores it detached).
        temperature: soft-argmin temperature (see :func:`~illuminv_torch.angle.invariant_angle`).
        step: resolution in degrees (default 0.5).
        coarse_step: coarse spacing of a full sweep in degrees (default 2).
        estimator: ``"fixed"`` (default) or ``"finlayson"``.
        kind: chromaticity, ``"band_ratio"`` (default) or ``"geometric_mean"``.
        bins: cells per axis of the 2-D histogram (default 128).
        span: histogram half-width in standard deviations (default 2).
        fine_bins: 1-D bins of the per-pixel stage (default 512).
        max_pixels: subsample larger images (default 16384; ``None``: every pixel).
        fallback_angle: angle for achromatic frames of a stream without an angle (default 120).
        eps: floor before the logarithm.
        dark: chromaticity-mask dark threshold.
        saturated: chromaticity-mask saturation threshold.
        chroma_pool: 2 (default): search on 2 x 2 block colours (4:2:0 chroma); 1: single pixels.
        prior: an :class:`~illuminv_torch.angle.prior.AnglePrior` added to the window's and the full sweep's
            curves (default :data:`~illuminv_torch.angle.prior.DEFAULT_PRIOR`), or ``None``; also used by
            :meth:`calibrate`.

    Shape:
        - input: :math:`(B, 3, H, W)`
        - output: an :class:`~illuminv_torch.angle.AngleEstimate`: angle :math:`(B,)`, entropy :math:`(B, A)`
          and angles :math:`(B, A)` of each frame's final fine window (``A = 2 window / step + 1``;
          ``A = 0`` with ``fixed_angle``), and the confidence :math:`(B,)` of that window (its rival is the
          lower end point; 1 with ``fixed_angle``, 0 for achromatic frames)

    Example:
        >>> tracker = AngleTracker()
        >>> video = torch.rand(4, 3, 32, 32)
        >>> angles = [tracker(frame[None]).angle for frame in video]
    """

    angle: torch.Tensor
    tracked: torch.Tensor

    def __init__(
        self,
        window: float = DEFAULT_WINDOW,
        mode: str = "streams",
        fixed_angle: float | None = None,
        soft: bool = False,
        temperature: float = DEFAULT_TEMPERATURE,
        step: float = DEFAULT_STEP,
        coarse_step: float = DEFAULT_COARSE_STEP,
        estimator: str = DEFAULT_ESTIMATOR,
        kind: str = "band_ratio",
        bins: int = DEFAULT_BINS,
        span: float = DEFAULT_SPAN,
        fine_bins: int = DEFAULT_FINE_BINS,
        max_pixels: int | None = DEFAULT_MAX_PIXELS,
        fallback_angle: float = DEFAULT_FALLBACK_ANGLE,
        eps: float = DEFAULT_EPS,
        dark: float = DEFAULT_DARK,
        saturated: float = DEFAULT_SATURATED,
        chroma_pool: int = DEFAULT_CHROMA_POOL,
        prior: AnglePrior | None = DEFAULT_PRIOR,
    ) -> None:
        super().__init__()
        if mode not in TRACKING_MODES:
            raise ValueError(f"mode must be one of {TRACKING_MODES}, got {mode!r}")
        _check_search_args(step, coarse_step, window, window, temperature)
        _check_histogram_args(bins, span, kind, max_pixels, eps, dark, saturated)
        _check_method(estimator, "histogram", fine_bins)
        _check_chroma_pool(chroma_pool)
        _check_prior(prior)
        self.window, self.mode, self.prior = float(window), mode, prior
        self.options = _Options(
            step,
            coarse_step,
            float(window),
            bool(soft),
            temperature,
            estimator,
            fine_bins,
            chroma_pool,
            prior_for_kind(prior, kind),
        )
        self.kind, self.bins, self.span, self.max_pixels = kind, bins, span, max_pixels
        self.fallback_angle, self.eps, self.dark, self.saturated = float(fallback_angle), eps, dark, saturated
        self.fixed_angle = None if fixed_angle is None else _finite_angle(fixed_angle)
        self.register_buffer("angle", torch.zeros(0, dtype=torch.float64))
        self.register_buffer("tracked", torch.zeros(0, dtype=torch.bool))
        self.angles_evaluated = 0
        self.full_sweeps = 0
        self.frames = 0

    @property
    def full_sweep_cost(self) -> int:
        """Angles one full sweep of this tracker evaluates (coarse sweep + fine window; 103 by default)."""
        opt = self.options
        cpu = torch.device("cpu")
        return (
            _coarse_grid(opt.coarse_step, torch.float64, cpu).numel()
            + _offsets(self.window, opt.step, torch.float64, cpu).numel()
        )

    def reset(self) -> None:
        """Forget every stream's angle and zero the counters (the next call runs full sweeps)."""
        self.angle = torch.zeros(0, dtype=self.angle.dtype, device=self.angle.device)
        self.tracked = torch.zeros(0, dtype=torch.bool, device=self.tracked.device)
        self.angles_evaluated = self.full_sweeps = self.frames = 0

    def calibrate(self, frames: torch.Tensor) -> float:
        """Set ``fixed_angle`` from many frames of this camera (:func:`estimate_camera_angle`) and return it."""
        angle = estimate_camera_angle(
            frames,
            step=self.options.step,
            coarse_step=self.options.coarse_step,
            estimator=self.options.estimator,
            kind=self.kind,
            bins=self.bins,
            span=self.span,
            fine_bins=self.options.fine_bins,
            max_pixels=self.max_pixels,
            fallback_angle=self.fallback_angle,
            eps=self.eps,
            dark=self.dark,
            saturated=self.saturated,
            chroma_pool=self.options.chroma_pool,
            prior=self.prior,
        ).angle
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

    def forward(self, image: torch.Tensor) -> AngleEstimate:
        """Track the angle of a batch of frames (see the class docstring for the two batch semantics)."""
        image = check_image(image)
        b = image.shape[0]
        if self.fixed_angle is not None:
            self.frames += b
            angle = torch.full((b,), self.fixed_angle, dtype=image.dtype, device=image.device)
            flat = _achromatic(image, self.max_pixels, self.dark, self.saturated)
            conf = (~flat).to(image.dtype)
            return AngleEstimate(angle, image.new_zeros(b, 0), image.new_zeros(b, 0), flat, conf)
        x = _subsample(image, self.max_pixels, self.options.chroma_pool, self.dark, self.saturated)
        chi, w, flat = _chroma_points(x, self.kind, self.eps, self.dark, self.saturated)
        # Speed: the window search of the "fixed" estimator needs the histogram's frame only; the 2-D mass is
        # built for the frames that need a full sweep (see _step)
        hist = _histogram(chi, w, self.bins, self.span, mass=self.options.estimator != "fixed")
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
            angle, entropy, grid = self._step(chi, w, hist, flat, torch.arange(b, device=image.device))
        else:
            parts = [
                self._step(
                    chi[t : t + 1],
                    w[t : t + 1],
                    _slice(hist, slice(t, t + 1)),
                    flat[t : t + 1],
                    torch.zeros(1, dtype=torch.long, device=image.device),
                )
                for t in range(b)
            ]
            angle, entropy, grid = (torch.cat(p) for p in zip(*parts))
        self.frames += b
        conf = _confidence(entropy, grid, angle, flat).to(image.dtype)
        return AngleEstimate(angle.to(image.dtype), entropy.to(image.dtype), grid, flat, conf)

    def _step(
        self, chi: torch.Tensor, w: torch.Tensor, hist: ChromaHistogram, flat: torch.Tensor, streams: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One frame per stream: windowed search where tracked, full sweep where needed; update the state."""
        opt = self.options
        prev = self.angle[streams].to(chi.dtype)
        tracked = self.tracked[streams]
        n = streams.numel()
        a = _offsets(self.window, opt.step, chi.dtype, chi.device).numel()
        angle = prev.clone()
        entropy = chi.new_zeros(n, a)
        grid = torch.round(prev / opt.step).unsqueeze(-1) * opt.step + _offsets(
            self.window, opt.step, chi.dtype, chi.device
        )
        need_full = ~tracked
        if bool(tracked.any()):
            found = _window(chi, w, hist, prev, self.window, opt)
            self.angles_evaluated += n * found.evaluated
            angle, entropy, grid = found.angle, found.entropy, found.angles
            need_full = need_full | (found.index == 0) | (found.index == a - 1)
        full_idx = (need_full & ~flat).nonzero().squeeze(-1)
        if full_idx.numel() > 0:
            sub = _slice(hist, full_idx)
            if sub.mass is None:
                sub = _histogram(chi[full_idx], w[full_idx], self.bins, self.span)
            fine = _full(chi[full_idx], w[full_idx], sub, opt)[1]
            self.angles_evaluated += full_idx.numel() * self.full_sweep_cost
            self.full_sweeps += full_idx.numel()
            angle = angle.index_copy(0, full_idx, fine.angle)
            entropy = entropy.index_copy(0, full_idx, fine.entropy)
            grid = grid.index_copy(0, full_idx, fine.angles)
        current = torch.where(tracked, prev, torch.full_like(prev, self.fallback_angle % 180.0))
        angle = torch.where(flat, current, angle)
        self.angle = self.angle.index_copy(
            0, streams, torch.where(flat, prev, angle.detach()).to(self.angle.dtype)
        )
        self.tracked = self.tracked.index_copy(0, streams, tracked | ~flat)
        return angle, entropy, grid


def _finite_angle(value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not abs(value) < float("inf"):
        raise ValueError(f"fixed_angle must be a finite number of degrees or None, got {value!r}")
    return float(value) % 180.0


def _pooled(
    entropy: torch.Tensor, valid: torch.Tensor, grid: torch.Tensor, prior: AnglePrior | None
) -> torch.Tensor:
    """``(1, A)`` sum of the valid frames' curves plus the prior's penalty once per valid frame, i.e. the
    frame count times the penalised mean curve (``valid`` ``(T, 1)`` of 0/1)."""
    total = (entropy * valid).sum(dim=0, keepdim=True)
    return total if prior is None else total + valid.sum() * prior.penalty(grid.to(total.dtype))


class CameraAngle(NamedTuple):
    """Result of :func:`estimate_camera_angle`.

    Attributes:
        angle: 0-d, the camera's invariant angle in degrees in ``[0, 180)``.
        confidence: 0-d in ``[0, 1]`` (semantics of :class:`~illuminv_torch.angle.AngleEstimate`).
        frames: the number of chromatic frames that voted.
    """

    angle: torch.Tensor
    confidence: torch.Tensor
    frames: int


def estimate_camera_angle(
    frames: torch.Tensor,
    step: float = DEFAULT_STEP,
    coarse_step: float = DEFAULT_COARSE_STEP,
    refine: float = DEFAULT_REFINE,
    estimator: str = DEFAULT_ESTIMATOR,
    kind: str = "band_ratio",
    bins: int = DEFAULT_BINS,
    span: float = DEFAULT_SPAN,
    fine_bins: int = DEFAULT_FINE_BINS,
    max_pixels: int | None = DEFAULT_MAX_PIXELS,
    fallback_angle: float = DEFAULT_FALLBACK_ANGLE,
    eps: float = DEFAULT_EPS,
    dark: float = DEFAULT_DARK,
    saturated: float = DEFAULT_SATURATED,
    chroma_pool: int = DEFAULT_CHROMA_POOL,
    prior: AnglePrior | None = DEFAULT_PRIOR,
) -> CameraAngle:
    """One invariant angle for a camera, from many of its frames: the minimum of the mean entropy.

    The angle is a property of the camera (eq. 12: ``e`` depends on the sensors only), so the entropy curves of
    all chromatic frames are averaged (achromatic frames are left out), the ``prior``'s penalty is added once to
    the mean (it keeps the weight it has for one image: the frames of one camera share their bias, so more
    frames do not make the data more right), and the full coarse-to-fine sweep of
    :func:`~illuminv_torch.angle.invariant_angle` is run on that curve: a frame whose own minimum is ambiguous
    is outvoted by the others. Use the result as :class:`AngleTracker`'s ``fixed_angle`` (or write it as a
    preset with ``illuminv calibrate``). The confidence is that of
    :class:`~illuminv_torch.angle.AngleEstimate` computed on the penalised mean coarse curve.

    Args:
        frames: frames of one camera, ``(T, 3, H, W)`` in ``[0, 1]``.
        step: fine resolution in degrees (default 0.5).
        coarse_step: coarse spacing in degrees (default 2).
        refine: half-width of the fine sweep in degrees (default 4).
        estimator: ``"fixed"`` (default) or ``"finlayson"``.
        kind: chromaticity, ``"band_ratio"`` (default) or ``"geometric_mean"``.
        bins: cells per axis of the 2-D histogram (default 128).
        span: histogram half-width in standard deviations (default 2).
        fine_bins: 1-D bins of the per-pixel stage (default 512).
        max_pixels: subsample larger frames (default 16384; ``None``: every pixel).
        fallback_angle: returned when every frame is achromatic, or there is no frame (default 120).
        eps: floor before the logarithm.
        dark: chromaticity-mask dark threshold.
        saturated: chromaticity-mask saturation threshold.
        chroma_pool: 2 (default): search on 2 x 2 block colours (4:2:0 chroma); 1: single pixels.
        prior: an :class:`~illuminv_torch.angle.prior.AnglePrior` (default
            :data:`~illuminv_torch.angle.prior.DEFAULT_PRIOR`, the sRGB angle), or ``None`` (raw/linear frames).

    Returns:
        A :class:`CameraAngle`: the angle in degrees in ``[0, 180)`` and the confidence (0-d tensors of the
        dtype of ``frames``; ``fallback_angle`` and 0 when every frame is achromatic) and the number of chromatic
        frames used.

    Shape:
        - frames: :math:`(T, 3, H, W)`
        - angle, confidence: :math:`()`
    """
    frames = check_image(frames, "frames")
    _check_search_args(step, coarse_step, refine, refine, DEFAULT_TEMPERATURE)
    _check_histogram_args(bins, span, kind, max_pixels, eps, dark, saturated)
    _check_method(estimator, "histogram", fine_bins)
    _check_chroma_pool(chroma_pool)
    _check_prior(prior)
    prior = prior_for_kind(prior, kind)
    opt = _Options(step, coarse_step, refine, False, DEFAULT_TEMPERATURE, estimator, fine_bins, chroma_pool)
    x = _subsample(frames, max_pixels, chroma_pool, dark, saturated)
    chi, w, flat = _chroma_points(x, kind, eps, dark, saturated)
    hist = _histogram(chi, w, bins, span)
    valid = (~flat).to(x.dtype).unsqueeze(-1)
    coarse, coarse_h = _coarse_sweep(hist, coarse_step, estimator)
    n_valid = valid.sum()
    coarse_h = _pooled(coarse_h, valid, coarse, prior)
    start = coarse.gather(0, coarse_h.argmin(dim=-1))
    grid = start + _offsets(refine, step, x.dtype, x.device)
    fine_h = _pooled(_fine_entropy(chi, w, hist, grid, opt), valid, grid, prior)
    angle = _hard_argmin(fine_h, grid.unsqueeze(0), step)[0]
    none = flat.all().reshape(1)
    angle = _fallback(angle, none, fallback_angle)
    confidence = _confidence(coarse_h / n_valid.clamp_min(1.0), coarse, angle, none)
    return CameraAngle(
        angle.reshape(()).to(frames.dtype), confidence.reshape(()).to(frames.dtype), int(n_valid.item())
    )
