r"""The whole illumination-invariant layer: Wiener reflectance, shadow-free invariant and their fusion.

Shakeri & Zhang (IROS 2016), Section III-C, as four stage modules: :class:`~illuminv_torch.angle.InvariantAngle`
(Sec. III-B), :class:`~illuminv_torch.chromaticity.ShadowFree` (eq. 11-13),
:class:`~illuminv_torch.wiener.Reflectance` (eq. 2-7) and :class:`~illuminv_torch.fusion.Fusion` (eq. 14).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal, NamedTuple

import torch
from torch import nn

from ._checks import check_image, check_trust, checks_disabled, compute_dtype
from ._chunks import in_chunks
from ._learnable import LEARNABLE, LEARNABLE_FUSION, LEARNABLE_REFLECTANCE
from .angle.settings import AngleSearch, Histogram
from .angle.stage import InvariantAngle, Tracking
from .chromaticity.log_chromaticity import log_chromaticity
from .chromaticity.stage import ShadowFree
from .config import SETTINGS_KEYS, layer_kwargs, load_config
from .fusion.settings import FusionSettings
from .fusion.stage import Fusion
from .wiener import DEFAULT_CUTOFF, WienerSettings, log_image
from .wiener.stage import Reflectance

__all__ = ["DEFAULT_CUTOFF", "LEARNABLE", "IlluminationInvariant", "InvariantResult", "layer_from_config"]

Output = Literal["fused", "nu", "shadow_free", "all"]

_SETTINGS = {parameter: settings for parameter, (settings, _) in SETTINGS_KEYS.items()}  # parameter: its class


class InvariantResult(NamedTuple):
    """Everything the layer computes (:meth:`IlluminationInvariant.forward_all`); images are :math:`(B, C, H, W)`.

    Attributes:
        f: the log grey image the Wiener stage ran on, :math:`(B, 1, H, W)`: eq. 2, or with the shadow
            compensation the compensated :math:`\\tilde f`, so that :math:`\\nu = (f - \\mu_x) + (f - \\mu_y)`.
        mu_x: illuminance along rows (eq. 7), :math:`(B, 1, H, W)`.
        mu_y: illuminance along columns (eq. 7), :math:`(B, 1, H, W)`.
        nu: reflectance :math:`\\nu`, :math:`(B, 1, H, W)`.
        chroma: log-chromaticity :math:`\\chi'` (eq. 11-12), :math:`(B, 2, H, W)`; zeros for grey input.
        shadow_free: :math:`I'` (eq. 13), :math:`(B, 1, H, W)`; zeros for untrusted images.
        mask: brightness mask :math:`M`, :math:`(B, 1, H, W)`.
        fused: :math:`I''`, :math:`(B, 1, H, W)`.
        angle: invariant angle in degrees, :math:`(B,)`.
        entropy: the entropy curve searched last, :math:`(B, A)` (``A = 0`` for a fixed angle).
        achromatic: :math:`(B,)` bool, the images without a trusted angle
            (:class:`~illuminv_torch.angle.InvariantAngle`); their :math:`I''` is :math:`\\nu` alone.
        trust: :math:`(B,)`, the trust :math:`t` of :math:`I'` the fusion used.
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


def _learnable_names(learnable: bool | Iterable[str], scale_free: bool) -> tuple[str, ...]:
    """The learnable names in the fixed order of :data:`LEARNABLE` (``True``: every one the layer uses, i.e.
    ``cutoff`` when ``scale_free`` (``lam=None``), else ``lam``)."""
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


def _settings_keyword_error(keywords: dict[str, Any]) -> TypeError:
    """The error for stage settings passed to the layer directly, naming the settings object that takes each."""
    hints, unknown = [], []
    for key, value in keywords.items():
        owner = next((p for p, cls in _SETTINGS.items() if key in {f.name for f in dataclasses.fields(cls)}), None)
        if owner is None:
            unknown.append(key)
        else:
            hints.append(f"{owner}={_SETTINGS[owner].__name__}({key}={value!r})")
    if unknown:
        return TypeError(f"IlluminationInvariant() got unexpected keyword argument(s) {', '.join(unknown)}")
    return TypeError(
        f"IlluminationInvariant() takes stage settings as settings objects: pass {', '.join(hints)} "
        "(or use IlluminationInvariant.from_config with flat keys)"
    )


