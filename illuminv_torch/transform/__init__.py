"""``illuminv transform`` as a dataset-scale job: streaming, resumable, sharded over torchrun, video-aware.

The contract (``illuminv transform IN... -o OUT``):

* **Streaming**: inputs are listed (no pixels read), decoded by ``--workers N`` DataLoader processes, batched
  (``--batch-size``), transformed and written as they come; memory does not grow with the number of files.
* **Sizes**: each image keeps its own size; ``--width W`` scales each to width ``W`` keeping its aspect ratio;
  an exact ``--size HxW`` that would change an input's aspect ratio (beyond rounding one side) is refused.
* **Failures**: an input that does not decode completely (truncated JPEG or PNG, corrupt, not an image) or
  cannot be transformed is recorded (input, frame, reason), nothing is written for it, and the job goes on;
  ``OUT/transform_report.json`` holds the status, the counts, the failures, the settings and the versions
  (:mod:`.report`). ``--strict`` stops at the first failure.
* **Exit status**: 0 every input written (or already done; status ``finished``); 3 (:data:`EXIT_FAILED_INPUTS`)
  the job went through every input but some failed (``finished with failures``); 2 bad input or usage, refused
  output folder, or ``--strict`` stopped (``stopped``); 1 an output could not be written (disk full); 130
  Ctrl-C (``interrupted``, the report written with the counts so far before exiting).
* **Crash-safe, resumable**: outputs are written atomically (temporary file, then rename); after a crash or
  ``kill -9`` the same command finishes the job without recomputing completed outputs, with byte-identical
  results and no temporary file left. An output folder whose report holds other settings (representation,
  config, ``--width``/``--size``, ``--every``, ``--sequence``) is refused unless ``--overwrite`` (which
  recomputes and rewrites every output of this job; files the new job does not write are left alone); a
  folder with files this job would write but no report is refused likewise.
* **torchrun**: ``torchrun --nproc_per_node N --no-python illuminv transform IN -o OUT`` (or
  ``torchrun ... -m illuminv_torch transform ...``): each rank takes a disjoint, deterministic share (batches and
  sequences round robin, torch.distributed with gloo), rank 0 merges the report; outputs are byte-identical to
  one process.
* **Video**: a video file OpenCV decodes (:data:`~illuminv_torch.transform.inputs.VIDEO_SUFFIXES`), or with
  ``--sequence`` a folder of frames, is one sequence: frames in order, the invariant angle tracked across them
  (``tracking="sequence"``), one ``<index>.png`` per frame (``000000.png``, the frame's index), every
  ``--every K``-th frame.
* **Layout**: one folder gives ``OUT/<stem>.png``; several inputs mirror their paths below their common folder
  (``day/ night/`` -> ``OUT/day/``, ``OUT/night/``); a clash of two inputs is refused before anything is written.

Modules: :mod:`.inputs` (listing, layout), :mod:`.decode` (DataLoader datasets), :mod:`.functions` (the batch
function), :mod:`.sharding` (ranks), :mod:`.report` (the report), :mod:`.job` (planning, running, resuming).
"""

from .functions import TransformFunction
from .inputs import VIDEO_SUFFIXES, list_inputs
from .job import EXIT_FAILED_INPUTS, JobOptions, JobResult, TransformJob
from .report import REPORT_NAME

__all__ = [
    "EXIT_FAILED_INPUTS",
    "REPORT_NAME",
    "VIDEO_SUFFIXES",
    "JobOptions",
    "JobResult",
    "TransformFunction",
    "TransformJob",
    "list_inputs",
]
