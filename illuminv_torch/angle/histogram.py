r"""Chromaticity points, their 2-D soft histogram, its projections and the entropy estimators (Sec. III-B).

The invariant angle minimises the entropy of the projected image ``I'(theta)`` (eq. 13): the points
(:func:`chroma_points`, log-chromaticity of eq. 11-12 and the mask), their soft histogram
(:func:`histogram_from_points`), the entropy of its projection with one bin width per image, on the histogram
(cost ``bins^2 x angles``, :func:`entropy_from_histogram`, :func:`sweep_entropy`) or per pixel
(cost ``pixels x angles``, :func:`pixel_entropy`). ``"fixed"`` (default) is the differential entropy
:math:`-\sum_k p_k \log p_k + \log h`; ``"finlayson"`` that of Finlayson, Drew & Lu (IJCV 2009): the middle
90 % of the projected mass, Scott's-rule bins :math:`h = 3.5 \sigma N^{-1/3}`, the discrete entropy. Both are
piecewise linear in the chromaticity and the angle, hence differentiable.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import torch

from .. import compiled
from .._cache import tensor_cache
from .._checks import check_angles, check_chromaticity, check_image, checks_disabled, compute_dtype
from .._chunks import chunk_sizes
from ..chromaticity.log_chromaticity import log_chromaticity, mask_and_achromatic
from .settings import ESTIMATORS, Histogram

__all__ = [
    "METHODS", "ChromaHistogram", "ChromaPoints", "achromatic_images", "cell_projections", "chroma_histogram",
    "chroma_points", "entropy_curve", "entropy_from_histogram", "histogram_from_points", "pixel_entropy",
    "projection_bins", "subsample_step", "sweep_entropy",
]  # fmt: skip

METHODS = ("histogram", "pixels")
"""The two estimates of :func:`entropy_curve`: on the 2-D histogram, or per pixel."""

_FINLAYSON_MAX_BINS = 512  # Scott's rule gives ~N^(1/3) bins: 512 covers images of tens of megapixels
_MIN_HALF_WIDTH = 1e-3  # floor of the histogram half-width (log units), for images of (almost) one colour
_SPEED_STEP = 4  # the largest step subsample_step takes for the sake of speed alone (one sample per 4 x 4 pixels)
_FINE_CHUNK_BYTES = 4 * 2**20  # bytes of pixel_entropy's (B, A, N) index tensor per chunk of the batch


class ChromaHistogram(NamedTuple):
    """A batch of 2-D soft histograms of log-chromaticity (see :func:`chroma_histogram`).

    Attributes:
        mass: ``(B, bins, bins)`` cell masses, axis 1 ``chi_1``, axis 2 ``chi_2``; ``None`` for a frame only.
        center: ``(B, 2)`` chromaticity of the grid's centre (the weighted mean).
        half_width: ``(B,)`` half the side of the square grid in log units; a cell is ``2 half_width / bins``.
        count: ``(B,)`` number of points that carry chromaticity.
    """

    mass: torch.Tensor
    center: torch.Tensor
    half_width: torch.Tensor
    count: torch.Tensor

    def select(self, index: torch.Tensor | slice) -> ChromaHistogram:
        """The histograms of the images ``index`` (a slice or an index tensor along the batch)."""
        return ChromaHistogram(*(None if t is None else t[index] for t in self))


class ChromaPoints(NamedTuple):
    """The chromaticity points of a batch that the angle stage works on (see :func:`chroma_points`).

    Attributes:
        chi: ``(B, 2, N)`` log-chromaticity of the samples in the compute dtype; 0 where the weight is 0.
        weight: ``(B, 1, N)`` 1 where :func:`~illuminv_torch.chromaticity.chromaticity_mask` keeps the sample.
        achromatic: ``(B,)`` bool, :func:`~illuminv_torch.chromaticity.is_achromatic` on the same samples.
    """

    chi: torch.Tensor
    weight: torch.Tensor
    achromatic: torch.Tensor

    def select(self, index: torch.Tensor | slice) -> ChromaPoints:
        """The points of the images ``index`` (a slice or an index tensor along the batch)."""
        return ChromaPoints(self.chi[index], self.weight[index], self.achromatic[index])


def chroma_histogram(
    image: torch.Tensor, chromaticity: str = "band_ratio", histogram: Histogram = Histogram()
) -> ChromaHistogram:
    r"""2-D soft histogram (:class:`ChromaHistogram`, compute dtype) of the masked log-chromaticity of each image.

    The square grid is centred on the mean :math:`\bar\chi` of the kept single pixels (at most ``max_pixels``),
    half-width :math:`s \sqrt{\sigma_1^2 + \sigma_2^2}` (``s = span``, floored at 1e-3); each point votes
    bilinearly into its four nearest cells (:func:`histogram_from_points`). Differentiable w.r.t. the image.

    Example:
        >>> chroma_histogram(torch.rand(2, 3, 16, 16), histogram=Histogram(bins=32)).mass.shape
        torch.Size([2, 32, 32])
    """
    image = check_image(image)
    check_chromaticity(chromaticity)
    return histogram_from_points(chroma_points(image, chromaticity, histogram), histogram)


def subsample_step(pixels: int, max_pixels: int | None) -> int:
    """The grid step ``s`` of the samples of ``pixels`` pixels: 1 up to ``max_pixels`` (or ``None``); above, the
    larger of ``ceil(sqrt(pixels / max_pixels))`` and the largest ``s <= 4`` keeping ``max_pixels / 4`` samples.

    Example:
        >>> subsample_step(480 * 640, 16384), subsample_step(224 * 224, 16384)
        (5, 3)
    """
    if max_pixels is None or pixels <= max_pixels:
        return 1
    dense = math.ceil(math.sqrt(pixels / max_pixels))
    return max(dense, min(_SPEED_STEP, math.isqrt(4 * pixels // max_pixels)))


def achromatic_images(image: torch.Tensor, histogram: Histogram = Histogram()) -> torch.Tensor:
    """``(B,)`` bool: :func:`~illuminv_torch.chromaticity.is_achromatic` on the single pixels a search samples."""
    s = subsample_step(image.shape[-2] * image.shape[-1], histogram.max_pixels)
    with checks_disabled():
        x = image.to(compute_dtype(image.dtype))[:, :, ::s, ::s]
        return mask_and_achromatic(x, histogram.dark, histogram.saturated)[1]


def chroma_points(image: torch.Tensor, chromaticity: str, histogram: Histogram, pool: int = 1) -> ChromaPoints:
    """The :class:`ChromaPoints` of an already checked batch.

    The samples are every ``s``-th pixel of every ``s``-th row (:func:`subsample_step`) or, with ``pool=2``
    (:attr:`~illuminv_torch.angle.Histogram.chroma_pool`), the mean colour of the 2 x 2 block at each of them
    (every block when ``s = 1``). A block with a pixel the mask rejects is set to 0, so the mask rejects the
    block too. Rejected samples get chromaticity 0, so a NaN or Inf pixel cannot reach the histogram's indices.
    """
    if compiled.usable(image):
        from ..compiled import angle as compiled_angle

        step = subsample_step(image.shape[-2] * image.shape[-1], histogram.max_pixels)
        return ChromaPoints(*compiled_angle.chroma_points(image, chromaticity, histogram, step, pool))
    x = image.to(compute_dtype(image.dtype))
    b, h, w = x.shape[0], x.shape[-2], x.shape[-1]
    s = subsample_step(h * w, histogram.max_pixels)
    if pool == 1 or min(h, w) < 2:
        x = x[:, :, ::s, ::s] if s > 1 else x
    else:
        step = 2 if s == 1 else s
        blocks = x.unfold(2, 2, step).unfold(3, 2, step)  # (B, 3, H', W', 2, 2)
        # the four pixels of every block copied once into one contiguous (4, B, 3, H', W') tensor
        blocks = blocks.permute(4, 5, 0, 1, 2, 3).reshape(4, *blocks.shape[:4])
        with torch.no_grad():
            lo, hi = blocks.amin(dim=0).amin(dim=1, keepdim=True), blocks.amax(dim=0).amax(dim=1, keepdim=True)
            keep = (lo >= histogram.dark) & (hi <= histogram.saturated)
        x00, x01, x10, x11 = blocks.unbind(0)
        x = torch.where(keep, (x00 + x01 + x10 + x11) * 0.25, 0.0)
    x = x.contiguous()  # the sums over the points below then run in one order whatever the input's layout
    with checks_disabled():
        chi = log_chromaticity(x, chromaticity, histogram.eps)
        kept, achromatic = mask_and_achromatic(x, histogram.dark, histogram.saturated)
    kept = kept.view(b, 1, x.shape[-2] * x.shape[-1])
    return ChromaPoints(torch.where(kept, chi.flatten(2), 0.0), kept.to(x.dtype), achromatic)


def histogram_from_points(points: ChromaPoints, histogram: Histogram, mass: bool = True) -> ChromaHistogram:
    r"""The 2-D soft histogram of :func:`chroma_histogram` of :class:`ChromaPoints`.

    With :math:`u = (\chi - \bar\chi)\, G / (2 w) + (G - 1) / 2` the cell coordinates of a point (cell
    centres at :math:`0 .. G-1`), the point votes :math:`(1 - f_1)(1 - f_2)`, :math:`(1 - f_1) f_2`,
    :math:`f_1 (1 - f_2)` and :math:`f_1 f_2` into the four cells around it, :math:`f = u - \lfloor u \rfloor`.
    ``mass=False`` returns the frame only (centre, half-width, count; ``mass`` None), all that
    :func:`pixel_entropy` needs.
    """
    chi, w = points.chi, points.weight
    bins, b = histogram.bins, chi.shape[0]
    count = w.sum(dim=2, keepdim=True)
    denom = count.clamp_min(1.0)
    center = chi.sum(dim=2, keepdim=True) / denom  # chi is 0 where w is
    dev = chi - center
    var = (dev.square() * w).sum(dim=(1, 2), keepdim=True) / denom
    half_width = histogram.span * torch.sqrt(var + (_MIN_HALF_WIDTH / histogram.span) ** 2)
    frame = (center.view(b, 2), half_width.view(b), count.view(b))
    if not mass:
        return ChromaHistogram(None, *frame)  # type: ignore[arg-type]
    return ChromaHistogram(_scatter_votes(dev, w, half_width, bins), *frame)


def _scatter_votes(dev: torch.Tensor, w: torch.Tensor, half_width: torch.Tensor, bins: int) -> torch.Tensor:
    """``(B, bins, bins)``: the bilinear votes of :func:`histogram_from_points` of the points ``dev`` ``(B, 2, N)``
    from the centre, weights ``w`` ``(B, 1, N)``, in grids of half-width ``half_width`` ``(B, 1, 1)``."""
    if compiled.usable(dev, w, half_width):
        from ..compiled import angle as compiled_angle

        return compiled_angle.cell_mass(dev, w, half_width, bins)
    b = dev.shape[0]
    # cell coordinates, clamped into a padding ring of the (bins + 3)^2 grid that collects what is dropped
    u = (dev * (bins / (2.0 * half_width)) + (bins - 1) / 2.0).clamp(-1.0, float(bins))
    i0 = u.floor()
    f = u - i0
    (ix, iy), (fx, fy) = i0.long().split(1, dim=1), f.split(1, dim=1)
    pad = bins + 3
    base = ix * pad + iy + (pad + 1)  # (B, 1, N): the first of the point's four cells
    wx1 = fx * w
    wx = torch.cat([w - wx1, wx1], dim=1)  # (B, 2, N): the weights of the two rows
    wy1 = wx * fy
    votes = torch.stack([wx - wy1, wy1], dim=2)  # (B, 2, 2, N): cells +0, +1, +pad, +pad+1
    index = torch.cat([base, base + 1, base + pad, base + (pad + 1)], dim=1)
    cells = dev.new_zeros(b, pad * pad).scatter_add_(1, index.flatten(1), votes.flatten(1))
    return cells.view(b, pad, pad)[:, 1 : bins + 1, 1 : bins + 1]


def projection_bins(bins: int) -> tuple[int, int]:
    """``(half, K = 2 half + 1)``, ``half = ceil((bins - 1) / sqrt 2) + 1``: the 1-D bins (cell units, centre at
    ``half``) that hold the projection of every cell of a ``bins x bins`` grid, its linear vote included."""
    half = math.ceil((bins - 1) / math.sqrt(2.0)) + 1
    return half, 2 * half + 1


def cell_projections(bins: int, grid: torch.Tensor) -> torch.Tensor:
    r"""``(..., A, G^2)``: :math:`c_i \cos\theta + c_j \sin\theta` for cell centres :math:`c_i = i - (G - 1)/2`
    (cell units, cell ``(i, j)`` at ``i G + j``, ``G = bins``) and angles ``grid`` in degrees (eq. 13)."""
    c = torch.arange(bins, dtype=grid.dtype, device=grid.device) - (bins - 1) / 2.0
    theta = torch.deg2rad(grid).unsqueeze(-1).unsqueeze(-1)  # (..., A, 1, 1)
    return (c.view(bins, 1) * torch.cos(theta) + c.view(1, bins) * torch.sin(theta)).flatten(-2)


def _project(mass: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """Radon transform: ``(B, G, G)`` masses, ``(A,)``/``(B, A)`` degrees -> ``(B, A, K)`` 1-D histograms."""
    b, g = mass.shape[0], mass.shape[1]
    half, k = projection_bins(g)
    q = cell_projections(g, grid) + half  # (..., A, G^2)
    i0 = q.detach().floor()
    f = q - i0
    # a NaN/Inf angle (possible only with the value checks off) must not give an out-of-range index
    i0 = torch.nan_to_num(i0, nan=0.0, posinf=0.0, neginf=0.0).clamp(0, k - 2).long()
    a = grid.shape[-1]
    m = mass.reshape(b, 1, g * g)
    if i0.ndim == 2:
        i0 = i0.unsqueeze(0).expand(b, a, g * g)
    src_hi = m * f
    out = torch.zeros(b, a, k, dtype=mass.dtype, device=mass.device)
    return out.scatter_add(2, i0, m - src_hi).scatter_add(2, i0 + 1, src_hi)


def _entropy(counts: torch.Tensor, cell: torch.Tensor | None = None) -> torch.Tensor:
    r"""Entropy in nats of ``(B, A, K)`` 1-D histograms, :math:`-\sum_k p_k \log p_k` (+ :math:`\log h` for bins
    of width ``cell`` ``(B,)``); finite gradients for an empty histogram and at ``p = 0``."""
    total = counts.sum(dim=-1, keepdim=True)
    p = counts / (total + (total == 0))
    plogp = (p * p.clamp_min(torch.finfo(p.dtype).tiny).log()).sum(dim=-1)
    return -plogp if cell is None else cell.log().unsqueeze(1) - plogp


def _finlayson(mass: torch.Tensor, grid: torch.Tensor, proj: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """Finlayson et al. 2009: middle 90 % of the mass, Scott's-rule bins, discrete Shannon entropy (nats)."""
    b, g = mass.shape[0], mass.shape[1]
    half = (proj.shape[-1] - 1) // 2
    total = proj.sum(dim=-1, keepdim=True)
    cdf = (proj / torch.where(total > 0, total, 1.0)).cumsum(dim=-1).detach().contiguous()
    probs = torch.tensor([0.05, 0.95], dtype=mass.dtype, device=mass.device).expand(*cdf.shape[:-1], 2).contiguous()
    lo_hi = torch.searchsorted(cdf, probs).to(mass.dtype) - half  # (B, A, 2) in cell units
    lo, hi = lo_hi[..., :1], lo_hi[..., 1:]
    p = cell_projections(g, grid)  # (..., A, G^2)
    p = p.expand(b, grid.shape[-1], g * g) if p.ndim == 2 else p
    m = mass.reshape(b, 1, g * g) * ((p >= lo) & (p <= hi))
    n = m.sum(dim=-1, keepdim=True)
    n = torch.where(n > 0, n, 1.0)
    mean = (m * p).sum(dim=-1, keepdim=True) / n
    sigma = torch.sqrt(((p - mean) ** 2 * m).sum(dim=-1, keepdim=True) / n + 1e-12)
    n_pixels = (0.9 * count).clamp_min(1.0).view(b, 1, 1)
    width = 3.5 * sigma * n_pixels.pow(-1.0 / 3.0)
    t = (p - lo) / width - 0.5
    i0 = t.detach().floor()
    f = t - i0
    i0 = (i0.long() + 1).clamp(0, _FINLAYSON_MAX_BINS - 2)
    src_hi = m * f
    hist = torch.zeros(b, grid.shape[-1], _FINLAYSON_MAX_BINS, dtype=mass.dtype, device=mass.device)
    return _entropy(hist.scatter_add(2, i0, m - src_hi).scatter_add(2, i0 + 1, src_hi))


