"""The ``illuminv`` command line: ``transform``, ``eval-vpr``, ``eval-match``, ``eval-shadow``, ``representations``,
``demo`` and ``calibrate``.

Every subcommand checks its inputs (folders, files, sizes, representation names) before it creates or writes
anything, writes each output file atomically (temporary file, then ``os.replace``), and reports a bad input
as ``illuminv <subcommand>: error: <message>`` on stderr with exit code 2, like argparse.

Output folders: an existing ``--out`` folder is reused; files of the same name are overwritten (each one
atomically, so a reader sees the old or the new file, never a half-written one), other files are left alone.
An evaluation is not resumed: rerunning it redoes (and rewrites) every output. ``transform`` is a resumable
dataset job instead (broken inputs reported with exit code 3, resume after a crash, settings guard, torchrun,
video): see :mod:`illuminv_torch.transform`. An output folder that cannot be
created (e.g. a path under a regular file) is a bad input (exit code 2); a file that cannot be written later
(disk full) exits with code 1; Ctrl-C (``KeyboardInterrupt``) stops the run with
``illuminv <subcommand>: interrupted`` and exit code 130, leaving the files already written complete and no
temporary file behind.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

    from .data import ImageSequence, PlaceRecognitionPairs
    from .data.io import Resize

# Only the standard library is imported at module level (``illuminv --help`` needs no torch); each command imports
# what it needs when it runs. See docs/performance.md, Core and applications.

__all__ = ["build_parser", "main"]

VPR_COLUMNS = (
    "representation",
    "descriptor",
    "R@1",
    "R@5",
    "R@10",
    "R@1_tol{t}",
    "R@5_tol{t}",
    "R@10_tol{t}",
    "AUC",
    "AUC_tol{t}",
    "R@100P",
)
SEPARATION_COLUMNS = (
    "representation",
    "descriptor",
    "d_prime",
    "mean_within",
    "std_within",
    "mean_between",
    "std_between",
)
MATCH_COLUMNS = (
    "representation",
    "criterion",
    "pairs",
    "matches",
    "good",
    "good_per_pair",
    "good_fraction",
    "median_good",
)


DESCRIPTOR_NAMES: tuple[str, ...] = ("thumbnail", "patchnorm", "hog")
"""The ``--descriptors`` choices: the keys of :data:`illuminv_torch.evaluation.DESCRIPTORS` (a test keeps them
equal), spelled out so that the parser needs no torch import."""


DEMO_DEFAULTS: tuple[str, ...] = ("raw", "stretch", "clahe", "nu", "nu_clahe", "fused", "keypoint", "paper")
"""What ``illuminv demo`` compares without ``--representations``: :data:`illuminv_torch.evaluation.demo.
DEMO_REPRESENTATIONS` (a test keeps them equal), spelled out so that the parser needs no torch import."""


class CommandError(Exception):
    """A user error detected by a subcommand, reported argparse-style."""


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
        if h <= 0 or w <= 0:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be HxW with positive integers, got {text!r}") from None
    return h, w


def _int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: an integer ``>= low`` (``--batch-size 0`` crashed, ``-1`` wrote nothing)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def _finite_float(low: float, high: float = float("inf"), open_low: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite float in ``[low, high]`` (``(low, high]`` with ``open_low``)."""
    interval = f"{'(' if open_low else '['}{low:g}, {high:g}]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number in {interval}, got {text!r}") from None
        if not (math.isfinite(value) and (value > low if open_low else value >= low) and value <= high):
            raise argparse.ArgumentTypeError(f"must be a finite number in {interval}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


def _range(text: str) -> tuple[int, int]:
    try:
        a, b = (int(v) for v in text.split(":"))
        if not 0 <= a < b:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"range must be START:STOP with 0 <= START < STOP, got {text!r}"
        ) from None
    return a, b


def _resize(args: argparse.Namespace) -> Resize:
    return args.size if getattr(args, "size", None) else getattr(args, "width", None)


