"""Robustness: the input contract of every public entry point, numerics at the edges, state and concurrency,
and the command line's failure modes (bad files, output folders, Ctrl-C, atomic writes, reruns).

Edge contents of one size are stacked into one batch (images are independent, see the batch-consistency
property in ``test_properties.py``), so each stage runs once per size.
"""

from __future__ import annotations

import copy
import io
import json
import os
import pickle
import threading
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Self

import cv2
import numpy as np
import pytest
import torch

import illuminv_torch as iv
from illuminv_torch import AngleTracker, IlluminationInvariant
from illuminv_torch.angle import DEFAULT_FALLBACK_ANGLE, chroma_histogram
from illuminv_torch.cli import main
from illuminv_torch.evaluation import outputs

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])

# ====================================================================== 1. input contract

ENTRY_POINTS: dict[str, tuple[str, Callable[[object], object]]] = {
    # name: (argument name used in messages, call)
    "IlluminationInvariant": ("image", lambda x: IlluminationInvariant(fixed_angle=120.0)(x)),
    "IlluminationInvariant(search)": ("image", lambda x: IlluminationInvariant(tracking="streams")(x)),
    "WienerReflectance": ("image", lambda x: iv.WienerReflectance()(x)),
    "wiener_decompose": ("image", lambda x: iv.wiener_decompose(x)),
    "brightness_mask": ("image", lambda x: iv.brightness_mask(x)),
    "chromaticity_mask": ("image", lambda x: iv.chromaticity_mask(x)),
    "is_achromatic": ("image", lambda x: iv.is_achromatic(x)),
    "log_chromaticity": ("image", lambda x: iv.log_chromaticity(x)),
    "shadow_free": ("image_or_chroma", lambda x: iv.shadow_free(x, 120.0)),
    "maddern_invariant": ("image", lambda x: iv.maddern_invariant(x, 0.48)),
    "entropy_curve": ("image", lambda x: iv.entropy_curve(x, torch.tensor([10.0, 100.0]))),
    "invariant_angle": ("image", lambda x: iv.invariant_angle(x)),
    "estimate_camera_angle": ("frames", lambda x: iv.estimate_camera_angle(x)),
    "AngleTracker": ("image", lambda x: AngleTracker()(x)),
    "chroma_histogram": ("image", lambda x: chroma_histogram(x)),
}

BAD_INPUTS: dict[str, tuple[Callable[[], object], type[Exception], str]] = {
    "not a tensor": (lambda: [[0.5]], TypeError, "must be a torch.Tensor, got list"),
    "numpy array": (
        lambda: np.zeros((1, 3, 4, 4)),
        TypeError,
        r"must be a torch.Tensor, got a NumPy array.*torch.from_numpy\(array\)",
    ),
    "3-D": (lambda: torch.rand(3, 4, 4), ValueError, r"must have shape \(B, C, H, W\).*unsqueeze\(0\)"),
    "5-D": (lambda: torch.rand(1, 1, 3, 4, 4), ValueError, r"must have shape \(B, C, H, W\)"),
    "4 channels": (lambda: torch.rand(1, 4, 4, 4), ValueError, "channels, got 4"),
    "zero height": (lambda: torch.rand(1, 3, 0, 4), ValueError, r"at least 1x1 pixels \(H x W\), got 0x4"),
    "uint8": (
        lambda: torch.zeros(1, 3, 4, 4, dtype=torch.uint8),
        TypeError,
        r"torch.uint8.*image.float\(\) / 255",
    ),
    "int64": (lambda: torch.zeros(1, 3, 4, 4, dtype=torch.int64), TypeError, "floating-point tensor"),
    "bool": (lambda: torch.zeros(1, 3, 4, 4, dtype=torch.bool), TypeError, "got dtype torch.bool"),
    "complex": (lambda: torch.zeros(1, 3, 4, 4, dtype=torch.complex64), TypeError, "got dtype torch.complex64"),
    "above 1": (lambda: torch.full((1, 3, 4, 4), 2.0), ValueError, r"values outside \[0, 1\].*max 2"),
    "below 0": (lambda: torch.full((1, 3, 4, 4), -0.6), ValueError, r"values outside \[0, 1\].*min -0.6"),
    "NaN": (lambda: torch.full((1, 3, 4, 4), float("nan")), ValueError, r"non-finite values \(NaN or Inf\)"),
    "Inf": (lambda: torch.full((1, 3, 4, 4), float("inf")), ValueError, r"non-finite values \(NaN or Inf\)"),
}


