r"""Is a shadow band left in a representation? The effect size between a lit and a shadowed patch of one surface.

For photos with by-eye labels (``tests/data/shadow_pairs.json``: per file name one ``lit`` and one ``shadow``
rectangle ``[x0, y0, x1, y1]`` of the same surface, in original pixels, ``x1``/``y1`` exclusive), the effect size
of a representation :math:`r` is

.. math::
    d = \frac{|\overline{r}_{\mathrm{lit}} - \overline{r}_{\mathrm{shadow}}|}
    {\sqrt{(\mathrm{var}_{\mathrm{lit}} + \mathrm{var}_{\mathrm{shadow}}) / 2}},

as in ``tests/test_real_shadows.py``: about 0 when the shadow is gone, 2-8 in the log intensity of these
photos; :math:`d \le 0.5` counts as removed. The labels are looked up by file stem, so a re-encoded copy
(the demo's ``sample_data/shadow/27.jpg``) uses the labels of ``27.png``, scaled to the size read.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..data import DatasetError, list_images, read_image
from ..layer import IlluminationInvariant
from .representations import represent

__all__ = ["shadow_band_effect", "shadow_band_table"]


def shadow_band_effect(image: np.ndarray, lit: Sequence[int], shadow: Sequence[int]) -> float:
    """The effect size :math:`d` (module doc) of a 2-D map between two ``[x0, y0, x1, y1]`` rectangles.

    Args:
        image: the representation, shape ``(H, W)``.
        lit: the lit rectangle.
        shadow: the shadowed rectangle of the same surface.

    Returns:
        :math:`d \\ge 0`; 0 when both patches are constant and equal.

    Raises:
        ValueError: a rectangle is empty or leaves the image.
    """
    h, w = image.shape
    for name, (x0, y0, x1, y1) in (("lit", lit), ("shadow", shadow)):
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
            raise ValueError(f"{name} rectangle {[x0, y0, x1, y1]} is empty or outside the {h}x{w} image")
    a = image[lit[1] : lit[3], lit[0] : lit[2]].astype(np.float64)
    b = image[shadow[1] : shadow[3], shadow[0] : shadow[2]].astype(np.float64)
    pooled = np.sqrt(0.5 * (a.var() + b.var()))
    diff = abs(a.mean() - b.mean())
    return float(diff / pooled) if pooled > 0 else (0.0 if diff == 0 else float("inf"))


def _scaled(box: Sequence[int], sx: float, sy: float) -> list[int]:
    x0, y0, x1, y1 = box
    return [round(x0 * sx), round(y0 * sy), round(x1 * sx), round(y1 * sy)]


def shadow_band_table(
    folder: str | Path,
    pairs: str | Path,
    representations: Sequence[str],
    width: int | None = None,
) -> list[dict[str, object]]:
    """One row per labelled photo of ``folder``: the layer's own angle and :math:`d` of every representation.

    Args:
        folder: a folder of photos; those whose stem has a label in ``pairs`` are measured.
        pairs: the JSON labels (module doc).
        representations: representation specs (``"nu"``, ``"fused:fixed_angle=120"``, ...).
        width: resize every photo to this width first (the demo reads its photo at 320 px); ``None``: as stored.

    Returns:
        Rows ``{"photo", "size", "angle", <spec>: d, ...}``; ``angle`` is the default layer's angle in degrees,
        marked ``(untrusted)`` when the layer does not use it.

    Raises:
        DatasetError: no labelled photo in ``folder``, or unreadable labels.
    """
    try:
        labels = {Path(name).stem: p for name, p in json.loads(Path(pairs).read_text()).items()}
    except (OSError, ValueError) as exc:
        raise DatasetError(f"cannot read the shadow labels {pairs}: {exc}") from None
    photos = [p for p in list_images(folder) if p.stem in labels]
    if not photos:
        raise DatasetError(f"no photo in {folder} has a label in {pairs} (labels: {', '.join(sorted(labels))})")
    rows: list[dict[str, object]] = []
    for path in photos:
        original = read_image(path)
        x = read_image(path, width)[None] if width else original[None]
        sy, sx = x.shape[-2] / original.shape[-2], x.shape[-1] / original.shape[-1]
        label = labels[path.stem]
        lit, shadow = _scaled(label["lit"], sx, sy), _scaled(label["shadow"], sx, sy)
        with torch.no_grad():
            found = IlluminationInvariant(output="all")(x)
        angle = f"{float(found.angle[0]):.0f}" + (" (untrusted)" if bool(found.achromatic[0]) else "")
        row: dict[str, object] = {"photo": path.name, "size": f"{x.shape[-1]}x{x.shape[-2]}", "angle": angle}
        for spec in representations:
            row[spec] = shadow_band_effect(represent(spec, x)[0, 0].numpy(), lit, shadow)
        rows.append(row)
    return rows