def _existing_out(out: Path) -> None:
    """Check ``out`` and create it (whether an existing folder may be reused is each command's decision)."""
    if out.exists() and not out.is_dir():
        raise CommandError(f"output path exists and is not a folder: {out}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f"cannot create output folder {out}: {exc.strerror or exc}") from exc


# ---------------------------------------------------------------- transform


def _transform(args: argparse.Namespace) -> int:
    """Plan the job (every check before anything is written), create the output folder, run, summarise."""
    from .evaluation.progress import plural, progress
    from .transform import JobOptions, TransformFunction, TransformJob

    if args.config is None:
        check_representations([args.representation])
    function = TransformFunction(args.representation, args.config)
    options = JobOptions(
        inputs=tuple(args.inputs),
        out=args.out,
        resize=_resize(args),
        batch_size=args.batch_size,
        workers=args.workers,
        every=args.every,
        sequence=args.sequence,
        strict=args.strict,
        overwrite=args.overwrite,
    )
    job = TransformJob(options, function)
    _existing_out(args.out)
    result = job.run(lambda items, total, desc: progress(items, total, desc=desc, stream=sys.stderr))
    t = result.tally
    if result.rank == 0:
        print(
            f"{t.status}: wrote {plural(t.written, 'image')} to {args.out} ({t.already_done} already done, "
            f"{len(t.failures)} failed, of {t.inputs} inputs) in {result.seconds:.1f} s, "
            f"{result.images_per_second:.1f} images/s; report {result.report}"
        )
    if t.stopped:
        raise CommandError(f"{t.stopped} (--strict: stopped at the first failure; see {result.report})")
    return result.exit_code


# ---------------------------------------------------------------- datasets


def _vpr_pairs(args: argparse.Namespace) -> PlaceRecognitionPairs:
    from .data import gardens_point, nordland, paired_folders, pairs_from_csv

    if args.dataset == "gardens_point":
        pairs = gardens_point(
            _need(args.root, "--root"), args.reference or "day_right", args.query or "night_right"
        )
    elif args.dataset == "nordland":
        pairs = nordland(_need(args.root, "--root"), args.reference or "summer", args.query or "winter")
    elif args.dataset == "folders":
        pairs = paired_folders(_need(args.reference, "--reference"), _need(args.query, "--query"))
    elif args.dataset == "csv":
        pairs = pairs_from_csv(_need(args.pairs, "--pairs"))
    else:  # argparse's --dataset choices leave only tilde, which both callers handle before calling this
        raise AssertionError(
            f"internal error: _vpr_pairs has no query/reference pairs for --dataset {args.dataset!r}; "
            "its caller (eval-vpr, eval-match) must handle that dataset first"
        )
    if args.queries:
        a, b = args.queries
        if b > len(pairs.query):
            raise CommandError(f"--queries {a}:{b} exceeds the {len(pairs.query)} queries of {pairs.name}")
        pairs = pairs.subset(list(range(a, b)))
    return pairs


def _need(value: object, flag: str) -> str:
    if not value:
        raise CommandError(f"this dataset needs {flag}")
    return str(value)


def _settings(args: argparse.Namespace) -> dict[str, object]:
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k != "func"}


# ---------------------------------------------------------------- eval-vpr


