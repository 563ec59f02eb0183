"""Training and evaluation images, cached in memory as small tensors, and the place-balanced batch sampler.

Real data (``training.data: real``): the Gardens Point ``train_traverses`` (default ``day_left`` and
``day_right``), frames ``train_frames`` (frame ``i`` of every traverse is place ``i``), plus the TILDE webcams, each camera cut into
``tilde_tiles`` fixed tiles — a camera is pixel-aligned, so one tile over all its frames (day, dusk, night,
fog) is one place. Evaluation: ``eval_reference`` -> ``eval_query`` on ``eval_frames``, kept apart from the
training frames. Synthetic data (``training.data: synthetic``) has the same structure for tests and notebooks.

Images are cached at ``size + 2 * pad`` so that training can crop with jitter (evaluation takes the centre).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F

from ..data import ImageSequence, gardens_point_root, nordland, tilde_cameras

__all__ = [
    "EvalSplit",
    "PlaceSet",
    "TildeSplit",
    "load_data",
    "load_gardens_point_pairs",
    "load_nordland",
    "load_tilde",
    "sample_batch",
    "synthetic_data",
]


@dataclass
class PlaceSet:
    """Training images with their place labels.

    Attributes:
        images: RGB in ``[0, 1]``, :math:`(N, 3, H, W)`.
        place: place index of each image, :math:`(N,)`.
        camera: camera index of each image (into ``cameras``), :math:`(N,)`.
        sequence: traverse index of each place's source, :math:`(N,)`: two different places of one
            traverse closer than ``negative_ignore`` frames are not used as negatives.
        position: frame position within the traverse, :math:`(N,)`.
        source: source name of each place (``"gardens_point"``, ``"tilde"``, ``"synthetic"``), per place.
        cameras: camera names.
    """

    images: torch.Tensor
    place: torch.Tensor
    camera: torch.Tensor
    sequence: torch.Tensor
    position: torch.Tensor
    source: list[str]
    cameras: list[str]


@dataclass
class EvalSplit:
    """A held-apart query/reference pair.

    Attributes:
        name: report label (``reference->query``).
        reference: reference RGB images, :math:`(N_r, 3, H, W)`.
        query: query RGB images, :math:`(N_q, 3, H, W)`.
        ground_truth: reference index of each query, :math:`(N_q,)`.
        reference_camera: camera index (into the training :attr:`PlaceSet.cameras`) of the references.
        query_camera: camera index of the queries.
    """

    name: str
    reference: torch.Tensor
    query: torch.Tensor
    ground_truth: torch.Tensor
    reference_camera: int
    query_camera: int


# ``training.tilde_train_frames`` -> the first frame of the every-2nd-frame subset trained on (``all``: every
# frame); TILDE's :math:`d'` evaluation takes the other parity (:func:`load_tilde`).
_TILDE_PARITY: dict[str, int] = {"odd": 1, "even": 0}


def _resize(images: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return F.interpolate(images, size=size, mode="area").clamp_(0.0, 1.0)


def load_data(options: dict[str, Any]) -> tuple[PlaceSet, EvalSplit]:
    """Load the training set and evaluation split described by a ``training`` section (real or synthetic).

    Args:
        options: validated training options (:func:`illuminv_torch.config.training_options`).

    Returns:
        ``(train, evaluation)``.

    Raises:
        illuminv_torch.data.DatasetError: a dataset folder is missing.
        ValueError: the frame ranges overlap or exceed the traverses.
    """
    if options["data"] == "synthetic":
        return synthetic_data(options)
    root = Path(options["data_root"])
    h, w = options["size"]
    pad = options["pad"]
    cache = (h + 2 * pad, w + 2 * pad)
    (t0, t1), (e0, e1) = options["train_frames"], options["eval_frames"]
    if t0 < e1 and e0 < t1:
        raise ValueError(f"training.train_frames {[t0, t1]} and training.eval_frames {[e0, e1]} overlap")
    gp = gardens_point_root(root / "gardens_point")
    cameras: list[str] = []
    images, place, camera, sequence, position, source = [], [], [], [], [], []

    def traverse(name: str, frames: range, setting: str) -> torch.Tensor:
        return _traverse(gp, name, frames, setting, cache)

    for name in options["train_traverses"]:
        cameras.append(f"gardens_point/{name}")
        images.append(traverse(name, range(t0, t1), "train_frames"))
        place += list(range(t1 - t0))
        camera += [len(cameras) - 1] * (t1 - t0)
        sequence += [0] * (t1 - t0)
        position += list(range(t0, t1))
    source += ["gardens_point"] * (t1 - t0)
    rows, cols = options["tilde_tiles"]
    for cam_name, seq in tilde_cameras(root / "webcam_tilde", options["tilde_cameras"]).items():
        cameras.append(f"tilde/{cam_name}")
        parity = _TILDE_PARITY.get(options["tilde_train_frames"])
        if parity is not None:
            seq = seq.subset(range(parity, len(seq), 2))
        frames = seq.load((rows * cache[0], cols * cache[1]))
        for r in range(rows):
            for c in range(cols):
                tile = frames[:, :, r * cache[0] : (r + 1) * cache[0], c * cache[1] : (c + 1) * cache[1]]
                images.append(tile)
                place += [len(source)] * len(tile)
                camera += [len(cameras) - 1] * len(tile)
                sequence += [len(source)] * len(tile)
                position += [0] * len(tile)
                source.append("tilde")
    train = PlaceSet(
        torch.cat(images),
        torch.tensor(place),
        torch.tensor(camera),
        torch.tensor(sequence),
        torch.tensor(position),
        source,
        cameras,
    )
    ref_name, query_name = options["eval_reference"], options["eval_query"]
    frames = range(e0, e1)
    images = {name: _traverse(gp, name, frames, "eval_frames", cache) for name in (ref_name, query_name)}
    return train, _gardens_point_split(train, ref_name, query_name, images, frames)


def _traverse(gp: Path, name: str, frames: range, setting: str, cache: tuple[int, int]) -> torch.Tensor:
    """Frames ``frames`` of the Gardens Point traverse ``name`` at the cache size (``setting`` names the option
    that chose them, for the error)."""
    seq = ImageSequence.from_folder(gp / name)
    if frames.stop > len(seq):
        raise ValueError(
            f"Gardens Point {name} has {len(seq)} frame(s) but training.{setting} "
            f"{[frames.start, frames.stop]} reaches frame {frames.stop - 1}; "
            f"its end must be at most {len(seq)}"
        )
    return seq.subset(frames).load(cache)


def _gardens_point_split(
    train: PlaceSet, ref_name: str, query_name: str, images: dict[str, torch.Tensor], frames: range
) -> EvalSplit:
    """``ref_name`` -> ``query_name`` on ``frames`` of the loaded traverses ``images``; traverses not trained on
    are appended to ``train.cameras``."""
    split_cams = []
    for name in (ref_name, query_name):
        key = f"gardens_point/{name}"
        if key not in train.cameras:
            train.cameras.append(key)
        split_cams.append(train.cameras.index(key))
    return EvalSplit(
        f"{ref_name}->{query_name} frames {frames.start}-{frames.stop - 1}",
        images[ref_name],
        images[query_name],
        torch.arange(len(frames)),
        split_cams[0],
        split_cams[1],
    )


def load_gardens_point_pairs(options: dict[str, Any], train: PlaceSet) -> list[EvalSplit]:
    """One held-apart split per ``[reference, query]`` pair of ``training.eval_pairs``, on ``eval_frames``.

    Together they give many more queries than the single ``eval_reference -> eval_query`` split (four pairs of
    the three traverses: 400 queries for 100 frames), so that a paired comparison of two setups can resolve
    a few queries' difference (:func:`~illuminv_torch.evaluation.paired_ratio_interval`).

    Args:
        options: validated training options with ``eval_pairs`` set.
        train: the training set (its ``cameras`` list is extended by traverses not trained on).

    Returns:
        The splits, in the order of ``eval_pairs``; ground truth is frame identity. Each traverse is read once,
        and the splits that use it share its tensor.
    """
    h, w = options["size"]
    cache = (h + 2 * options["pad"], w + 2 * options["pad"])
    gp = gardens_point_root(Path(options["data_root"]) / "gardens_point")
    frames = range(*options["eval_frames"])
    names = dict.fromkeys(name for pair in options["eval_pairs"] for name in pair)
    images = {name: _traverse(gp, name, frames, "eval_frames", cache) for name in names}
    return [_gardens_point_split(train, ref, query, images, frames) for ref, query in options["eval_pairs"]]


@dataclass
class TildeSplit:
    """Held-out TILDE frames for place separation: each fixed camera is one place.

    Attributes:
        images: camera index (into the training :attr:`PlaceSet.cameras`) -> its frames of the parity not
            trained on (even-numbered for ``tilde_train_frames: odd``, odd-numbered for ``even``), whole,
            resized to the training cache size, RGB :math:`(N_c, 3, H, W)`.
    """

    images: dict[int, torch.Tensor]


def load_nordland(options: dict[str, Any], train: PlaceSet) -> EvalSplit:
    """Nordland summer (references) -> winter (queries), one half of the route (``training.nordland_half``:
    ``second``, the held-out half, by default; ``first``, the project's tuning half), every
    ``training.nordland_step``-th frame.

    No Nordland frame is ever trained on. The 64 x 32 thumbnails
    are resized to the training cache size (``size + 2 * pad``). The two seasons are appended to
    ``train.cameras`` (``nordland/summer``, ``nordland/winter``), so that a per-camera layer estimates their
    angles from these frames (an unsupervised, per-camera quantity).

    Args:
        options: validated training options.
        train: the training set (its ``cameras`` list is extended).

    Returns:
        The split; ground truth is frame identity.
    """
    h, w = options["size"]
    cache = (h + 2 * options["pad"], w + 2 * options["pad"])
    pairs = nordland(Path(options["data_root"]) / "nordland_64x32")
    half = len(pairs.query) // 2
    step = options["nordland_step"]
    first, stop = (0, half) if options["nordland_half"] == "first" else (half, len(pairs.query))
    pick = list(range(first, stop, step))
    split_cams = []
    for season in ("summer", "winter"):
        train.cameras.append(f"nordland/{season}")
        split_cams.append(len(train.cameras) - 1)
    return EvalSplit(
        f"summer->winter frames {first}-{stop - 1} every {step}",
        pairs.reference.subset(pick).load(cache),
        pairs.query.subset(pick).load(cache),
        torch.arange(len(pick)),
        split_cams[0],
        split_cams[1],
    )


def load_tilde(options: dict[str, Any], train: PlaceSet) -> TildeSplit:
    """The frames of the training TILDE cameras that training does not see, whole, for :math:`d'`: the
    even-numbered ones for ``tilde_train_frames: odd``, the odd-numbered ones for ``even`` (see
    :class:`TildeSplit`).

    Args:
        options: validated training options (``tilde_train_frames`` ``odd`` or ``even``, so that these frames
            are unseen).
        train: the training set (its cameras ``tilde/<name>``).

    Returns:
        The split.

    Raises:
        ValueError: ``tilde_train_frames`` is ``all``.
    """
    if options["tilde_train_frames"] not in _TILDE_PARITY:
        raise ValueError(
            f"load_tilde needs training.tilde_train_frames odd or even, got {options['tilde_train_frames']!r} "
            "(then every TILDE frame is a training image)"
        )
    h, w = options["size"]
    cache = (h + 2 * options["pad"], w + 2 * options["pad"])
    root = Path(options["data_root"]) / "webcam_tilde"
    held = 1 - _TILDE_PARITY[options["tilde_train_frames"]]
    return TildeSplit(
        {
            train.cameras.index(f"tilde/{name}"): seq.subset(range(held, len(seq), 2)).load(cache)
            for name, seq in tilde_cameras(root, options["tilde_cameras"]).items()
        }
    )


def _smooth_noise(generator: torch.Generator, channels: int, size: tuple[int, int], cells: int) -> torch.Tensor:
    coarse = torch.rand(1, channels, cells, max(2, round(cells * size[1] / size[0])), generator=generator)
    return F.interpolate(coarse, size=size, mode="bicubic", align_corners=False)[0]


def _lit(texture: torch.Tensor, generator: torch.Generator, dark: bool) -> torch.Tensor:
    """One view of a place texture under a random illuminant, exposure and shadow (``dark``: night-like)."""
    u = lambda lo, hi, n=1: lo + (hi - lo) * torch.rand(n, generator=generator)
    _, h, w = texture.shape
    gain = u(0.15, 0.35) if dark else u(0.7, 1.1)
    tint = u(0.8, 1.2, 3).view(3, 1, 1)
    yy, xx = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-1, 1, w), indexing="ij")
    theta = float(u(0, 2 * math.pi))
    edge = torch.sigmoid(8.0 * (xx * math.cos(theta) + yy * math.sin(theta) - float(u(-0.5, 0.5))))
    shadow = 1.0 - float(u(0.4, 0.7)) * edge
    shift = (
        int(torch.randint(-2, 3, (1,), generator=generator)),
        int(torch.randint(-2, 3, (1,), generator=generator)),
    )
    view = texture.roll(shift, dims=(1, 2)) * gain * tint * shadow
    return view.clamp(0.0, 1.0)


def synthetic_data(options: dict[str, Any]) -> tuple[PlaceSet, EvalSplit]:
    """Synthetic places: colour textures seen under random illuminants, exposures and cast shadows.

    Two thirds of ``synthetic_places`` are training places with ``synthetic_images_per_place`` views each;
    the rest are evaluation places, a bright shadow-free reference and a dark, shadowed query each. One camera.

    Args:
        options: validated training options (uses ``size``, ``pad``, ``synthetic_places``,
            ``synthetic_images_per_place`` and ``seed``).

    Returns:
        ``(train, evaluation)``.
    """
    generator = torch.Generator().manual_seed(options["seed"])
    h, w = options["size"]
    size = (h + 2 * options["pad"], w + 2 * options["pad"])
    n = options["synthetic_places"]
    n_train = max(2, (2 * n) // 3)
    textures = [
        (0.2 + 0.7 * (0.6 * _smooth_noise(generator, 3, size, 4) + 0.4 * _smooth_noise(generator, 3, size, 12)))
        for _ in range(n)
    ]
    k = options["synthetic_images_per_place"]
    images = torch.stack([_lit(textures[p], generator, dark=i % 2 == 1) for p in range(n_train) for i in range(k)])
    place = torch.arange(n_train).repeat_interleave(k)
    train = PlaceSet(
        images,
        place,
        torch.zeros_like(place),
        place.clone(),
        torch.zeros_like(place),
        ["synthetic"] * n_train,
        ["synthetic"],
    )
    held = range(n_train, n)
    evaluation = EvalSplit(
        "synthetic day->night",
        torch.stack([_lit(textures[p], generator, dark=False) for p in held]),
        torch.stack([_lit(textures[p], generator, dark=True) for p in held]),
        torch.arange(len(held)),
        0,
        0,
    )
    return train, evaluation


def sample_batch(
    train: PlaceSet,
    places_per_batch: dict[str, int],
    images_per_place: int,
    generator: torch.Generator,
    rank: int = 0,
    world_size: int = 1,
) -> torch.Tensor:
    """Indices of one place-balanced batch: ``places_per_batch[source]`` places per source, ``K`` images each.

    Every rank draws the same global batch from the same generator state and keeps its share of the places
    (``places[rank::world_size]``), so the ranks of a distributed run see disjoint parts of one batch.

    Args:
        train: the training set.
        places_per_batch: number of places drawn from each source (a source absent from ``train`` is an error).
        images_per_place: images drawn per place (without replacement where the place has enough).
        generator: the random state (advanced identically on every rank).
        rank: this process's rank.
        world_size: number of processes.

    Returns:
        Image indices into ``train.images``, grouped by place.

    Raises:
        ValueError: a source is unknown or has fewer places than asked for.
    """
    available: dict[str, list[int]] = {}
    for p, src in enumerate(train.source):
        available.setdefault(src, []).append(p)
    chosen: list[int] = []
    for src, count in places_per_batch.items():
        if count == 0:
            continue
        pool = available.get(src, [])
        if count > len(pool):
            raise ValueError(
                f"training.places_per_batch.{src} = {count} but the data has {len(pool)} places from {src!r} "
                f"(sources: {', '.join(sorted(available))})"
            )
        pick = torch.randperm(len(pool), generator=generator)[:count]
        chosen += [pool[int(i)] for i in pick]
    order = torch.randperm(len(chosen), generator=generator)
    chosen = [chosen[int(i)] for i in order]
    out = []
    for i, p in enumerate(chosen):
        members = (train.place == p).nonzero().flatten()
        if len(members) >= images_per_place:
            pick = members[torch.randperm(len(members), generator=generator)[:images_per_place]]
        else:
            pick = members[torch.randint(len(members), (images_per_place,), generator=generator)]
        if i % world_size == rank:
            out.append(pick)
    return torch.cat(out)
