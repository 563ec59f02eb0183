"""Train and compare place-recognition setups with and without the illumination-invariant layer.

Command line (single process, or under ``torchrun`` with DistributedDataParallel)::

    python -m illuminv_torch.training.train --config configs/train.yaml
    torchrun --nproc_per_node 2 -m illuminv_torch.training.train --config configs/train.yaml

Every setup of the configuration's ``setups`` list is built, trained (unless ``train: false``) with the
multi-similarity loss on place-balanced batches, and evaluated on the held-apart split by Recall@K
(:func:`illuminv_torch.evaluation.recall_at_k`), optionally also on Nordland summer -> winter
(``training.eval_nordland``) and by :math:`d'` on held-out TILDE frames (``training.eval_tilde``); rank 0
prints a Markdown table and writes the rows to the JSON file ``training.output``. With ``--seeds 0,1,2`` every
setup is run once per seed and a mean ± standard deviation table follows. Frontends without learnable
parameters are computed once and cached. A pretrained backbone is frozen unless ``training.backbone_lr`` is
positive, which fine-tunes its weights end to end at that learning rate (BatchNorm statistics kept).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
import yaml
from torch.nn.parallel import DistributedDataParallel

from ..baselines import CIConvW
from ..config import ConfigError, load_config, setup_entries, training_options
from ..evaluation import (
    markdown_table,
    paired_ratio_interval,
    positives_from_ground_truth,
    recall_at_k,
    score_vpr,
    top1_hits,
)
from .data import (
    EvalSplit,
    PlaceSet,
    TildeSplit,
    load_data,
    load_gardens_point_pairs,
    load_nordland,
    load_tilde,
    sample_batch,
)
from .distributed import DistInfo, init_distributed, shutdown_distributed
from .losses import multi_similarity_loss
from .model import LUMA, EfficientNetLite, Frontend, PlaceNet, camera_angle, crop
from .offshelf import tilde_d_prime

__all__ = [
    "apply_overrides",
    "build_frontend",
    "build_model",
    "camera_angles",
    "evaluate",
    "main",
    "paired_comparison",
    "query_hits",
    "run",
    "seed_list",
    "seed_summary",
    "tilde_separation",
    "train_model",
]

TABLE_COLUMNS = (
    "setup",
    "backbone",
    "frontend",
    "trained",
    "R@1",
    "R@5",
    "R@10",
    "R@1_tol{t}",
    "GP pairs R@1",
    "NL R@1",
    "NL R@5",
    "TILDE d'",
    "train_s",
    "lam",
    "cutoff",
    "gamma",
    "mask_sigma",
    "fusion_weights",
    "ciconv_sigma",
)
#: The metrics averaged over seeds by :func:`seed_summary`.
SUMMARY_METRICS = ("R@1", "R@5", "R@10", "R@1_tol{t}", "GP pairs R@1", "NL R@1", "NL R@5", "TILDE d'")
#: The learned values listed per seed by :func:`seed_summary`.
LEARNED = ("lam", "cutoff", "gamma", "mask_sigma", "fusion_weights", "ciconv_sigma")


def apply_overrides(config: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Set ``section.key=value`` overrides (values parsed as YAML) in a loaded configuration, in place.

    Args:
        config: a configuration from :func:`illuminv_torch.config.load_config`.
        overrides: e.g. ``["training.steps=20", "layer.lam=1.0"]``.

    Returns:
        ``config``.

    Raises:
        ConfigError: an override is not ``layer.<key>=<value>`` or ``training.<key>=<value>``.
    """
    for item in overrides:
        key, sep, text = item.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot or section not in ("layer", "training") or not name:
            raise ConfigError(f"override {item!r} must be layer.<key>=<value> or training.<key>=<value>")
        target = config.setdefault(section, {})
        if target is None:
            target = config[section] = {}
        target[name] = yaml.safe_load(text)
    return config


