"""``illuminv transform`` as a dataset-scale job, through ``subprocess`` on real files.

Broken inputs reported, ``kill -9`` then resume byte-identical, changed settings refused, torchrun shards
identical to one process, videos as tracked sequences, flat memory, several input folders mirrored.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from illuminv_torch import IlluminationInvariant
from illuminv_torch.cli import main
from illuminv_torch.evaluation import to_uint8

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": ""}
CLI = [sys.executable, "-m", "illuminv_torch", "transform"]
# The same command with Python's Ctrl-C handler installed first: a process started with SIGINT ignored (as some
# test runners' workers are, and children inherit it) would otherwise never see the interrupt it is sent.
INTERRUPTIBLE_CLI = [
    sys.executable,
    "-c",
    (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv[0] = 'illuminv'; runpy.run_module('illuminv_torch', run_name='__main__')"
    ),
    "transform",
]


def _scene(seed: int, h: int = 48, w: int = 64) -> np.ndarray:
    """A smooth colour scene with a shadow-like dark band (BGR uint8), different for every seed."""
    rng = np.random.default_rng(seed)
    x = np.mgrid[0:h, 0:w][1].astype(np.float64)
    waves = [0.4 + 0.3 * np.sin(x / (5 + c + rng.uniform(0, 4)) + rng.uniform(0, 6)) for c in range(3)]
    base = np.stack(waves, -1)
    base *= np.where((x + rng.uniform(-20, 20) > w / 2)[..., None], 0.45, 1.0)
    return np.clip(base * 255 + rng.normal(0, 4, (h, w, 3)), 5, 250).astype(np.uint8)


def _images(folder: Path, n: int, h: int = 48, w: int = 64, start: int = 0) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(start, start + n):
        path = folder / f"img{i:04d}.png"
        cv2.imwrite(str(path), _scene(zlib.crc32(f"{folder.name}{i}".encode()), h, w))
        paths.append(path)
    return paths


def _video(path: Path, frames: int = 30, h: int = 48, w: int = 64) -> list[np.ndarray]:
    """An MJPG .avi of a scene panning right; returns the frames as OpenCV decodes them (BGR)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (w, h))
    scene = _scene(7, h, 2 * w)
    for t in range(frames):
        writer.write(np.ascontiguousarray(scene[:, t : t + w]))
    writer.release()
    capture, decoded = cv2.VideoCapture(str(path)), []
    while True:
        ok, frame = capture.read()
        if not ok:
            return decoded
        decoded.append(frame)


