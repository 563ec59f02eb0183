"""Forward time of the default layer against the old default (the paper preset), one thread, one process."""
import time

import torch

from illuminv_torch import FusionSettings, IlluminationInvariant, WienerSettings, to_uint8

torch.set_num_threads(1)
torch.manual_seed(0)
x = torch.rand(4, 3, 240, 320)
old, new = IlluminationInvariant(wiener=WienerSettings(lam=0.5), fusion=FusionSettings(normalize=True)), IlluminationInvariant()
def t(f, n=7):
    f(); ts=[]
    for _ in range(n):
        a=time.perf_counter(); f(); ts.append(time.perf_counter()-a)
    return sorted(ts)[n//2]
with torch.no_grad():
    res = {}
    for rnd in range(2):  # interleaved
        res.setdefault("old", []).append(t(lambda: old(x)))
        res.setdefault("new", []).append(t(lambda: new(x)))
        res.setdefault("new+to_uint8", []).append(t(lambda: to_uint8(new(x))))
for k,v in res.items(): print(k, ["%.1f ms" % (1e3*s) for s in v])
print(f"ratio new/old {min(res['new']) / min(res['old']):.2f}, new+to_uint8/old {min(res['new+to_uint8']) / min(res['old']):.2f}")
