"""Forward time of the default layer, the previous default (w_I' = 0.25) and the opt-in shadow removal.

One thread, one process, (4, 3, 240, 320), median of 7 after a warm-up, two interleaved rounds; prints the ratios
against the previous default (best of the rounds). ``python docs/speed_fusion.py``
"""

import time

import torch

from illuminv_torch import FusionSettings, IlluminationInvariant

torch.set_num_threads(1)
torch.manual_seed(0)
x = torch.rand(4, 3, 240, 320)
layers = {
    "previous default (w_I' = 0.25)": IlluminationInvariant(fusion=FusionSettings(weights=(1.0, 0.25))),
    "default": IlluminationInvariant(),
    "shadow_removal=1": IlluminationInvariant(fusion=FusionSettings(shadow_removal=1.0)),
}


def median_time(f, n=7):
    f()
    ts = []
    for _ in range(n):
        a = time.perf_counter()
        f()
        ts.append(time.perf_counter() - a)
    return sorted(ts)[n // 2]


res: dict[str, list[float]] = {k: [] for k in layers}
with torch.no_grad():
    for _ in range(2):
        for name, layer in layers.items():
            res[name].append(median_time(lambda layer=layer: layer(x)))
base = min(res["previous default (w_I' = 0.25)"])
for name, v in res.items():
    print(f"{name}: {', '.join(f'{1e3 * s:.1f} ms' for s in v)}; ratio {min(v) / base:.2f}")
