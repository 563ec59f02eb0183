r"""One interface for every image representation compared in the evaluations.

A representation is a callable ``batch (B, 3, H, W) float RGB in [0, 1] -> (B, 1, H, W) float``. Its output
scale is free (log-domain outputs are not in ``[0, 1]``): the descriptors are zero-mean and unit-norm, and
keypoint matching converts each image to 8 bits with :func:`illuminv_torch.evaluation.to_uint8`.

Registered names (``available_representations()``):

* ``raw`` — luma :math:`0.299R + 0.587G + 0.114B` (ITU-R BT.601).
* ``stretch`` — ``raw`` with a per-image percentile contrast stretch (1st -> 0, 99th -> 1, clamped).
* ``clahe`` — OpenCV CLAHE (clip limit 2, 8 x 8 tiles) on the 8-bit ``raw`` image
  (:func:`~illuminv_torch.baselines.clahe_opencv`).
* ``clahe_kornia`` — kornia's differentiable CLAHE, same settings (:func:`~illuminv_torch.baselines.clahe_kornia`).
* ``msr`` — multi-scale retinex, Jobson et al. 1997 (:func:`~illuminv_torch.baselines.multiscale_retinex`).
* ``ciconv_w`` — CIConv's W invariant, Lengyel et al. 2021, at its initial scale :math:`\sigma = 1` px
  (keyword ``scale``, log2 of :math:`\sigma`; :func:`~illuminv_torch.baselines.ciconv_w`).
* ``log`` — :math:`\log(\mathrm{raw} + 1/255)`.
* ``maddern`` — Maddern et al. 2014: :math:`0.5 + \log G - \alpha \log B - (1 - \alpha) \log R` with
  :math:`1/\lambda_G = \alpha/\lambda_B + (1 - \alpha)/\lambda_R`; for typical colour-sensor peaks
  470 / 540 / 640 nm this gives :math:`\alpha = 0.512` (Maddern's Bumblebee2 value is 0.48).
  Degenerate (constant) on grey input such as Gardens Point's night frames.
* ``nu`` — the layer's Wiener log reflectance :math:`\nu = \nu_x + \nu_y` (paper Sec. III-A) with the
  layer's defaults (the scale-free cut-off); keywords are the layer's (``lam`` in pixels, e.g. ``nu:lam=0.5``
  for the paper's, ``cutoff``, ``gamma``, ``eps``).
* ``nu_clahe`` — ``nu`` converted to 8 bits (:func:`~illuminv_torch.evaluation.to_uint8`) then CLAHE;
  keywords ``lam`` (default 0.05, tuned for night-vs-day SIFT matching, see ``docs/results.md``), ``clip`` (3).
  Not part of the paper: an evaluation finding.
* ``mu`` — the Wiener illumination estimate :math:`(\mu_x + \mu_y) / 2` (the paper describes keypoints on it).
* ``shadow_free`` — :math:`I'`, the entropy-minimising shadow-free invariant (paper eq. 13).
* ``fused`` — :math:`I''` of the default layer ``IlluminationInvariant()`` (scale-free, trust fusion);
  keywords are the layer's numeric ones (e.g. ``shadow_compensation=0``, ``fixed_angle=120``) and ``fusion_weight=w``,
  which sets :math:`w_{I'}` (``fusion_weights=(1, w)``).
* ``fused_u8`` — ``illuminv_torch.to_uint8(IlluminationInvariant()(x)) / 255``, the default 8-bit output for
  keypoints (keywords ``equalize`` (0 or 1) and ``highpass`` of :func:`~illuminv_torch.to_uint8`, ``highpass=0``
  for none; the others are the layer's, as for ``fused``).
* ``keypoint`` — :func:`illuminv_torch.keypoint_image` / 255, the keypoint image for SIFT / ORB (:math:`\nu` at
  ``cutoff`` 8 cycles per width through :func:`~illuminv_torch.to_uint8`, equalisation clip ``clip`` 3, binomial
  smoothing of size ``smooth`` 3; ``smooth=0`` for none).
* ``paper`` — the paper's literal layer, ``configs/paper.yaml`` (:math:`\lambda = 0.5` px, eq. 14 with
  standardised terms); keywords are the layer's.

A name may carry keyword arguments, parsed by
:func:`parse_representation`: ``"nu:lam=4"`` or ``"fused:lam=2,gamma=2"``.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import inspect
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import torch

from .._checks import checks_disabled
from .._color import to_grey
from ..baselines import ciconv_w, clahe_kornia, clahe_opencv, multiscale_retinex
from ..baselines.maddern import maddern_alpha, maddern_invariant
from ..config import nest_settings
from ..fusion.settings import FusionSettings
from ..layer import IlluminationInvariant
from ..output import DEFAULT_CLIP, DEFAULT_SMOOTH, KEYPOINT_CUTOFF, keypoint_image
from ..output.uint8 import to_uint8 as to_uint8_batch
from ..wiener import WienerSettings, log_image, wiener_decompose
from .checks import check_representation_batch
from .uint8 import to_uint8

__all__ = [
    "MADDERN_ALPHA",
    "Representation",
    "available_representations",
    "describe_representation",
    "get_representation",
    "keys_text",
    "layer_keywords",
    "parse_representation",
    "register_representation",
    "represent",
    "representation_keys",
]

Representation = Callable[[torch.Tensor], torch.Tensor]

_REGISTRY: dict[str, tuple[Callable[..., torch.Tensor], str]] = {}


MADDERN_ALPHA: float = float(maddern_alpha((640.0, 540.0, 470.0)))
"""Maddern's alpha for typical colour-sensor peaks R/G/B = 640/540/470 nm (0.512)."""


