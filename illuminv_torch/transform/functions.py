"""The batch function of a ``transform`` job: a representation spec or a layer preset, per image or per sequence.

Independent images are transformed one batch at a time with the angle searched per image (``tracking="off"``,
whatever a preset says: tracking across unrelated images would make an output depend on its neighbours).
Sequences (videos, folders of frames) use the layer's ``tracking="sequence"`` semantics: frame ``t`` is
searched in a window around frame ``t - 1``'s angle, and the first frame of a batch around the last frame of the
previous batch, so splitting a sequence into batches does not change its angles
(:class:`~illuminv_torch.angle.AngleTracker`). A fixed ``angle`` is kept as it is. Representations without an
angle (``raw``, ``nu``, ...) are the same function for both.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from .._checks import checks_disabled
from ..config import ConfigError, layer_kwargs, load_config
from ..data.errors import DatasetError
from ..evaluation.representations import get_representation, layer_keywords, parse_representation
from ..layer import IlluminationInvariant

__all__ = ["BatchFunction", "TransformFunction"]

_LAYER_REPRESENTATIONS = ("fused", "shadow_free")



def _plain(value: object) -> object:
    """JSON form of a preset value that is not a JSON type (an :class:`~illuminv_torch.angle.AnglePrior`)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")

class TransformFunction:
    """``(B, 3, H, W)`` RGB in ``[0, 1]`` -> ``(B, 1, H, W)``, from ``--representation`` or ``--config``.

    Args:
        representation: a representation spec (``"fused"``, ``"nu:lam=0.005"``), used when ``config`` is None.
        config: a layer preset (YAML path), whose ``layer`` section builds an
            :class:`~illuminv_torch.layer.IlluminationInvariant`.

    Raises:
        DatasetError: the preset is unusable (message prefixed ``config``).
        ValueError: the spec is unknown or malformed (a spec whose arguments the function rejects is checked by
            the caller on a probe image).
    """

    def __init__(self, representation: str = "fused", config: str | Path | None = None) -> None:
        self.label = representation if config is None else f"config {Path(config).name}"
        if config is not None:
            try:
                kwargs = layer_kwargs(load_config(config).get("layer"))
                IlluminationInvariant(**kwargs)
            except (ConfigError, OSError, ValueError) as exc:
                raise DatasetError(f"config {config}: {exc}") from exc
            if kwargs.get("output", "fused") == "all":
                raise DatasetError(
                    f"config {config}: layer.output must be an image ('fused', 'nu' or 'shadow_free'), not 'all'"
                )
            self._layer_kwargs: dict[str, Any] | None = kwargs
            self.settings: dict[str, Any] = {"representation": None, "config": json.loads(json.dumps(kwargs, default=_plain))}
        else:
            name, kwargs = parse_representation(representation)
            self._layer_kwargs = {"output": name, **layer_keywords(kwargs)} if name in _LAYER_REPRESENTATIONS else None
            self._spec = representation
            self.settings = {"representation": representation.strip(), "config": None}
        self.images = self._function(sequence=False)

    def _function(self, sequence: bool) -> BatchFunction:
        if self._layer_kwargs is None:
            return BatchFunction(get_representation(self._spec))
        kwargs = dict(self._layer_kwargs)
        kwargs["tracking"] = "sequence" if sequence and kwargs.get("fixed_angle") is None else "off"
        return BatchFunction(IlluminationInvariant(**kwargs))

    def sequence(self, state: dict[str, list[Any]] | None = None) -> BatchFunction:
        """A fresh function for one sequence (its own tracked angle), resumed from ``state`` if given.

        Args:
            state: what :meth:`BatchFunction.tracking_state` returned after the last batch done, or ``None``.
        """
        fn = self._function(sequence=True)
        if state and fn.tracker is not None:
            fn.tracker.angle = torch.tensor(state["angle"], dtype=torch.float64)
            fn.tracker.tracked = torch.tensor(state["tracked"], dtype=torch.bool)
        return fn


class BatchFunction:
    """A representation or layer applied without autograd and with the value checks off (inputs are decoded
    files, finite and in ``[0, 1]``), returning ``float32``."""

    def __init__(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> None:
        self.fn = fn
        self.tracker = fn.tracker if isinstance(fn, IlluminationInvariant) else None

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        with torch.no_grad(), checks_disabled():
            return self.fn(images).float()

    def tracking_state(self) -> dict[str, list[Any]]:
        """The tracked angle (JSON-ready; float64 angles round-trip exactly through ``json``)."""
        if self.tracker is None:
            return {"angle": [], "tracked": []}
        return {"angle": self.tracker.angle.tolist(), "tracked": self.tracker.tracked.tolist()}
