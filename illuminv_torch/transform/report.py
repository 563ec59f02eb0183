"""``transform_report.json``: what a ``transform`` job did, written into its output folder.

The report is written (atomically) when the job starts, with ``"status": "running"``, the settings and zero
counts, and again when it ends (by rank 0, with the merged counts of all ranks)::

    {
      "command": "transform",
      "status": "finished" | "finished with failures" | "stopped" | "interrupted" | "running",
      "settings": {"representation": ..., "config": ..., "resize": ..., "every": ..., "sequence": ...,
                   "inputs": [absolute paths]},
      "counts": {"total": N, "inputs": ..., "written": ..., "already_done": ..., "failed": ...},
      "failures": [{"input": path, "frame": index or null, "reason": text}, ...],
      "run": {"inputs": [...], "out": ..., "batch_size": ..., "workers": ..., "ranks": ..., "strict": ...,
              "seconds": ..., "images_per_second": ...},
      "versions": {"illuminv_torch": ..., "torch": ..., "opencv": ..., "numpy": ..., "python": ...}
    }

Statuses (the exit code of ``illuminv transform`` in brackets):

* ``finished`` (0): every input was written, now or by an earlier run (``already_done``).
* ``finished with failures`` (3): the job went through every input, and the ``failed`` ones are listed in
  ``failures`` with their reasons; nothing was written for them. Rerunning retries only those.
* ``stopped`` (2): ``--strict`` stopped the job at its first failure; the inputs after it were not read.
* ``interrupted`` (130): Ctrl-C stopped the job; the counts say how far it got (under torchrun, rank 0's
  share only). Rerunning the same command resumes it.
* ``running``: the job is running, or was killed without a chance to write (``kill -9``, power loss);
  rerunning the same command resumes it.

``counts.total`` is the number of inputs of the whole job (images, and the frames kept of each sequence; a
video's from its header, which may be approximate); ``inputs`` those handled, ``written + already_done +
failed``. ``settings`` is what decides the pixels of an output; a later run in the same folder with other
settings is refused (see :mod:`illuminv_torch.transform.job`). Failures are sorted by input and frame.
"""

from __future__ import annotations

import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from ..evaluation.outputs import write_json

__all__ = ["REPORT_NAME", "Tally", "read_settings", "versions", "write_report"]

REPORT_NAME = "transform_report.json"


@dataclass
class Tally:
    """One rank's counts and failures (merged across ranks with :meth:`merge`)."""

    total: int = 0
    inputs: int = 0
    written: int = 0
    already_done: int = 0
    failures: list[dict[str, Any]] = field(default_factory=list)
    stopped: str = ""
    interrupted: bool = False

    def fail(self, source: Path, frame: int | None, reason: str) -> None:
        self.inputs += 1
        self.failures.append({"input": str(source), "frame": frame, "reason": reason})

    @classmethod
    def merge(cls, parts: list[Tally]) -> Tally:
        out = cls(total=parts[0].total)
        for part in parts:
            out.inputs += part.inputs
            out.written += part.written
            out.already_done += part.already_done
            out.failures += part.failures
            out.stopped = out.stopped or part.stopped
        out.failures.sort(key=lambda f: (f["input"], -1 if f["frame"] is None else f["frame"]))
        return out

    @property
    def status(self) -> str:
        if self.interrupted:
            return "interrupted"
        if self.stopped:
            return "stopped"
        return "finished with failures" if self.failures else "finished"


def versions() -> dict[str, str]:
    """The versions that can change an output's bytes."""
    from .. import __version__

    return {
        "illuminv_torch": __version__,
        "torch": torch.__version__,
        "opencv": cv2.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def write_report(out: Path, settings: dict[str, Any], run: dict[str, Any], tally: Tally, status: str = "") -> Path:
    """Write ``out/transform_report.json`` with ``tally``'s counts, under ``status`` (default
    ``tally.status``; ``"running"`` when the job starts)."""
    report: dict[str, Any] = {"command": "transform", "status": status or tally.status, "settings": settings}
    report["counts"] = {
        "total": tally.total,
        "inputs": tally.inputs,
        "written": tally.written,
        "already_done": tally.already_done,
        "failed": len(tally.failures),
    }
    report["failures"] = tally.failures
    report["run"] = run
    report["versions"] = versions()
    return write_json(out / REPORT_NAME, report)


def read_settings(out: Path) -> dict[str, Any] | None:
    """The settings of the report in ``out``; ``None`` without a report, ``{}`` for an unreadable one."""
    path = out / REPORT_NAME
    if not path.is_file():
        return None
    try:
        settings = json.loads(path.read_text()).get("settings")
    except (OSError, ValueError, AttributeError):
        return {}
    return settings if isinstance(settings, dict) else {}
