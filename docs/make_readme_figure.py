"""Make README's picture: one place by day and by night, and the default layer's output of each.

    python docs/make_readme_figure.py            # writes docs/images/day_night_default.png from the shipped sample

Uses only the sample shipped in the package (Gardens Point Walking, day_right and night_right of one place).
The output panels are what ``illuminv transform`` writes for these frames: ``IlluminationInvariant()`` (the
default layer, its fused output I'') converted to 8 bits by the robust min-max of ``illuminv_torch.evaluation.
to_uint8``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

import illuminv_torch as il
from illuminv_torch.data import read_image
from illuminv_torch.evaluation import to_uint8
from illuminv_torch.evaluation.figures import image_grid

SAMPLE = Path(il.__file__).parent / "sample_data" / "gardens_point"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frame", default="Image150.jpg", help="the place (a file name in the sample)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "images" / "day_night_default.png")
    args = parser.parse_args()
    day, night = (read_image(SAMPLE / side / args.frame) for side in ("day_right", "night_right"))
    with torch.no_grad():
        default = il.IlluminationInvariant()(torch.stack([day, night]))
    panels = [(x.permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8) for x in (day, night)]
    panels += [to_uint8(default[0]), to_uint8(default[1])]
    titles = ["Day (input)", "Night (input)", "Day: default output", "Night: default output"]
    notes = ["RGB", "RGB", "IlluminationInvariant()", "IlluminationInvariant()"]
    title = f"Gardens Point Walking, {Path(args.frame).stem}: the same place by day and by night"
    image_grid(panels, titles, notes, args.out, columns=2, title=title)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
