"""Learnable settings of a stage: named values, each an ``nn.Parameter`` kept above a bound by a softplus."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["LEARNABLE", "LEARNABLE_FUSION", "LEARNABLE_REFLECTANCE", "LearnableValues"]

#: The learnable values of the Wiener stage (:class:`~illuminv_torch.wiener.Reflectance`) and their lower bounds.
LEARNABLE_REFLECTANCE: dict[str, float] = {"lam": 1e-4, "cutoff": 0.1, "gamma": 0.1}
#: The learnable values of the fusion stage (:class:`~illuminv_torch.fusion.Fusion`).
LEARNABLE_FUSION: dict[str, float] = {"mask_sigma": 1e-3, "fusion_weights": 0.0}
#: Names accepted by the layer's ``learnable=``, with their lower bounds.
LEARNABLE: dict[str, float] = {**LEARNABLE_REFLECTANCE, **LEARNABLE_FUSION}


def _inverse_softplus(y: float) -> float:
    return y + math.log(-math.expm1(-y)) if y < 20.0 else y


class LearnableValues(nn.Module):
    r"""A stage's named values; those in ``learnable`` are parameters :math:`v = b + \mathrm{softplus}(r)`, whose
    ``raw_<name>`` starts where :math:`v` is the given value (at least :math:`b + 10^{-6}`).

    Args:
        values: each name's value (a float, a tuple of floats, or ``None`` for an unused value).
        bounds: each learnable name's lower bound :math:`b`.
        learnable: the names to learn, registered in this order (DistributedDataParallel relies on it).
    """

    def __init__(self, values: Mapping[str, Any], bounds: Mapping[str, float], learnable: tuple[str, ...]) -> None:
        super().__init__()
        self._values = dict(values)
        self._bounds = {name: bounds[name] for name in learnable}
        for name in learnable:
            value = torch.as_tensor(self._values[name], dtype=torch.float32)
            raw = [_inverse_softplus(max(float(v) - self._bounds[name], 1e-6)) for v in value.reshape(-1)]
            self.register_parameter(f"raw_{name}", nn.Parameter(torch.tensor(raw).reshape(value.shape)))

    @property
    def learnable(self) -> tuple[str, ...]:
        """The names whose values are parameters, in registration order."""
        return tuple(self._bounds)

    def value(self, name: str) -> Any:
        """The current value of ``name``: a tensor :math:`b + \\mathrm{softplus}(r)` if learnable, else as given."""
        if name in self._bounds:
            return self._bounds[name] + F.softplus(getattr(self, f"raw_{name}"))
        return self._values[name]