def camera_angles(train: PlaceSet, evaluations: Sequence[EvalSplit], frames: int) -> list[float]:
    """The fixed invariant angle of every camera, estimated from its training frames (evaluation-only
    cameras from their evaluation frames; the angle is an unsupervised, per-camera quantity).

    Args:
        train: the training set.
        evaluations: the evaluation splits (each camera of ``train.cameras`` without training frames is the
            reference or query camera of one of them).
        frames: frames used per camera (see :func:`~illuminv_torch.training.model.camera_angle`).

    Returns:
        One angle in degrees per camera in ``train.cameras``.
    """
    out = []
    for c in range(len(train.cameras)):
        images = train.images[train.camera == c]
        if not len(images):
            split = next(e for e in evaluations if c in (e.reference_camera, e.query_camera))
            images = split.reference if c == split.reference_camera else split.query
        out.append(camera_angle(images, frames))
    return out


def build_frontend(setup: dict[str, Any], options: dict[str, Any], angles: Sequence[float] | None) -> Frontend:
    """The frontend of one setup (per-camera angles when ``training.angle`` is ``camera`` and the layer's
    configuration fixes none)."""
    channels = 3 if setup["backbone"] == "efficientnet_lite0" else 1
    if setup["frontend"] != "layer":
        return Frontend(setup["frontend"], channels=channels)
    kwargs = dict(setup["layer"])
    per_camera = options["angle"] == "camera" and kwargs.get("fixed_angle") is None
    return Frontend("layer", kwargs, angles if per_camera else None, channels=channels)


def build_model(setup: dict[str, Any], options: dict[str, Any], angles: Sequence[float] | None) -> PlaceNet:
    """The :class:`~illuminv_torch.training.model.PlaceNet` of one (non-ZNCC) setup, seeded by ``training.seed``.

    An untrained setup (``train: false``) keeps the pooled backbone features (no random linear layer).
    """
    torch.manual_seed(options["seed"])
    frontend = build_frontend(setup, options, angles)
    dim = options["embedding_dim"] if setup["train"] else 0
    fine_tune = setup["train"] and options["backbone_lr"] > 0
    return PlaceNet(frontend, setup["backbone"], dim, options["size"], fine_tune)


def _embed(
    model: PlaceNet, images: torch.Tensor, camera: int, device: torch.device, batch: int = 50
) -> torch.Tensor:
    out = []
    with torch.no_grad():
        for i in range(0, len(images), batch):
            x = images[i : i + batch].to(device)
            out.append(model(x, torch.full((len(x),), camera, device=device)).cpu())
    return torch.cat(out)


def evaluate(model: PlaceNet, evaluation: EvalSplit, tolerance: int, device: torch.device) -> dict[str, float]:
    """Recall@1/5/10, exact and within ``±tolerance`` frames, of embedding-similarity retrieval.

    Args:
        model: the trained model.
        evaluation: the held-apart split.
        tolerance: frames either side accepted by the tolerant recall.
        device: where to run.

    Returns:
        ``{"R@1", "R@5", "R@10", "R@1_tol<t>", "R@5_tol<t>"}``.
    """
    model.eval()
    sim = (
        _embed(model, evaluation.query, evaluation.query_camera, device)
        @ _embed(model, evaluation.reference, evaluation.reference_camera, device).T
    )
    gt = evaluation.ground_truth
    exact = recall_at_k(sim, positives_from_ground_truth(gt, sim.shape[1], 0), (1, 5, 10))
    tolerant = recall_at_k(sim, positives_from_ground_truth(gt, sim.shape[1], tolerance), (1, 5))
    out = {f"R@{k}": v for k, v in exact.items()}
    out.update({f"R@{k}_tol{tolerance}": v for k, v in tolerant.items()})
    return out


