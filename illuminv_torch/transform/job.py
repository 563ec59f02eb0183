"""A ``transform`` job: plan (list, check, shard), then stream inputs through the layer to 8-bit PNGs.

Planning reads no pixels: inputs are listed (:mod:`~illuminv_torch.transform.inputs`), and every check that
can refuse the job runs before the output folder is touched: missing inputs, clashing outputs, an exact
``--size`` that would change an input's aspect ratio (sizes from file headers (Pillow) and video headers
(OpenCV); each image keeps its own size by default, ``--width`` keeps its aspect ratio), and an output folder
that holds the outputs of other settings (representation or preset, resize, ``every``, ``sequence``, or other inputs: the
absolute paths given), or files this job would replace without a report of an earlier job (``--overwrite``
allows both). Resuming means running the same command: the batch size is not a setting, but a resumed
job is byte-identical to an uninterrupted one only with the same ``--batch-size``.

Running: the fixed list of *units* (batches of ``batch_size`` images in input order, and whole sequences) is
shared round robin between torchrun ranks (:class:`~illuminv_torch.transform.sharding.Ranks`). Images are
decoded by DataLoader workers, a sequence by one worker in frame order; outputs are written atomically
(:func:`~illuminv_torch.evaluation.outputs.write_png`). A batch is always the same set of images, in every
run and on every rank, so outputs are byte-identical whether the job runs at once, resumed, or on N ranks.

Resuming: a batch whose outputs all exist is skipped; a batch with a missing output is recomputed and only
its missing outputs are written. A sequence keeps ``sequence_state.json`` in its output folder (next
position, the tracked angle, done count, failures), written after each batch; a resumed sequence restarts at
the last recorded batch boundary with that angle (at most the one batch in flight when the job was killed is
computed again, and rewritten with the same bytes).

A file that cannot be decoded completely (truncated, corrupt, not an image), or that the layer cannot
transform, is recorded as a failure, nothing is written for it, and the job goes on (``strict=True`` stops at
the first one). Under ``strict`` with several ranks, the rank that met the failure stops; the others finish
their share. Ctrl-C (``KeyboardInterrupt``) writes the report with the status ``interrupted`` and this rank's
counts (no collective call: the other ranks may be gone) before it is raised again.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import torch
from PIL import Image

from ..data.errors import DatasetError
from ..data.io import Resize
from ..evaluation.outputs import write_json, write_png
from ..evaluation.uint8 import to_uint8
from .decode import Decoded, ImageBatches, SequenceFrames, loader
from .functions import BatchFunction, TransformFunction
from .inputs import FrameSequence, frame_name, list_inputs, video_info
from .report import REPORT_NAME, Tally, read_settings, write_report
from .sharding import Ranks

__all__ = ["EXIT_FAILED_INPUTS", "SEQUENCE_STATE", "JobOptions", "JobResult", "TransformJob"]

EXIT_FAILED_INPUTS = 3
"""Exit status of a job that finished but could not transform some inputs (listed in the report)."""

SEQUENCE_STATE = "sequence_state.json"

_STALE = re.compile(r"^\..+\.(png|json)\.[A-Za-z0-9_]+\.tmp$")
"""The temporary files of :func:`~illuminv_torch.evaluation.outputs.atomic_write_bytes` for this job's outputs."""

Progress = Callable[[Iterable[int], int, str], Iterable[int]]


@dataclass(frozen=True)
class JobOptions:
    """The command line of a job (see ``illuminv transform --help``) except what it computes: the inputs, the
    output folder and how the job reads, batches and writes. The function (``--representation`` or ``--config``)
    is the job's :class:`~illuminv_torch.transform.TransformFunction`."""

    inputs: tuple[str, ...]
    out: Path
    resize: Resize = None
    batch_size: int = 8
    workers: int = 2
    every: int = 1
    sequence: bool = False
    strict: bool = False
    overwrite: bool = False


@dataclass
class JobResult:
    """The merged outcome of all ranks; ``exit_code`` is 0, :data:`EXIT_FAILED_INPUTS`, or 2 when stopped."""

    tally: Tally
    seconds: float
    rank: int
    report: Path

    @property
    def exit_code(self) -> int:
        if self.tally.stopped:
            return 2
        return EXIT_FAILED_INPUTS if self.tally.failures else 0

    @property
    def images_per_second(self) -> float:
        return (self.tally.written + len(self.tally.failures)) / max(self.seconds, 1e-9)


def _header_shape(path: Path) -> tuple[int, int] | None:
    """An image file's ``(H, W)`` from its header; ``None`` when Pillow cannot tell (the decoder decides
    later)."""
    try:
        with Image.open(path) as image:
            width, height = image.size
    except Exception:  # noqa: BLE001 - an unreadable header only means "size unknown here"
        return None
    return height, width


