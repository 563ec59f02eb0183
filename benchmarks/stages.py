"""The stages the benchmark times, discovered by name so that stages written later are picked up when they exist.

Each stage is a function ``make(x) -> callable`` that builds (outside the timed region) whatever the stage needs
from the input batch ``x`` (``(B, 3, H, W)`` in ``[0, 1]``) and returns the timed callable; the callable
returns the stage's main output tensor (what the fwd+bwd timing back-propagates a fixed cotangent through).

Assumptions about stages that did not exist when this was written (reported in the output as ``assumed``):

* ``illuminv_torch.IlluminationInvariant``: an ``nn.Module`` constructible with no arguments whose forward
  takes ``(B, 3, H, W)`` and returns a tensor (or a tuple / NamedTuple / dict whose first tensor is the
  fused image). Its default configuration is timed, i.e. including its full angle sweep.
* ``illuminv_torch.angle.search.invariant_angle(image)``: returns an object with ``.angle`` (``(B,)`` degrees)
  or a tensor of angles; the stage times the search *and* the projection ``shadow_free(image, angle)``, so that
  fwd+bwd has an image-sized output.
* ``illuminv_torch.angle.tracking.AngleTracker``: constructible with no arguments; an ``nn.Module`` is called
  (otherwise ``update``, ``step``, ``forward`` or ``__call__``, in that order of preference) with the image
  batch, timed after a first call that initialises the track (so the timed call is the windowed search; every
  batch element is a stream). Its output (the angle) is not differentiable, so it has no fwd+bwd time.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import torch

Maker = Callable[[torch.Tensor], Callable[[], torch.Tensor]]


def _optional(module: str, name: str):
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return None


def first_tensor(out) -> torch.Tensor:
    """The main tensor of a stage output (tensor, tuple/NamedTuple, dict, or an object with tensor fields)."""
    if isinstance(out, torch.Tensor):
        return out
    if isinstance(out, dict):
        out = list(out.values())
    if isinstance(out, (tuple, list)):
        for item in out:
            if isinstance(item, torch.Tensor):
                return item
    for name in ("fused", "output", "image", "nu", "angle"):
        value = getattr(out, name, None)
        if isinstance(value, torch.Tensor):
            return value
    raise TypeError(f"cannot find a tensor in a stage output of type {type(out).__name__}")


def _wiener(x: torch.Tensor):
    import illuminv_torch as il

    return lambda: il.wiener_decompose(x).nu


def _chromaticity(x: torch.Tensor):
    from illuminv_torch.chromaticity import chromaticity_mask, log_chromaticity

    def run():
        chi = log_chromaticity(x)
        mask = chromaticity_mask(x)
        return chi * mask  # the masked chromaticity the angle search consumes

    return run


def _angle(x: torch.Tensor):
    from illuminv_torch.chromaticity import shadow_free

    invariant_angle = _optional("illuminv_torch.angle.search", "invariant_angle")
    if invariant_angle is None:
        raise NotImplementedError("illuminv_torch.angle.search.invariant_angle does not exist yet")

    def run():
        est = invariant_angle(x)
        angle = est if isinstance(est, torch.Tensor) else est.angle
        return shadow_free(x, angle)

    return run


def _tracking(x: torch.Tensor):
    tracker_cls = _optional("illuminv_torch.angle.tracking", "AngleTracker")
    if tracker_cls is None:
        raise NotImplementedError("illuminv_torch.angle.tracking.AngleTracker does not exist yet")
    tracker = tracker_cls()
    if isinstance(tracker, torch.nn.Module):
        call = tracker  # nn.Module: forward through __call__ (hooks)
    else:
        call = next(getattr(tracker, m) for m in ("update", "step", "forward", "__call__") if hasattr(tracker, m))
    call(x)  # first frame: full sweep, initialises the track; timed calls are the windowed search

    def run():
        return first_tensor(call(x))

    return run


def _fusion(x: torch.Tensor):
    from illuminv_torch.fusion import brightness_mask, fuse

    g = torch.Generator().manual_seed(1)
    shape = (x.shape[0], 1, x.shape[2], x.shape[3])
    nu = torch.randn(shape, generator=g, dtype=x.dtype).to(x.device)
    sf = torch.randn(shape, generator=g, dtype=x.dtype).to(x.device)
    if x.requires_grad:
        nu.requires_grad_(True)
        sf.requires_grad_(True)

    def run():
        return fuse(nu, sf, brightness_mask(x))

    return run


def _layer(x: torch.Tensor):
    layer_cls = _optional("illuminv_torch", "IlluminationInvariant")
    if layer_cls is None:
        layer_cls = _optional("illuminv_torch.layer", "IlluminationInvariant")
    if layer_cls is None:
        raise NotImplementedError("illuminv_torch.IlluminationInvariant does not exist yet")
    module = layer_cls().to(device=x.device, dtype=x.dtype)

    def run():
        return first_tensor(module(x))

    return run


def _floor(x: torch.Tensor):
    return lambda: x * 1.0001


#: name -> (maker, has a numpy baseline stage of that name, description)
STAGES: dict[str, tuple[Maker, str | None, str]] = {
    "floor": (_floor, None, "x * 1.0001 on the (B,3,H,W) input: the elementwise bandwidth floor"),
    "wiener": (_wiener, "wiener", "wiener_decompose(x).nu: grey, log, row + column solves of eq. 7, nu"),
    "chromaticity": (_chromaticity, "chromaticity", "log_chromaticity(x) * chromaticity_mask(x)"),
    "angle": (_angle, "angle", "invariant_angle(x) (default full 180 deg sweep) + shadow_free(x, angle)"),
    "tracking": (_tracking, None, "AngleTracker: one tracked (windowed) frame update on the batch"),
    "fusion": (_fusion, "fusion", "brightness_mask(x) + fuse(nu, I', M)"),
    "layer": (_layer, "layer", "IlluminationInvariant()(x), the whole layer"),
}

ASSUMED = {
    "angle": "illuminv_torch.angle.search.invariant_angle(image) -> .angle (B,) degrees",
    "tracking": "illuminv_torch.angle.tracking.AngleTracker()(images) after an initial call (tracked frames)",
    "layer": "illuminv_torch.IlluminationInvariant() (no-arg nn.Module), forward(x) -> tensor or tuple",
}