def query_hits(model: PlaceNet, evaluations: Sequence[EvalSplit], device: torch.device) -> list[int]:
    """Top-1 correctness (exact frame) of every query of every split, in split order: the per-query record
    a paired comparison of two setups resamples (:func:`~illuminv_torch.evaluation.paired_ratio_interval`).

    Each camera's images are embedded once: the splits of one camera hold the same frames (as
    :func:`~illuminv_torch.training.data.load_gardens_point_pairs` builds them).

    Args:
        model: the trained model.
        evaluations: the held-apart splits (e.g. :func:`~illuminv_torch.training.data.load_gardens_point_pairs`).
        device: where to run.

    Returns:
        0 or 1 per query.
    """
    model.eval()
    embedded: dict[int, torch.Tensor] = {}

    def embed(images: torch.Tensor, camera: int) -> torch.Tensor:
        if camera not in embedded:
            embedded[camera] = _embed(model, images, camera, device)
        return embedded[camera]

    hits: list[int] = []
    for split in evaluations:
        sim = embed(split.query, split.query_camera) @ embed(split.reference, split.reference_camera).T
        hits += top1_hits(sim, split.ground_truth)
    return hits


def tilde_separation(model: PlaceNet, split: TildeSplit, device: torch.device) -> float:
    """:math:`d'` of within- vs between-camera similarities of the model's embeddings of held-out TILDE frames.

    Args:
        model: the trained model.
        split: the held-out frames of each camera.
        device: where to run.

    Returns:
        :math:`d'` (:func:`~illuminv_torch.training.offshelf.tilde_d_prime`).
    """
    model.eval()
    return tilde_d_prime({str(c): _embed(model, images, c, device) for c, images in split.images.items()})


def _evaluate_zncc(
    setup: dict[str, Any], options: dict[str, Any], evaluation: EvalSplit, angles: Sequence[float] | None
) -> dict[str, float]:
    """ZNCC of thumbnails of the frontend's output (the evaluation code's descriptor), nothing learned."""
    frontend = build_frontend(setup, options, angles)

    def rep(images: torch.Tensor, camera: int) -> torch.Tensor:
        with torch.no_grad():
            return crop(frontend(images, torch.full((len(images),), camera)), options["size"])

    result = score_vpr(
        rep(evaluation.query, evaluation.query_camera),
        rep(evaluation.reference, evaluation.reference_camera),
        evaluation.ground_truth,
        setup["name"],
        "thumbnail",
        options["tolerance"],
        (1, 5, 10),
    )
    out = {f"R@{k}": v for k, v in result.recall.items()}
    out.update({f"R@{k}_tol{result.tolerance}": v for k, v in result.recall_tolerant.items() if k in (1, 5)})
    return out


def _cached_frontend(
    model: PlaceNet, images: torch.Tensor, camera: torch.Tensor, device: torch.device, batch: int = 64
) -> torch.Tensor:
    out = []
    with torch.no_grad():
        for i in range(0, len(images), batch):
            out.append(model.frontend(images[i : i + batch].to(device), camera[i : i + batch].to(device)))
    return torch.cat(out)


def _grey(images: torch.Tensor) -> torch.Tensor:
    """RGB images turned grey (BT.601 luma in all three channels), like Gardens Point's night frames."""
    luma = torch.tensor(LUMA, dtype=images.dtype).view(1, 3, 1, 1)
    return (images * luma).sum(1, keepdim=True).expand_as(images).contiguous()