def _eval_vpr(args: argparse.Namespace) -> int:
    from .data import DatasetError
    from .evaluation import markdown_table, represent, score_vpr
    from .evaluation.figures import plot_pr_curves, plot_similarity
    from .evaluation.outputs import safe_name, write_csv, write_json
    from .evaluation.progress import progress

    check_representations(args.representations)
    start = time.monotonic()
    if args.dataset == "tilde":
        return _eval_separation(args, start)
    pairs = _vpr_pairs(args)
    query = pairs.query.load(_resize(args))
    reference = pairs.reference.load(_resize(args))
    if query.shape[2:] != reference.shape[2:]:
        raise DatasetError(
            f"query images are {query.shape[3]}x{query.shape[2]} but reference images are "
            f"{reference.shape[3]}x{reference.shape[2]} after resizing; pass --width or --size"
        )
    results = []
    n_images = len(query) + len(reference)
    reps = args.representations
    for r in progress(reps, len(reps) * n_images, f"eval-vpr {pairs.name}", sys.stderr, count=lambda _: n_images):
        rq, rr = represent(r, query), represent(r, reference)
        results += [score_vpr(rq, rr, pairs.ground_truth, r, d, args.tolerance) for d in args.descriptors]
    rows = [res.row() for res in results]
    _existing_out(args.out)
    write_csv(args.out / "vpr.csv", rows)
    for res in results:
        tag = f"{safe_name(res.representation)}_{res.descriptor}"
        plot_similarity(
            res.similarity,
            args.out / f"similarity_{tag}.png",
            f"{pairs.name} {res.representation} ({res.descriptor})",
        )
    for d in args.descriptors:
        curves = {r.representation: r.pr for r in results if r.descriptor == d}
        plot_pr_curves(curves, args.out / f"pr_{d}.png", f"{pairs.name}, {d}, exact ground truth")
    meta = {
        "command": "eval-vpr",
        "dataset": pairs.name,
        "queries": len(pairs.query),
        "references": len(pairs.reference),
        "image_size": list(query.shape[2:]),
        "seconds": round(time.monotonic() - start, 1),
        "settings": _settings(args),
        "results": rows,
    }
    write_json(args.out / "metrics.json", meta)
    columns = [c.format(t=args.tolerance) for c in VPR_COLUMNS]
    print(
        f"{pairs.name}: {len(pairs.query)} queries, {len(pairs.reference)} references, "
        f"images {tuple(query.shape[2:])}"
    )
    print(markdown_table(rows, columns))
    return 0


def _load_cameras(args: argparse.Namespace) -> dict[str, tuple[ImageSequence, torch.Tensor]]:
    from .data import tilde_cameras

    cams = tilde_cameras(_need(args.root, "--root"), args.cameras)
    return {name: (seq, seq.load(_resize(args))) for name, seq in cams.items()}


def _eval_separation(args: argparse.Namespace, start: float) -> int:
    from .evaluation import markdown_table, place_separation, represent
    from .evaluation.figures import plot_separation, plot_similarity
    from .evaluation.outputs import safe_name, write_csv, write_json
    from .evaluation.progress import progress

    cams = _load_cameras(args)
    images = {name: imgs for name, (_, imgs) in cams.items()}
    results = []
    n_images, reps = sum(len(imgs) for imgs in images.values()), args.representations
    for r in progress(reps, len(reps) * n_images, "eval-vpr tilde", sys.stderr, count=lambda _: n_images):
        reps = {name: represent(r, imgs) for name, imgs in images.items()}
        results += [place_separation(reps, r, d, precomputed=True) for d in args.descriptors]
    rows = [res.row() for res in results]
    _existing_out(args.out)
    write_csv(args.out / "separation.csv", rows)
    for d in args.descriptors:
        sub = [r for r in results if r.descriptor == d]
        plot_separation(
            {r.representation: (r.within, r.between) for r in sub},
            {r.representation: r.d_prime for r in sub},
            args.out / f"separation_{d}.png",
            f"TILDE {', '.join(cams)}: within vs between camera ZNCC ({d})",
        )
    for res in results:
        plot_similarity(
            res.similarity,
            args.out / f"similarity_{safe_name(res.representation)}_{res.descriptor}.png",
            f"TILDE {res.representation} ({res.descriptor})",
            "image",
            "image",
        )
    meta = {
        "command": "eval-vpr",
        "dataset": "tilde",
        "cameras": {n: len(s) for n, (s, _) in cams.items()},
        "seconds": round(time.monotonic() - start, 1),
        "settings": _settings(args),
        "results": rows,
    }
    write_json(args.out / "metrics.json", meta)
    print(f"TILDE place separation, cameras {', '.join(f'{n} ({len(s)})' for n, (s, _) in cams.items())}")
    print(markdown_table(rows, SEPARATION_COLUMNS))
    return 0


# ---------------------------------------------------------------- eval-match


