"""Compilers and export of the fixed-angle inference path: torch.compile, torch.export and ONNX (onnxruntime).

The searched angle is not covered: ``torch.export`` (and so the ONNX exporter) stops at the angle search's
sparse CSR Radon operator ("Sparse CSR tensors do not have strides"); see docs/training.md.
"""

from __future__ import annotations

import shutil
import threading
import warnings

import onnxruntime
import pytest
import torch

from illuminv_torch import compiled as compiled_backend
from illuminv_torch.layer import IlluminationInvariant
from illuminv_torch.wiener import WienerSettings

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("one_thread")]

ANGLE = 40.0




def _inputs() -> list[torch.Tensor]:
    """Two colour batches and one grey (R = G = B) batch: the exported graph must keep the achromatic branch."""
    g = torch.Generator().manual_seed(0)
    colour = [0.05 + 0.9 * torch.rand(2, 3, 24, 32, generator=g) for _ in range(2)]
    grey = (0.05 + 0.9 * torch.rand(2, 1, 24, 32, generator=g)).expand(2, 3, 24, 32).contiguous()
    return [*colour, grey]


def test_compile_fixed_angle_matches_eager():
    torch._dynamo.reset()
    layer = IlluminationInvariant(fixed_angle=ANGLE).eval()
    compiled = torch.compile(layer)
    for x in _inputs():
        torch.testing.assert_close(compiled(x), layer(x), rtol=1e-4, atol=1e-4)



def test_cached_builder_runs_eagerly_once_under_compile():
    """A ``tensor_cache`` builder called inside a compiled function runs eagerly and is cached: built once for two
    compiled calls (a traced builder was rebuilt in every call, the angle search's sparse ``coalesce`` 0.45 s of a
    0.47 s call), and what it caches is a real tensor, which a later eager call gets back."""
    from illuminv_torch._cache import tensor_cache

    torch._dynamo.reset()
    builds = []

    @tensor_cache(maxsize=2)
    def operator(n: int) -> torch.Tensor:
        builds.append(n)
        return torch.arange(float(n))

    compiled = torch.compile(lambda x: x * operator(x.shape[-1]), backend="eager")
    x = torch.ones(2, 5)
    for _ in range(2):
        torch.testing.assert_close(compiled(x), torch.arange(5.0).expand(2, 5))
    assert builds == [5]
    assert type(operator(5)) is torch.Tensor and builds == [5]


def test_static_sizes_specialises_the_image_size_under_compile():
    """``static_sizes`` gives the sizes as ints; under ``torch.compile(dynamic=True)`` a function that uses it gets
    one static graph per image size (dynamo guards on the values), while the batch size stays symbolic."""
    from illuminv_torch._shapes import static_sizes

    assert static_sizes(torch.zeros(2, 1, 5, 7)) == (5, 7)
    torch._dynamo.reset()
    graphs: list[list[object]] = []

    def backend(gm, example_inputs):
        graphs.append([tuple(e.shape) if isinstance(e, torch.Tensor) else e for e in example_inputs])
        return gm

    @torch.compile(backend=backend, dynamic=True)
    def scaled(x):
        h, w = static_sizes(x)
        return x * (0.5 * min(h, w))

    for b, h, w in ((2, 4, 6), (3, 4, 6), (2, 5, 8)):
        torch.testing.assert_close(scaled(torch.ones(b, 1, h, w)), torch.full((b, 1, h, w), 0.5 * min(h, w)))
    assert len(graphs) == 2  # a new batch size reuses the graph, a new image size compiles a new one
    image_sizes = [shape[-2:] for inputs in graphs for shape in inputs if isinstance(shape, tuple)]
    assert image_sizes == [(4, 6), (5, 8)]  # constants in the graphs, not symbols


@pytest.mark.filterwarnings("ignore:Dynamo does not know how to trace the builtin:UserWarning")
def test_compiled_tracked_layer_compiles_once_not_per_frame():
    """The tracked layer (the robot preset's ``tracking``) under ``torch.compile``: the tracker's counters and
    streams are Python state that changes every frame. Traced, each new value was a guard and each frame a
    recompilation (6 frames: 29 -> 47 graphs with this counting backend); the tracker now runs eagerly inside
    the compiled layer, so after the first frame no graph is added, and every frame equals the eager layer's."""
    torch._dynamo.reset()
    graphs: list[int] = []

    def backend(gm, example_inputs):
        graphs.append(len(example_inputs))
        return gm.forward

    compiled_layer, eager_layer = (IlluminationInvariant(tracking="streams") for _ in range(2))
    compiled = torch.compile(compiled_layer, backend=backend)
    g = torch.Generator().manual_seed(0)
    counts = []
    with torch.no_grad():
        for _ in range(6):
            x = torch.rand(2, 3, 32, 48, generator=g)
            with compiled_backend.disabled():  # the eager torch path: what the traced graph computes
                expected = eager_layer(x)
            assert torch.equal(compiled(x), expected)
            counts.append(len(graphs))
    assert counts[0] > 0 and counts[1:] == [counts[0]] * 5
    assert compiled_layer.tracker.frames == eager_layer.tracker.frames == 12
    assert torch.equal(compiled_layer.tracker.angle, eager_layer.tracker.angle)