def train_model(
    model: PlaceNet, train: PlaceSet, options: dict[str, Any], info: DistInfo, log: bool = True
) -> list[float]:
    """Train ``model`` in place with the multi-similarity loss; under ``torchrun`` through DistributedDataParallel.

    Each step draws one place-balanced global batch (:func:`~illuminv_torch.training.data.sample_batch`,
    identical on every rank), of which each rank embeds its share; DDP averages the gradients, so the
    parameters — the learnable :math:`\\lambda, \\gamma, \\sigma` and fusion weights included — stay identical
    on every rank; at the end the buffers (BatchNorm statistics) are broadcast from rank 0 as well, so every
    rank holds the same model. Frozen frontends are computed once, before the loop. Augmentation: a random
    crop (``pad`` pixels of jitter) and, with probability ``grey_prob`` per image, a grey version of the image
    (the Gardens Point night traverse is grey, so the layer sees achromatic inputs too).

    Args:
        model: the model (on ``info.device``).
        train: the training set (on the CPU).
        options: validated training options.
        info: this process's place in the run.
        log: print the loss every ``log_every`` steps (rank 0).

    Returns:
        The loss of every step on this rank.
    """
    device = info.device
    params_layer = [p for p in model.frontend.parameters() if p.requires_grad]
    pretrained = isinstance(model.backbone, EfficientNetLite)
    params_backbone = [p for p in model.backbone.parameters() if p.requires_grad] if pretrained else []
    params_rest = [
        p for n, p in model.named_parameters()
        if p.requires_grad and not n.startswith("frontend.") and not (pretrained and n.startswith("backbone."))
    ]  # fmt: skip
    groups = [{"params": params_rest, "lr": options["lr"], "weight_decay": options["weight_decay"]}]
    if params_backbone:
        groups.append(
            {"params": params_backbone, "lr": options["backbone_lr"], "weight_decay": options["weight_decay"]}
        )
    if params_layer:
        groups.append({"params": params_layer, "lr": options["layer_lr"], "weight_decay": 0.0})
    optimizer = torch.optim.AdamW(groups)
    grey = _grey(train.images)
    cached = None
    if not model.frontend.trainable:
        colour = _cached_frontend(model, train.images, train.camera, device)
        greyed = _cached_frontend(model, grey, train.camera, device) if options["grey_prob"] > 0 else colour
        cached = (colour, greyed)
    net = DistributedDataParallel(model) if info.distributed else model
    model.train()
    batches = torch.Generator().manual_seed(options["seed"])
    jitter = torch.Generator().manual_seed(options["seed"] * 1000 + info.rank + 1)
    pad = options["pad"]
    losses: list[float] = []
    for step in range(options["steps"]):
        idx = sample_batch(
            train, options["places_per_batch"], options["images_per_place"], batches, info.rank, info.world_size
        )
        offsets = torch.randint(0, 2 * pad + 1, (len(idx), 2), generator=jitter)
        labels = train.place[idx].to(device)
        seq, pos = train.sequence[idx], train.position[idx]
        ignore = (seq.view(-1, 1) == seq.view(1, -1)) & (
            (pos.view(-1, 1) - pos.view(1, -1)).abs() <= options["negative_ignore"]
        )
        to_grey = (torch.rand(len(idx), generator=jitter) < options["grey_prob"]).view(-1, 1, 1, 1)
        if cached is None:
            images = torch.where(to_grey, grey[idx], train.images[idx]).to(device)
            emb = net(images, train.camera[idx].to(device), offsets)
        else:
            inputs = torch.where(to_grey.to(device), cached[1][idx], cached[0][idx])
            emb = net(inputs, None, offsets, apply_frontend=False)
        loss = multi_similarity_loss(
            emb,
            labels,
            ignore.to(device),
            options["loss_alpha"],
            options["loss_beta"],
            options["loss_lambda"],
            options["loss_margin"],
        )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        if log and info.main and (step + 1) % options["log_every"] == 0:
            window = losses[-options["log_every"] :]
            print(f"  step {step + 1:4d}/{options['steps']}  loss {sum(window) / len(window):.4f}", flush=True)
    if info.distributed:
        for buffer in model.buffers():  # BatchNorm statistics: keep rank 0's, as DDP does before each step
            dist.broadcast(buffer, 0)
    model.eval()
    return losses


def _layer_values(frontend: Frontend) -> dict[str, object]:
    """The values a front end uses (its learned ones after training): the layer's :math:`\\lambda`, cut-off,
    :math:`\\gamma`, mask :math:`\\sigma` and fusion weights, or CIConv-W's Gaussian :math:`\\sigma` in pixels
    (``ciconv_sigma``); empty for the other front ends."""
    if isinstance(frontend.invariant, CIConvW):
        return {"ciconv_sigma": round(frontend.invariant.sigma, 4)}
    layer = frontend.layer
    if layer is None:
        return {}
    out: dict[str, object] = {}
    for name in ("lam", "cutoff", "gamma", "mask_sigma", "fusion_weights"):
        value = layer.value(name)
        if isinstance(value, torch.Tensor):
            value = value.detach().flatten().tolist()
            value = value[0] if len(value) == 1 else [round(v, 4) for v in value]
        out[name] = (
            round(value, 4) if isinstance(value, float) else list(value) if isinstance(value, tuple) else value
        )
    return out


