"""Within-place vs between-place similarity of fixed cameras (the paper's Fig. 6 protocol, on TILDE).

Every image of every camera is described; all pairs of images of the same camera are within-place pairs,
pairs from different cameras are between-place pairs; :math:`d'` measures how far apart the two ZNCC
distributions lie.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch

from .descriptors import describe
from .metrics import d_prime, within_between
from .representations import represent

__all__ = ["SeparationResult", "place_separation"]


@dataclass(frozen=True)
class SeparationResult:
    """Place separation of one representation.

    Attributes:
        representation: the representation spec.
        descriptor: the descriptor name.
        similarity: all-images ZNCC matrix, cameras in blocks, :math:`(N, N)`.
        labels: the camera of each row.
        within: same-camera similarities (upper triangle).
        between: different-camera similarities.
        d_prime: the separation :math:`d'`.
    """

    representation: str
    descriptor: str
    similarity: torch.Tensor
    labels: list[str]
    within: torch.Tensor
    between: torch.Tensor
    d_prime: float

    def row(self) -> dict[str, object]:
        """A flat dict for CSV and JSON."""
        return {
            "representation": self.representation,
            "descriptor": self.descriptor,
            "d_prime": self.d_prime,
            "mean_within": float(self.within.mean()),
            "std_within": float(self.within.std()),
            "mean_between": float(self.between.mean()),
            "std_between": float(self.between.std()),
        }


def place_separation(
    cameras: Mapping[str, torch.Tensor],
    representation: str,
    descriptor: str = "thumbnail",
    precomputed: bool = False,
) -> SeparationResult:
    """ZNCC within- and between-camera distributions and their :math:`d'`.

    Args:
        cameras: camera name -> its images, RGB in ``[0, 1]``, shape :math:`(N_c, 3, H_c, W_c)` (sizes may
            differ between cameras; descriptors are fixed-size thumbnails).
        representation: representation spec.
        descriptor: descriptor name.
        precomputed: ``cameras`` already hold the representation, :math:`(N_c, 1, H_c, W_c)`
            (``representation`` is then only recorded).

    Returns:
        The result.
    """
    if len(cameras) < 2:
        raise ValueError("place separation needs at least two cameras (places)")
    descs, labels = [], []
    for name, images in cameras.items():
        descs.append(describe(images if precomputed else represent(representation, images), descriptor))
        labels += [name] * images.shape[0]
    d = torch.cat(descs)
    sim = d @ d.T
    within, between = within_between(sim, labels)
    return SeparationResult(representation, descriptor, sim, labels, within, between, d_prime(within, between))