def register_representation(
    name: str, description: str
) -> Callable[[Callable[..., torch.Tensor]], Callable[..., torch.Tensor]]:
    """Decorator registering ``fn(batch, **kwargs) -> (B, 1, H, W)`` under ``name``.

    Args:
        name: the registry key (lower case, no ``:``).
        description: one line for reports and ``illuminv --help``.
    """

    def decorate(fn: Callable[..., torch.Tensor]) -> Callable[..., torch.Tensor]:
        if ":" in name or name in _REGISTRY:
            raise ValueError(f"representation name {name!r} is invalid or already registered")
        _REGISTRY[name] = (fn, description)
        return fn

    return decorate


def available_representations() -> list[str]:
    """The registered names, in registration order."""
    return list(_REGISTRY)


def describe_representation(name: str) -> str:
    """The one-line description of a registered representation (without keyword arguments)."""
    return _REGISTRY[parse_representation(name)[0]][1]


def representation_keys(name: str) -> dict[str, float | None]:
    """The keyword arguments a registered representation takes, with their defaults (``None``: no default).

    A representation computed by the layer (``fused``, ``shadow_free``) takes the layer's numeric settings
    (:class:`~illuminv_torch.layer.IlluminationInvariant`: the numbers of its
    :class:`~illuminv_torch.wiener.WienerSettings`, ``lam``, ``cutoff``, ``gamma``, ``eps``, then ``fixed_angle``,
    then those of its :class:`~illuminv_torch.fusion.FusionSettings`, ``mask_sigma``, ``shadow_compensation``).

    Args:
        name: a registered name, without arguments.

    Returns:
        ``{key: default}`` in signature order, e.g. ``{"lam": 0.5, "gamma": 2.0, "eps": 0.0039...}`` for ``nu``.
    """
    params = list(inspect.signature(_REGISTRY[name][0]).parameters.values())[1:]
    if any(p.kind is p.VAR_KEYWORD for p in params):
        numeric = ("float", "float | None")
        settings = {"wiener": WienerSettings, "fusion": FusionSettings}  # their numeric fields, given flat (lam=0.5)
        layer: dict[str, float | None] = {}
        for p in inspect.signature(IlluminationInvariant).parameters.values():
            if p.name in settings:
                layer |= {f.name: f.default for f in dataclasses.fields(settings[p.name]) if str(f.type) in numeric}
            elif str(p.annotation) in numeric:
                layer[p.name] = None if p.default is p.empty else p.default
        keys = {p.name: (None if p.default is p.empty else p.default) for p in params if p.kind is not p.VAR_KEYWORD}
        # fusion_weight=w: w_I' of the layer's fusion_weights (1, w), one number on the command line (see _layer)
        return {**keys, **layer, "fusion_weight": None}
    return {p.name: (None if p.default is p.empty else p.default) for p in params}


def keys_text(name: str) -> str:
    """``"lam (default 0.5), gamma (default 2), ..."`` for a registered name, or ``"no arguments"``."""
    keys = representation_keys(name)
    return ", ".join(k if v is None else f"{k} (default {v:g})" for k, v in keys.items()) or "no arguments"