def seed_summary(rows: Sequence[dict[str, object]], tolerance: int) -> list[dict[str, object]]:
    """Mean ± sample standard deviation over seeds of every setup's metrics, and its learned values per seed.

    Args:
        rows: the rows of :func:`run` (``seed`` in each).
        tolerance: the tolerance of the ``R@1_tol<t>`` column.

    Returns:
        One row per setup, in first-seen order: ``setup``, ``seeds`` (how many), each metric of
        :data:`SUMMARY_METRICS` as ``"m ± s"`` (``"m"`` for one seed or where every seed gave the same value),
        and ``learned``: the learned values of each seed, ``;``-separated.
    """
    names = list(dict.fromkeys(str(r["setup"]) for r in rows))
    out = []
    for name in names:
        group = [r for r in rows if r["setup"] == name]
        summary: dict[str, object] = {"setup": name, "seeds": len(group)}
        for metric in (m.format(t=tolerance) for m in SUMMARY_METRICS):
            values = [float(r[metric]) for r in group if r.get(metric) is not None]  # type: ignore[arg-type]
            if not values:
                continue
            t = torch.tensor(values, dtype=torch.float64)
            spread = float(t.std()) if len(values) > 1 else 0.0
            summary[metric] = f"{float(t.mean()):.3f}" + (f" ± {spread:.3f}" if spread > 0 else "")
        learned = [
            ", ".join(f"{k} {_short(r[k])}" for k in LEARNED if r.get(k) is not None)
            for r in group
            if r["trained"]
        ]
        summary["learned"] = "; ".join(v for v in learned if v)
        out.append(summary)
    return out


def paired_comparison(rows: Sequence[dict[str, object]], level: float = 0.95) -> list[dict[str, object]]:
    """Every setup's pooled Gardens Point pairs R@1 against the best other setup's, paired by query.

    Args:
        rows: the rows of :func:`run`, each with ``hits`` (per-query top-1 correctness on the
            ``training.eval_pairs`` splits); every setup run with the same seeds.
        level: the bootstrap interval's coverage.

    Returns:
        One row per setup: its R@1 (mean over seeds), the best other setup and its R@1, their ratio and its
        paired percentile bootstrap interval over queries (:func:`~illuminv_torch.evaluation.paired_ratio_interval`,
        hits averaged over seeds per query).
    """
    names = list(dict.fromkeys(str(r["setup"]) for r in rows if r.get("hits") is not None))
    hits = {n: torch.tensor([r["hits"] for r in rows if r["setup"] == n], dtype=torch.float64) for n in names}
    recall = {n: float(h.mean()) for n, h in hits.items()}
    out = []
    for name in names:
        others = [n for n in names if n != name]
        if not others:
            break
        best = max(others, key=recall.__getitem__)
        interval = paired_ratio_interval(hits[name], hits[best], level)
        out.append({
            "setup": name, "R@1": round(recall[name], 4), "best other": best, "other R@1": round(recall[best], 4),
            "ratio": round(interval.ratio, 3), "95% interval": f"[{interval.low:.3f}, {interval.high:.3f}]",
            "low": interval.low, "high": interval.high,
        })  # fmt: skip
    return out


def _short(value: object) -> str:
    if isinstance(value, list):
        return "(" + ", ".join(f"{float(v):.2f}" for v in value) + ")"
    return f"{float(value):.3g}" if isinstance(value, (int, float)) else str(value)


