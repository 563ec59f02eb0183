"""The stages the benchmark times.

Each stage is a function ``make(x) -> callable`` that builds (outside the timed region) whatever the stage needs
from the input batch ``x`` (``(B, 3, H, W)`` in ``[0, 1]``) and returns the timed callable; the callable
returns the stage's main output tensor (what the fwd+bwd timing back-propagates a fixed cotangent through).

* angle: ``invariant_angle(x)`` (its default full sweep) *and* the projection ``shadow_free(x, angle)``, so that
  fwd+bwd has an image-sized output;
* tracking: ``AngleTracker()`` timed after a first call that initialises the track (the timed call is the
  windowed search; every batch element is a stream); its output, the angle, is not differentiable;
* angle_search: ``invariant_angle(x).angle`` alone (the full sweep the tracker is compared with);
* layer: ``IlluminationInvariant()`` with its defaults (full angle sweep); layer_tracking: the same with
  ``tracking="streams"``, timed after a first call (each batch element a stream, every timed call tracked);
  layer_learnable: ``IlluminationInvariant(learnable=True)`` (every parameter an ``nn.Parameter``; its fwd+bwd
  also differentiates them; a learnable gamma takes the spectral Wiener path); layer_learnable_cutoff: the
  learnable cut-off alone (gamma = 2: the blocked exact solve with a tensor lambda); layer_compiled: ``torch.compile(IlluminationInvariant())`` with default settings,
  compiled once per input shape and dtype (the compilation is not in the timed calls; its wall time, the first
  call, is kept in :data:`COMPILE_SECONDS`; forward only, see :data:`FORWARD_ONLY`);
* to_uint8: ``to_uint8(I'')``, the 8-bit keypoint output, on the layer's output computed outside the timing;
* clahe: what users run instead, OpenCV CLAHE (``cv2.createCLAHE(2.0, (8, 8)).apply``) on the 8-bit grey of
  each image in turn (the grey made outside the timing, ``cv2.cvtColor(round(255 x), COLOR_RGB2GRAY)``); the
  speed table's goals are ratios to it.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
import torch

Maker = Callable[[torch.Tensor], Callable[[], torch.Tensor]]


def _wiener(x: torch.Tensor):
    import illuminv_torch as il

    module = il.WienerReflectance()

    return lambda: module(x)


def _wiener_all(x: torch.Tensor):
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
    from illuminv_torch import invariant_angle, shadow_free

    return lambda: shadow_free(x, invariant_angle(x).angle)


def _angle_search(x: torch.Tensor):
    from illuminv_torch import invariant_angle

    return lambda: invariant_angle(x).angle


def _tracking(x: torch.Tensor):
    from illuminv_torch import AngleTracker

    tracker = AngleTracker()
    tracker(x)  # first frame: full sweep, initialises the track; timed calls are the windowed search
    return lambda: tracker(x).angle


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
    from illuminv_torch import IlluminationInvariant

    module = IlluminationInvariant().to(device=x.device, dtype=x.dtype)
    return lambda: module(x)


def _layer_tracking(x: torch.Tensor):
    from illuminv_torch import IlluminationInvariant

    module = IlluminationInvariant(tracking="streams").to(device=x.device, dtype=x.dtype)
    module(x)  # first frame: full sweeps; the timed calls track (+-3 deg windows)
    return lambda: module(x)


def _learnable_layer(x: torch.Tensor, learnable):
    from illuminv_torch import IlluminationInvariant

    module = IlluminationInvariant(learnable=learnable).to(device=x.device, dtype=x.dtype)

    def run():
        return module(x)

    run.leaves = list(module.parameters())  # fwd+bwd: the gradient of every learnable parameter too
    return run


def _layer_learnable(x: torch.Tensor):
    return _learnable_layer(x, True)


def _layer_learnable_cutoff(x: torch.Tensor):
    return _learnable_layer(x, ["cutoff"])


_COMPILED: dict = {}
#: (shape, dtype, device) -> seconds of the first compiled call (the compilation), for the report
COMPILE_SECONDS: dict = {}


def _layer_compiled(x: torch.Tensor):
    import time

    from illuminv_torch import IlluminationInvariant

    key = (x.dtype, x.device)
    if key not in _COMPILED:  # one compiled module per dtype/device: later rounds reuse its compiled graphs
        _COMPILED[key] = torch.compile(IlluminationInvariant().to(device=x.device, dtype=x.dtype))
    module = _COMPILED[key]
    shape_key = (tuple(x.shape), x.dtype, x.device)
    start = time.perf_counter()
    with torch.no_grad():
        module(x)  # compile for this shape outside the timed calls
    COMPILE_SECONDS.setdefault(shape_key, time.perf_counter() - start)  # later rounds: already compiled
    return lambda: module(x)


def _to_uint8(x: torch.Tensor):
    import illuminv_torch as il

    with torch.no_grad():
        fused = il.IlluminationInvariant().to(device=x.device, dtype=x.dtype)(x)
    return lambda: il.to_uint8(fused)


def _grey_uint8(x: torch.Tensor) -> list[np.ndarray]:
    """The 8-bit grey (``cv2.COLOR_RGB2GRAY`` of ``round(255 x)``) of each image of a ``(B, 3, H, W)`` batch."""
    rgb = (x.detach().cpu().double().permute(0, 2, 3, 1).numpy() * 255 + 0.5).astype(np.uint8)
    return [cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY) for image in rgb]


def _clahe(x: torch.Tensor):
    clahe = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8))
    greys = _grey_uint8(x)
    return lambda: [clahe.apply(grey) for grey in greys]


def _floor(x: torch.Tensor):
    return lambda: x * 1.0001


#: name -> (maker, has a numpy baseline stage of that name, description)
STAGES: dict[str, tuple[Maker, str | None, str]] = {
    "floor": (_floor, None, "x * 1.0001 on the (B,3,H,W) input: the elementwise bandwidth floor"),
    "wiener": (
        _wiener,
        "wiener",
        "WienerReflectance()(x): grey, log, eq. 7 along rows and columns, nu",
    ),
    "wiener_all": (_wiener_all, "wiener", "wiener_decompose(x): the same with f, mu_x, mu_y and nu all returned"),
    "chromaticity": (_chromaticity, "chromaticity", "log_chromaticity(x) * chromaticity_mask(x)"),
    "angle": (_angle, "angle", "invariant_angle(x) (default full 180 deg sweep) + shadow_free(x, angle)"),
    "angle_search": (_angle_search, None, "invariant_angle(x).angle alone: the full sweep, no projection"),
    "tracking": (_tracking, None, "AngleTracker: one tracked (windowed) frame update on the batch"),
    "fusion": (_fusion, "fusion", "brightness_mask(x) + fuse(nu, I', M)"),
    "layer": (_layer, "layer", "IlluminationInvariant()(x), the whole layer"),
    "layer_tracking": (_layer_tracking, None, "IlluminationInvariant(tracking='streams'), a tracked frame"),
    "layer_learnable": (_layer_learnable, None, "IlluminationInvariant(learnable=True)(x)"),
    "layer_learnable_cutoff": (
        _layer_learnable_cutoff,
        None,
        "IlluminationInvariant(learnable=['cutoff'])(x): a learnable Wiener cut-off alone (gamma stays 2)",
    ),
    "layer_compiled": (_layer_compiled, None, "torch.compile(IlluminationInvariant())(x), default settings"),
    "to_uint8": (_to_uint8, None, "to_uint8(I''): the 8-bit keypoint output of the layer's output"),
    "clahe": (_clahe, None, "cv2.createCLAHE(2.0, (8, 8)).apply on each image's 8-bit grey: what users run instead"),
}

#: stages timed forward only: the compiled layer (compiling the backward of the whole layer is not what this
#: benchmark measures) and the 8-bit outputs (not differentiable); no peak memory is measured for them either
FORWARD_ONLY = frozenset({"layer_compiled", "to_uint8", "clahe"})