def _run(*args: object, spawn: bool = False) -> subprocess.CompletedProcess[str]:
    """``illuminv transform ARGS`` in a fresh process (``spawn``: the acceptance runs), else in this one through
    :func:`illuminv_torch.cli.main` with stdout/stderr captured (same code path, no interpreter start)."""
    if spawn:
        command = [*CLI, *map(str, args)]
        return subprocess.run(command, capture_output=True, text=True, timeout=120, env=ENV, check=False)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["transform", *map(str, args)])
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def _files(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` except the report (its timings differ), by relative path."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != "transform_report.json"
    }


def _signal_after(inputs: Path, out: Path, args: list[str], outputs: int, sig: int) -> subprocess.Popen[str]:
    """Start ``illuminv transform INPUTS -o OUT ARGS`` in its own process group and send ``sig`` to the group
    (the job and its decoding workers, as a terminal's Ctrl-C does) once ``outputs`` PNGs exist below ``out``."""
    job = subprocess.Popen(
        [*INTERRUPTIBLE_CLI, str(inputs), "-o", str(out), *args],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while job.poll() is None and time.monotonic() < deadline and len(list(out.rglob("*.png"))) < outputs:
        time.sleep(0.005)
    if job.poll() is None:
        os.killpg(job.pid, sig)
    return job


def _report(folder: Path) -> dict:
    return json.loads((folder / "transform_report.json").read_text())


def _luma(bgr: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.float64)


def test_a_corrupt_file_is_reported_and_every_readable_input_written(tmp_path: Path) -> None:
    paths = _images(tmp_path / "in", 120)
    (tmp_path / "in" / "img0060b.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    done = _run(
        tmp_path / "in", "-o", tmp_path / "out", "-r", "raw", "--batch-size", "16", "--workers", "2", spawn=True
    )
    assert done.returncode == 3, done.stderr[-2000:]
    outputs = sorted(p.name for p in (tmp_path / "out").glob("*.png"))
    assert outputs == [p.with_suffix(".png").name for p in paths]
    report = _report(tmp_path / "out")
    assert report["status"] == "finished with failures"
    assert report["counts"] == {"total": 121, "inputs": 121, "written": 120, "already_done": 0, "failed": 1}
    assert [f["input"] for f in report["failures"]] == [str(tmp_path / "in" / "img0060b.jpg")]
    assert "cannot read image file (not an image, or corrupt)" in report["failures"][0]["reason"]
    assert report["settings"]["representation"] == "raw" and report["versions"]["torch"] == torch.__version__
    assert "failed (1 so far): cannot read image file" in done.stderr  # announced while it runs
    assert "wrote 120 images" in done.stdout and "1 failed" in done.stdout and "images/s" in done.stdout
    # each output is its own input: raw is a monotone stretch of the luma, so it correlates with the source's
    # luma and not with a neighbour's
    for k in (0, 59, 61, 119):
        out = cv2.imread(str(tmp_path / "out" / paths[k].with_suffix(".png").name), cv2.IMREAD_UNCHANGED)
        assert out.shape == (48, 64) and out.dtype == np.uint8
        own = np.corrcoef(out.ravel(), _luma(cv2.imread(str(paths[k]))).ravel())[0, 1]
        other = np.corrcoef(out.ravel(), _luma(cv2.imread(str(paths[(k + 1) % 120]))).ravel())[0, 1]
        assert own > 0.99 and other < 0.95


def test_strict_stops_at_the_first_failure(tmp_path: Path) -> None:
    _images(tmp_path / "in", 3)
    (tmp_path / "in" / "img0001b.png").write_bytes(b"\x89PNG broken")
    done = _run(tmp_path / "in", "-o", tmp_path / "out", "-r", "raw", "--batch-size", "1", "--strict")
    assert done.returncode == 2
    assert "illuminv transform: error: cannot read image file (not an image, or corrupt)" in done.stderr
    assert "img0001b.png" in done.stderr and "(--strict: stopped at the first failure; see" in done.stderr
    report = _report(tmp_path / "out")
    assert report["status"] == "stopped" and report["counts"]["failed"] == 1
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == ["img0000.png", "img0001.png"]


def test_kill_9_at_any_moment_then_rerun_is_complete_and_byte_identical(tmp_path: Path) -> None:
    _images(tmp_path / "in", 40)
    _video(tmp_path / "in" / "clip.avi", 24)
    args = ["-r", "fused", "--batch-size", "3", "--workers", "1"]
    assert _run(tmp_path / "in", "-o", tmp_path / "ref", *args).returncode == 0
    reference = _files(tmp_path / "ref")
    assert len([k for k in reference if k.endswith(".png")]) == 64
    out = tmp_path / "out"
    kept: dict[str, tuple[int, int]] = {}
    for kill_after in (5, 48):  # among the images, inside the video
        _signal_after(tmp_path / "in", out, args, kill_after, signal.SIGKILL).communicate(timeout=30)
        for p in out.rglob("*.png"):
            stat = p.stat()
            kept.setdefault(str(p.relative_to(out)), (stat.st_ino, stat.st_mtime_ns))
    assert kept and len(kept) < 64, "the job finished before it could be killed: nothing was tested"
    assert any(k.startswith("clip/") for k in kept)  # the second kill came inside the video
    assert not json.loads((out / "clip" / "sequence_state.json").read_text())["complete"]
    done = _run(tmp_path / "in", "-o", out, *args, spawn=True)  # the same command
    assert done.returncode == 0, done.stderr[-2000:]
    assert _files(out) == reference  # complete and byte-identical, sequence state included
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]  # no temporary file left
    for name, (inode, mtime) in kept.items():  # completed outputs were not redone (images of a resumed video
        if name.startswith("clip/"):  # batch computed again are rewritten, the others are not touched)
            continue
        assert (out / name).stat().st_ino == inode and (out / name).stat().st_mtime_ns == mtime
    report = _report(out)
    assert report["status"] == "finished" and report["counts"]["inputs"] == report["counts"]["total"] == 64
    assert report["counts"]["already_done"] >= len([k for k in kept if not k.startswith("clip/")])


def test_a_changed_setting_is_refused_unless_overwrite(tmp_path: Path) -> None:
    _images(tmp_path / "in", 4)
    out = tmp_path / "out"
    assert _run(tmp_path / "in", "-o", out, "-r", "raw").returncode == 0
    before = _files(out)
    for change, key in ((["-r", "nu"], "representation"), (["-r", "raw", "--width", "32"], "resize")):
        done = _run(tmp_path / "in", "-o", out, *change, spawn=key == "representation")
        assert done.returncode == 2
        expected = f"illuminv transform: error: output folder {out} holds the outputs of other settings ("
        assert expected in done.stderr
        assert f"{key}: " in done.stderr
        assert "; pass --overwrite to replace them, or choose another --out" in done.stderr
        assert _files(out) == before  # nothing touched
    again = _run(tmp_path / "in", "-o", out, "-r", "raw")  # the same settings: everything already done
    assert again.returncode == 0 and "wrote 0 images" in again.stdout and "4 already done" in again.stdout
    assert _run(tmp_path / "in", "-o", out, "-r", "raw", "--width", "32", "--overwrite").returncode == 0
    assert cv2.imread(str(out / "img0000.png"), cv2.IMREAD_UNCHANGED).shape == (24, 32)
    assert _report(out)["settings"]["resize"] == 32


def test_files_of_the_same_name_without_a_report_are_not_silently_replaced(tmp_path: Path) -> None:
    _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    out.mkdir()
    (out / "img0001.png").write_bytes(b"somebody else's file")
    done = _run(tmp_path / "in", "-o", out, "-r", "raw")
    assert done.returncode == 2
    assert f"output folder {out} already holds {out / 'img0001.png'} (and 0 more this job would write) but no" in (
        done.stderr
    )
    assert "more this job would write) but no transform_report.json of an earlier job; pass --overwrite" in (
        done.stderr
    )
    assert (out / "img0001.png").read_bytes() == b"somebody else's file"
    assert _run(tmp_path / "in", "-o", out, "-r", "raw", "--overwrite").returncode == 0
    assert cv2.imread(str(out / "img0001.png")) is not None


def _torchrun(*args: str) -> subprocess.CompletedProcess[str]:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr"]
    command += ["127.0.0.1", "--master_port", str(port), "-m", "illuminv_torch", "transform", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=150, env=ENV, check=False)


def test_torchrun_two_ranks_write_what_one_process_writes(tmp_path: Path) -> None:
    _images(tmp_path / "in", 13)
    (tmp_path / "in" / "img0005b.png").write_bytes(b"broken")
    _video(tmp_path / "in" / "clip.avi", 8)
    args = ["-r", "fused", "--batch-size", "2", "--workers", "1"]
    one = _run(tmp_path / "in", "-o", tmp_path / "one", *args)
    two = _torchrun(str(tmp_path / "in"), "-o", str(tmp_path / "two"), *args)
    assert one.returncode == 3
    assert "exitcode  : 3" in two.stderr, two.stderr[-3000:]  # both ranks: finished with a failed input
    assert _files(tmp_path / "two") == _files(tmp_path / "one")
    a, b = _report(tmp_path / "one"), _report(tmp_path / "two")
    counts = {"total": 22, "inputs": 22, "written": 21, "already_done": 0, "failed": 1}
    assert a["counts"] == b["counts"] == counts
    assert a["failures"] == b["failures"] and b["run"]["ranks"] == 2
    assert two.stdout.count("wrote 21 images") == 1  # the summary of the merged job, from rank 0


def test_a_video_is_a_tracked_sequence_with_one_output_per_frame(tmp_path: Path) -> None:
    frames = _video(tmp_path / "clip.avi", 30)
    assert len(frames) == 30
    done = _run(tmp_path / "clip.avi", "-o", tmp_path / "b4", "--batch-size", "4", "--workers", "1", spawn=True)
    assert done.returncode == 0, done.stderr[-2000:]
    names = sorted(p.name for p in (tmp_path / "b4" / "clip").glob("*.png"))
    assert names == [f"{i:06d}.png" for i in range(30)]
    # the public layer with tracking="sequence" on the whole video at once, from OpenCV's own decoding
    rgb = torch.from_numpy(np.stack([f[..., ::-1] for f in frames]).astype(np.float32) / 255).permute(0, 3, 1, 2)
    with torch.no_grad():
        expected = IlluminationInvariant(tracking="sequence")(rgb.contiguous())
    for i in (0, 1, 13, 29):
        out = cv2.imread(str(tmp_path / "b4" / "clip" / names[i]), cv2.IMREAD_UNCHANGED).astype(int)
        assert np.abs(out - to_uint8(expected[i]).astype(int)).max() <= 1
    # batching does not change the tracked angles: one batch of 30 writes the same bytes as batches of 4
    one_batch = _run(tmp_path / "clip.avi", "-o", tmp_path / "b30", "--batch-size", "30", "--workers", "0")
    assert one_batch.returncode == 0
    assert _files(tmp_path / "b30") == _files(tmp_path / "b4")
    assert _run(tmp_path / "clip.avi", "-o", tmp_path / "k3", "--every", "3").returncode == 0
    kept = sorted(p.name for p in (tmp_path / "k3" / "clip").glob("*.png"))
    assert kept == [f"{i:06d}.png" for i in range(0, 30, 3)]


def test_a_folder_of_frames_with_sequence_is_tracked_like_the_video(tmp_path: Path) -> None:
    frames = _video(tmp_path / "clip.avi", 10)
    (tmp_path / "frames").mkdir()
    for i, frame in enumerate(frames):
        cv2.imwrite(str(tmp_path / "frames" / f"f{i:03d}.png"), frame)
    assert _run(tmp_path / "frames", "-o", tmp_path / "seq", "--sequence", "--batch-size", "3").returncode == 0
    assert _run(tmp_path / "clip.avi", "-o", tmp_path / "vid", "--batch-size", "3").returncode == 0
    seq = {k: v for k, v in _files(tmp_path / "seq").items() if k.endswith(".png")}
    vid = {k[len("clip/") :]: v for k, v in _files(tmp_path / "vid").items() if k.endswith(".png")}
    assert sorted(seq) == [f"{i:06d}.png" for i in range(10)] and seq == vid


def test_an_unreadable_video_is_a_reported_failure(tmp_path: Path) -> None:
    _images(tmp_path / "in", 2)
    (tmp_path / "in" / "broken.avi").write_bytes(b"RIFF\x00\x00\x00\x00AVI garbage" * 10)
    done = _run(tmp_path / "in", "-o", tmp_path / "out", "-r", "raw")
    assert done.returncode == 3
    (failure,) = _report(tmp_path / "out")["failures"]
    assert failure["input"] == str(tmp_path / "in" / "broken.avi")
    assert any(
        text in failure["reason"]
        for text in ("cannot open video file (no OpenCV decoder for it, or corrupt)", "no frame could be decoded")
    )
    assert len(list((tmp_path / "out").glob("*.png"))) == 2


def test_peak_memory_is_flat_from_12_to_120_files(tmp_path: Path) -> None:
    """Peak RSS of a fresh process per run (``RUSAGE_CHILDREN`` of a wrapper: the job and its workers).
    At 256x192 the 120 decoded images alone are 70 MB, so a job holding its inputs would exceed 1.3x."""
    peaks = {}
    for n in (12, 120):
        _images(tmp_path / f"in{n}", n, 192, 256)
        code = (
            "import resource, subprocess, sys; "
            f"subprocess.run({CLI + [str(tmp_path / f'in{n}'), '-o', str(tmp_path / f'out{n}')]!r} + "
            "['-r', 'raw', '--batch-size', '4', '--workers', '1'], check=True, capture_output=True); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
        )
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=120, check=False
        )
        assert done.returncode == 0, done.stderr[-2000:]
        peaks[n] = int(done.stdout.split()[-1])
        assert len(list((tmp_path / f"out{n}").glob("*.png"))) == n
    assert peaks[120] < 1.3 * peaks[12], peaks


def test_several_input_folders_are_mirrored_and_clashes_refused(tmp_path: Path) -> None:
    day = _images(tmp_path / "day", 2)
    _images(tmp_path / "night", 2)  # the same file names
    done = _run(tmp_path / "day", tmp_path / "night", "-o", tmp_path / "out", "-r", "raw")
    assert done.returncode == 0, done.stderr
    mirrored = ["day/img0000.png", "day/img0001.png", "night/img0000.png", "night/img0001.png"]
    assert sorted(_files(tmp_path / "out")) == mirrored
    assert _files(tmp_path / "out")["day/img0000.png"] != _files(tmp_path / "out")["night/img0000.png"]
    own = cv2.imread(str(tmp_path / "out" / "day" / "img0000.png"), cv2.IMREAD_UNCHANGED).ravel()
    assert np.corrcoef(own, _luma(cv2.imread(str(day[0]))).ravel())[0, 1] > 0.95
    cv2.imwrite(str(tmp_path / "day" / "img0000.jpg"), _scene(1))  # img0000.jpg and img0000.png clash
    done = _run(tmp_path / "day", "-o", tmp_path / "clash", "-r", "raw")
    assert done.returncode == 2 and "error: two inputs would write the same output img0000.png:" in done.stderr
    assert not (tmp_path / "clash").exists()
    _video(tmp_path / "seq" / "x.avi", 2)  # x.avi writes x/000000.png, and so would the folder x/
    (tmp_path / "seq" / "x").mkdir()
    cv2.imwrite(str(tmp_path / "seq" / "x" / "000000.png"), _scene(2))
    done = _run(tmp_path / "seq" / "x.avi", tmp_path / "seq" / "x", "-o", tmp_path / "clash", "-r", "raw")
    assert done.returncode == 2
    assert "error: two inputs would write the same output folder x: the frames of" in done.stderr
    assert " and the image " in done.stderr
    _video(tmp_path / "v" / "a.avi", 2)
    (tmp_path / "v" / "a.mp4").write_bytes((tmp_path / "v" / "a.avi").read_bytes())
    done = _run(tmp_path / "v", "-o", tmp_path / "clash", "-r", "raw")
    assert done.returncode == 2 and "two inputs would write the same output a/000000.png" in done.stderr


def test_mixed_sizes_keep_their_own_size_and_aspect_ratio_and_a_distorting_size_is_refused(tmp_path: Path) -> None:
    _images(tmp_path / "day", 1, 48, 64)
    _images(tmp_path / "night", 1, 30, 40)
    _images(tmp_path / "tall", 1, 50, 20)
    inputs = [tmp_path / "day", tmp_path / "night", tmp_path / "tall"]

    def shapes(out: Path) -> list[tuple[int, ...]]:
        return [cv2.imread(str(out / f / "img0000.png"), cv2.IMREAD_UNCHANGED).shape for f in ("day", "night", "tall")]

    done = _run(*inputs, "-o", tmp_path / "own", "-r", "raw")
    assert done.returncode == 0, done.stderr
    assert shapes(tmp_path / "own") == [(48, 64), (30, 40), (50, 20)]  # each at its own size
    done = _run(*inputs, "-o", tmp_path / "w32", "-r", "raw", "--width", "32")
    assert done.returncode == 0, done.stderr
    assert shapes(tmp_path / "w32") == [(24, 32), (24, 32), (80, 32)]  # width 32, each its own aspect ratio
    done = _run(*inputs, "-o", tmp_path / "s", "-r", "raw", "--size", "24x32")
    assert done.returncode == 2
    assert "error: --size 24x32 would distort img0000.png: it is 50x20 (H x W), another aspect ratio" in done.stderr
    assert "pass --width 32 to scale each image to that width keeping its aspect ratio" in done.stderr
    assert not (tmp_path / "s").exists()  # refused before anything is written
    # a size of the images' aspect ratio within rounding one side (64x48 -> 25x33: 33 * 48 / 64 = 24.75) is taken
    done = _run(tmp_path / "day", tmp_path / "night", "-o", tmp_path / "s", "-r", "raw", "--size", "25x33")
    assert done.returncode == 0, done.stderr
    assert cv2.imread(str(tmp_path / "s" / "night" / "img0000.png"), cv2.IMREAD_UNCHANGED).shape == (25, 33)
    done = _run(tmp_path / "day", "-o", tmp_path / "s2", "-r", "raw", "--size", "26x33")  # 26 vs 24.75: refused
    assert done.returncode == 2 and "--size 26x33 would distort img0000.png: it is 48x64 (H x W)" in done.stderr


def test_an_image_the_layer_cannot_transform_is_a_failure_and_its_batch_goes_on(tmp_path: Path) -> None:
    """E.g. one huge image whose batch runs out of memory: the batch is retried image by image, the one that
    fails is recorded, its batch-mates are written (in-process, with a function that fails on bright images)."""
    from illuminv_torch.evaluation.representations import get_representation
    from illuminv_torch.transform import JobOptions, TransformJob
    from illuminv_torch.transform.functions import BatchFunction

    paths = _images(tmp_path / "in", 3)
    cv2.imwrite(str(tmp_path / "in" / "img0001w.png"), np.full((48, 64, 3), 255, np.uint8))
    raw = get_representation("raw")

    def fragile(batch: torch.Tensor) -> torch.Tensor:
        if bool((batch.mean(dim=(1, 2, 3)) > 0.99).any()):
            raise RuntimeError("DefaultCPUAllocator: not enough memory")
        return raw(batch)

    job = TransformJob(JobOptions(inputs=(str(tmp_path / "in"),), out=tmp_path / "out", batch_size=4, workers=0))
    job.function.images = BatchFunction(fragile)
    (tmp_path / "out").mkdir()
    log = io.StringIO()
    result = job.run(lambda items, total, desc: items, log=log)
    assert result.exit_code == 3 and result.tally.written == 3
    assert "illuminv transform: failed (1 so far): cannot transform " in log.getvalue()
    (failure,) = result.tally.failures
    assert failure["input"] == str(tmp_path / "in" / "img0001w.png")
    assert failure["reason"].startswith("cannot transform ") and "not enough memory" in failure["reason"]
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == [p.name for p in paths]


def test_preset_settings_are_json_with_the_angle_prior_as_a_mapping():
    """A preset's AnglePrior goes into the settings guard as its fields; other non-JSON values are refused."""
    from illuminv_torch.angle import DEFAULT_PRIOR
    from illuminv_torch.transform.functions import TransformFunction, _plain

    settings = TransformFunction(config="robot_tracking").settings
    prior = settings["config"]["search"]["prior"]
    assert prior == {"angle": DEFAULT_PRIOR.angle, "strength": DEFAULT_PRIOR.strength}
    with pytest.raises(TypeError, match=r"^Object of type object is not JSON serializable$"):
        _plain(object())



@pytest.mark.parametrize(
    "spec, settings",
    [
        ("fused:mask_sigma=0.2", {"fusion": {"mask_sigma": 0.2}}),
        ("fused:fusion_weight=0.5,lam=0.01", {"fusion": {"weights": (1.0, 0.5)}, "wiener": {"lam": 0.01}}),
    ],
)
def test_a_layer_spec_with_settings_of_every_stage_is_the_layer_with_those_settings(spec: str, settings: dict) -> None:
    """A representation spec's flat numbers reach the layer's settings objects, as in ``illuminv eval-*``."""
    from illuminv_torch import FusionSettings, WienerSettings
    from illuminv_torch.transform.functions import TransformFunction

    classes = {"fusion": FusionSettings, "wiener": WienerSettings}
    expected = IlluminationInvariant(**{name: classes[name](**fields) for name, fields in settings.items()})
    x = torch.rand(2, 3, 24, 32)
    torch.testing.assert_close(TransformFunction(spec).images(x), expected(x), rtol=0, atol=0)


def _photos(shared_data: Path, folder: Path) -> dict[str, tuple[int, int]]:
    """Seven real photos of six sizes (crops and resizes of TILDE webcam and Gardens Point frames), a JPEG cut
    at 40 % of its bytes and a text file named ``.png``, written into ``folder``; returns each photo's (H, W)."""
    tilde = shared_data / "webcam_tilde" / "data" / "webcam"
    gp = shared_data / "gardens_point" / "PR_bench" / "GardensPointWalking"
    cham = cv2.imread(str(min((tilde / "chamonix").glob("*.png"))))
    courb = cv2.imread(str(min((tilde / "courbevoie").glob("*.png"))))
    frank = cv2.imread(str(min((tilde / "frankfurt").glob("*.png"))))
    photos = {
        "chamonix.png": cham,  # 704 x 547, as stored
        "courbevoie.png": courb,  # 640 x 471
        "frankfurt.png": cv2.resize(frank, (512, 313), interpolation=cv2.INTER_AREA),
        "gp_day.jpg": cv2.resize(cv2.imread(str(gp / "day_right" / "Image010.jpg")), (480, 270)),
        "gp_night.jpg": cv2.resize(cv2.imread(str(gp / "night_right" / "Image010.jpg")), (480, 270)),
        "portrait.png": np.ascontiguousarray(cham[100:500, 200:500]),  # 300 wide, 400 high
        "square.jpg": np.ascontiguousarray(courb[100:356, 200:456]),
    }
    folder.mkdir(parents=True)
    for name, image in photos.items():
        assert cv2.imwrite(str(folder / name), image)
    whole = (folder / "gp_day.jpg").read_bytes()
    (folder / "truncated.jpg").write_bytes(whole[: len(whole) * 2 // 5])
    (folder / "notes.png").write_text("not an image, only a text file named .png\n")
    return {name: image.shape[:2] for name, image in photos.items()}


def test_a_folder_of_real_photos_of_six_sizes_with_two_broken_files(shared_data: Path, tmp_path: Path) -> None:
    """``illuminv transform IN -o OUT``, no flags: every photo at its own size through the default layer, the
    truncated JPEG and the text file failed with their reasons and nothing written for them, exit 3."""
    from illuminv_torch.data.io import read_image

    shapes = _photos(shared_data, tmp_path / "in")
    assert len(set(shapes.values())) == 6
    done = _run(tmp_path / "in", "-o", tmp_path / "out", spawn=True)
    assert done.returncode == 3, done.stderr[-2000:]
    written = sorted(p.name for p in (tmp_path / "out").iterdir() if p.name != "transform_report.json")
    assert written == sorted(Path(name).with_suffix(".png").name for name in shapes)  # nothing for the broken two
    layer = IlluminationInvariant()
    for name, shape in shapes.items():
        out = cv2.imread(str(tmp_path / "out" / Path(name).with_suffix(".png")), cv2.IMREAD_UNCHANGED)
        assert out.shape == shape, name  # its own size, so its own aspect ratio
        with torch.no_grad():
            expected = to_uint8(layer(read_image(tmp_path / "in" / name)[None])[0]).astype(int)
        assert np.abs(out.astype(int) - expected).max() <= 1, name  # the default layer's output of that photo
    report = _report(tmp_path / "out")
    assert report["status"] == "finished with failures"
    assert report["counts"] == {"total": 9, "inputs": 9, "written": 7, "already_done": 0, "failed": 2}
    reasons = {Path(f["input"]).name: f["reason"] for f in report["failures"]}
    assert sorted(reasons) == ["notes.png", "truncated.jpg"]
    assert reasons["truncated.jpg"].startswith("image file does not decode completely (truncated or corrupt: ")
    assert reasons["notes.png"].startswith("cannot read image file (not an image, or corrupt): ")
    assert "finished with failures: wrote 7 images" in done.stdout and "2 failed, of 9 inputs" in done.stdout


def test_ctrl_c_writes_an_interrupted_report_with_counts_and_a_rerun_resumes_byte_identical(tmp_path: Path) -> None:
    """SIGINT to the job's process group (what Ctrl-C in a terminal sends: the job and its decoding workers).

    The frames are 192 x 256 and go one per batch, so that the 34 outputs after the sixth take far longer than
    the 5 ms between two looks at the output folder, on an idle machine too."""
    _images(tmp_path / "in", 40, h=192, w=256)
    args = ["-r", "fused", "--batch-size", "1", "--workers", "1"]
    # the reference runs in a process like the job's: at this size the thread count decides the last bit
    assert _run(tmp_path / "in", "-o", tmp_path / "ref", *args, spawn=True).returncode == 0
    reference = _files(tmp_path / "ref")
    out = tmp_path / "out"
    job = _signal_after(tmp_path / "in", out, args, 6, signal.SIGINT)
    _, stderr = job.communicate(timeout=60)
    assert job.returncode == 130, stderr[-2000:]
    assert "illuminv transform: interrupted after " in stderr and "rerun the same command to resume" in stderr
    report = _report(out)
    counts, on_disk = report["counts"], len(list(out.glob("*.png")))
    assert report["status"] == "interrupted" and counts["total"] == 40 and counts["failed"] == 0
    assert 6 <= on_disk < 40, "the job finished before it could be interrupted: nothing was tested"
    # the interrupt may land between an output's rename and its count: at most that one output is uncounted
    assert counts["inputs"] == counts["written"] and on_disk - 1 <= counts["written"] <= on_disk
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    done = _run(tmp_path / "in", "-o", out, *args, spawn=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert _files(out) == reference
    again = _report(out)
    assert again["status"] == "finished" and again["counts"]["already_done"] == on_disk  # none rewritten
