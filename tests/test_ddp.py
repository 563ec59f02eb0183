"""The training script under torchrun: 2 CPU processes (gloo) on loopback, DistributedDataParallel."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest
import torch
import yaml

from illuminv_torch.config import load_config, setup_entries, training_options
from illuminv_torch.training import load_data, multi_similarity_loss
from illuminv_torch.training.train import build_model

CONFIG = {
    "layer": {"fixed_angle": 45.0, "shadow_compensation": 0, "learnable": ["cutoff", "gamma", "mask_sigma", "fusion_weights"]},
    "training": {
        "data": "synthetic",
        "size": [24, 32],
        "pad": 2,
        "synthetic_places": 18,
        "synthetic_images_per_place": 4,
        "places_per_batch": {"synthetic": 8},
        "steps": 40,
        "embedding_dim": 16,
        "threads": 1,
        "log_every": 10,
    },
    "setups": [{"name": "cnn_learnable", "backbone": "small_cnn", "frontend": "layer"}],
}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _full_loss(model, train) -> float:
    model.eval()
    with torch.no_grad():
        return float(multi_similarity_loss(model(train.images, train.camera), train.place))


@pytest.fixture(scope="module")
def ddp_run(tmp_path_factory):
    """Run the real entry point with torchrun, 2 processes; return (config, per-rank saved states)."""
    folder = tmp_path_factory.mktemp("ddp")
    config = {**CONFIG, "training": {**CONFIG["training"], "output": str(folder / "results.json")}}
    (folder / "config.yaml").write_text(yaml.safe_dump(config))
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nnodes",
        "1",
        "--nproc_per_node",
        "2",
        "--master_addr",
        "127.0.0.1",
        "--master_port",
        str(_free_port()),
        "-m",
        "illuminv_torch.training.train",
        "--config",
        str(folder / "config.yaml"),
        "--rank-state",
        str(folder / "state"),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": ""}
    done = subprocess.run(command, check=False, capture_output=True, text=True, timeout=150, env=env)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    states = [torch.load(folder / "state" / f"cnn_learnable.rank{r}.pt") for r in range(2)]
    return config, states, done.stdout, folder


def test_ranks_hold_identical_parameters(ddp_run):
    _, states, _, _ = ddp_run
    a, b = (s["state_dict"] for s in states)
    assert a.keys() == b.keys()
    for name in a:
        assert torch.equal(a[name], b[name]), name
    assert states[0]["layer"] == states[1]["layer"]
    # the ranks trained on different halves of each batch, so their own losses differ
    assert states[0]["losses"] != states[1]["losses"] and len(states[0]["losses"]) == 40


def test_learnable_layer_moved_and_loss_fell(ddp_run):
    config, states, stdout, folder = ddp_run
    loaded = load_config(config)
    options = training_options(loaded)
    (setup,) = setup_entries(loaded)
    train, _ = load_data(options)
    torch.manual_seed(0)
    initial = build_model(setup, options, None)  # the same seed: the model every rank started from
    trained = build_model(setup, options, None)
    trained.load_state_dict(states[0]["state_dict"])
    for name in ("reflectance.raw_cutoff", "reflectance.raw_gamma", "fusion.raw_mask_sigma", "fusion.raw_fusion_weights"):
        key = f"frontend.invariant.{name}"
        assert not torch.equal(initial.state_dict()[key], trained.state_dict()[key]), name
    # 40 steps of 8-place batches: per-batch losses swing 0.05-0.6, and float32 rounding differences (~1e-6
    # relative in the layer's gradients) change the end point: measured 0.726 and 0.799 from 0.947 for two
    # implementations with equal float64 gradients. A 10 % drop is what a working run always reaches.
    assert _full_loss(trained, train) < 0.9 * _full_loss(initial, train)
    assert "| cnn_learnable | small_cnn | layer |" in stdout and (folder / "results.json").is_file()