@dataclass
class _Plan:
    """A rank's share: image batches (indices into the job's images) and sequences, with what ``--size``
    would distort and the files this job would replace without a report."""

    batches: list[list[int]] = field(default_factory=list)
    sequences: list[FrameSequence] = field(default_factory=list)
    distorted: list[tuple[int, str, tuple[int, int]]] = field(default_factory=list)
    taken: list[str] = field(default_factory=list)

    def check_size(self, order: int, source: Path, shape: tuple[int, int] | None, size: tuple[int, int]) -> None:
        """Record ``source`` (of ``shape``, from its header; ``None``: unknown, the decoder decides) when the
        exact ``size`` changes its aspect ratio by more than rounding one side: ``(h, w)`` scaled to
        ``(H, W)`` keeps it when ``H`` is within one pixel of ``h W / w`` or ``W`` within one of ``w H / h``,
        that is ``|H w - W h| < max(h, w)``."""
        if shape is not None and abs(size[0] * shape[1] - size[1] * shape[0]) >= max(shape):
            self.distorted.append((order, str(source), shape))


class TransformJob:
    """Plan a job (every check, on every rank, before the output folder is touched); :meth:`run` does it.

    Args:
        options: the job's options.
        function: the batch function (``None``: ``TransformFunction()``, the default layer's ``fused`` output).

    Raises:
        DatasetError: a bad input or output folder (see the module docstring); nothing is written then.
    """

    def __init__(self, options: JobOptions, function: TransformFunction | None = None) -> None:
        self.options = options
        self.function = function or TransformFunction()
        self.inputs = list_inputs(options.inputs, options.sequence)
        settings = {**self.function.settings, "resize": options.resize, "every": options.every}
        settings |= {"sequence": options.sequence, "inputs": [os.path.abspath(p) for p in options.inputs]}
        self.settings: dict[str, Any] = json.loads(json.dumps(settings))
        n = len(self.inputs.images)
        batches = [list(range(i, min(i + options.batch_size, n))) for i in range(0, n, options.batch_size)]
        units: list[tuple[str, int]] = [("images", k) for k in range(len(batches))]
        units += [("sequence", k) for k in range(len(self.inputs.sequences))]
        self.ranks = Ranks.start()
        planned = False
        try:
            self._plan = self._check(batches, self.ranks.shard(units))
            planned = True
        finally:
            if not planned:  # a refused job leaves the torchrun group at once
                self.ranks.close()

    def _check(self, batches: list[list[int]], units: list[tuple[str, int]]) -> _Plan:
        out, opts = self.options.out, self.options
        if out.exists() and not out.is_dir():
            raise DatasetError(f"output path exists and is not a folder: {out}")
        previous = read_settings(out) if out.is_dir() else None
        guard = previous is None and not opts.overwrite and out.is_dir()
        plan = _Plan()
        n = len(self.inputs.images)
        for kind, k in units:
            if kind == "images":
                plan.batches.append(batches[k])
                for i in batches[k]:
                    item = self.inputs.images[i]
                    if isinstance(opts.resize, tuple):
                        plan.check_size(i, item.path, _header_shape(item.path), opts.resize)
                    if guard and (out / item.output).exists():
                        plan.taken.append(str(out / item.output))
                continue
            seq = self.inputs.sequences[k]
            plan.sequences.append(seq)
            if isinstance(opts.resize, tuple):
                if seq.is_video:
                    info = video_info(seq.source)
                    plan.check_size(n + k, seq.source, None if info is None else info[1:], opts.resize)
                for frame in seq.frames[:: opts.every]:
                    plan.check_size(n + k, frame, _header_shape(frame), opts.resize)
            for name in (SEQUENCE_STATE, frame_name(0)):
                if guard and (out / seq.output / name).exists():
                    plan.taken.append(str(out / seq.output / name))
        parts = self.ranks.gather((plan.distorted, plan.taken))
        distorted = sorted(d for part, _ in parts for d in part)
        if distorted:
            _, source, (h, w) = distorted[0]
            height, width = opts.resize
            more = f" (and {len(distorted) - 1} more inputs)" if len(distorted) > 1 else ""
            raise DatasetError(
                f"--size {height}x{width} would distort {Path(source).name}{more}: it is {h}x{w} (H x W), "
                f"another aspect ratio; pass --width {width} to scale each image to that width keeping its "
                "aspect ratio, or neither --width nor --size to keep every image at its own size"
            )
        taken = sorted(t for _, part in parts for t in part)
        if taken:
            raise DatasetError(
                f"output folder {out} already holds {taken[0]} (and {len(taken) - 1} more this job would write) "
                "but no transform_report.json of an earlier job; pass --overwrite to replace them, "
                "or choose another --out"
            )
        if previous is not None and previous != self.settings and not opts.overwrite:
            keys = sorted(set(previous) | set(self.settings))
            changed = [k for k in keys if previous.get(k) != self.settings.get(k)]
            diff = "; ".join(f"{k}: {previous.get(k)!r} there, {self.settings.get(k)!r} now" for k in changed)
            raise DatasetError(
                f"output folder {out} holds the outputs of other settings ({diff}); pass --overwrite to "
                "replace them, or choose another --out"
            )
        return plan

    @property
    def rank(self) -> int:
        return self.ranks.rank

    def _run_info(self) -> dict[str, Any]:
        o = self.options
        return {
            "inputs": [str(p) for p in o.inputs],
            "out": str(o.out),
            "batch_size": o.batch_size,
            "workers": o.workers,
            "ranks": self.ranks.world,
            "strict": o.strict,
            "overwrite": o.overwrite,
        }

    def run(self, progress: Progress, log: TextIO | None = None) -> JobResult:
        """Transform this rank's share, merge the counts, and (rank 0) write the final report.

        Args:
            progress: ``progress(items, total, desc)`` drawing a bar over the items (one per input); used on
                rank 0 only.
            log: where failures are announced as they happen (default stderr).

        Returns:
            The merged result of all ranks.
        """
        out, log = self.options.out, log or sys.stderr
        tally = Tally(total=self._total())
        start = time.monotonic()
        try:
            self.ranks.barrier()  # every rank has read the earlier report before rank 0 replaces it
            if self.rank == 0:
                self._remove_stale_temporaries()
                write_report(out, self.settings, self._run_info(), tally, status="running")
            self.ranks.barrier()
            start = time.monotonic()
            steps = self._steps(tally, log)
            total = sum(len(b) for b in self._plan.batches) + sum(self._frames(s) for s in self._plan.sequences)
            desc = f"transform {self.function.label}"
            try:
                for _ in progress(steps, total, desc) if self.rank == 0 else steps:
                    pass
            except KeyboardInterrupt:
                tally.interrupted = True
                if self.rank == 0:
                    result = JobResult(tally, time.monotonic() - start, self.rank, out / REPORT_NAME)
                    write_report(out, self.settings, self._timed_info(result), tally)
                    print(
                        f"illuminv transform: interrupted after {tally.inputs} of {tally.total} inputs "
                        f"({tally.written} written now); rerun the same command to resume; report {result.report}",
                        file=log,
                        flush=True,
                    )
                raise
            merged = Tally.merge(self.ranks.gather(tally))
            result = JobResult(merged, time.monotonic() - start, self.rank, out / REPORT_NAME)
            if self.rank == 0:
                write_report(out, self.settings, self._timed_info(result), merged)
            return result
        finally:
            self.ranks.close()

    def _timed_info(self, result: JobResult) -> dict[str, Any]:
        info = {**self._run_info(), "seconds": round(result.seconds, 3)}
        return info | {"images_per_second": round(result.images_per_second, 2)}

    def _total(self) -> int:
        """The inputs of the whole job (all ranks): images, and frames kept of each sequence (of a video, from
        its header, which may be approximate)."""
        return len(self.inputs.images) + sum(self._frames(s) for s in self.inputs.sequences)

    def _remove_stale_temporaries(self) -> None:
        """Delete what a killed run left of its atomic writes (``.<name>.<random>.tmp`` next to the outputs;
        no rank is writing yet)."""
        out = self.options.out
        folders = {out} | {out / i.output.parent for i in self.inputs.images}
        folders |= {out / s.output for s in self.inputs.sequences}
        for folder in sorted(folders):
            if folder.is_dir():
                for path in folder.iterdir():
                    if _STALE.match(path.name) and path.is_file():
                        path.unlink(missing_ok=True)

    def _frames(self, seq: FrameSequence) -> int:
        every = self.options.every
        if not seq.is_video:
            return (len(seq.frames) + every - 1) // every
        info = video_info(seq.source)
        return 0 if info is None else (info[0] + every - 1) // every

    def _fail(self, tally: Tally, source: Path, frame: int | None, reason: str, log: TextIO) -> bool:
        """Record a failure; True when the job must stop (``strict``)."""
        tally.fail(source, frame, reason)
        print(f"illuminv transform: failed ({len(tally.failures)} so far): {reason}", file=log, flush=True)
        if self.options.strict:
            tally.stopped = reason
        return self.options.strict

    def _apply(self, fn: BatchFunction, decoded: list[Decoded], name: Callable[[Decoded], str]) -> list[Any]:
        """Outputs (``(1, H, W)`` tensors) or failure reasons, per decoded image, in order; images of one size
        go through ``fn`` together (consecutive runs, so a sequence keeps its order)."""
        results: list[Any] = []
        run: list[Decoded] = []
        for d in [*decoded, None]:
            if run and (d is None or d.image.shape != run[0].image.shape):
                try:
                    results += list(fn(torch.stack([r.image for r in run])))
                except (RuntimeError, ValueError):  # find which image the layer refuses; the others go on
                    for r in run:
                        try:
                            results += list(fn(r.image[None]))
                        except (RuntimeError, ValueError) as exc:
                            results.append(f"cannot transform {name(r)}: {exc}")
                run = []
            if d is not None:
                run.append(d)
        return results

    def _steps(self, tally: Tally, log: TextIO) -> Iterator[int]:
        """Do this rank's share, yielding once per input (for the progress bar)."""
        out, opts = self.options.out, self.options
        resume = not opts.overwrite
        images = self.inputs.images
        todo = []
        for batch in self._plan.batches:
            if resume and all((out / images[i].output).exists() for i in batch):
                tally.inputs += len(batch)
                tally.already_done += len(batch)
                yield from batch
            else:
                todo.append(batch)
        dataset = ImageBatches([item.path for item in images], todo, opts.resize)
        for decoded in loader(dataset, min(opts.workers, len(todo))):
            good = []
            for d in decoded:
                if d.image is None:
                    if self._fail(tally, images[d.key].path, None, d.reason, log):
                        return
                    yield d.key
                else:
                    good.append(d)
            for d, rep in zip(good, self._apply(self.function.images, good, lambda d: str(images[d.key].path))):
                target = out / images[d.key].output
                if isinstance(rep, str):
                    if self._fail(tally, images[d.key].path, None, rep, log):
                        return
                elif resume and target.exists():
                    tally.inputs += 1
                    tally.already_done += 1
                else:
                    write_png(target, to_uint8(rep))
                    tally.inputs += 1
                    tally.written += 1
                yield d.key
        for seq in self._plan.sequences:
            if not (yield from self._sequence(seq, tally, log)):
                return

    def _sequence(self, seq: FrameSequence, tally: Tally, log: TextIO) -> Iterator[int]:
        """One sequence, from its saved state when resuming; returns False when the job must stop."""
        out, opts = self.options.out / seq.output, self.options
        state_path = out / SEQUENCE_STATE
        state: dict[str, Any] = {"next": 0, "done": 0, "failures": [], "tracker": None, "complete": False}
        if not opts.overwrite and state_path.is_file():
            state = json.loads(state_path.read_text())
        tally.inputs += state["done"]
        tally.already_done += state["done"]
        yield from range(state["done"])
        for f in state["failures"]:
            tally.fail(Path(f["input"]), f["frame"], f["reason"])
        if opts.strict and state["failures"]:
            tally.stopped = state["failures"][0]["reason"]
            return False
        if state["complete"]:
            return True
        fn = self.function.sequence(state["tracker"])
        frames = SequenceFrames(
            seq.source if seq.is_video else None,
            seq.frames,
            opts.every,
            state["next"],
            opts.batch_size,
            opts.resize,
        )

        def source(d: Decoded) -> Path:
            return seq.source if seq.is_video else seq.frames[d.key]

        def name(d: Decoded) -> str:
            return f"frame {d.key} of {seq.source}"

        seen = state["next"] > 0
        for decoded in loader(frames, min(opts.workers, 1)):
            seen = True
            good = []
            for d in decoded:
                if d.image is None:
                    frame = None if d.key < 0 else d.key
                    state["failures"].append({"input": str(source(d)), "frame": frame, "reason": d.reason})
                    if self._fail(tally, source(d), frame, d.reason, log):
                        return False
                    yield d.key
                else:
                    good.append(d)
            for d, rep in zip(good, self._apply(fn, good, name)):
                if isinstance(rep, str):
                    state["failures"].append({"input": str(source(d)), "frame": d.key, "reason": rep})
                    if self._fail(tally, source(d), d.key, rep, log):
                        return False
                else:
                    write_png(out / frame_name(d.key), to_uint8(rep))
                    tally.inputs += 1
                    tally.written += 1
                    state["done"] += 1
                yield d.key
            state["next"] += len(decoded)
            state["tracker"] = fn.tracking_state()
            write_json(state_path, state)
        if not seen and seq.is_video:
            reason = f"no frame could be decoded from video file {seq.source}"
            state["failures"].append({"input": str(seq.source), "frame": None, "reason": reason})
            if self._fail(tally, seq.source, None, reason, log):
                return False
        state["complete"] = True
        write_json(state_path, state)
        return True