@pytest.mark.parametrize("bad", list(BAD_INPUTS))
@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_every_entry_point_rejects_bad_input_clearly(entry: str, bad: str) -> None:
    argname, call = ENTRY_POINTS[entry]
    make, exc, pattern = BAD_INPUTS[bad]
    with pytest.raises(exc, match=pattern) as info:
        call(make())
    assert str(info.value).startswith(argname) or bad in ("above 1", "below 0")


def test_shadow_free_range_error_names_the_argument() -> None:
    with pytest.raises(ValueError, match=r"^image_or_chroma has values outside \[0, 1\]"):
        iv.shadow_free(torch.full((1, 3, 2, 2), 1.6), 120.0)
    # a 2-channel log-chromaticity may hold any finite values
    assert torch.isfinite(iv.shadow_free(torch.full((1, 2, 2, 2), -7.0), 120.0)).all()
    with pytest.raises(ValueError, match="image_or_chroma contains non-finite values"):
        iv.shadow_free(torch.full((1, 2, 2, 2), float("nan")), 120.0)


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_disabled_checks_do_not_read_the_values(entry: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the value checks off nothing reads the data (no host sync on CUDA): NaN passes through."""
    from illuminv_torch import _checks

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("value check ran while disabled")

    monkeypatch.setattr(_checks, "check_finite", forbidden)
    x = torch.rand(1, 3, 6, 6)
    x[0, 0, 0, 0] = float("nan")
    with iv.checks_disabled():
        ENTRY_POINTS[entry][1](x)  # must not raise


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_disabled_checks_never_sync_on_cuda() -> None:
    x = torch.rand(2, 3, 16, 16, device="cuda")
    layer = IlluminationInvariant(fixed_angle=120.0).cuda()
    layer(x)
    torch.cuda.synchronize()
    with iv.checks_disabled():
        torch.cuda.set_sync_debug_mode("error")
        try:
            layer(x)
        finally:
            torch.cuda.set_sync_debug_mode("default")


# ====================================================================== 2. numerics at the edges

SIZES = [(1, 1), (1, 7), (7, 1), (2, 2), (9, 13)]


def _edge_batch(h: int, w: int, channels: int = 3) -> torch.Tensor:
    """All the edge contents of one size, one per batch element."""
    g = torch.Generator().manual_seed(h * 100 + w)
    rand = torch.rand(channels, h, w, generator=g)
    colour = torch.tensor([0.8, 0.3, 0.1][:channels]).view(channels, 1, 1).expand(channels, h, w)
    one_zero = rand.clone()
    one_zero[min(1, channels - 1)] = 0.0
    saturated = rand.clone()
    saturated[:, : max(1, h // 2)] = 1.0
    night = rand * 0.01
    night[:, 0, 0] = 0.5
    night_black = rand * 1e-4
    return torch.stack(
        [
            torch.zeros(channels, h, w),  # all black
            torch.ones(channels, h, w),  # all white
            torch.full((channels, h, w), 0.4),  # constant grey
            colour.clone(),  # single colour
            one_zero,  # one channel zero
            saturated,  # saturated region
            night,  # night frame: most pixels near 0, one lamp
            night_black,  # night frame, no light at all
            rand,  # ordinary
        ]
    )


def _finite(out: object) -> bool:
    parts = out if isinstance(out, tuple) else (out,)
    return all(
        bool(torch.isfinite(p).all()) for p in parts if isinstance(p, torch.Tensor) and p.is_floating_point()
    )


def _check_grad(x: torch.Tensor, out: object, params: tuple[torch.Tensor, ...] = ()) -> None:
    parts = out if isinstance(out, tuple) else (out,)
    loss = torch.zeros((), dtype=torch.float64)
    for p in parts:
        if isinstance(p, torch.Tensor) and p.is_floating_point() and p.requires_grad:
            loss = loss + (p.double() * torch.linspace(-1, 1, p.numel(), dtype=torch.float64).view(p.shape)).sum()
    if not loss.requires_grad:
        return
    grads = torch.autograd.grad(loss, [x, *params], allow_unused=True)
    for g in grads:
        assert g is None or bool(torch.isfinite(g).all())


EDGE_STAGES: dict[str, Callable[[torch.Tensor], object]] = {
    "layer all (search)": lambda x: IlluminationInvariant(output="all")(x),
    "layer fused geometric_mean finlayson": lambda x: IlluminationInvariant(
        chromaticity="geometric_mean", histogram=iv.Histogram(estimator="finlayson")
    )(x),
    "wiener_decompose": lambda x: tuple(iv.wiener_decompose(x)),
    "wiener_decompose spectral linearize": lambda x: tuple(
        iv.wiener_decompose(x, solver="spectral", linearize=True)
    ),
    "shadow_free": lambda x: iv.shadow_free(x, 120.0),
    "entropy_curve fixed": lambda x: iv.entropy_curve(x, torch.linspace(0.0, 179.0, 7)),
    "entropy_curve pixels": lambda x: iv.entropy_curve(x, torch.linspace(0.0, 179.0, 7), method="pixels"),
    "entropy_curve finlayson": lambda x: iv.entropy_curve(
        x, torch.linspace(0.0, 179.0, 7), histogram=iv.Histogram(estimator="finlayson")
    ),
    "invariant_angle": lambda x: tuple(iv.invariant_angle(x)),
    "invariant_angle soft": lambda x: tuple(iv.invariant_angle(x, search=iv.AngleSearch(soft=True))),
    "brightness_mask": lambda x: iv.brightness_mask(x),
    "fuse": lambda x: iv.fuse(x[:, :1], x[:, -1:], iv.brightness_mask(x)),
}


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("stage", list(EDGE_STAGES))
def test_edge_images_give_finite_outputs_and_gradients(stage: str, size: tuple[int, int]) -> None:
    x = _edge_batch(*size).requires_grad_(True)
    out = EDGE_STAGES[stage](x)
    assert _finite(out)
    _check_grad(x, out)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_edge_images_learnable_soft_tracked_layer(size: tuple[int, int], dtype: torch.dtype) -> None:
    soft = iv.AngleSearch(soft=True)
    layer = IlluminationInvariant(output="all", learnable=True, search=soft, tracking="streams")
    x = _edge_batch(*size).to(dtype).requires_grad_(True)
    for _ in range(2):  # first call: full sweeps; second: windows around the tracked angles
        out = layer(x)
        assert _finite(out)
        _check_grad(x, out, tuple(layer.parameters()))


@pytest.mark.parametrize("size", [(1, 1), (9, 13)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_edge_grey_images(size: tuple[int, int]) -> None:
    x = _edge_batch(*size, channels=1).requires_grad_(True)
    out = IlluminationInvariant(output="all", learnable=True)(x)
    assert _finite(out) and bool(out.achromatic.all())
    _check_grad(x, out)


def test_angle_search_without_chromaticity_returns_the_documented_fallback() -> None:
    """Black, white, grey, saturated and pitch-dark frames carry no chromaticity: the angle is
    ``DEFAULT_FALLBACK_ANGLE`` (120 deg), the entropy curve finite, and I'' falls back to the standardised nu."""
    x = _edge_batch(9, 13)[[0, 1, 2, 7]]
    found = iv.invariant_angle(x)
    assert torch.equal(found.angle, torch.full((4,), DEFAULT_FALLBACK_ANGLE))
    assert torch.isfinite(found.entropy).all()
    other = iv.invariant_angle(x, search=iv.AngleSearch(fallback_angle=33.0))
    assert torch.equal(other.angle, torch.full((4,), 33.0))
    assert torch.equal(
        iv.invariant_angle(x, search=iv.AngleSearch(soft=True)).angle, torch.full((4,), DEFAULT_FALLBACK_ANGLE)
    )
    res = IlluminationInvariant(output="all")(x)
    assert bool(res.achromatic.all()) and torch.equal(res.shadow_free, torch.zeros_like(res.shadow_free))
    assert torch.equal(iv.estimate_camera_angle(x).angle, torch.tensor(DEFAULT_FALLBACK_ANGLE))
    tracker = AngleTracker()
    assert torch.equal(tracker(x).angle, torch.full((4,), DEFAULT_FALLBACK_ANGLE))
    assert not bool(tracker.tracked.any())  # achromatic frames leave the state untouched


def test_very_large_image_nu_and_fixed_angle() -> None:
    """4096 x 4096: the Wiener stage and the fixed-angle layer stay finite (and fast)."""
    g = torch.Generator().manual_seed(1)
    x = torch.rand(1, 3, 4096, 4096, generator=g)
    start = time.perf_counter()
    nu = IlluminationInvariant(output="nu")(x)
    assert nu.shape == (1, 1, 4096, 4096) and bool(torch.isfinite(nu).all())
    sf = IlluminationInvariant(output="shadow_free", fixed_angle=120.0)(x)
    assert bool(torch.isfinite(sf).all())
    assert time.perf_counter() - start < 30.0


# ====================================================================== 4. state and concurrency


def _frames(n: int = 3, b: int = 2, seed: int = 0) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    base = torch.rand(b, 3, 12, 16, generator=g) * 0.8 + 0.1
    return [(base * (0.6 + 0.2 * t)).clamp(0, 1) for t in range(n)]


@pytest.mark.parametrize("tracking", ["streams", "sequence"])
@pytest.mark.parametrize("how", ["state_dict", "deepcopy", "pickle", "to"])
def test_tracking_state_survives_copies(tracking: str, how: str) -> None:
    frames = _frames()
    layer = IlluminationInvariant(tracking=tracking, output="all")
    layer(frames[0])
    if how == "state_dict":
        clone = IlluminationInvariant(tracking=tracking, output="all")
        buffer = io.BytesIO()
        torch.save(layer.state_dict(), buffer)
        buffer.seek(0)
        clone.load_state_dict(torch.load(buffer, weights_only=False))
    elif how == "deepcopy":
        clone = copy.deepcopy(layer)
    elif how == "pickle":
        clone = pickle.loads(pickle.dumps(layer))
    else:
        clone = copy.deepcopy(layer).to(DEVICES[-1]).to("cpu")
    assert torch.equal(clone.tracker.angle, layer.tracker.angle)
    assert torch.equal(clone.tracker.tracked, layer.tracker.tracked)
    assert clone.tracker.get_extra_state() == layer.tracker.get_extra_state()
    for frame in frames[1:]:
        a, b = layer(frame), clone(frame)
        for u, v in zip(a, b, strict=True):
            assert torch.equal(u, v)
    assert clone.tracker.get_extra_state() == layer.tracker.get_extra_state()


def test_tracker_state_dict_loads_into_a_fresh_tracker() -> None:
    t = AngleTracker()
    t(_frames()[0])
    fresh = AngleTracker()
    fresh.load_state_dict(t.state_dict())
    assert torch.equal(fresh.angle, t.angle) and fresh.frames == t.frames == 2


@pytest.mark.parametrize("tracking", ["streams", "sequence"])
def test_reset_restores_a_fresh_state(tracking: str) -> None:
    frames = _frames(seed=3)
    used = IlluminationInvariant(tracking=tracking, output="all")
    for f in _frames(seed=4):
        used(f)
    used.reset()
    fresh = IlluminationInvariant(tracking=tracking, output="all")
    assert used.tracker.get_extra_state() == fresh.tracker.get_extra_state()
    for f in frames:
        for u, v in zip(used(f), fresh(f), strict=True):
            assert torch.equal(u, v)


def test_module_used_from_several_threads_matches_one_thread() -> None:
    layer = IlluminationInvariant(output="all")
    inputs = [_frames(1, 2, seed=s)[0] for s in range(8)]
    expected = [layer(x) for x in inputs]
    results: dict[int, object] = {}
    errors: list[BaseException] = []

    def work(i: int) -> None:
        try:
            for j in range(i, len(inputs), 4):
                with iv.checks_disabled() if i % 2 else _nullcontext():
                    results[j] = layer(inputs[j])
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for j, exp in enumerate(expected):
        for u, v in zip(results[j], exp, strict=True):
            assert torch.equal(u, v)
    assert iv.checks_enabled()  # the threads' checks_disabled blocks did not leak


class _nullcontext:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *args: object) -> None:
        return None


class _LayerDataset(torch.utils.data.Dataset):
    """Applies the layer inside ``__getitem__`` (as an augmentation pipeline would)."""

    def __init__(self, inputs: list[torch.Tensor]) -> None:
        self.inputs = inputs
        self.layer = IlluminationInvariant(fixed_angle=None, output="fused")

    def __len__(self) -> int:
        return len(self.inputs)

    def __getitem__(self, i: int) -> torch.Tensor:
        return self.layer(self.inputs[i][None])[0]


def _layer_collate(batch: list[torch.Tensor]) -> torch.Tensor:
    return IlluminationInvariant(output="nu")(torch.stack(batch))


def test_dataloader_workers_match_one_process() -> None:
    inputs = [_frames(1, 1, seed=s)[0][0] for s in range(6)]
    ds = _LayerDataset(inputs)
    expected = torch.stack([ds[i] for i in range(len(ds))])
    loader = torch.utils.data.DataLoader(ds, batch_size=2, num_workers=2)
    got = torch.cat(list(loader))
    assert torch.equal(got, expected)
    plain = torch.utils.data.DataLoader(inputs, batch_size=3, num_workers=2, collate_fn=_layer_collate)
    assert torch.equal(torch.cat(list(plain)), IlluminationInvariant(output="nu")(torch.stack(inputs)))


# ====================================================================== 5. command line failures


def _img(path: Path, h: int = 12, w: int = 16) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(zlib.crc32(path.name.encode()))
    cv2.imwrite(str(path), rng.integers(20, 230, (h, w, 3), dtype=np.uint8))
    return path


def _transform(inp: Path, out: Path, *extra: str) -> int:
    return main(["transform", str(inp), "-o", str(out), "-r", "raw", "--batch-size", "1", *extra])


@pytest.mark.parametrize(
    "content",
    [b"", b"not an image at all", b"\x89PNG\r\n\x1a\n" + b"\x00" * 10, b"\xff\xd8\xff\xe0" + b"\x00" * 20],
    ids=["empty file", "text", "png header only", "jpeg header only"],
)
def test_cli_rejects_non_image_files(tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes) -> None:
    """Contract of issue 16: a broken file is a reported failure (exit 3, the others written); ``--strict`` stops
    at it (exit 2) as every run did before."""
    _img(tmp_path / "in" / "a.png")
    (tmp_path / "in" / "b.jpg").write_bytes(content)
    assert _transform(tmp_path / "in", tmp_path / "out") == 3
    report = json.loads((tmp_path / "out" / "transform_report.json").read_text())
    assert [f["input"] for f in report["failures"]] == [str(tmp_path / "in" / "b.jpg")]
    assert report["failures"][0]["reason"].startswith("cannot read image file (not an image, or corrupt)")
    assert (tmp_path / "out" / "a.png").is_file()
    capsys.readouterr()
    assert _transform(tmp_path / "in", tmp_path / "strict", "--strict") == 2
    err = capsys.readouterr().err
    assert "illuminv transform: error: cannot read image file (not an image, or corrupt)" in err and "b.jpg" in err


def test_cli_rejects_a_truncated_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    full = _img(tmp_path / "src" / "t.png", 64, 64).read_bytes()
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "t.png").write_bytes(full[: len(full) // 2])
    assert _transform(tmp_path / "in", tmp_path / "out") == 3
    assert "image file does not decode completely (truncated or corrupt: image file is truncated)" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "out" / "t.png").exists()


def test_cli_empty_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "notes.txt").write_text("no images here")
    assert _transform(tmp_path / "in", tmp_path / "out") == 2
    assert "illuminv transform: error: no image files (.png" in capsys.readouterr().err


def test_cli_existing_output_folder_is_overwritten_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Contract of issue 16: a file this job would write, in a folder without a report of an earlier job, is
    not replaced silently (``--overwrite`` replaces it); a rerun resumes (completed outputs are not rewritten)."""
    for name in ("a", "b"):
        _img(tmp_path / "in" / f"{name}.png")
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.png").write_bytes(b"stale")
    (out / "keep.txt").write_text("mine")
    assert _transform(tmp_path / "in", out) == 2
    assert "already holds" in capsys.readouterr().err and (out / "a.png").read_bytes() == b"stale"
    assert _transform(tmp_path / "in", out, "--overwrite") == 0
    assert cv2.imread(str(out / "a.png")) is not None  # the stale file was replaced
    assert (out / "keep.txt").read_text() == "mine"  # other files are left alone
    first, stamp = (out / "b.png").read_bytes(), (out / "b.png").stat().st_mtime_ns
    assert _transform(tmp_path / "in", out) == 0  # a rerun resumes: nothing left to do
    assert (out / "b.png").read_bytes() == first and (out / "b.png").stat().st_mtime_ns == stamp
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "b.png", "keep.txt", "transform_report.json"]