def run(
    config: dict[str, Any],
    info: DistInfo,
    only: Sequence[str] | None = None,
    rank_state: str | Path | None = None,
    seeds: Sequence[int] | None = None,
) -> list[dict[str, object]]:
    """Load the data once, then build, train and evaluate every setup of a loaded configuration, per seed.

    Args:
        config: a configuration from :func:`illuminv_torch.config.load_config`.
        info: this process's place in the run.
        only: restrict to these setup names.
        rank_state: a folder to save every rank's final ``state_dict`` and losses into
            (``<setup>.rank<r>.pt``), to check that distributed ranks agree.
        seeds: run every setup once with each of these ``training.seed`` values (the data, synthetic
            places included, is drawn once with ``training.seed``); ``None``: ``training.seed`` only.

    Returns:
        One result row per setup and seed (rank 0 also prints the table, with several seeds the mean ± std
        table of :func:`seed_summary`, and writes ``training.output``).

    Raises:
        ConfigError: invalid configuration, or ``only`` names an unknown setup.
    """
    options = training_options(config)
    setups = setup_entries(config)
    if only:
        unknown = sorted(set(only) - {s["name"] for s in setups})
        if unknown:
            raise ConfigError(f"unknown setup(s) {unknown}; the config has {[s['name'] for s in setups]}")
        setups = [s for s in setups if s["name"] in only]
    if options["threads"]:
        torch.set_num_threads(options["threads"])
    start = time.perf_counter()
    train, evaluation = load_data(options)
    pairs = load_gardens_point_pairs(options, train) if options["eval_pairs"] else []
    route = load_nordland(options, train) if options["eval_nordland"] else None
    tilde = load_tilde(options, train) if options["eval_tilde"] else None
    splits = [evaluation, *pairs] + ([route] if route is not None else [])
    angles = camera_angles(train, splits, options["angle_frames"]) if options["angle"] == "camera" else None
    if info.main:
        extra = f"; Nordland {route.name} ({len(route.query)} queries)" if route is not None else ""
        if pairs:
            extra += f"; {len(pairs)} Gardens Point pairs ({sum(len(p.query) for p in pairs)} queries)"
        if tilde is not None:
            extra += f"; TILDE d' on {sum(len(v) for v in tilde.images.values())} held-out frames"
        print(
            f"data: {len(train.images)} training images, {len(set(train.place.tolist()))} places; "
            f"evaluation {evaluation.name} ({len(evaluation.query)} queries){extra} "
            f"[{time.perf_counter() - start:.1f} s]",
            flush=True,
        )
        if angles is not None:
            print(
                "camera angles: " + ", ".join(f"{c} {a:.1f}" for c, a in zip(train.cameras, angles, strict=True))
            )
    rows: list[dict[str, object]] = []
    for seed in [options["seed"]] if seeds is None else list(seeds):
        seeded = {**options, "seed": int(seed)}
        for setup in setups:
            rows.append(
                _run_setup(setup, seeded, info, train, (evaluation, route, tilde, pairs), angles, rank_state)
            )
    if info.main:
        t = options["tolerance"]
        print(f"\nRecall on {evaluation.name} (reference->query):")
        print(markdown_table(rows, ["seed", *(c.format(t=t) for c in TABLE_COLUMNS)]))
        summary = seed_summary(rows, t) if seeds is not None and len(seeds) > 1 else None
        if summary is not None:
            print(f"Mean ± std over seeds {', '.join(map(str, seeds))}:")  # type: ignore[arg-type]
            metrics = [m.format(t=t) for m in SUMMARY_METRICS if any(m.format(t=t) in r for r in summary)]
            print(markdown_table(summary, ["setup", "seeds", *metrics, "learned"]))
        paired = paired_comparison(rows) if pairs else None
        if paired is not None:
            print("GP pairs R@1 of each setup against the best other (mean over seeds), 95 % paired bootstrap:")
            print(markdown_table(paired, ["setup", "R@1", "best other", "other R@1", "ratio", "95% interval"]))
        output = Path(options["output"])
        output.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "evaluation": evaluation.name,
            "nordland": None if route is None else route.name,
            "options": options,
            "seeds": [options["seed"]] if seeds is None else list(seeds),
            "camera_angles": None if angles is None else dict(zip(train.cameras, angles, strict=True)),
            "world_size": info.world_size,
            "total_s": round(time.perf_counter() - start, 1),
            "rows": rows,
            "summary": summary,
            "paired": paired,
        }
        output.write_text(json.dumps(payload, indent=2, default=_json_default) + "\n")
        print(f"wrote {output}")
    return rows


