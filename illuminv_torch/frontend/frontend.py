r"""Front ends: what a place-recognition backbone sees, one interface for every image representation.

A front end maps RGB :math:`(B, 3, H, W)` in :math:`[0, 1]` to the input of a pretrained ImageNet backbone:
three channels on the scale the backbone was trained on.

* ``rgb`` is normalised with the ImageNet mean and standard deviation, the statistics the backbone's weights
  were fitted to (so the pretrained first layer sees the inputs it knows).
* Every other front end gives one channel whose units differ from front end to front end (log reflectance
  for the layer, :math:`[0, 1]` for CLAHE, an instance-normalised log for CIConv-W). ImageNet's per-colour
  statistics mean nothing for such a channel, so it is standardised per image (zero mean, unit variance,
  which is the range of an ImageNet-normalised image) and repeated to three channels. Per-image
  standardisation also removes the global gain and offset that an illumination change leaves, as CIConv's
  instance normalisation does.

Registered names (:data:`FRONTENDS`), besides which every evaluation representation spec
(:mod:`illuminv_torch.evaluation.representations`, e.g. ``"msr"``, ``"fused_u8"``, ``"nu:lam=4"``) is a fixed
front end, so the evaluation and the networks share one list of names.

The non-RGB front ends compute in float32 with autocast switched off (the layer's angle search uses a sparse
product that has no bfloat16 kernel, and log-image differences of one 8-bit code are below bfloat16's
resolution); the backbone after them runs in the autocast dtype.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from .._color import to_grey
from ..layer import IlluminationInvariant

# The baselines (OpenCV's CLAHE) and the evaluation representations (OpenCV, NumPy) are imported by the front
# ends that use them, so that ``Frontend("default")`` and ``import illuminv_torch`` need neither.

__all__ = [
    "FRONTENDS",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "LUMA",
    "ROBUST_LIMIT",
    "SCALINGS",
    "CameraLayer",
    "Frontend",
    "available_frontends",
    "robust_standardize_images",
    "standardize_images",
]

#: ITU-R BT.601 luma weights (R, G, B), as in the evaluation code's ``raw`` representation.
LUMA: tuple[float, float, float] = (0.299, 0.587, 0.114)
#: ImageNet per-channel mean and standard deviation (R, G, B) of the pretrained backbones.
IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)

#: The named front ends and what each computes.
FRONTENDS: dict[str, str] = {
    "rgb": "RGB with ImageNet mean/std (the pretrained backbone's own input)",
    "grey": "BT.601 luma",
    "clahe": "OpenCV CLAHE of the 8-bit luma, clip 2, 8x8 tiles (no gradient)",
    "clahe_kornia": "kornia's differentiable CLAHE of the luma, clip 2, 8x8 tiles",
    "ciconv_w": "CIConv's W invariant with its learnable log2 scale (CIConvW, initial sigma 1 px)",
    "paper": "the paper's literal layer, IlluminationInvariant.from_config('paper'), fixed",
    "default": "the default layer IlluminationInvariant() (scale-free cut-off, trust fusion), fixed",
    "learnable": "the default layer with every value it uses learnable, IlluminationInvariant(learnable=True)",
    "layer": "IlluminationInvariant(**layer_kwargs), optionally one fixed angle per camera",
}


def available_frontends() -> list[str]:
    """The named front ends (:data:`FRONTENDS`) followed by the evaluation representations not among them."""
    from ..evaluation.representations import available_representations

    return list(FRONTENDS) + [r for r in available_representations() if r not in FRONTENDS]


def standardize_images(x: torch.Tensor) -> torch.Tensor:
    """Per-image, per-channel zero mean and unit variance, :math:`(B, C, H, W)`."""
    mean = x.mean(dim=(2, 3), keepdim=True)
    std = x.std(dim=(2, 3), keepdim=True).clamp_min(1e-6)
    return (x - mean) / std


#: Robust scaling's soft limit: ``c * tanh(z / c)``, the largest magnitude of an ImageNet-normalised pixel
#: (``(1 - 0.406) / 0.225 = 2.64``, rounded).
ROBUST_LIMIT = 2.5


def robust_standardize_images(x: torch.Tensor) -> torch.Tensor:
    r"""Per-image, per-channel robust standardisation with a soft limit, :math:`(B, C, H, W)`.

    :math:`z = (x - \mathrm{median}) / (\mathrm{IQR} / 1.349)` (the interquartile range of a unit normal is
    1.349, so a normal channel gets unit variance as with :func:`standardize_images`), then
    :math:`c \tanh(z / c)` with :math:`c =` :data:`ROBUST_LIMIT`, the range of an ImageNet-normalised image.
    Unlike the mean and standard deviation, the median and IQR are not pulled by the heavy tails of a
    log-reflectance image (very dark pixels, specular highlights), and the tails are squashed into the range
    the backbone's first layer was trained on instead of dominating it.
    """
    flat = x.flatten(2)
    q = torch.quantile(flat, torch.tensor([0.25, 0.5, 0.75], dtype=x.dtype, device=x.device), dim=2)
    scale = ((q[2] - q[0]) / 1.349).clamp_min(1e-6)
    z = (x - q[1][..., None, None]) / scale[..., None, None]
    return ROBUST_LIMIT * torch.tanh(z / ROBUST_LIMIT)


#: How a single-channel front end's output is brought to the backbone's input scale.
SCALINGS: dict[str, Any] = {"standard": standardize_images, "robust": robust_standardize_images}


class CameraLayer(nn.Module):
    """The layer with one fixed angle per camera and shared learnable parameters.

    Args:
        layer_kwargs: keyword arguments of :class:`~illuminv_torch.layer.IlluminationInvariant`
            (any ``fixed_angle`` in them is replaced).
        angles: the fixed angle of each camera, in degrees.

    Shape:
        - images: :math:`(B, 3, H, W)`; camera: :math:`(B,)` indices into ``angles``.
        - Output: :math:`(B, 1, H, W)`.
    """

    def __init__(self, layer_kwargs: dict[str, Any], angles: Sequence[float]) -> None:
        super().__init__()
        self.layers = nn.ModuleList(IlluminationInvariant(**{**layer_kwargs, "fixed_angle": a}) for a in angles)
        first = self.layers[0]
        for layer in self.layers[1:]:  # one Wiener and one fusion stage: the learnable values are shared
            layer.reflectance, layer.fusion = first.reflectance, first.fusion

    @property
    def layer(self) -> IlluminationInvariant:
        """The first camera's layer (every camera's learnable values are the same parameters)."""
        return self.layers[0]

    def forward(self, images: torch.Tensor, camera: torch.Tensor) -> torch.Tensor:
        out = images.new_empty(images.shape[0], 1, *images.shape[2:])
        for c in torch.unique(camera).tolist():
            sel = (camera == c).nonzero().flatten()
            out = out.index_copy(0, sel, self.layers[c](images[sel]))
        return out


def _module(kind: str, layer_kwargs: dict[str, Any], angles: Sequence[float] | None) -> nn.Module | None:
    """The ``nn.Module`` computing a named single-channel front end (``None`` for ``grey``)."""
    if kind == "ciconv_w":
        from ..baselines import CIConvW

        return CIConvW()
    if kind == "clahe_kornia":
        from ..baselines import CLAHE

        return CLAHE()
    if kind == "paper":
        return IlluminationInvariant.from_config("paper")
    if kind == "default":
        return IlluminationInvariant()
    if kind == "learnable":
        return IlluminationInvariant(learnable=True)
    if kind == "layer":
        return CameraLayer(layer_kwargs, angles) if angles is not None else IlluminationInvariant(**layer_kwargs)
    return None


class Frontend(nn.Module):
    """A front end by name: RGB, grey, CLAHE, CIConv-W, the paper's, the default or a learnable layer.

    Args:
        kind: a name of :data:`FRONTENDS`, or any evaluation representation spec (``"msr"``, ``"nu:lam=4"``;
            computed by :func:`~illuminv_torch.evaluation.get_representation`, fixed).
        layer_kwargs: the layer's keyword arguments (``kind="layer"``).
        angles: per-camera fixed angles (``kind="layer"``); ``None`` uses the layer as configured (its own
            fixed, searched, tracked or soft angle).
        channels: output channels, 3 (default: what a pretrained ImageNet backbone takes; single-channel
            front ends are repeated) or 1 (for a backbone trained from scratch; not for ``rgb``).
        scaling: how a single-channel output is scaled (:data:`SCALINGS`): ``"standard"`` (per-image mean and
            standard deviation, :func:`standardize_images`) or ``"robust"`` (median and IQR with a soft limit,
            :func:`robust_standardize_images`); ``rgb`` always uses the ImageNet mean and std.

    Raises:
        ValueError: an unknown ``kind`` or ``scaling``, ``channels`` other than 1 or 3, or ``kind="rgb"`` with
            1 channel.

    Shape:
        - images: :math:`(B, 3, H, W)` RGB in :math:`[0, 1]`; camera (per-camera layer only): :math:`(B,)`.
        - Output: :math:`(B, \\mathrm{channels}, H, W)` float32: ImageNet-normalised RGB for ``rgb``, else
          the front end's channel standardised per image (zero mean, unit variance), repeated.

    Example:
        >>> Frontend("default")(torch.rand(2, 3, 32, 48)).shape
        torch.Size([2, 3, 32, 48])
    """

    def __init__(
        self,
        kind: str,
        layer_kwargs: dict[str, Any] | None = None,
        angles: Sequence[float] | None = None,
        channels: int = 3,
        scaling: str = "standard",
    ) -> None:
        super().__init__()
        if scaling not in SCALINGS:
            raise ValueError(f"scaling must be one of {', '.join(map(repr, SCALINGS))}, got {scaling!r}")
        if channels not in (1, 3):
            raise ValueError(f"a frontend gives 1 or 3 channels, got channels={channels}")
        if kind == "rgb" and channels != 3:
            raise ValueError(
                f"the rgb frontend gives 3 channels, got channels={channels}; pass channels=3 (or leave it out)"
            )
        self.kind, self.channels, self.scaling = kind, channels, scaling
        self.invariant = _module(kind, dict(layer_kwargs or {}), angles)
        self.representation = None
        if kind not in FRONTENDS or kind == "clahe":  # "clahe" is OpenCV's, the evaluation representation
            from ..evaluation.representations import get_representation

            try:
                self.representation = get_representation(kind)
            except ValueError as error:
                raise ValueError(
                    f"unknown frontend {kind!r}: not one of {', '.join(FRONTENDS)} and not a representation "
                    f"({error})"
                ) from None
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    @property
    def layer(self) -> IlluminationInvariant | None:
        """The illumination-invariant layer (``None`` for the front ends without one)."""
        if isinstance(self.invariant, CameraLayer):
            return self.invariant.layer
        return self.invariant if isinstance(self.invariant, IlluminationInvariant) else None

    @property
    def trainable(self) -> bool:
        """Whether the frontend has learnable parameters (else its output can be cached)."""
        return any(p.requires_grad for p in self.parameters())

    def channel(self, images: torch.Tensor, camera: torch.Tensor | None = None) -> torch.Tensor:
        """The single-channel front end's output before its scaling, :math:`(B, 1, H, W)` float32, in its own
        units (not for ``rgb``); :meth:`forward` scales and repeats it."""
        if self.kind == "rgb":
            raise ValueError("the rgb frontend has no single channel; call the frontend itself")
        with torch.autocast(images.device.type, enabled=False):
            x = images.float()
            if self.representation is not None:
                out = self.representation(x)
            elif self.invariant is None:
                out = to_grey(x)
            elif isinstance(self.invariant, CameraLayer):
                if camera is None:
                    raise ValueError("a per-camera layer needs the camera index of every image")
                out = self.invariant(x, camera)
            else:
                out = self.invariant(x)
            return out.float()

    def forward(self, images: torch.Tensor, camera: torch.Tensor | None = None) -> torch.Tensor:
        if self.kind == "rgb":
            return (images.float() - self.mean) / self.std
        with torch.autocast(images.device.type, enabled=False):
            out = SCALINGS[self.scaling](self.channel(images, camera))
        return out.expand(-1, self.channels, -1, -1) if self.channels > 1 else out
