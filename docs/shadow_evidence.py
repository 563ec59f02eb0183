"""How many frames of the evaluation data show shadow evidence (the default layer's shadow compensation).

    python docs/shadow_evidence.py --data ../shared/data

For each set, the chromatic frames at the evaluation's working width and the number whose trust of I' (the angle's
trust times the shadow evidence, ``InvariantResult.trust``) is above 0, i.e. whose log image the default layer
compensates (docs/results.md, "Shadow compensation").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from illuminv_torch import IlluminationInvariant
from illuminv_torch.data import list_images, read_image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    args = parser.parse_args()
    gp = args.data / "gardens_point" / "PR_bench" / "GardensPointWalking"
    sets = {
        "Gardens Point day_right (320 px)": (list_images(gp / "day_right"), 320),
        "Gardens Point day_left (320 px)": (list_images(gp / "day_left"), 320),
        "TILDE, 3 cameras (320 px)": (
            sorted(p for c in ("chamonix", "courbevoie", "frankfurt") for p in list_images(args.data / "webcam_tilde" / "data" / "webcam" / c)),
            320,
        ),
        "Nordland summer, every 4th frame (64 px)": (
            list_images(args.data / "nordland_64x32" / "datasets" / "nordland_trimmed" / "summer")[::4],
            64,
        ),
    }
    layer = IlluminationInvariant(output="all")
    print("| set | chromatic frames | with shadow evidence | largest trust |")
    print("|---|---|---|---|")
    for name, (paths, width) in sets.items():
        trust = []
        for path in paths:
            x = read_image(path, width)[None]
            if x.shape[1] == 3:
                with torch.no_grad():
                    result = layer(x)
                if not bool(result.achromatic[0]):
                    trust.append(float(result.trust[0]))
        print(f"| {name} | {len(trust)} | {sum(t > 0 for t in trust)} | {max(trust, default=0.0):.2f} |")


if __name__ == "__main__":
    main()
