"""Sharding a ``transform`` job over the ranks of ``torchrun`` (``torch.distributed``, gloo on CPU).

Under ``torchrun`` (``WORLD_SIZE`` > 1 in the environment) every rank lists the same inputs, takes the units
``rank, rank + world, rank + 2 world, ...`` of the job's fixed list of units (batches of images, whole
sequences), and the ranks exchange small Python objects (sizes found, counts, failures) with
``all_gather_object``. Without ``torchrun`` this is a one-rank world and nothing is initialised.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import torch.distributed as dist

__all__ = ["Ranks"]

T = TypeVar("T")


@dataclass
class Ranks:
    """This process's place in the job: ``rank`` of ``world``; ``owns`` says whether it started the group."""

    rank: int = 0
    world: int = 1
    owns: bool = False

    @classmethod
    def start(cls) -> Ranks:
        """Join the torchrun group (gloo) when ``WORLD_SIZE`` > 1, else a one-rank world."""
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world <= 1:
            return cls()
        if dist.is_initialized():
            return cls(dist.get_rank(), dist.get_world_size())
        dist.init_process_group("gloo")
        return cls(dist.get_rank(), dist.get_world_size(), owns=True)

    def shard(self, units: Sequence[T]) -> list[T]:
        """This rank's units: a disjoint, deterministic share (round robin)."""
        return list(units[self.rank :: self.world])

    def gather(self, obj: Any) -> list[Any]:
        """Every rank's ``obj``, in rank order (``[obj]`` in a one-rank world)."""
        if self.world == 1:
            return [obj]
        out: list[Any] = [None] * self.world
        dist.all_gather_object(out, obj)
        return out

    def barrier(self) -> None:
        """Wait for every rank."""
        if self.world > 1:
            dist.barrier()

    def close(self) -> None:
        """Leave the group if this object started it."""
        if self.owns and dist.is_initialized():
            dist.destroy_process_group()