def _match_sets(
    args: argparse.Namespace,
) -> list[tuple[str, ImageSequence, ImageSequence, list[tuple[int, int]], str]]:
    """(label, sequence A, sequence B, index pairs, geometry) groups to match."""
    from .data import DatasetError, tilde_cameras, tilde_night_day_split

    if args.dataset == "tilde":
        groups = []
        for name, seq in tilde_cameras(_need(args.root, "--root"), args.cameras).items():
            night, day = tilde_night_day_split(name, seq)
            if not night or not day:
                continue
            step = max(1, len(day) // args.max_day) if args.max_day else 1
            day = day[args.day_offset :: step][: args.max_day or None]
            a, b = seq.subset(night), seq.subset(day)
            groups.append((name, a, b, [(i, j) for i in range(len(night)) for j in range(len(day))], "identity"))
        if not groups:
            raise DatasetError(
                f"no TILDE camera under {args.root} has both listed night frames and daytime frames"
            )
        return groups
    pairs = _vpr_pairs(args)
    if args.step > 1:
        pairs = pairs.subset(list(range(0, len(pairs.query), args.step)))
    n_ref = len(pairs.reference)
    ref = pairs.reference.subset([(g + args.wrong_place_offset) % n_ref for g in pairs.ground_truth.tolist()])
    geometry = args.geometry or ("identity" if args.dataset == "folders" else "fundamental")
    return [(pairs.name, ref, pairs.query, [(i, i) for i in range(len(pairs.query))], geometry)]


def _eval_match(args: argparse.Namespace) -> int:
    import torch

    from .data import DatasetError
    from .evaluation import evaluate_matching, markdown_table
    from .evaluation.figures import draw_matches
    from .evaluation.outputs import safe_name, write_csv, write_json
    from .evaluation.progress import progress

    check_representations(args.representations)
    start = time.monotonic()
    groups = _match_sets(args)
    loaded = []
    for label, a, b, idx, geometry in groups:
        ia, ib = a.load(_resize(args)), b.load(_resize(args))
        if ia.shape[2:] != ib.shape[2:]:
            raise DatasetError(
                f"{label}: the two image sets differ in size after resizing; pass --width or --size"
            )
        loaded.append((label, a, b, ia, ib, idx, geometry))
    jobs = [(spec, g) for spec in args.representations for g in loaded]
    per_spec: dict[str, list[tuple[tuple, object]]] = {s: [] for s in args.representations}
    total = sum(len(g[5]) for _, g in jobs)  # image pairs: g[5] holds a job's index pairs
    for spec, g in progress(
        jobs, total, "eval-match", sys.stderr, count=lambda job: len(job[1][5]), unit="image pair"
    ):
        label, a, b, ia, ib, idx, geometry = g
        per_spec[spec].append((g, evaluate_matching(ia, ib, idx, spec, geometry, args.tolerance, args.ratio)))
    rows, pair_rows = [], []
    for spec, items in per_spec.items():
        n_pairs = sum(len(r.pairs) for _, r in items)
        n_match = sum(len(p.matches) for _, r in items for p in r.pairs)
        n_good = sum(p.num_good for _, r in items for p in r.pairs)
        goods = sorted(p.num_good for _, r in items for p in r.pairs)
        rows.append(
            {
                "representation": spec,
                "criterion": items[0][1].criterion,
                "pairs": n_pairs,
                "matches": n_match,
                "good": n_good,
                "good_per_pair": n_good / max(n_pairs, 1),
                "good_fraction": n_good / n_match if n_match else 0.0,
                "median_good": float(torch.tensor(goods, dtype=torch.float64).median()) if goods else 0.0,
            }
        )
        for g, r in items:
            label, a, b = g[0], g[1], g[2]
            for p in r.pairs:
                pair_rows.append(
                    {
                        "representation": spec,
                        "set": label,
                        "image_a": a.paths[p.pair[0]].name,
                        "image_b": b.paths[p.pair[1]].name,
                        "keypoints_a": p.matches.keypoints_a,
                        "keypoints_b": p.matches.keypoints_b,
                        "matches": len(p.matches),
                        "good": p.num_good,
                    }
                )
    _existing_out(args.out)
    write_csv(args.out / "matches.csv", rows)
    write_csv(args.out / "matches_per_pair.csv", pair_rows)
    for spec, items in per_spec.items():
        g, r = items[0]
        p = r.pairs[0]
        draw_matches(r.images_a[p.pair[0]], r.images_b[p.pair[1]], p, args.out / f"matches_{safe_name(spec)}.png")
    meta = {
        "command": "eval-match",
        "dataset": args.dataset,
        "sets": [g[0] for g in groups],
        "seconds": round(time.monotonic() - start, 1),
        "settings": _settings(args),
        "results": rows,
    }
    write_json(args.out / "metrics.json", meta)
    print(
        f"{args.dataset} matching, sets {', '.join(g[0] for g in groups)}, images {tuple(loaded[0][3].shape[2:])}"
    )
    print(markdown_table(rows, MATCH_COLUMNS))
    return 0


# ---------------------------------------------------------------- shadow band


def _eval_shadow(args: argparse.Namespace) -> int:
    from .evaluation import markdown_table
    from .evaluation.outputs import write_csv, write_json
    from .evaluation.shadow_band import shadow_band_table

    check_representations(args.representations)
    start = time.monotonic()
    rows = []
    for folder in args.root:
        rows += shadow_band_table(folder, args.pairs, args.representations, args.width)
    _existing_out(args.out)
    write_csv(args.out / "shadow_band.csv", rows)
    write_json(
        args.out / "metrics.json",
        {
            "command": "eval-shadow",
            "seconds": round(time.monotonic() - start, 1),
            "settings": {**_settings(args), "root": [str(r) for r in args.root]},
            "results": rows,
        },
    )
    print(f"shadow band effect size |mean lit - mean shadow| / pooled std (<= 0.5: no band), labels {args.pairs}")
    print(markdown_table(rows, list(rows[0])))
    return 0


# ---------------------------------------------------------------- representations


def _representations(args: argparse.Namespace) -> int:
    from .evaluation.representations import available_representations, describe_representation, keys_text

    for name in available_representations():
        print(f"{name:12s} {describe_representation(name)}\n{'':12s} takes {keys_text(name)}")
    return 0


# ---------------------------------------------------------------- demo


def _demo(args: argparse.Namespace) -> int:
    from .evaluation.demo import DEMO_REPRESENTATIONS, run_demo

    representations = args.representations or list(DEMO_REPRESENTATIONS)
    check_representations(representations)
    sample = Path(args.sample) if args.sample else Path(__file__).resolve().parent / "sample_data"
    _existing_out(args.out)
    report = run_demo(sample, args.out, representations)
    print(f"wrote {report}")
    return 0


# ---------------------------------------------------------------- parser


def _calibrate(args: argparse.Namespace) -> int:
    from .calibrate import run_calibrate

    return run_calibrate(args)


def build_parser() -> argparse.ArgumentParser:
    """The ``illuminv`` argument parser (one sub-parser per subcommand)."""
    parser = argparse.ArgumentParser(
        prog="illuminv",
        description="Illumination-invariant images (Shakeri & Zhang, IROS 2016): transform and evaluate.",
        epilog="Representations (-r, --representations): a name with optional arguments, name:key=value,... "
        "(e.g. nu:lam=0.005); 'illuminv representations' lists the names and their keys. For eval-match, "
        "detect+describe (e.g. nu+mu) detects on one and describes on the other.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def resize_opts(p: argparse.ArgumentParser, width: int | None, size_help: str) -> None:
        g = p.add_mutually_exclusive_group()
        default = f"default {width}" if width else "default: each image at its own size"
        g.add_argument(
            "--width",
            type=_int_at_least(1),
            default=width,
            help=f"scale each image to this width, keeping its aspect ratio ({default})",
        )
        g.add_argument("--size", type=_size, metavar="HxW", help=size_help)

    def dataset_opts(p: argparse.ArgumentParser, choices: Sequence[str]) -> None:
        p.add_argument(
            "--dataset",
            required=True,
            choices=choices,
            help="gardens_point, nordland or tilde under --root; folders: --reference and --query folders whose "
            "files of one name show one place; csv: --pairs",
        )
        p.add_argument("--root", type=Path, help="dataset folder (gardens_point, nordland, tilde)")
        p.add_argument("--reference", help="reference traverse name (gardens_point, nordland) or folder (folders)")
        p.add_argument("--query", help="query traverse name or folder")
        p.add_argument("--pairs", type=Path, help="CSV with query,reference columns (csv)")
        p.add_argument("--cameras", nargs="+", help="TILDE camera folders (default: all)")
        p.add_argument("--queries", type=_range, help="only queries START:STOP (e.g. 100:200)")
        p.add_argument("--out", type=Path, required=True, help="output folder")

    t = sub.add_parser(
        "transform",
        help="images, videos or folders -> invariant images (8-bit PNG) on disk, resumable",
        description="Write one 8-bit PNG per input image (OUT/<stem>.png; several inputs mirror their folders "
        "below their common folder) and per video frame (OUT/<video stem>/<index>.png), streaming, with the "
        "invariant angle tracked across the frames of a video (or of a folder with --sequence). Each image keeps "
        "its own size (--width W: its own aspect ratio at width W). Every output is written atomically "
        "(temporary file, then rename). A file that does not decode completely (truncated, corrupt, not an "
        "image) is a failure: nothing is written for it, it is listed with its reason in "
        "OUT/transform_report.json, and the job goes on. The report's status: finished (exit 0), finished with "
        "failures (exit 3), stopped (--strict, exit 2), interrupted (Ctrl-C, exit 130), running (in progress, or "
        "killed); always with counts. Resume: rerunning the same command after a crash or Ctrl-C finishes the "
        "job and skips completed outputs; an output folder of other settings, or with files of these names but "
        "no report, is refused unless --overwrite. Other exit statuses: 2 bad input or refused output folder, "
        "1 a write failed. Under torchrun (torchrun --nproc_per_node N --no-python illuminv transform ...) the "
        "ranks share the inputs and write the same bytes as one process.",
    )
    t.add_argument("inputs", nargs="+", help="image files, video files and/or folders of them")
    t.add_argument("-o", "--out", type=Path, required=True, help="output folder")
    t.add_argument("-r", "--representation", default="fused", help="representation spec (default fused)")
    t.add_argument(
        "--config",
        type=Path,
        help="a layer preset, by name (paper, robot_tracking, ...) or YAML path, instead of --representation",
    )
    t.add_argument("--batch-size", type=_int_at_least(1), default=8, help="images per batch (default 8)")
    t.add_argument(
        "--workers", type=_int_at_least(0), default=2, help="decoding processes (default 2; 0: in this one)"
    )
    t.add_argument(
        "--every", type=_int_at_least(1), default=1, help="sequences: transform every K-th frame (default 1)"
    )
    t.add_argument(
        "--sequence", action="store_true", help="read each input folder's images as one sequence of frames"
    )
    t.add_argument("--strict", action="store_true", help="stop at the first input that fails (exit 2)")
    t.add_argument(
        "--overwrite", action="store_true", help="recompute and replace outputs of other settings or origin"
    )
    resize_opts(t, None, "exact size HxW; refused if it would change an input's aspect ratio (beyond rounding)")
    t.set_defaults(func=_transform)

    v = sub.add_parser(
        "eval-vpr",
        help="place recognition (Recall@K, PR/AUC) or TILDE place separation (d')",
        description="Score each representation at night-to-day (or any query-to-reference) place recognition: "
        "every query's whole-image descriptor (--descriptors) is compared with every reference's by ZNCC; writes "
        "OUT/vpr.csv (Recall@1/5/10 exact and within --tolerance frames, PR AUC, recall at 100% precision), "
        "OUT/metrics.json, a similarity matrix per representation and PR curves. With --dataset tilde (no "
        "ground-truth pairs) it writes OUT/separation.csv instead: d', how far apart the within-camera and "
        "between-camera similarities are.",
    )
    dataset_opts(v, ("gardens_point", "nordland", "folders", "csv", "tilde"))
    v.add_argument(
        "--representations",
        nargs="+",
        default=["raw", "stretch", "clahe", "nu", "fused"],
        metavar="SPEC",
        help="representation specs to compare ('illuminv representations' lists them; "
        "default raw stretch clahe nu fused)",
    )
    v.add_argument(
        "--descriptors",
        nargs="+",
        default=["thumbnail"],
        choices=DESCRIPTOR_NAMES,
        help="whole-image descriptors (default thumbnail)",
    )
    v.add_argument(
        "--tolerance", type=_int_at_least(0), default=2, help="frames either side for the tolerant metrics (default 2)"
    )
    resize_opts(v, 320, "exact working size HxW (stretches images of another aspect ratio)")
    v.set_defaults(func=_eval_vpr)

    m = sub.add_parser(
        "eval-match",
        help="SIFT matching: correct matches (TILDE) or RANSAC inliers",
        description="Detect and match SIFT keypoints on each representation (Lowe --ratio) between image pairs "
        "and count the good matches: on TILDE (fixed webcams) a match is correct when its two points are within "
        "--tolerance pixels (each night frame against --max-day daytime frames of its camera); on traverses "
        "(gardens_point, nordland, folders, csv) a good match is a RANSAC inlier of --geometry. Writes "
        "OUT/matches.csv (totals and the median per pair), OUT/matches_per_pair.csv, OUT/metrics.json and one "
        "match drawing per representation.",
    )
    dataset_opts(m, ("tilde", "gardens_point", "nordland", "folders", "csv"))
    m.add_argument(
        "--representations",
        nargs="+",
        default=["raw", "stretch", "clahe", "nu", "nu+mu", "fused"],
        metavar="SPEC",
        help="representation specs to compare; detect+describe (e.g. nu+mu) detects on one and describes on the "
        "other (default raw stretch clahe nu nu+mu fused)",
    )
    m.add_argument(
        "--geometry",
        choices=("identity", "fundamental", "homography"),
        help="how a match is judged (default identity for tilde/folders, fundamental otherwise)",
    )
    m.add_argument(
        "--tolerance",
        type=_finite_float(0.0, open_low=True),
        default=3.0,
        help="pixel tolerance (correct match / RANSAC; default 3)",
    )
    m.add_argument(
        "--ratio", type=_finite_float(0.0, 1.0, open_low=True), default=0.8, help="Lowe ratio (default 0.8)"
    )
    m.add_argument("--max-day", type=_int_at_least(0), default=4, help="TILDE: daytime frames per camera (0: all)")
    m.add_argument(
        "--day-offset",
        type=_int_at_least(0),
        default=0,
        help="TILDE: first of the evenly spaced daytime frames (1 gives a disjoint tuning set)",
    )
    m.add_argument(
        "--wrong-place-offset",
        type=int,
        default=0,
        help="traverses: pair each query with the reference OFFSET frames later (a wrong-place control "
        "that measures the RANSAC inlier floor; 0: the true place)",
    )
    m.add_argument("--step", type=_int_at_least(1), default=10, help="traverses: match every STEP-th query")
    resize_opts(m, 640, "exact working size HxW (stretches images of another aspect ratio)")
    m.set_defaults(func=_eval_match)

    e = sub.add_parser(
        "eval-shadow",
        help="shadow band left in each representation: effect size on labelled shadow photos",
        description="Measure how much of a cast shadow each representation leaves: on photos with labelled lit "
        "and shadowed points of one surface (--pairs), the effect size |mean lit - mean shadow| / pooled std "
        "(0.5 or less: no visible band). Writes OUT/shadow_band.csv and OUT/metrics.json and prints the table.",
    )
    e.add_argument("--root", type=Path, nargs="+", required=True, help="folders of shadow photos")
    e.add_argument("--pairs", type=Path, required=True, help="JSON labels (tests/data/shadow_pairs.json)")
    e.add_argument(
        "--representations",
        nargs="+",
        default=["nu", "shadow_free", "fused", "paper"],
        metavar="SPEC",
        help="representation specs to measure (default nu shadow_free fused paper)",
    )
    e.add_argument("--width", type=_int_at_least(1), help="resize every photo to this width (default: as stored)")
    e.add_argument("--out", type=Path, required=True, help="output folder")
    e.set_defaults(func=_eval_shadow)

    r = sub.add_parser(
        "representations",
        help="list the representation names and the key=value arguments each takes",
        description="List every representation name that -r/--representation(s) accept, what it computes, and "
        "the key=value arguments it takes (name:key=value,...).",
    )
    r.set_defaults(func=_representations)

    d = sub.add_parser(
        "demo",
        help="run on the bundled sample and write a Markdown report with figures",
        description="Compare representations on the bundled sample (100 Gardens Point places by day and by "
        "night, TILDE webcam frames, two shadow photos): night-to-day place recognition, TILDE place separation "
        "and SIFT matches; writes OUT/report.md with its figures and OUT/metrics.json.",
    )
    d.add_argument("--out", type=Path, required=True, help="output folder")
    d.add_argument("--sample", type=Path, help="sample folder (default: the bundled sample_data)")
    d.add_argument(
        "--representations",
        nargs="+",
        metavar="SPEC",
        help=f"representation specs to compare (default {' '.join(DEMO_DEFAULTS)})",
    )
    d.set_defaults(func=_demo)

    c = sub.add_parser(
        "calibrate",
        help="frames of one camera -> a layer preset with its invariant angle (YAML)",
        description="Estimate one camera's invariant angle from several of its frames and write a layer preset "
        "(fixed_angle: ...) that --config and IlluminationInvariant.from_config load. Written atomically.",
    )
    c.add_argument("frames", nargs="*", help="image files of one camera (same size)")
    c.add_argument("-o", "--out", type=Path, required=True, help="the preset to write, e.g. camera.yaml")
    c.add_argument(
        "--no-prior",
        action="store_true",
        help="plain entropy search, without the sRGB angle prior (for linear or raw-sensor frames)",
    )
    c.set_defaults(func=_calibrate)
    return parser


def check_representations(specs: Sequence[str]) -> None:
    """Run every representation spec of a command on a tiny image, so that an unknown or unusable one fails
    before any work (the command line's ``-r`` / ``--representations``).

    Args:
        specs: representation specs (``"fused"``, ``"nu:lam=4"``), or matching specs ``"detect+describe"``.

    Raises:
        CommandError: a spec is unknown, malformed or unusable (the message names it and why); the command line
            reports it as a usage error.
    """
    import torch

    from .evaluation import represent, split_matching_spec

    ramp = torch.linspace(0.1, 0.9, 24 * 32).view(1, 1, 24, 32)
    probe = torch.cat([ramp, ramp.flip(-1), ramp.flip(-2)], dim=1)
    for spec in specs:
        for part in dict.fromkeys(split_matching_spec(spec)):
            try:
                represent(part, probe)
            except (ValueError, TypeError, ImportError, AttributeError) as exc:
                raise CommandError(f"representation {part!r} is not usable: {exc}") from exc


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``illuminv`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    Bad input (missing folders, unreadable or mixed-size images, unknown representations, an output folder
    that cannot be created) prints ``illuminv <command>: error: <message>`` on stderr and returns 2; argparse
    usage errors exit with 2; a failure to write an output file returns 1; Ctrl-C returns 130; ``transform``
    returns 3 when it finished but some inputs failed (listed in its ``transform_report.json``).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    from .data import DatasetError  # after parsing: --help exits above without importing torch

    try:
        return int(args.func(args))
    except (DatasetError, CommandError) as exc:
        print(f"illuminv {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"illuminv {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"illuminv {args.command}: error: cannot write output: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