# The angle sweep's sparse Radon operator is built with torch.sparse_coo_tensor, which dynamo does not trace: it
# breaks the graph there (runs that part eagerly) and says so once; the result is still checked against eager.
@pytest.mark.filterwarnings("ignore:Dynamo does not know how to trace the builtin:UserWarning")
def test_compile_default_layer_matches_eager():
    """``torch.compile(IlluminationInvariant())`` with default settings (searched angle, scale-free Wiener, trust
    fusion) equals eager up to the rounding of inductor's fused kernels (measured 2e-6 here): the compiled layer
    runs the same paths, the blocked Wiener solve included (its cached operators are built eagerly,
    ``illuminv_torch._cache``).

    A second input size recompiles with the default ``dynamic=None``, i.e. with symbolic sizes; before
    ``illuminv_torch._shapes.static_sizes`` that recompilation ran for more than 200 s at these sizes (inductor's
    range analysis of the size arithmetic), now 20 s on the project's Intel Xeon host (2 threads, inductor's cache
    warm) and 308 s on its AMD EPYC 2.0 GHz host with an empty cache and the other core busy (session 10; 118 s there
    with a warm cache). The watchdog turns a hang into a failure; at 600 s it leaves that slow host a margin of 1.9x
    (at 400 s, 1.3x), and the hang it guards against did not finish in 12 minutes on the faster host."""
    if shutil.which("c++") is None and shutil.which("g++") is None and shutil.which("clang++") is None:
        pytest.skip("torch.compile's default backend (inductor) needs a C++ compiler on the CPU; none on PATH")
    torch._dynamo.reset()
    layer = IlluminationInvariant()
    compiled = torch.compile(layer)
    g = torch.Generator().manual_seed(1)
    results: dict[tuple[int, int], tuple[torch.Tensor, torch.Tensor]] = {}

    def run() -> None:
        for size in ((24, 32), (40, 48)):
            low = torch.rand(2, 3, 3, 4, generator=g)
            x = (0.7 * torch.nn.functional.interpolate(low, size=size, mode="bilinear") + 0.25 * torch.rand(
                2, 3, *size, generator=g)).clamp(0.0, 1.0)
            with torch.no_grad():
                results[size] = (compiled(x), layer(x))

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(timeout=600.0)
    assert not worker.is_alive(), "torch.compile with default settings took > 600 s for two input sizes"
    assert list(results) == [(24, 32), (40, 48)]
    for found, expected in results.values():
        assert torch.isfinite(found).all()
        torch.testing.assert_close(found, expected, rtol=1e-5, atol=1e-5)


def test_export_fixed_angle_inference_path():
    layer = IlluminationInvariant(fixed_angle=ANGLE).eval()
    first, *others = _inputs()
    program = torch.export.export(layer, (first,))
    for x in others:  # new values through the traced graph, the grey batch included
        torch.testing.assert_close(program.module()(x), layer(x), rtol=1e-5, atol=1e-5)


def test_onnx_export_fixed_angle_matches_onnxruntime(tmp_path):
    layer = IlluminationInvariant(fixed_angle=ANGLE).eval()
    first, *others = _inputs()
    path = tmp_path / "layer.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(layer, (first,), str(path), dynamo=True, opset_version=18)
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    for x in others:
        (out,) = session.run(None, {name: x.numpy()})
        torch.testing.assert_close(torch.from_numpy(out), layer(x), rtol=1e-4, atol=1e-4)


def test_eager_calls_after_export_do_not_reuse_traced_operators():
    # Operators cached per shape (banded factorisation, grey weights, interpolation matrices) must not be
    # built from the fake tensors of an export trace: an eager call of the same, so far unseen, shape after
    # the export must still compute real values (it used to fail on a cached fake tensor).
    layer = IlluminationInvariant(fixed_angle=ANGLE).eval()
    x = 0.05 + 0.9 * torch.rand(1, 3, 26, 34, generator=torch.Generator().manual_seed(3))
    torch.export.export(layer, (x,))
    out = layer(x)
    assert type(out) is torch.Tensor
    # an independent Wiener path
    reference = IlluminationInvariant(wiener=WienerSettings(solver="spectral"), fixed_angle=ANGLE).eval()(x)
    torch.testing.assert_close(out, reference, rtol=1e-4, atol=1e-4)