class IlluminationInvariant(nn.Module):
    r"""Illumination-invariant representation :math:`I''` of RGB images (after Shakeri & Zhang 2016).

    .. math::
        \nu = (f - \mu_x) + (f - \mu_y), \qquad I' = \chi' \cdot (\cos\theta, \sin\theta),

    with :math:`\mu` the Wiener illuminance of eq. 7 along rows and columns, :math:`\theta` the angle that
    minimises the entropy of :math:`I'` and :math:`M` a Gaussian-blurred brightness. By default :math:`\lambda`
    follows from a cut-off in cycles per image width, cast shadows are lifted from :math:`f` where the image
    shows shadow evidence, and the trust fusion
    :math:`I'' = \mathrm{std}(w_\nu \nu + w_{I'} t M (I' - \overline{I'}))` gives each output image zero mean and
    unit variance (keypoint pipelines use :func:`illuminv_torch.to_uint8`). The paper's layer is the preset
    ``"paper"``: ``wiener=WienerSettings(lam=0.5), fusion=FusionSettings(normalize=True),
    search=AngleSearch(prior=None)``, :math:`I'' = \hat\nu (1 - M) + \hat I' M` (eq. 14). Images without a
    trusted angle (grey input, R = G = B, an ambiguous entropy minimum) get :math:`I''` from :math:`\nu` alone.
    How each default was chosen is in ``docs/results.md``.

    Args:
        wiener: the :class:`~illuminv_torch.wiener.WienerSettings` of :math:`f` and :math:`\nu` (eq. 2-7).
        chromaticity: ``"band_ratio"`` (eq. 11) or ``"geometric_mean"``.
        fixed_angle: a fixed angle in degrees, or ``None`` to search it.
        tracking: ``"off"``, ``"streams"`` or ``"sequence"`` (see :class:`~illuminv_torch.angle.InvariantAngle`).
        search: the :class:`~illuminv_torch.angle.AngleSearch` settings of the angle search and tracker.
        histogram: the :class:`~illuminv_torch.angle.Histogram` settings of the entropy.
        fusion: the :class:`~illuminv_torch.fusion.FusionSettings` of the mask and the fusion.
        output: ``"fused"`` (:math:`I''`, default), ``"nu"``, ``"shadow_free"`` or ``"all"`` (an
            :class:`InvariantResult`, as :meth:`forward_all`).
        learnable: ``True`` or a subset of :data:`LEARNABLE` to make ``nn.Parameter`` of the stages that use
            them (``"cutoff"`` with ``lam=None``, ``"lam"`` with a ``lam`` in pixels); each is kept above its
            bound in :data:`LEARNABLE` by a softplus.

    The forward pass also takes an optional per-image ``trust`` :math:`(B,)` in :math:`[0, 1]`, the weight of
    :math:`I'` in the trust fusion (for example an angle estimate's confidence).

    Shape:
        - Input: :math:`(B, 3, H, W)` RGB (or :math:`(B, 1, H, W)` grey) in :math:`[0, 1]`.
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
        **settings_keywords: Any,
    ) -> None:
        super().__init__()
        if settings_keywords:
            raise _settings_keyword_error(settings_keywords)
        if output not in ("fused", "nu", "shadow_free", "all"):
            raise ValueError(f"output must be 'fused', 'nu', 'shadow_free' or 'all', got {output!r}")
        for name, value in (("wiener", wiener), ("fusion", fusion)):
            if not isinstance(value, _SETTINGS[name]):
                raise TypeError(f"{name} must be a {_SETTINGS[name].__name__}, got {type(value).__name__}")
        self.output = output
        self.learnable = _learnable_names(learnable, scale_free=wiener.lam is None)
        self.angle = InvariantAngle(fixed_angle, tracking, chromaticity, search, histogram)
        self.shadow_free = ShadowFree(chromaticity, wiener.eps, wiener.linearize)
        self.reflectance = Reflectance(wiener, tuple(n for n in self.learnable if n in LEARNABLE_REFLECTANCE))
        self.fusion = Fusion(fusion, chromaticity, wiener.eps, tuple(n for n in self.learnable if n in LEARNABLE_FUSION))

    @classmethod
    def from_config(cls, source: Any) -> IlluminationInvariant:
        """Build a layer from a preset name (``"paper"``, ``"robot_tracking"``, ...), a YAML path or a mapping.

        Unknown or out-of-range keys raise :class:`~illuminv_torch.config.ConfigError` naming the key (see
        :func:`~illuminv_torch.config.load_config` and :func:`~illuminv_torch.config.layer_kwargs`).
        """
        return cls(**layer_kwargs(load_config(source).get("layer")))

    @property
    def wiener(self) -> WienerSettings:
        """The Wiener settings."""
        return self.reflectance.settings

    @property
    def fixed_angle(self) -> float | None:
        """The fixed angle in degrees, or ``None`` when it is searched or tracked."""
        return self.angle.fixed_angle

    @property
    def tracker(self) -> nn.Module | None:
        """The :class:`~illuminv_torch.angle.AngleTracker` of a tracking layer, else ``None``."""
        return self.angle.tracker

    def value(self, name: str) -> Any:
        """The current value of ``lam`` (``None`` when set by ``cutoff``), ``cutoff``, ``gamma``, ``mask_sigma`` or
        ``fusion_weights`` (a tensor if learnable)."""
        return (self.reflectance if name in LEARNABLE_REFLECTANCE else self.fusion).value(name)

    def reset(self) -> None:
        """Forget the tracked angles: the next call runs a full sweep for every stream."""
        self.angle.reset()

    def forward(self, image: torch.Tensor, trust: torch.Tensor | None = None) -> torch.Tensor | InvariantResult:
        r""":math:`I''` (or the ``output`` chosen) of ``image``; ``trust``: optional :math:`(B,)` weight of
        :math:`I'` in the trust fusion."""
        if self.output == "all":
            return self.forward_all(image, trust)
        x, t = self._prepare(image, trust)
        per_image = 3 * x.shape[-2] * x.shape[-1] * x.element_size()  # the largest temporaries: three planes
        with checks_disabled(), torch.autocast(x.device.type, enabled=False):
            if self.output == "nu":
                return in_chunks(self._nu, per_image, x=x).to(image.dtype)
            angle, _, untrusted = self.angle(x)  # Sec. III-B, once for the whole batch (a subsample)
            return in_chunks(self._section_iii, per_image, x=x, angle=angle, untrusted=untrusted, t=t).to(image.dtype)

    def _nu(self, x: torch.Tensor) -> torch.Tensor:
        return self.reflectance(log_image(x, self.wiener.eps, self.wiener.linearize))  # eq. 2 and eq. 7

    def _section_iii(self, x: torch.Tensor, angle: torch.Tensor, untrusted: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        keep = ~untrusted
        grey, f, sf = self.shadow_free(x, angle, keep)  # eq. 2 and eq. 11-13
        if self.output == "shadow_free":
            return sf
        f, t = self.fusion.compensate(f, x, angle, t * keep)  # not in the paper: cast shadows lifted from f
        nu = self.reflectance(f)  # eq. 7: nu = (f - mu_x) + (f - mu_y)
        return self.fusion(nu, sf, self.fusion.mask(grey, keep=keep), t)  # eq. 14 / the trust fusion

    def forward_all(self, image: torch.Tensor, trust: torch.Tensor | None = None) -> InvariantResult:
        """Every intermediate of the layer on ``image`` as an :class:`InvariantResult` (no chunking)."""
        x, t = self._prepare(image, trust)
        with checks_disabled(), torch.autocast(x.device.type, enabled=False):
            angle, entropy, untrusted = self.angle(x)
            grey, f, sf = self.shadow_free(x, angle, ~untrusted)
            f, t = self.fusion.compensate(f, x, angle, t * ~untrusted)
            mu_x, mu_y, nu = self.reflectance.decompose(f)
            mask = self.fusion.mask(grey)
            fused = self.fusion(nu, sf, mask, t, untrusted)
            b, _, h, w = x.shape
            chroma = x.new_zeros(b, 2, h, w) if x.shape[1] == 1 else log_chromaticity(x, self.angle.chromaticity)
        fields = (f, mu_x, mu_y, nu, chroma, sf, mask, fused, angle, entropy)
        return InvariantResult(*(v.to(image.dtype) for v in fields), untrusted, t.to(image.dtype))

    def _prepare(self, image: torch.Tensor, trust: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """The checked image in its compute dtype and the caller's trust (ones when ``None``)."""
        image = check_image(image, "image", channels=(1, 3))
        x = image.to(compute_dtype(image.dtype))
        if trust is None:
            return x, x.new_ones(x.shape[0])
        check_trust(trust, image.shape[0])
        if not self.fusion.settings.trust:
            raise ValueError("trust is used by the trust fusion (normalize='output') only")
        return x, trust.to(x.dtype)

    def extra_repr(self) -> str:
        fixed = self.fixed_angle is not None
        angle = f"fixed_angle={self.fixed_angle}" if fixed else f"tracking={self.angle.tracking!r}"
        learn = f", learnable={sorted(self.learnable)}" if self.learnable else ""
        lam = self.wiener.lam
        scale = f"cutoff={self.wiener.cutoff}" if lam is None else f"lam={float(lam)}"
        return (
            f"{scale}, normalize={self.fusion.settings.normalize!r}, gamma={float(self.wiener.gamma)}, {angle}, "
            f"mask_sigma={self.fusion.settings.mask_sigma}, output={self.output!r}{learn}"
        )


def layer_from_config(source: str | Path | Mapping[str, Any]) -> IlluminationInvariant:
    """The layer of a configuration's ``layer`` section: :meth:`IlluminationInvariant.from_config`, the function
    behind the command line's ``--config``.

    Args:
        source: a preset name (e.g. ``"robot_tracking"``), a YAML path or a mapping (a full configuration, or a
            bare layer section).

    Example:
        >>> layer_from_config("paper").value("lam")
        0.5
    """
    return IlluminationInvariant.from_config(source)

