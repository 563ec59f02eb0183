#!/usr/bin/env python
"""How a single-channel front end is handed to a frozen EfficientNet-Lite0: per-image standardisation against a
local contrast normalisation (issue #13, the off-the-shelf comparison; tuning split only).

    OMP_NUM_THREADS=1 python benchmarks/offshelf_adapters.py --root ../shared/data

Every front end of ``--frontends`` is computed once per image (``Frontend(kind)`` without its scaling, i.e. the raw
channel), then brought to the backbone's input by each adapter of ``--adapters``:

* ``standard``: per-image zero mean and unit variance (what :class:`~illuminv_torch.frontend.Frontend` does);
* ``u8``: :func:`illuminv_torch.to_uint8` (a high-pass at ``hp`` cycles per width, a robust min-max and the
  histogram equalisation, ``eq=0`` without it), then kornia's CLAHE with clip limit ``clip`` (``clip=0``: none),
  then standardised; options as ``u8:clip=2,hp=40,eq=0`` (the local contrast normalisation the earlier
  ``to_uint8`` applied by default).

A front end ``stack:FIELD,FIELD,FIELD`` gives the backbone three different channels instead of one repeated: the
named fields of the default layer's :class:`~illuminv_torch.layer.InvariantResult` (e.g.
``stack:fused,nu,shadow_free``; ``f`` is the log grey image), each scaled by the adapter on its own.

The adapters are applied to every front end alike (the layer's ``default`` and the baselines ``clahe`` and
``ciconv_w``), so that a gain that comes from the adapter shows up for the baselines too. Benchmarks and metrics
are those of :mod:`illuminv_torch.training.offshelf` on its tuning split (Gardens Point frames 0-99, Nordland's
first half every ``--nordland-step``-th frame, TILDE's odd frames); the held-out split is not loaded.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import kornia
import torch

from illuminv_torch import IlluminationInvariant, to_uint8
from illuminv_torch.evaluation import markdown_table
from illuminv_torch.frontend import Frontend, standardize_images
from illuminv_torch.training.model import EFFICIENTNET_LITE, EfficientNetLite
from illuminv_torch.training.offshelf import benchmark_metrics, descriptors, load_benchmarks


def adapt(x: torch.Tensor, adapter: str) -> torch.Tensor:
    """The backbone's 3-channel input from a raw single-channel output ``x`` (N, 1, H, W)."""
    name, _, args = adapter.partition(":")
    options = {k: float(v) for k, v in (item.split("=") for item in args.split(",") if item)}
    if name == "standard":
        out = standardize_images(x)
    elif name == "u8":
        hp, clip = options.get("hp", 40.0), options.get("clip", 3.0)
        parts = [
            to_uint8(x[i : i + 25], equalize=options.get("eq", 0.0) > 0, highpass=hp if hp > 0 else None)
            for i in range(0, len(x), 25)
        ]
        out = torch.cat(parts).float() / 255.0
        if clip > 0:
            out = kornia.enhance.equalize_clahe(out, clip_limit=clip, grid_size=(8, 8))
        out = standardize_images(out)
    else:
        raise SystemExit(f"unknown adapter {adapter!r}: standard or u8[:clip=..,hp=..,eq=..]")
    return out.expand(-1, 3, -1, -1).contiguous()  # a stack's three channels stay as they are


def raw_outputs(kind: str, images: torch.Tensor) -> torch.Tensor:
    """The front end's single channel before any scaling (:meth:`~illuminv_torch.frontend.Frontend.channel`), or
    for ``stack:...`` the named fields of the default layer's ``output="all"`` (module docstring)."""
    name, _, fields = kind.partition(":")
    if name == "stack":
        layer = IlluminationInvariant(output="all").eval()
        with torch.no_grad():
            parts = [layer(images[i : i + 25]) for i in range(0, len(images), 25)]
        return torch.cat([torch.cat([getattr(r, f) for f in fields.split(",")], 1) for r in parts])
    frontend = Frontend(kind).eval()
    with torch.no_grad():
        return torch.cat([frontend.channel(images[i : i + 25]) for i in range(0, len(images), 25)])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", type=Path, default=Path("../shared/data"))
    p.add_argument("--frontends", nargs="+", default=["default", "clahe", "ciconv_w"])
    p.add_argument("--adapters", nargs="+", default=["standard", "u8:clip=3,hp=40", "u8:clip=2,hp=40",
                                                     "u8:clip=3,hp=0", "u8:local=0"])
    p.add_argument("--nordland-step", type=int, default=4)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    began = time.monotonic()
    data = load_benchmarks(args.root, "tuning", nordland_step=args.nordland_step)
    net = EfficientNetLite(EFFICIENTNET_LITE["efficientnet_lite0"])
    sets = {"gp": data.gardens_point, "nordland": data.nordland, "tilde": data.tilde}
    rows = []
    for kind in args.frontends:
        raw = {key: {name: raw_outputs(kind, batch) for name, batch in part.items()} for key, part in sets.items()}
        for adapter in args.adapters:
            d = {key: {name: descriptors(net, adapt(x, adapter)) for name, x in part.items()}
                 for key, part in raw.items()}
            metrics = benchmark_metrics(d["gp"], d["nordland"], d["tilde"])
            rows.append({"frontend": kind, "adapter": adapter, **metrics})
            print(f"  {kind} / {adapter}: {time.monotonic() - began:.0f} s", file=sys.stderr, flush=True)
    print(f"EfficientNet-Lite0 + GeM + L2, {data.description}; torch {torch.__version__}, "
          f"{args.threads} thread(s), {time.monotonic() - began:.0f} s\n")
    print(markdown_table(rows, list(rows[0])), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
