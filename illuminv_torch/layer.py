r"""The whole illumination-invariant layer: Wiener reflectance, shadow-free invariant and their fusion.

Shakeri & Zhang (IROS 2016), Section III-C: compute :math:`\mu_x, \mu_y` by eq. 7 along rows and columns,
:math:`\nu = (f - \mu_x) + (f - \mu_y)`; the shadow-free :math:`I'` of eq. 13 at the entropy-minimising angle;
and :math:`I'' = \nu (1 - M) + I' M` (eq. 14) with a smooth brightness mask :math:`M`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any, Literal, NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from ._checks import (
    check_chromaticity,
    check_fixed_angle,
    check_image,
    check_trust,
    checks_disabled,
    compute_dtype,
)
from ._chunks import chunk_sizes
from .angle.histogram import achromatic_images
from .angle.search import TRUSTED_CONFIDENCE, invariant_angle
from .angle.settings import AngleSearch, Histogram
from .angle.tracking import AngleTracker
from .chromaticity.log_chromaticity import DEFAULT_EPS, log_chromaticity
from .chromaticity.projection import projection_weights, shadow_free
from .fusion.fuse import fuse
from .fusion.mask import brightness_mask
from .fusion.settings import FusionSettings
from .fusion.shadow_edges import remove_shadow_edges
from .fusion.shadow_field import compensate_shadows
from .fusion.trust import trust_fuse
from .wiener import DEFAULT_CUTOFF, WienerSettings, decompose_log, lambda_for_cutoff, log_image, reflectance_log
from .wiener._image_logs import image_logs

__all__ = ["DEFAULT_CUTOFF", "LEARNABLE", "IlluminationInvariant", "InvariantResult"]

Output = Literal["fused", "nu", "shadow_free", "all"]
Tracking = Literal["off", "streams", "sequence"]

#: Names accepted by ``learnable=``, with the lower bound each learnable value is kept above.
#: ``"cutoff"`` is learnable when the layer uses it (``lam=None``), ``"lam"`` when it is given in pixels.
LEARNABLE: dict[str, float] = {
    "lam": 1e-4,
    "cutoff": 0.1,
    "gamma": 0.1,
    "mask_sigma": 1e-3,
    "fusion_weights": 0.0,
}


class InvariantResult(NamedTuple):
    """Everything the layer computes (``output="all"``); images are :math:`(B, C, H, W)`.

    Attributes:
        f: the log grey image the Wiener stage ran on, :math:`(B, 1, H, W)`: eq. 2, or with the layer's shadow
            compensation or removal (``fusion.shadow_compensation``, ``fusion.shadow_removal``) the compensated
            :math:`\\tilde f`, so that :math:`\\nu = (f - \\mu_x) + (f - \\mu_y)` holds for the fields.
        mu_x: illuminance along rows (eq. 7), :math:`(B, 1, H, W)`.
        mu_y: illuminance along columns (eq. 7), :math:`(B, 1, H, W)`.
        nu: reflectance :math:`\\nu`, :math:`(B, 1, H, W)`.
        chroma: log-chromaticity :math:`\\chi'` (eq. 11-12), :math:`(B, 2, H, W)`; zeros for grey input.
        shadow_free: :math:`I'` (eq. 13), :math:`(B, 1, H, W)`; zeros for achromatic images.
        mask: brightness mask :math:`M`, :math:`(B, 1, H, W)`.
        fused: :math:`I''` (eq. 14), :math:`(B, 1, H, W)`.
        angle: invariant angle in degrees, :math:`(B,)`.
        entropy: the entropy curve searched last, :math:`(B, A)` (``A = 0`` for a fixed angle).
        achromatic: :math:`(B,)` bool, images without chromaticity or whose angle is not trusted
            (confidence below :data:`~illuminv_torch.angle.TRUSTED_CONFIDENCE`); fused falls back to :math:`\\nu`.
        trust: :math:`(B,)`, the trust :math:`t` of :math:`I'` the fusion used: 0 for achromatic images, the
            caller's ``trust``, and with the shadow compensation times the image's shadow evidence
            (:func:`~illuminv_torch.fusion.compensate_shadows`).
    """

    f: torch.Tensor
    mu_x: torch.Tensor
    mu_y: torch.Tensor
    nu: torch.Tensor
    chroma: torch.Tensor
    shadow_free: torch.Tensor
    mask: torch.Tensor
    fused: torch.Tensor
    angle: torch.Tensor
    entropy: torch.Tensor
    achromatic: torch.Tensor
    trust: torch.Tensor


def _concat(parts: list[Any]) -> Any:
    """Concatenate per-chunk outputs (tensors, or :class:`InvariantResult` field by field) along the batch."""
    if isinstance(parts[0], torch.Tensor):
        return torch.cat(parts)
    return InvariantResult(*(torch.cat(fields) for fields in zip(*parts)))


def _inverse_softplus(y: float) -> float:
    return y + math.log(-math.expm1(-y)) if y < 20.0 else y


def _learnable_names(learnable: bool | Iterable[str], scale_free: bool) -> tuple[str, ...]:
    """The learnable names in the fixed order of :data:`LEARNABLE` (``True``: every one the layer uses, i.e.
    ``cutoff`` when ``scale_free`` (``lam=None``), else ``lam``).

    The order matters: parameters are registered in it, and DistributedDataParallel matches gradients across
    processes by registration order (a ``set``'s order depends on each process's hash seed).
    """
    unused = "lam" if scale_free else "cutoff"
    if isinstance(learnable, bool):
        return tuple(n for n in LEARNABLE if n != unused) if learnable else ()
    names = set(learnable)
    unknown = names - set(LEARNABLE)
    if unknown:
        raise ValueError(f"unknown learnable parameter(s) {sorted(unknown)}; choose from {sorted(LEARNABLE)}")
    if unused in names and unused == "lam":
        raise ValueError("learnable 'lam' needs lam given in pixels (lam=...)")
    if unused in names:
        raise ValueError("learnable 'cutoff' needs lam=None (lam in pixels overrides the cut-off)")
    return tuple(n for n in LEARNABLE if n in names)


class IlluminationInvariant(nn.Module):
    r"""Illumination-invariant representation :math:`I''` of RGB images (after Shakeri & Zhang 2016).

    .. math::
        \nu = (f - \mu_x) + (f - \mu_y), \qquad I' = \chi' \cdot (\cos\theta, \sin\theta),

    with :math:`\mu` the Wiener illuminance of eq. 7, :math:`\theta` the angle that minimises the entropy of
    :math:`I'` and :math:`M` a Gaussian-blurred brightness (:math:`\sigma` a fraction of the shorter side).

    Defaults (chosen on tuning splits, reported on held-out ones, ``docs/results.md``): scale-free and
    trust-weighted. :math:`\lambda` follows from a cut-off of ``cutoff`` cycles per image width
    (:func:`~illuminv_torch.wiener.cutoff.lambda_for_cutoff`), so one default serves every resolution; the
    fusion is :func:`~illuminv_torch.fusion.trust_fuse`,
    :math:`I'' = \mathrm{std}(w_\nu \nu + w_{I'} t M (I' - \overline{I'}))` with :math:`t` the per-image
    trust in :math:`I'`; each output image has zero mean and unit variance (for networks; keypoint pipelines
    use :func:`illuminv_torch.to_uint8`). The default :math:`w_{I'}` is 0.25, the largest weight that lost to
    :math:`\nu` on no tuning table (:data:`~illuminv_torch.fusion.DEFAULT_SHADOW_FREE_WEIGHT`). Not in the
    paper, on by default with the trust fusion: the shadow compensation
    (:func:`~illuminv_torch.fusion.compensate_shadows`) lifts the plateaus of cast shadows from :math:`f` before
    the Wiener stage where the image shows shadow evidence :math:`g`, and :math:`t` becomes :math:`t g` (no
    :math:`I'` without that evidence; ``fusion=FusionSettings(shadow_compensation=0)`` turns it off). The
    gradient-domain ``fusion.shadow_removal`` is off by default (it lost on the tuning splits: in day/night
    retrieval :math:`I'` exists on the day side only). Deviation from eq. 14, by measurement; the paper's mix is the preset below. The
    paper's layer is ``wiener=WienerSettings(lam=0.5), fusion=FusionSettings(normalize=True),
    search=AngleSearch(prior=None)``
    (``configs/paper.yaml``): :math:`I'' = \hat\nu (1 - M) + \hat I' M` (eq. 14) with :math:`\hat\cdot` a
    per-image standardisation (:func:`~illuminv_torch.fusion.fuse`; the paper is silent on the scales).

    Angle: ``fixed_angle=<degrees>`` fixes it (a calibrated camera; see also
    :func:`~illuminv_torch.angle.estimate_camera_angle`); otherwise it is searched per image
    (``tracking="off"``, a full 0-180 deg sweep), or tracked (``tracking="streams"``: batch element ``b`` is
    stream ``b`` across calls; ``tracking="sequence"``: the batch is one time-ordered sequence), searching a
    window around the previous angle (see :class:`~illuminv_torch.angle.AngleTracker`).
    ``AngleSearch(soft=True)`` makes the angle a differentiable soft argmin of the entropy curve. The search and
    the tracker add the prior's penalty to the entropy (default: the invariant angle of sRGB images,
    :data:`~illuminv_torch.angle.DEFAULT_PRIOR`; ``AngleSearch(prior=None)`` for linear or raw-sensor input).

    Achromatic images (grey input, or RGB with R = G = B such as Gardens Point's night frames) carry no
    chromaticity; for them :math:`I''` is the standardised :math:`\nu` alone (trust 0; never a mix with a zero
    :math:`I'`), and the angle is the search's documented fallback. The test is
    :func:`~illuminv_torch.chromaticity.is_achromatic` on the pixels the angle search uses (a regular grid of
    at most 16384 per image, also with a fixed angle), so the layer never mixes in an :math:`I'` whose angle
    the search could not find. Likewise an image whose searched angle is not trusted
    (:attr:`~illuminv_torch.angle.AngleEstimate.confidence` below
    :data:`~illuminv_torch.angle.TRUSTED_CONFIDENCE` = 0.5: another angle at least 10 deg away has almost the
    same entropy) is treated as achromatic: its :math:`I'` is zero and :math:`I''` is the standardised
    :math:`\nu`. A fixed angle is always trusted on chromatic images.

    Args:
        wiener: the :class:`~illuminv_torch.wiener.WienerSettings` of :math:`f` and :math:`\nu` (eq. 2-7):
            ``lam`` in pixels (paper: 0.5) or, by default, ``cutoff`` in cycles per image width
            (:data:`DEFAULT_CUTOFF`), ``gamma``, ``eps``, ``linearize`` and the ``solver``.
        chromaticity: ``"band_ratio"`` (eq. 11) or ``"geometric_mean"`` (Finlayson 2009).
        fixed_angle: a fixed angle in degrees, or ``None`` to search it.
        tracking: ``"off"``, ``"streams"`` or ``"sequence"`` (ignored with a ``fixed_angle``).
        search: the :class:`~illuminv_torch.angle.AngleSearch` settings of the angle search and tracker (its
            ``window`` is the tracking window; its ``prior`` defaults to the angle of sRGB images,
            :data:`~illuminv_torch.angle.DEFAULT_PRIOR`; ``prior=None`` is the plain entropy search of the paper
            preset, for linear or raw-sensor input).
        histogram: the :class:`~illuminv_torch.angle.Histogram` settings of the entropy (estimator, bins,
            subsampling); also the pixels on which achromatic images are detected.
        fusion: the :class:`~illuminv_torch.fusion.FusionSettings` of the brightness mask and the fusion
            (``mask_sigma``, ``weights``, ``normalize``, ``shadow_removal``, ``shadow_compensation``; default: the
            trust fusion with :math:`w_{I'}` = 0.25 and the shadow compensation, no shadow removal).
        output: ``"fused"`` (:math:`I''`, default), ``"nu"``, ``"shadow_free"`` or ``"all"``
            (an :class:`InvariantResult`).
        learnable: ``True`` or a subset of :data:`LEARNABLE` to make ``nn.Parameter`` (``"cutoff"`` with
            ``lam=None``, ``"lam"`` with a ``lam`` in pixels); each is kept in its valid range by a softplus
            above the bound in :data:`LEARNABLE`. A learnable :math:`\gamma` takes the spectral (FFT) Wiener
            path; a learnable cut-off or :math:`\lambda` (with :math:`\gamma = 2`) the blocked exact solve,
            as fast as a fixed one (``benchmarks/run.py --quick``, speed table).

    The forward pass also takes an optional per-image ``trust`` :math:`(B,)` in :math:`[0, 1]`, the weight of
    :math:`I'` in the trust fusion (for example an angle estimate's confidence); the layer multiplies it
    by its own (0 for achromatic images).

    Shape:
        - Input: :math:`(B, 3, H, W)` RGB (or :math:`(B, 1, H, W)` grey, treated as achromatic) in
          :math:`[0, 1]`.
        - Output: :math:`(B, 1, H, W)`, or an :class:`InvariantResult` with ``output="all"``.

    Example:
        >>> layer = IlluminationInvariant()
        >>> layer(torch.rand(2, 3, 60, 80)).shape
        torch.Size([2, 1, 60, 80])
    """

    def __init__(
        self,
        wiener: WienerSettings = WienerSettings(),  # noqa: B008 (frozen, so one shared default is safe)
        chromaticity: Literal["band_ratio", "geometric_mean"] = "band_ratio",
        fixed_angle: float | None = None,
        tracking: Tracking = "off",
        search: AngleSearch = AngleSearch(),
        histogram: Histogram = Histogram(),
        fusion: FusionSettings = FusionSettings(),  # noqa: B008 - frozen dataclass, immutable
        output: Output = "fused",
        learnable: bool | Iterable[str] = False,
    ) -> None:
        super().__init__()
        if output not in ("fused", "nu", "shadow_free", "all"):
            raise ValueError(f"output must be 'fused', 'nu', 'shadow_free' or 'all', got {output!r}")
        if tracking not in ("off", "streams", "sequence"):
            raise ValueError(f"tracking must be 'off', 'streams' or 'sequence', got {tracking!r}")
        check_chromaticity(chromaticity)
        if not isinstance(search, AngleSearch):
            raise TypeError(f"search must be an AngleSearch, got {type(search).__name__}")
        if not isinstance(histogram, Histogram):
            raise TypeError(f"histogram must be a Histogram, got {type(histogram).__name__}")
        if not isinstance(fusion, FusionSettings):
            raise TypeError(f"fusion must be a FusionSettings, got {type(fusion).__name__}")
        if not isinstance(wiener, WienerSettings):
            raise TypeError(f"wiener must be a WienerSettings, got {type(wiener).__name__}")
        self.learnable = _learnable_names(learnable, scale_free=wiener.lam is None)
        self.fusion = fusion
        self.wiener = wiener
        self.chromaticity, self.search, self.histogram = chromaticity, search, histogram
        self.output = output
        self.fixed_angle = None if fixed_angle is None else check_fixed_angle(fixed_angle)
        self.tracking = tracking
        self.tracker = (
            AngleTracker(tracking, chromaticity=chromaticity, search=search, histogram=histogram)
            if tracking != "off" and fixed_angle is None
            else None
        )
        self._values: dict[str, Any] = {
            "lam": None if wiener.lam is None else float(wiener.lam),
            "cutoff": float(wiener.cutoff),
            "gamma": float(wiener.gamma),
            "mask_sigma": fusion.mask_sigma,
            "fusion_weights": fusion.resolved_weights,
        }
        for name in self.learnable:
            bound = LEARNABLE[name]
            value = torch.as_tensor(self._values[name], dtype=torch.float32)
            raw = torch.tensor([_inverse_softplus(max(float(v) - bound, 1e-6)) for v in value.reshape(-1)])
            self.register_parameter(f"raw_{name}", nn.Parameter(raw.reshape(value.shape)))

    @classmethod
    def from_config(cls, source: Any) -> IlluminationInvariant:
        """Build a layer from a preset name (``"paper"``, ``"robot_tracking"``, ...), a YAML path or a mapping.

        The presets ship inside the package (:func:`illuminv_torch.config.available_presets`), so a name works
        from any folder.

        Unknown or out-of-range keys raise :class:`~illuminv_torch.config.ConfigError` naming the key; see
        :func:`illuminv_torch.config.layer_from_config`.
        """
        from .config import layer_from_config  # config imports this module

        return layer_from_config(source)

    def value(self, name: str) -> float | tuple[float, float] | torch.Tensor:
        """The current value of ``lam`` (``None`` when set by ``cutoff``), ``cutoff``, ``gamma``, ``mask_sigma`` or
        ``fusion_weights`` (a tensor if learnable)."""
        if name in self.learnable:
            return LEARNABLE[name] + F.softplus(getattr(self, f"raw_{name}"))
        return self._values[name]

    def reset(self) -> None:
        """Forget the tracked angles: the next call runs a full sweep for every stream."""
        if self.tracker is not None:
            self.tracker.reset()

    def _angle(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(angle (B,), entropy (B, A), untrusted (B,))``: ``untrusted`` = achromatic (decided on the search's
        pixels) or a searched angle whose confidence is below :data:`~illuminv_torch.angle.TRUSTED_CONFIDENCE`."""
        if self.fixed_angle is not None:
            angle = torch.full((image.shape[0],), self.fixed_angle, dtype=image.dtype, device=image.device)
            return angle, image.new_zeros(image.shape[0], 0), achromatic_images(image, self.histogram)
        if self.tracker is not None:
            found = self.tracker(image)
        else:
            found = invariant_angle(image, None, None, self.chromaticity, self.search, self.histogram)
        return found.angle, found.entropy, found.achromatic | (found.confidence < TRUSTED_CONFIDENCE)

    def forward(self, image: torch.Tensor, trust: torch.Tensor | None = None) -> torch.Tensor | InvariantResult:
        r""":math:`I''` (or the ``output`` chosen) of ``image``; ``trust``: optional :math:`(B,)` weight in
        :math:`[0, 1]` of :math:`I'` in the trust fusion (see the class docstring)."""
        image = check_image(image, "image", channels=(1, 3))
        if trust is not None:
            check_trust(trust, image.shape[0])
            if not self.fusion.trust:
                raise ValueError("trust is used by the trust fusion (normalize='output') only")
        # Autocast (e.g. bf16 on the CPU in front of a network) is switched off inside the layer: the log-domain
        # solves, histograms and the sparse Radon operator run in the input's compute dtype, so the output under
        # autocast equals the output without it; the network after the layer still runs in bf16.
        with checks_disabled(), torch.autocast(image.device.type, enabled=False):
            sizes = self._chunk_sizes(image)
            if len(sizes) == 1:
                return self._forward(image, trust=trust)
            # The angle search works on a subsample (<= 16384 pixels per image): it runs once on the whole batch
            # (one set of per-call costs, and the tracker sees the batch as it would unchunked); only the
            # full-resolution work is chunked.
            found = self._angle(image.to(compute_dtype(image.dtype))) if self._searches(image) else None
            # inference of I'': each chunk's last pass writes into the output (no concatenation copy)
            direct = (
                self.output == "fused"
                and not torch.is_grad_enabled()
                and compute_dtype(image.dtype) == image.dtype
            )
            out = image.new_empty(image.shape[0], 1, *image.shape[2:]) if direct else None
            parts, start = [], 0
            for part, n in zip(image.split(sizes), sizes):
                sliced = None if found is None else tuple(t[start : start + n] for t in found)
                part_trust = None if trust is None else trust[start : start + n]
                parts.append(
                    self._forward(part, sliced, None if out is None else out[start : start + n], part_trust)
                )
                start += n
            return out if out is not None else _concat(parts)

    def _searches(self, image: torch.Tensor) -> bool:
        """Whether the forward pass needs the angle (RGB input, an output that uses I')."""
        return image.shape[1] == 3 and self.output != "nu"

    def _chunk_sizes(self, image: torch.Tensor) -> list[int]:
        """Batch sizes of the chunks the full-resolution work runs in: balanced, in order, each chunk's
        3-channel compute-dtype temporaries within :data:`~illuminv_torch._chunks.CHUNK_BYTES` (32 MiB, see
        :mod:`illuminv_torch._chunks`); one image is never split."""
        b, _, h, w = image.shape
        return chunk_sizes(b, 3 * h * w * torch.empty((), dtype=compute_dtype(image.dtype)).element_size())

    def _forward(
        self,
        image: torch.Tensor,
        found: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
        out: torch.Tensor | None = None,
        trust: torch.Tensor | None = None,
    ) -> torch.Tensor | InvariantResult:
        """The layer on one chunk, in the order of Section III-C: :math:`\theta`, :math:`f` and :math:`I'`,
        :math:`\nu`, :math:`M`, :math:`I''`.

        ``found`` = ``(angle, entropy, achromatic)`` when searched for the whole batch; ``out``: where
        :math:`I''` goes (``output="fused"`` without a graph, in the compute dtype); ``trust``: the caller's
        per-image trust in :math:`I'`.
        """
        x = image.to(compute_dtype(image.dtype))
        # Sec. III-B: the invariant angle theta, and the images without a (trusted) chromaticity
        angle, entropy, achromatic = self._invariant_angle(x, found)
        # eq. 2 and eq. 13: the log image f and the shadow-free I' (plus the grey image that M blurs)
        grey, f, sf = self._log_images(x, angle, achromatic)
        if self.output == "shadow_free":
            return sf.to(image.dtype)
        t = (~achromatic).to(x.dtype) if trust is None else (~achromatic).to(x.dtype) * trust.to(x.dtype)
        # not in the paper: the cast shadows lifted from f, and the trust of I' times the shadow evidence
        f, t = self._shadows(x, f, sf, angle, achromatic, t)
        # Sec. III-A, eq. 7: nu = (f - mu_x) + (f - mu_y)
        mu_x, mu_y, nu = self._reflectance(x, f)
        if self.output == "nu":
            return nu.to(image.dtype)
        # eq. 14: I'' from nu, I' and the brightness mask M (for I'' alone, M = 0 on achromatic images is folded
        # into the small mask instead of a full-size pass)
        mask = brightness_mask(grey, self._mask_sigma(), keep=~achromatic if self.output == "fused" else None)
        fused = self._fuse(nu, sf, mask, t, achromatic, out)
        if self.output == "fused":
            return fused.to(image.dtype)
        b, _, h, w = x.shape
        chroma = x.new_zeros(b, 2, h, w) if x.shape[1] == 1 else log_chromaticity(x, self.chromaticity)
        fields = (f, mu_x, mu_y, nu, chroma, sf, mask, fused, angle, entropy)
        return InvariantResult(*(v.to(image.dtype) for v in fields), achromatic, t.to(image.dtype))

    def _invariant_angle(
        self, x: torch.Tensor, found: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(angle, entropy, achromatic)``: searched (or ``found`` for the batch); grey input and ``output="nu"``
        need none (angle 0, an empty curve, every image achromatic)."""
        if found is not None:
            return found
        if x.shape[1] == 1 or self.output == "nu":
            b = x.shape[0]
            return x.new_zeros(b), x.new_zeros(b, 0), torch.ones(b, dtype=torch.bool, device=x.device)
        return self._angle(x)

    def _log_images(
        self, x: torch.Tensor, angle: torch.Tensor, achromatic: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(grey or the image M is computed from, f (eq. 2), I' (eq. 13))``; I' is zero for achromatic images.

        RGB: one pass for the three with one fused backward (``wiener/_image_logs.py``); grey input,
        ``linearize`` and ``output="nu"``: :func:`~illuminv_torch.wiener.log_image` and
        :func:`~illuminv_torch.chromaticity.shadow_free` on their own.
        """
        b, c, h, w = x.shape
        if c == 3 and not self.wiener.linearize and self.output != "nu":
            weights = projection_weights(angle, self.chromaticity, keep=~achromatic)
            return image_logs(x, weights, self.wiener.eps, DEFAULT_EPS)
        f = log_image(x, self.wiener.eps, self.wiener.linearize)
        if self.output == "nu":  # I' is not used: a zero view, no full-size pass
            return x, f, x.new_zeros(1, 1, 1, 1).expand(b, 1, h, w)
        if c == 1:
            return x, f, x.new_zeros(b, 1, h, w)
        return x, f, shadow_free(x, angle, self.chromaticity, DEFAULT_EPS, keep=~achromatic)

    def _shadows(
        self,
        x: torch.Tensor,
        f: torch.Tensor,
        sf: torch.Tensor,
        angle: torch.Tensor,
        achromatic: torch.Tensor,
        t: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        r"""``(f, t)``: the log image with its cast shadows compensated and the trust of I' for the fusion.

        With ``fusion.shadow_compensation`` (default for the trust fusion), f becomes
        :func:`~illuminv_torch.fusion.compensate_shadows`'s :math:`\tilde f` and the trust of I' becomes
        :math:`t g` (I' only with shadow evidence); with ``fusion.shadow_removal`` the shadow edges are then
        reintegrated away (:func:`~illuminv_torch.fusion.remove_shadow_edges`). Neither for ``output="nu"``,
        grey input or images under 2 px a side (no gradient field to reintegrate).
        """
        h, w = x.shape[-2:]
        if self.output == "nu" or x.shape[1] != 3 or min(h, w) < 2:
            return f, t
        compensation = self.fusion.resolved_shadow_compensation
        if compensation > 0:
            f, t = compensate_shadows(f, x, angle, t * compensation, self.chromaticity, self.wiener.eps)
            t = t / compensation
        if self.fusion.shadow_removal > 0:
            light = shadow_free(x, angle - 90.0, self.chromaticity, DEFAULT_EPS, keep=~achromatic)
            f = remove_shadow_edges(f, sf, light, t * self.fusion.shadow_removal)
        return f, t

    def _reflectance(
        self, x: torch.Tensor, f: torch.Tensor
    ) -> tuple[torch.Tensor | None, torch.Tensor | None, torch.Tensor]:
        """``(mu_x, mu_y, nu)`` of eq. 7 (``mu`` only for ``output="all"``), with the layer's lambda and gamma."""
        lam, gamma = self._wiener_parameters(x.shape[-1], x.dtype)
        if self.output == "all":
            return decompose_log(f, lam, gamma, self.wiener.solver)
        return None, None, reflectance_log(f, lam, gamma, self.wiener.solver)

    def _wiener_parameters(
        self, width: int, dtype: torch.dtype
    ) -> tuple[float | torch.Tensor, float | torch.Tensor]:
        """``(lambda, gamma)`` of eq. 4 and 7: learnable ones as 0-d tensors of ``dtype``; with ``lam=None``,
        lambda follows from the cut-off in cycles per image width (:func:`~illuminv_torch.wiener.lambda_for_cutoff`)."""

        def scalar(value: float | torch.Tensor | None) -> float | torch.Tensor | None:
            return value.to(dtype).reshape(()) if isinstance(value, torch.Tensor) else value

        gamma = scalar(self.value("gamma"))
        lam = scalar(self.value("lam"))
        if lam is None:
            lam = scalar(lambda_for_cutoff(scalar(self.value("cutoff")), width, gamma))
        return lam, gamma

    def _fuse(
        self,
        nu: torch.Tensor,
        sf: torch.Tensor,
        mask: torch.Tensor,
        t: torch.Tensor,
        achromatic: torch.Tensor,
        out: torch.Tensor | None,
    ) -> torch.Tensor:
        """:math:`I''`: the trust fusion (default, :func:`~illuminv_torch.fusion.trust_fuse`) or eq. 14 on
        standardised terms (the paper preset, :func:`~illuminv_torch.fusion.fuse`)."""
        weights = self.value("fusion_weights")
        if self.fusion.trust:
            return trust_fuse(nu, sf, mask, t, weights, out=out)
        flags = None if self.output == "fused" else achromatic  # for I'' alone M is already 0 there
        return fuse(nu, sf, mask, weights, self.fusion.normalize, flags, out=out)

    def _mask_sigma(self) -> float | torch.Tensor:
        sigma = self.value("mask_sigma")
        return sigma.reshape(()) if isinstance(sigma, torch.Tensor) else sigma

    def extra_repr(self) -> str:
        fixed = self.fixed_angle is not None
        angle = f"fixed_angle={self.fixed_angle}" if fixed else f"tracking={self.tracking!r}"
        learn = f", learnable={sorted(self.learnable)}" if self.learnable else ""
        lam = self._values["lam"]
        scale = f"cutoff={self._values['cutoff']}" if lam is None else f"lam={lam}"
        return (
            f"{scale}, normalize={self.fusion.normalize!r}, gamma={self._values['gamma']}, {angle}, "
            f"mask_sigma={self._values['mask_sigma']}, output={self.output!r}{learn}"
        )
