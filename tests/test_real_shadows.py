"""Real shadow photos (DC-ShadowNet's inputs): is the shadow gone from I' at the layer's own angle?

``tests/data/shadow_pairs.json`` holds, per photo, one lit and one shadowed rectangle of the same surface,
labelled by eye before any output of the method was looked at: ``{"27.png": {"surface": "grass", "lit":
[x0, y0, x1, y1], "shadow": [x0, y0, x1, y1]}, ...}`` in original pixels (x right, y down, x1 and y1
exclusive). The effect size of a pair is ``|mean_lit - mean_shadow| / sqrt((var_lit + var_shadow) / 2)``.

The issue's acceptance (effect <= 0.5 on >= 7 of 8) is met with the layer's default sRGB angle prior
(:data:`~illuminv_torch.angle.DEFAULT_PRIOR`): 7 of 8 (``6.png``, dry grass and soil, keeps its shadow: the
angle that removes it there is 152 deg, far from the sRGB angle; see docs/shadow_free.md). Without the prior
(the plain entropy search) it is 4 of 8. The test pins the 7-of-8 floor, and checks that the labels are sound
independently of the search: the shadow is strong in log intensity and an angle exists that removes it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from illuminv_torch import IlluminationInvariant, shadow_free
from illuminv_torch.data import read_image

PAIRS = Path(__file__).resolve().parent / "data" / "shadow_pairs.json"
INPUTS = "dcshadownet_sfchroma/0_Shadow-Free_Chromaticity_matlab/input"


def effect_size(image: np.ndarray, lit: list[int], shadow: list[int]) -> float:
    """``|Δmean| / pooled std`` of a 2-D map between two ``[x0, y0, x1, y1]`` rectangles."""
    a = image[lit[1] : lit[3], lit[0] : lit[2]]
    b = image[shadow[1] : shadow[3], shadow[0] : shadow[2]]
    return float(abs(a.mean() - b.mean()) / np.sqrt(0.5 * (a.var() + b.var())))


@pytest.fixture(scope="module")
def photos(shared_data: Path) -> dict[str, tuple[torch.Tensor, dict]]:
    pairs = json.loads(PAIRS.read_text())
    return {name: (read_image(shared_data / INPUTS / name)[None], p) for name, p in pairs.items()}


def test_labels_cover_every_photo_and_lie_inside_it(shared_data: Path, photos) -> None:
    names = {p.name for p in (shared_data / INPUTS).iterdir()} - {"ilu.png"}
    assert set(photos) == names and len(names) == 8
    for name, (x, p) in photos.items():
        h, w = x.shape[-2:]
        assert set(p) == {"surface", "lit", "shadow"} and isinstance(p["surface"], str), name
        for x0, y0, x1, y1 in (p["lit"], p["shadow"]):
            assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h and (x1 - x0) * (y1 - y0) >= 400, name


def test_labels_mark_a_real_shadow_that_some_angle_removes(photos) -> None:
    for name, (x, p) in photos.items():
        f = x.clamp_min(1.0 / 255.0).log().mean(dim=1)[0].numpy()
        assert effect_size(f, p["lit"], p["shadow"]) > 2.0, name  # clearly darker in log intensity
        sweep = [
            effect_size(shadow_free(x, float(t))[0, 0].numpy(), p["lit"], p["shadow"]) for t in range(90, 161, 2)
        ]
        assert min(sweep) <= 0.25, name


def test_shadow_gone_at_the_layers_own_angle(photos) -> None:
    layer = IlluminationInvariant(output="all")
    gone = []
    for x, p in photos.values():
        angle = layer(x).angle
        e = effect_size(shadow_free(x, angle)[0, 0].numpy(), p["lit"], p["shadow"])
        gone.append(e <= 0.5)
    assert sum(gone) >= 7, gone  # the acceptance (module docstring)