def test_cli_help_documents_the_overwrite_policy(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["transform", "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "written atomically" in text and "skips completed outputs" in text and "--overwrite" in text
    assert "finished (exit 0), finished with failures (exit 3), stopped (--strict, exit 2)" in text
    assert "interrupted (Ctrl-C, exit 130)" in text


def test_cli_output_folder_that_cannot_be_created(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _img(tmp_path / "in" / "a.png")
    blocker = tmp_path / "file"
    blocker.write_text("a regular file")
    assert _transform(tmp_path / "in", blocker / "out") == 2
    err = capsys.readouterr().err
    assert "illuminv transform: error: cannot create output folder" in err and "file/out" in err
    assert _transform(tmp_path / "in", blocker) == 2
    assert "output path exists and is not a folder" in capsys.readouterr().err
    assert (
        main(["demo", "--out", str(blocker / "demo"), "--representations", "raw"]) == 2
    )  # the demo checks its folder too
    assert "cannot create output folder" in capsys.readouterr().err


def test_cli_write_failure_is_reported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    _img(tmp_path / "in" / "a.png")

    def full_disk(path: object, data: bytes) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs, "atomic_write_bytes", full_disk)
    assert _transform(tmp_path / "in", tmp_path / "out") == 1
    assert "illuminv transform: error: cannot write output: [Errno 28] No space left on device" in (
        capsys.readouterr().err
    )


def test_cli_keyboard_interrupt_mid_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    for name in "abcd":
        _img(tmp_path / "in" / f"{name}.png")
    out = tmp_path / "out"
    real_fdopen = os.fdopen
    writes = {"n": 0}

    class Interrupting:
        """A file object that raises KeyboardInterrupt half-way through the 3rd write."""

        def __init__(self, handle: io.BufferedWriter) -> None:
            self.handle = handle

        def __enter__(self) -> Self:
            return self

        def __exit__(self, *args: object) -> None:
            self.handle.close()

        def write(self, data: bytes) -> int:
            writes["n"] += data[:4] == b"\x89PNG"  # the images (the report is written too)
            if writes["n"] == 3 and data[:4] == b"\x89PNG":
                self.handle.write(data[: len(data) // 2])
                raise KeyboardInterrupt
            return self.handle.write(data)

    def fdopen(fd: int, mode: str = "r", *args: object, **kwargs: object) -> object:
        return Interrupting(real_fdopen(fd, mode, *args, **kwargs))

    monkeypatch.setattr(outputs.os, "fdopen", fdopen)
    assert _transform(tmp_path / "in", out) == 130
    assert "illuminv transform: interrupted" in capsys.readouterr().err
    # the two finished images are complete, the third never got its final name, no temp file is left
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "b.png", "transform_report.json"]
    assert all(cv2.imread(str(out / n)) is not None for n in ("a.png", "b.png"))
    monkeypatch.setattr(outputs.os, "fdopen", real_fdopen)
    assert _transform(tmp_path / "in", out) == 0  # a rerun completes
    assert sorted(p.name for p in out.glob("*.png")) == ["a.png", "b.png", "c.png", "d.png"]
    assert all(cv2.imread(str(p)) is not None for p in out.glob("*.png"))


def test_disabled_checks_non_finite_angles_do_not_crash_the_search() -> None:
    """Before the fix a NaN/Inf angle (or a NaN pixel) with the checks off gave a histogram index of -2**63:
    ``RuntimeError: index ... is out of bounds`` on CPU, a device-side assert on CUDA."""
    x = torch.rand(2, 3, 8, 8)
    bad = torch.tensor([float("nan"), 3.0])
    with iv.checks_disabled():
        assert iv.entropy_curve(x, bad).shape == (2, 2)
        assert iv.entropy_curve(x, bad, method="pixels").shape == (2, 2)
        assert iv.invariant_angle(x, center=bad).angle.shape == (2,)
        assert iv.invariant_angle(x, angles=torch.tensor([float("inf"), 3.0])).angle.shape == (2,)
    with pytest.raises(ValueError, match="angles contains non-finite values"):
        iv.entropy_curve(x, bad)


def test_cli_outputs_get_the_usual_file_mode(tmp_path: Path) -> None:
    """Before the fix every output had mode 0600 (``tempfile.mkstemp``'s, kept by ``os.replace``): unreadable
    by the group and others, unlike a plain ``open(path, "w")``."""
    _img(tmp_path / "in" / "a.png")
    assert _transform(tmp_path / "in", tmp_path / "out") == 0
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "out" / "a.png").stat().st_mode & 0o777 == 0o666 & ~umask