def _run_setup(
    setup: dict[str, Any],
    options: dict[str, Any],
    info: DistInfo,
    train: PlaceSet,
    splits: tuple[EvalSplit, EvalSplit | None, TildeSplit | None, Sequence[EvalSplit]],
    angles: Sequence[float] | None,
    rank_state: str | Path | None,
) -> dict[str, object]:
    """Build, train and evaluate one setup with ``options["seed"]``: its result row."""
    evaluation, route, tilde, pairs = splits
    t0 = time.perf_counter()
    row: dict[str, object] = {
        "setup": setup["name"],
        "seed": options["seed"],
        "backbone": setup["backbone"],
        "frontend": setup["frontend"],
        "trained": setup["train"],
    }
    if info.main:
        print(f"[{setup['name']}] seed {options['seed']}", flush=True)
    if setup["backbone"] == "zncc":
        metrics = _evaluate_zncc(setup, options, evaluation, angles)
        losses: list[float] = []
        values = _layer_values(build_frontend(setup, options, angles))
    else:
        model = build_model(setup, options, angles).to(info.device)
        steps = options["steps"] if setup["steps"] is None else setup["steps"]
        losses = train_model(model, train, {**options, "steps": steps}, info) if setup["train"] else []
        metrics = evaluate(model, evaluation, options["tolerance"], info.device)
        if route is not None:
            on_route = evaluate(model, route, options["tolerance"], info.device)
            metrics.update({"NL R@1": on_route["R@1"], "NL R@5": on_route["R@5"]})
        if tilde is not None:
            metrics["TILDE d'"] = tilde_separation(model, tilde, info.device)
        if pairs:
            hits = query_hits(model, pairs, info.device)
            metrics["GP pairs R@1"], metrics["hits"] = sum(hits) / len(hits), hits
        values = _layer_values(model.frontend)
        if rank_state is not None:
            folder = Path(rank_state)
            folder.mkdir(parents=True, exist_ok=True)
            torch.save(
                {"state_dict": model.state_dict(), "losses": losses, "layer": values},
                folder / f"{setup['name']}.rank{info.rank}.pt",
            )
    row.update(metrics)
    row["train_s"] = round(time.perf_counter() - t0, 1)
    if losses:
        tail = losses[-max(1, len(losses) // 10) :]
        row["final_loss"] = sum(tail) / len(tail)
    row.update(values)
    if info.main:
        print(f"  R@1 {row['R@1']:.3f}  R@5 {row['R@5']:.3f}  ({row['train_s']} s)", flush=True)
    return row


def _json_default(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (tuple, Path)):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def seed_list(text: str) -> list[int]:
    """``--seeds``: comma-separated integers >= 0 (an ``argparse`` type)."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts or not all(p.isdigit() for p in parts):
        raise argparse.ArgumentTypeError(
            f"--seeds must be comma-separated integers >= 0, e.g. 0,1,2; got {text!r}"
        )
    return [int(p) for p in parts]


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``python -m illuminv_torch.training.train``."""
    parser = argparse.ArgumentParser(
        prog="python -m illuminv_torch.training.train",
        description="Train and compare place-recognition setups with and without the illumination-invariant "
        "layer.",
    )
    parser.add_argument("--config", required=True, help="training YAML (e.g. configs/train.yaml)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a layer or training key (YAML value); repeatable",
    )
    parser.add_argument("--setups", default=None, help="comma-separated setup names to run (default: all)")
    parser.add_argument("--rank-state", default=None, help="folder for every rank's final state (DDP checks)")
    parser.add_argument(
        "--seeds",
        type=seed_list,
        default=None,
        help="comma-separated seeds: run every setup once per seed, then mean ± std",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for a configuration error, reported on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    info = init_distributed()
    try:
        config = apply_overrides(load_config(args.config), args.overrides)
        only = [s for s in args.setups.split(",") if s] if args.setups else None
        run(config, info, only, args.rank_state, args.seeds)
    except ConfigError as error:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 2
    finally:
        shutdown_distributed()
    return 0


if __name__ == "__main__":
    sys.exit(main())
