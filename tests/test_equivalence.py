"""The layer computes what it computed before its stages became modules (commit ``REFERENCE``).

The reference is the package as it was at that commit, taken from this repository's history with
``git archive`` and run in a subprocess beside this checkout's package on the same inputs: RGB texture, grey,
achromatic RGB, a real shadow photo and a real day frame (both from the shipped sample), and a mixed batch,
in float64 and float32, through the default layer, the ``paper`` preset, the tracked layer (three calls) and
the learnable layer. Outputs, input gradients and parameter gradients must agree to 1e-12 (float64) and 1e-6 (float32),
relative to each tensor's largest magnitude (at least 1). A checkout without the git history (an unpacked
release) skips; under ``CI`` it fails instead.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
REFERENCE = "43b7234"  # the last commit with the layer's stages inside layer.py

CHILD = r"""
import sys, torch
from pathlib import Path
torch.set_num_threads(1)
import illuminv_torch as il
from illuminv_torch.data import read_image
sample = Path(sys.argv[2])
day = read_image(next(iter(sorted(sample.rglob("day_right/*.jpg")))))
def fit(x, h=60, w=80):
    return torch.nn.functional.interpolate(x[None], size=(h, w), mode="area")[0]
g = torch.Generator().manual_seed(0)
tex = torch.rand(1, 3, 60, 80, generator=g, dtype=torch.float64)
shadow = read_image(sample / "shadow" / "27.jpg")
ins = {
    "rgb": tex,
    "grey": tex.mean(1, keepdim=True),
    "achromatic": tex.mean(1, keepdim=True).expand(1, 3, 60, 80).contiguous(),
    "shadow": fit(shadow).double()[None],
    "day": fit(day).double()[None],
}
ins["batch"] = torch.cat([ins["rgb"], ins["achromatic"], ins["shadow"], ins["day"]])
layers = {
    "default": lambda: il.IlluminationInvariant(),
    "paper": lambda: il.IlluminationInvariant.from_config("paper"),
    "tracked": lambda: il.IlluminationInvariant(tracking="streams"),
    "learnable": lambda: il.IlluminationInvariant(learnable=True),
}
out = {}
for dtype in (torch.float64, torch.float32):
    for lname, make in layers.items():
        for iname, x in ins.items():
            layer = make()
            for call in range(3 if lname == "tracked" else 1):
                xx = x.to(dtype).clone().requires_grad_(True)
                y = layer(xx)
                w = torch.linspace(-1, 1, y.numel(), dtype=dtype).view_as(y)
                grads = torch.autograd.grad((y * w).sum(), [xx, *layer.parameters()], allow_unused=True)
                out[f"{dtype}|{lname}|{iname}|{call}"] = [y.detach(), *(gr for gr in grads if gr is not None)]
torch.save(out, sys.argv[1])
"""


def _run(package_root: Path, result: Path) -> dict[str, list[torch.Tensor]]:
    env = dict(os.environ, PYTHONPATH=str(package_root), OMP_NUM_THREADS="1")
    sample = REPO / "illuminv_torch" / "sample_data"
    subprocess.run([sys.executable, "-c", CHILD, str(result), str(sample)], env=env, check=True, cwd=package_root)
    return torch.load(result)


@pytest.mark.slow
def test_layer_equals_the_reference_commit(tmp_path: Path) -> None:
    archive = tmp_path / "reference.tar"
    made = subprocess.run(
        ["git", "-C", str(REPO), "archive", "-o", str(archive), REFERENCE, "illuminv_torch", "configs"],
        capture_output=True,
        text=True,
        check=False,
    )
    if made.returncode != 0:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but the reference commit {REFERENCE} is not in this checkout: {made.stderr}")
        pytest.skip(f"needs the git history (commit {REFERENCE}): {made.stderr.strip()}")
    with tarfile.open(archive) as tar:
        tar.extractall(tmp_path / "reference", filter="data")
    before = _run(tmp_path / "reference", tmp_path / "before.pt")
    after = _run(REPO, tmp_path / "after.pt")
    assert before.keys() == after.keys()
    worst = {torch.float64: 0.0, torch.float32: 0.0}
    for key, tensors in before.items():
        assert len(tensors) == len(after[key]), key
        for a, b in zip(tensors, after[key]):
            assert a.shape == b.shape, key
            scale = max(1.0, float(a.abs().max())) if a.numel() else 1.0
            diff = float((a - b).abs().max()) / scale if a.numel() else 0.0
            worst[a.dtype] = max(worst[a.dtype], diff)
    assert worst[torch.float64] <= 1e-12, worst
    assert worst[torch.float32] <= 1e-6, worst