def entropy_from_histogram(
    hist: ChromaHistogram, angles: torch.Tensor | float, estimator: str = "fixed"
) -> torch.Tensor:
    """``(B, A)`` entropy in nats of the projection (eq. 13) of the histograms onto ``angles`` (degrees, ``(A,)``
    or ``(B, A)``) with the ``estimator``; constant over the angles for an image whose mask is empty."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    mass = hist.mass
    grid = check_angles(angles, mass.shape[0], mass)
    proj = _project(mass, grid)
    if estimator == "finlayson":
        return _finlayson(mass, grid, proj, hist.count)
    return _entropy(proj, 2.0 * hist.half_width / mass.shape[1])


@tensor_cache(maxsize=8)
def _radon_operator(
    bins: int, n_angles: int, device: torch.device, dtype: torch.dtype, first: int | None = None
) -> torch.Tensor:
    """:func:`_project` on the grid ``k 180 / n_angles`` (its first ``first`` angles), a cached CSR matrix."""
    grid = torch.arange(n_angles if first is None else first, dtype=torch.float64) * (180.0 / n_angles)
    n_angles = grid.numel()
    g = bins
    half, k = projection_bins(g)
    q = cell_projections(g, grid) + half  # (A, G^2)
    i0 = q.floor()
    f = q - i0
    rows = (torch.arange(n_angles).view(-1, 1) * k + i0.long()).flatten()
    cols = torch.arange(g * g).repeat(n_angles)
    index = torch.stack([torch.cat([rows, rows + 1]), torch.cat([cols, cols])])
    values = torch.cat([(1.0 - f).flatten(), f.flatten()])
    coo = torch.sparse_coo_tensor(index, values, (n_angles * k, g * g), check_invariants=False).coalesce()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta state"
        csr = coo.to_sparse_csr()
        return torch.sparse_csr_tensor(  # int32 indices
            csr.crow_indices().to(torch.int32), csr.col_indices().to(torch.int32), csr.values(), csr.shape
        ).to(device=device, dtype=dtype)


@tensor_cache(maxsize=8)
def _symmetric_sources(n_angles: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """``(view, angle)``: grid angle ``p`` is angle ``angle[p] <= 45`` deg of view ``view[p]`` (sweep_entropy)."""
    half, quarter = n_angles // 2, n_angles // 4
    view, angle = [], []
    for p in range(n_angles):
        if p <= quarter:  # phi = theta
            view.append(0), angle.append(p)
        elif p <= half:  # phi = 90 - theta: the transposed mass
            view.append(1), angle.append(half - p)
        elif p <= half + quarter:  # phi = 90 + theta: the transpose of the flipped mass
            view.append(3), angle.append(p - half)
        else:  # phi = 180 - theta: the mass flipped along chi_1
            view.append(2), angle.append(n_angles - p)
    return torch.tensor(view, device=device), torch.tensor(angle, device=device)


def sweep_entropy(hist: ChromaHistogram, step: float, estimator: str = "fixed") -> tuple[torch.Tensor, torch.Tensor]:
    r"""``(grid (n,), entropy (B, n))``: the entropy on the ``n = round(180 / step)`` angles ``k 180 / n`` (the
    coarse sweep), without gradient.

    ``"fixed"`` applies a cached sparse Radon operator (the values of :func:`entropy_from_histogram` up to
    rounding). The cell centres are symmetric, so the projection onto :math:`90° - \theta`, :math:`180° - \theta`
    or :math:`90° + \theta` is that onto :math:`\theta` of the transposed, flipped or flipped-and-transposed
    histogram: for an even ``n`` and batch 1 the operator holds the angles up to 45° only, applied to the four
    views at once.
    """
    mass = hist.mass
    b, g = mass.shape[0], mass.shape[1]
    n = max(round(180.0 / step), 1)
    grid = torch.arange(n, dtype=mass.dtype, device=mass.device) * (180.0 / n)
    # no bf16 sparse-CSR matmul exists; the mass is float32 or float64
    with torch.no_grad(), torch.autocast(mass.device.type, enabled=False):
        if estimator != "fixed":
            return grid, entropy_from_histogram(hist, grid, estimator)
        if n % 2 or b != 1:
            op = _radon_operator(g, n, mass.device, mass.dtype)
            proj = (op @ mass.reshape(b, g * g).T.contiguous()).T.reshape(b, n, op.shape[0] // n)
        else:
            base = n // 4 + 1  # the grid angles 0 .. 45 deg
            op = _radon_operator(g, n, mass.device, mass.dtype, base)
            m = mass[0]
            flipped = m.flip(0)
            # the four views as the columns of one row-major (G^2, 4) operand (a transposed one is copied first)
            proj = op @ torch.stack((m, m.T, flipped, flipped.T), dim=-1).reshape(g * g, 4)  # (base * K, 4)
            view, angle = _symmetric_sources(n, mass.device)
            proj = proj.view(base, op.shape[0] // base, 4)[angle, :, view].unsqueeze(0)  # (1, n, K)
        return grid, _entropy(proj.clamp_min(0.0), 2.0 * hist.half_width / g)


def entropy_curve(
    image: torch.Tensor,
    angles: torch.Tensor | float,
    method: str = "histogram",
    chromaticity: str = "band_ratio",
    histogram: Histogram = Histogram(),
) -> torch.Tensor:
    """Shannon entropy of the shadow-free image ``I'(theta)`` (eq. 13) for each image and candidate angle.

    A soft-histogram estimate (:mod:`~illuminv_torch.angle.histogram`) on the masked single pixels, at most
    ``max_pixels`` per image; differentiable w.r.t. the image and the angles.

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        angles: candidate ``theta`` in degrees, shared ``(A,)`` or per image ``(B, A)``.
        method: ``"histogram"`` (default, cost ``bins^2 x A``) or ``"pixels"`` (cost ``pixels x A``, the
            ``"fixed"`` estimator only).
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        histogram: the :class:`~illuminv_torch.angle.Histogram` settings.

    Returns:
        Entropy in nats, in the dtype of ``image``.

    Raises:
        ValueError: an unknown ``method``, or ``"pixels"`` with the ``"finlayson"`` estimator.

    Shape:
        - image: :math:`(B, 3, H, W)`; angles :math:`(A,)` or :math:`(B, A)`; output :math:`(B, A)`

    Example:
        >>> entropy_curve(torch.rand(2, 3, 16, 16), torch.arange(0.0, 180.0, 10.0)).shape
        torch.Size([2, 18])
    """
    image = check_image(image)
    check_chromaticity(chromaticity)
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "pixels" and histogram.estimator != "fixed":
        raise ValueError('method="pixels" computes the "fixed" estimator only')
    points = chroma_points(image, chromaticity, histogram)
    hist = histogram_from_points(points, histogram)
    if method == "pixels":
        grid = check_angles(angles, points.chi.shape[0], points.chi)
        return pixel_entropy(points, hist, grid, histogram.fine_bins).to(image.dtype)
    return entropy_from_histogram(hist, angles, histogram.estimator).to(image.dtype)


def pixel_entropy(points: ChromaPoints, hist: ChromaHistogram, grid: torch.Tensor, bins: int) -> torch.Tensor:
    r"""``(B, A)`` differential entropy of the per-pixel projections onto ``grid`` (the ``"fixed"`` estimator).

    Each point inside the histogram's square (``hist`` may be a frame only) votes :math:`1 - f` and :math:`f`
    into the 1-D bins :math:`\lfloor q \rfloor` and :math:`\lfloor q \rfloor + 1` of
    :math:`q = (\cos\theta, \sin\theta) \cdot (\chi - \bar\chi) / h + \mathrm{half}`, bins of width
    :math:`h = 2 w / \mathrm{bins}`. Large batches run in chunks so that the ``(B, A, N)`` temporaries stay small.
    """
    if compiled.usable(points.chi, points.weight, hist.center, hist.half_width, grid):
        from ..compiled import angle as compiled_angle

        counts = compiled_angle.window_histograms(points.chi, points.weight, hist.center, hist.half_width, grid, bins)
        return _entropy(counts, 2.0 * hist.half_width / bins)
    chi = points.chi
    b, a, n = chi.shape[0], grid.shape[-1], chi.shape[-1]
    sizes = chunk_sizes(b, a * n * 8, _FINE_CHUNK_BYTES)  # the int64 bin indices are the largest temporary
    if len(sizes) > 1:
        parts, start = [], 0
        for size in sizes:
            part = slice(start, start + size)
            g = grid if grid.ndim == 1 else grid[part]
            parts.append(pixel_entropy(points.select(part), hist.select(part), g, bins))
            start += size
        return torch.cat(parts)
    half_width = hist.half_width.view(b, 1, 1)
    half = math.ceil(bins / math.sqrt(2.0)) + 1
    # a NaN/Inf angle (possible only with the value checks off) is mapped to 0 so that every index stays in range
    theta = torch.nan_to_num(torch.deg2rad(grid), nan=0.0, posinf=0.0, neginf=0.0).expand(b, a)
    # q = half + direction . dev as ONE product with a constant third coordinate
    direction = torch.stack([torch.cos(theta), torch.sin(theta), torch.full_like(theta, float(half))], dim=-1)
    dev = chi - hist.center.unsqueeze(-1)
    used = (dev.abs() <= half_width).all(dim=1, keepdim=True) & (points.weight > 0)  # (B, 1, N)
    dev = torch.where(used, dev, 0.0) * (bins / (2.0 * half_width))
    # |direction . dev| <= sqrt(2) bins / 2 <= half - 1, so q lies in [1, 2 half - 1] (truncation is the floor)
    q = torch.bmm(direction, torch.nn.functional.pad(dev, (0, 0, 0, 1), value=1.0))  # (B, A, N)
    i0 = q.long()
    upper = q.new_zeros(b, a, 2 * half + 2).scatter_add_(2, i0, torch.frac(q))
    count = torch.zeros_like(upper).scatter_add_(2, i0, used.to(q.dtype).expand(b, a, n))
    # the lower vote 1 - f of a point is its count minus its upper vote; the last bin's upper vote is always 0
    return _entropy(count - upper + upper.roll(1, dims=-1), 2.0 * hist.half_width / bins)