def parse_representation(spec: str) -> tuple[str, dict[str, float]]:
    """Split ``"name:key=value,key=value"`` into the name and float keyword arguments.

    Raises:
        ValueError: unknown name, a malformed keyword argument, or a key the representation does not take (the
            message lists the keys it takes, see :func:`representation_keys`).
    """
    name, _, args = spec.strip().partition(":")
    if name not in _REGISTRY:
        raise ValueError(f"unknown representation {name!r}; choose from {', '.join(_REGISTRY)}")
    kwargs: dict[str, float] = {}
    for item in filter(None, (a.strip() for a in args.split(","))):
        key, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            kwargs[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"bad argument {item!r} in representation {spec!r}; write key=number") from None
    keys = representation_keys(name)
    for key in kwargs:
        if key not in keys:
            close = difflib.get_close_matches(key, list(keys), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ValueError(f"representation {name!r} has no argument {key!r}; {hint}it takes {keys_text(name)}")
    return name, kwargs


def get_representation(spec: str) -> Representation:
    """The callable for ``spec`` (a registered name, optionally with ``:key=value`` arguments).

    Args:
        spec: e.g. ``"clahe"``, ``"nu:lam=4"``.

    Returns:
        ``batch (B, 3, H, W) -> (B, 1, H, W)``, computed without gradient tracking requirements (gradients
        flow where the underlying operation is differentiable).
    """
    name, kwargs = parse_representation(spec)
    return functools.partial(_REGISTRY[name][0], **kwargs)


def _luma(batch: torch.Tensor) -> torch.Tensor:
    return to_grey(check_representation_batch(batch))


def _as_rgb(batch: torch.Tensor) -> torch.Tensor:
    batch = check_representation_batch(batch)
    return batch.expand(-1, 3, -1, -1) if batch.shape[1] == 1 else batch


@register_representation("raw", "grey luma 0.299R+0.587G+0.114B")
def _raw(batch: torch.Tensor) -> torch.Tensor:
    return _luma(batch)


@register_representation("stretch", "luma, per-image percentile stretch (1st..99th -> 0..1)")
def _stretch(batch: torch.Tensor, low: float = 1.0, high: float = 99.0) -> torch.Tensor:
    grey = _luma(batch)
    flat = grey.flatten(1)
    lo = torch.quantile(flat, low / 100.0, dim=1).view(-1, 1, 1, 1)
    hi = torch.quantile(flat, high / 100.0, dim=1).view(-1, 1, 1, 1)
    return ((grey - lo) / (hi - lo).clamp_min(1e-6)).clamp(0.0, 1.0)


@register_representation("clahe", "OpenCV CLAHE on 8-bit luma (clip 2, 8x8 tiles)")
def _clahe(batch: torch.Tensor, clip: float = 2.0, tiles: float = 8) -> torch.Tensor:
    return clahe_opencv(check_representation_batch(batch), clip, int(tiles))


register_representation("clahe_kornia", "kornia's differentiable CLAHE on luma (clip 2, 8x8 tiles)")(clahe_kornia)


@register_representation("msr", "multi-scale retinex, Jobson et al. 1997 (sigma 15, 80, 250 px)")
def _msr(batch: torch.Tensor) -> torch.Tensor:
    return multiscale_retinex(check_representation_batch(batch))


register_representation("ciconv_w", "CIConv W invariant, Lengyel et al. 2021 (scale = log2 sigma, default 0)")(
    ciconv_w
)


@register_representation("log", "log(luma + 1/255)")
def _log(batch: torch.Tensor) -> torch.Tensor:
    return log_image(check_representation_batch(batch))


@register_representation("maddern", "Maddern et al. 2014 log-chromaticity invariant, alpha from 470/540/640 nm")
def _maddern(batch: torch.Tensor, alpha: float = MADDERN_ALPHA) -> torch.Tensor:
    return maddern_invariant(_as_rgb(batch), alpha)


def _wiener(batch: torch.Tensor, lam: float, gamma: float, eps: float):
    return wiener_decompose(_as_rgb(batch), lam=lam, gamma=gamma, eps=eps)


def _layer_output(output: str) -> Callable[..., torch.Tensor]:
    """The representation ``batch, **layer keywords -> the layer's output`` (``"nu"``, ``"shadow_free"``, ...)."""

    def represent_layer(batch: torch.Tensor, **kwargs: float) -> torch.Tensor:
        return _layer(batch, output, **kwargs)

    return represent_layer


register_representation("nu", "the layer's Wiener log reflectance nu (its defaults; lam, cutoff, gamma, eps)")(
    _layer_output("nu")
)


@register_representation("mu", "Wiener illumination estimate (mu_x + mu_y) / 2 (lam, gamma, eps)")
def _mu(batch: torch.Tensor, lam: float = 0.5, gamma: float = 2.0, eps: float = 1.0 / 255.0) -> torch.Tensor:
    result = _wiener(batch, lam, gamma, eps)
    return 0.5 * (result.mu_x + result.mu_y)


@register_representation("nu_clahe", "CLAHE (clip, 8x8 tiles) on the 8-bit nu (lam, gamma, eps, clip)")
def _nu_clahe(
    batch: torch.Tensor, lam: float = 0.05, gamma: float = 2.0, eps: float = 1.0 / 255.0, clip: float = 3.0
) -> torch.Tensor:
    nu = _wiener(batch, lam, gamma, eps).nu
    clahe = cv2.createCLAHE(clipLimit=clip, tileGridSize=(8, 8))
    out = np.stack([clahe.apply(to_uint8(x))[None] for x in nu]).astype(np.float32) / 255.0
    return torch.from_numpy(out).to(nu.device)


def layer_keywords(spec_keywords: dict[str, float]) -> dict[str, Any]:
    """The layer's keyword arguments from the numbers of a layer representation spec (``fused:lam=0.5,...``).

    ``normalize`` is 0 or 1 (eq. 14 without / with standardisation), ``fusion_weight`` the one number
    :math:`w_{I'}` of the fusion weights :math:`(1, w_{I'})`; the flat keys go into the layer's settings objects
    (:func:`~illuminv_torch.config.nest_settings`).

    Args:
        spec_keywords: the keywords of :func:`parse_representation`.

    Returns:
        Keyword arguments of :class:`~illuminv_torch.layer.IlluminationInvariant`.
    """
    kwargs: dict[str, Any] = dict(spec_keywords)
    if "normalize" in kwargs:
        kwargs["normalize"] = bool(kwargs["normalize"])
    if "fusion_weight" in kwargs:
        kwargs["fusion_weights"] = (1.0, kwargs.pop("fusion_weight"))
    return nest_settings(kwargs)


def _layer(batch: torch.Tensor, output: str, **kwargs: float) -> torch.Tensor:
    return IlluminationInvariant(output=output, **layer_keywords(kwargs))(_as_rgb(batch))


register_representation("shadow_free", "I', entropy-minimising shadow-free invariant (paper eq. 13)")(
    _layer_output("shadow_free")
)
register_representation("fused", "I'' of the default layer (scale-free cut-off, trust fusion); the layer's keywords")(
    _layer_output("fused")
)


@register_representation(
    "fused_u8", "illuminv_torch.to_uint8 of the default I'' (equalize, highpass; the layer's keywords)"
)
def _fused_u8(
    batch: torch.Tensor, equalize: float | None = None, highpass: float | None = None, **kwargs: float
) -> torch.Tensor:
    fused = _layer(batch, "fused", **kwargs)
    options: dict[str, Any] = {} if equalize is None else {"equalize": equalize > 0}
    if highpass is not None:  # 0 on the command line: no high-pass
        options["highpass"] = highpass if highpass > 0 else None
    return to_uint8_batch(fused, **options).float() / 255.0


@register_representation("keypoint", "illuminv_torch.keypoint_image: nu at 8 cycles per width, equalised, smoothed")
def _keypoint(
    batch: torch.Tensor, cutoff: float = KEYPOINT_CUTOFF, clip: float = DEFAULT_CLIP, smooth: float = DEFAULT_SMOOTH
) -> torch.Tensor:
    size = int(smooth) if smooth else None  # 0 on the command line: no smoothing
    return keypoint_image(_as_rgb(batch), cutoff=cutoff, clip=clip, smooth=size).float() / 255.0


@register_representation("paper", "the paper's literal layer (configs/paper.yaml: lam = 0.5 px, eq. 14)")
def _paper(batch: torch.Tensor, **kwargs: float) -> torch.Tensor:
    return _layer(batch, "fused", **{"lam": 0.5, "normalize": True, **kwargs})


def represent(spec: str, images: torch.Tensor, batch_size: int = 32) -> torch.Tensor:
    """Apply the representation ``spec`` to a stack of images in batches, without autograd.

    Args:
        spec: a representation name, optionally with arguments (``"nu:lam=4"``).
        images: RGB images in ``[0, 1]``.
        batch_size: images per call.

    Returns:
        The representation, ``float32``.

    The core layer's value checks (range, finiteness) are switched off inside: the dataset readers already
    guarantee finite values in ``[0, 1]``, and the checks would read every batch once more.

    Shape:
        - images: :math:`(N, 3, H, W)`
        - Output: :math:`(N, 1, H, W)`.
    """
    fn = get_representation(spec)
    with torch.no_grad(), checks_disabled():
        parts = [fn(images[i : i + batch_size]).float() for i in range(0, images.shape[0], batch_size)]
    return torch.cat(parts)
