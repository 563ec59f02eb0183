"""Chromaticity points, their 2-D soft histogram, its projections and the entropy estimators (Finlayson 2009).

The paper (Shakeri & Zhang 2016, Sec. III-B) finds the invariant direction of eq. 13 by minimising the Shannon
entropy of the projected image ``I'(theta)``. This module holds everything the angle stage computes on the
chromaticity of an image, in the order an image goes through it:

1. **points** (:func:`chroma_points`): the image subsampled to at most ``max_pixels`` pixels (:func:`subsample`,
   optionally 2 x 2 chroma-pooled), its log-chromaticity ``chi'`` (eq. 11-12) and the weight of each point
   (:func:`~illuminv_torch.chromaticity.chromaticity_mask`), plus whether the image is achromatic;
2. **histogram** (:func:`histogram_from_points`): one 2-D soft histogram of ``chi'`` per image (bilinear
   assignment of every weighted point to a ``bins x bins`` grid of square cells centred on the weighted mean with
   half-width ``span`` total standard deviations; points outside are dropped);
3. **projection geometry** (:func:`cell_projections`, :func:`projection_bins`): the projection of every cell
   centre onto each angle, shared by the Radon transform, its cached sparse operator and the Finlayson estimator;
4. **estimators**, neither of which builds a ``(pixels x angles x bins)`` tensor:

   * on the histogram (cost ``bins^2 x angles``, independent of the image size; used for sweeps): each cell's
     mass is projected onto each angle and assigned linearly (triangular kernel) to 1-D bins as wide as the
     cells (:func:`entropy_from_histogram`, :func:`sweep_entropy`);
   * per pixel (cost ``pixels x angles``; used to refine a few angles, :func:`pixel_entropy`): every point's
     ``I'`` is assigned linearly to 1-D bins ``2 half_width / fine_bins`` wide (default 512 bins, about 0.006
     log units), a resolution the 2-D grid cannot afford and that the narrow clusters of textured materials
     need.

Both are piecewise linear in the chromaticity and the angle, hence differentiable w.r.t. the image and the
angle. The estimator (:attr:`~illuminv_torch.angle.Histogram.estimator`):

* ``"fixed"`` (default): the differential entropy ``-sum p log p + log h`` with one absolute bin width ``h``
  for every angle of an image. A consistent bandwidth is what makes entropies at different angles comparable:
  with a width that follows the spread of each projection, the entropy no longer sees the spread that
  collapses at the invariant angle. On the synthetic Planckian scenes of the tests it finds the true angle
  far more often than the baseline (see the printed distributions).
* ``"finlayson"``: the faithful baseline of Finlayson, Drew & Lu (IJCV 2009), on the 2-D histogram: per angle
  the middle 90 % of the projected mass is kept (the 5 % tails are dropped, not clipped), the bin width follows
  Scott's rule ``h = 3.5 sigma N^(-1/3)`` from the trimmed standard deviation ``sigma`` and count ``N``, and
  the discrete Shannon entropy ``-sum p log p`` of that histogram is returned.

The fast paths (subsampling, the cached sparse sweep and its symmetric quarter operator, the scatter of the
per-pixel votes) are described in ``docs/performance.md``, "Angle search".
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import torch
import torch.nn.functional as F

from .._cache import tensor_cache
from .._checks import check_angles, check_chromaticity, check_image, checks_disabled, compute_dtype
from .._chunks import chunk_sizes
from ..chromaticity.log_chromaticity import (
    DEFAULT_DARK,
    DEFAULT_SATURATED,
    is_achromatic,
    log_chromaticity,
    mask_and_achromatic,
)
from .settings import ESTIMATORS, Histogram

__all__ = [
    "METHODS",
    "ChromaHistogram",
    "ChromaPoints",
    "achromatic_images",
    "cell_projections",
    "chroma_histogram",
    "chroma_points",
    "entropy_curve",
    "entropy_from_histogram",
    "histogram_from_points",
    "pixel_entropy",
    "projection_bins",
    "subsample",
    "subsample_step",
    "sweep_entropy",
]

METHODS = ("histogram", "pixels")
"""The two estimates of :func:`entropy_curve`: on the 2-D histogram, or per pixel."""

_FINLAYSON_MAX_BINS = 512  # Scott's rule gives ~N^(1/3) bins: 512 covers images of tens of megapixels
_MIN_HALF_WIDTH = 1e-3  # floor of the histogram half-width (log units), for images of (almost) one colour
#: The largest step :func:`subsample_step` takes for the sake of speed alone (one sample per 4 x 4 pixels).
_SPEED_STEP = 4
#: Bytes of the per-pixel stage's ``(B, A, N)`` index tensor per chunk of the batch (:func:`pixel_entropy`):
#: small enough that its temporaries stay in the CPU's L2 cache (docs/performance.md, "Angle search").
_FINE_CHUNK_BYTES = 4 * 2**20


class ChromaHistogram(NamedTuple):
    """A batch of 2-D soft histograms of log-chromaticity (see :func:`chroma_histogram`).

    Attributes:
        mass: ``(B, bins, bins)`` cell masses (sum of mask weights); axis 1 is ``chi_1``, axis 2 ``chi_2``;
            ``None`` for a frame without mass (:func:`histogram_from_points` with ``mass=False``).
        center: ``(B, 2)`` chromaticity of the grid's centre (the weighted mean).
        half_width: ``(B,)`` half the side of the square grid, in log units; a cell is ``2 half_width / bins``.
        count: ``(B,)`` total mask weight (number of pixels that carry chromaticity).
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
        chi: ``(B, 2, N)`` log-chromaticity of the (subsampled) pixels, in the compute dtype; 0 where the weight
            is 0.
        weight: ``(B, N)`` mask weight of each point: 1 where
            :func:`~illuminv_torch.chromaticity.chromaticity_mask` keeps it (its chromaticity is then finite),
            else 0.
        achromatic: ``(B,)`` bool, :func:`~illuminv_torch.chromaticity.is_achromatic` (default tolerances) on
            the same pixels.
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
    r"""2-D soft histogram of the log-chromaticity of each image, weighted by the chromaticity mask.

    The grid is square (same cell size on both axes, so that its projection onto any direction has the same
    absolute resolution), centred on the mask-weighted mean of :math:`\chi'` with half-width
    ``span * sqrt(var_1 + var_2)`` (floored at 1e-3); each pixel's weight is split bilinearly between the
    four nearest cell centres; pixels beyond the grid, and pixels the mask rejects, are dropped. Centre and
    width are differentiable functions of the image, so the whole histogram is.

    Images larger than ``histogram.max_pixels`` are subsampled on a regular grid (:func:`subsample`) before the
    histogram: the angle is a global statistic, 16384 pixels are plenty for it, and the cost then no longer grows
    with the image. Gradients reach only the sampled pixels; ``max_pixels=None`` uses every pixel. Single pixels
    are binned (``histogram.chroma_pool`` is the search's).

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        chromaticity: ``"band_ratio"`` (eq. 11, default) or ``"geometric_mean"``.
        histogram: the :class:`~illuminv_torch.angle.Histogram` settings (``bins``, ``span``, ``max_pixels``,
            ``eps``, ``dark``, ``saturated`` are used).

    Returns:
        A :class:`ChromaHistogram` in the compute dtype (float32 for half-precision input).

    Shape:
        - image: :math:`(B, 3, H, W)`
        - mass: :math:`(B, bins, bins)`; center :math:`(B, 2)`; half_width, count :math:`(B,)`

    Example:
        >>> chroma_histogram(torch.rand(2, 3, 16, 16), histogram=Histogram(bins=32)).mass.shape
        torch.Size([2, 32, 32])
    """
    image = check_image(image)
    check_chromaticity(chromaticity)
    return histogram_from_points(chroma_points(image, chromaticity, histogram), histogram)


def subsample(
    image: torch.Tensor,
    max_pixels: int | None,
    pool: int = 1,
    dark: float = DEFAULT_DARK,
    saturated: float = DEFAULT_SATURATED,
) -> torch.Tensor:
    """Every ``s``-th row and column (:func:`subsample_step`), in the compute dtype, contiguous.

    ``pool=2``: the mean colour of the 2 x 2 block starting at each sampled pixel instead (the chroma resolution
    of 4:2:0 JPEG, see :data:`~illuminv_torch.angle.DEFAULT_CHROMA_POOL`); when no subsampling is needed
    (``s = 1``) the image is 2 x 2 average-pooled (a trailing odd row or column is dropped), so the search sees a
    quarter of the pixels. A block with a pixel that :func:`~illuminv_torch.chromaticity.chromaticity_mask`
    rejects (a channel below ``dark`` or above ``saturated``) is set to 0, so the mask rejects the block too:
    the mean of clipped or black pixels is no colour of the scene. Images with a side below 2 are only
    subsampled. Fast path: see ``docs/performance.md``, "Angle search".

    Args:
        image: an already checked RGB batch.
        max_pixels: the largest number of samples per image (:func:`subsample_step`), or ``None``.
        pool: 1 (single pixels) or 2 (2 x 2 blocks).
        dark: the mask's dark threshold (``pool=2`` only).
        saturated: the mask's saturation threshold (``pool=2`` only).

    Returns:
        The subsampled batch ``(B, 3, H', W')``.
    """
    x = image.to(compute_dtype(image.dtype))
    h, w = x.shape[-2:]
    s = subsample_step(h * w, max_pixels)
    if pool == 1 or min(h, w) < 2:
        return (x[:, :, ::s, ::s] if s > 1 else x).contiguous()
    step = 2 if s == 1 else s
    a, b = x[:, :, 0 : h - 1 : step], x[:, :, 1:h:step]
    # the four pixels of every block copied once into one contiguous (4, B, C, nr, nc) tensor, then reduced one
    # dimension at a time (see docs/performance.md)
    blocks = torch.stack((a[..., 0 : w - 1 : step], a[..., 1:w:step], b[..., 0 : w - 1 : step], b[..., 1:w:step]))
    with torch.no_grad():
        lo = blocks.amin(dim=0).amin(dim=1)
        hi = blocks.amax(dim=0).amax(dim=1)
        keep = ((lo >= dark) & (hi <= saturated)).unsqueeze(1)
    mean = (blocks[0] + blocks[1] + blocks[2] + blocks[3]) * 0.25
    return torch.where(keep, mean, torch.zeros_like(mean))


def subsample_step(pixels: int, max_pixels: int | None) -> int:
    """The grid step ``s`` of :func:`subsample` for an image of ``pixels`` pixels.

    ``s = 1`` up to ``max_pixels`` pixels; above, ``s = ceil(sqrt(pixels / max_pixels))`` (at most ``max_pixels``
    samples) or, if larger, the largest ``s <= 4`` that keeps at least ``max_pixels / 4`` samples. The second
    makes the search's cost follow the image's size between ``max_pixels`` and ``16 max_pixels`` pixels
    instead of sampling small images densely (224 x 224 is searched on 75 x 75 = 5625 samples instead of
    112 x 112 = 12544); 480 x 640 and larger images keep ``s = ceil(sqrt(pixels / max_pixels))``.

    Args:
        pixels: ``H W`` of the image.
        max_pixels: the sample budget, or ``None`` (``s = 1``).

    Returns:
        The step ``s >= 1``.

    Example:
        >>> subsample_step(480 * 640, 16384), subsample_step(224 * 224, 16384)
        (5, 3)
    """
    if max_pixels is None or pixels <= max_pixels:
        return 1
    dense = math.ceil(math.sqrt(pixels / max_pixels))
    return max(dense, min(_SPEED_STEP, math.isqrt(4 * pixels // max_pixels)))


def achromatic_images(image: torch.Tensor, histogram: Histogram = Histogram()) -> torch.Tensor:
    """``(B,)`` :func:`~illuminv_torch.chromaticity.is_achromatic` on the single pixels an angle search samples.

    Args:
        image: an already checked RGB batch.
        histogram: the settings whose ``max_pixels``, ``dark`` and ``saturated`` are used.

    Returns:
        ``True`` for each achromatic image.
    """
    x = subsample(image, histogram.max_pixels)
    with checks_disabled():
        return is_achromatic(x, dark=histogram.dark, saturated=histogram.saturated)


def chroma_points(image: torch.Tensor, chromaticity: str, histogram: Histogram, pool: int = 1) -> ChromaPoints:
    """The :class:`ChromaPoints` of an already checked batch: :func:`subsample`, log-chromaticity, mask.

    ``achromatic`` is :func:`~illuminv_torch.chromaticity.is_achromatic` with its default tolerances, on the
    same pixels (mask and achromatic test from one pass, :func:`~illuminv_torch.chromaticity.mask_and_achromatic`).
    The chromaticity of every point the mask rejects is zeroed: its weight is 0 anyway, and with the value checks
    off a NaN or Inf pixel (which every mask comparison rejects) then cannot reach the histogram indices (an
    out-of-bounds scatter: a crash on CPU, a device assert on CUDA).

    Args:
        image: RGB batch, already checked.
        chromaticity: ``"band_ratio"`` or ``"geometric_mean"`` (already checked).
        histogram: the settings (``max_pixels``, ``eps``, ``dark``, ``saturated``).
        pool: 1 (single pixels) or ``histogram.chroma_pool`` (the search's points).

    Returns:
        The points, their weights and the achromatic flags.
    """
    x = subsample(image, histogram.max_pixels, pool, histogram.dark, histogram.saturated)
    with checks_disabled():
        chi = log_chromaticity(x, chromaticity, histogram.eps).flatten(2)
        kept, gray = mask_and_achromatic(x, histogram.dark, histogram.saturated)
    kept = kept.flatten(1)
    chi = torch.where(kept.unsqueeze(1), chi, torch.zeros_like(chi))
    return ChromaPoints(chi, kept.to(x.dtype), gray)


def histogram_from_points(points: ChromaPoints, histogram: Histogram, mass: bool = True) -> ChromaHistogram:
    """The 2-D soft histogram of :func:`chroma_histogram` of :class:`ChromaPoints`.

    Args:
        points: the points and weights.
        histogram: the settings (``bins``, ``span``).
        mass: ``False`` returns the histogram's frame only (``mass`` None: centre, half-width, count), all that
            the per-pixel entropy needs; a tracker's window search skips the four scatters of the 2-D mass.

    Returns:
        The :class:`ChromaHistogram`.
    """
    chi, w = points.chi, points.weight
    bins, span = histogram.bins, histogram.span
    b = chi.shape[0]
    count = w.sum(dim=1)
    denom = count.clamp_min(1.0)
    center = (chi * w.unsqueeze(1)).sum(dim=2) / denom.unsqueeze(1)
    dev = chi - center.unsqueeze(2)
    var = (dev.square() * w.unsqueeze(1)).sum(dim=(1, 2)) / denom
    half_width = span * torch.sqrt(var + (_MIN_HALF_WIDTH / span) ** 2)
    if not mass:
        return ChromaHistogram(None, center, half_width, count)  # type: ignore[arg-type]
    # cell coordinates (centres at 0..G-1), clamped into a padding ring that collects what is dropped
    u = (dev * (bins / (2.0 * half_width)).view(b, 1, 1) + (bins - 1) / 2.0).clamp(-1.0, float(bins))
    i0 = u.detach().floor()
    f = u - i0
    i0 = i0.long()
    pad = bins + 3
    base = i0[:, 0] * pad + i0[:, 1] + (pad + 1)  # the lower-left of the four cells of each point
    wx1 = f[:, 0] * w
    wx0 = w - wx1
    fy = f[:, 1]
    w01, w11 = wx0 * fy, wx1 * fy
    # the four votes at the same index into the grid shifted by 0, 1, pad and pad + 1 cells (no index passes)
    cells = torch.zeros(b, pad * pad, dtype=chi.dtype, device=chi.device)
    for shift, vote in ((0, wx0 - w01), (1, w01), (pad, wx1 - w11), (pad + 1, w11)):
        cells[:, shift:].scatter_add_(1, base, vote)
    return ChromaHistogram(cells.view(b, pad, pad)[:, 1 : bins + 1, 1 : bins + 1], center, half_width, count)


def projection_bins(bins: int) -> tuple[int, int]:
    """``(half, K)``: the 1-D bins of the projection of a ``bins x bins`` grid, in cell units.

    ``K = 2 half + 1`` with ``half = ceil((bins - 1) / sqrt 2) + 1`` always holds the whole projection of every
    cell (with its linear vote), so no mass is lost; bin ``half`` is the grid's centre.
    """
    half = math.ceil((bins - 1) / math.sqrt(2.0)) + 1
    return half, 2 * half + 1


def cell_projections(bins: int, grid: torch.Tensor) -> torch.Tensor:
    r"""The projection :math:`c_i \cos\theta + c_j \sin\theta` of every cell centre onto each angle (eq. 13).

    Cell centres are :math:`c_i = i - (G - 1)/2` in cell units; the result is in the dtype and on the device of
    ``grid``.

    Args:
        bins: cells per axis ``G``.
        grid: angles in degrees, ``(A,)`` or ``(B, A)``.

    Returns:
        ``(..., A, G^2)``, cell ``(i, j)`` at ``i G + j``.
    """
    c = torch.arange(bins, dtype=grid.dtype, device=grid.device) - (bins - 1) / 2.0
    theta = torch.deg2rad(grid).unsqueeze(-1).unsqueeze(-1)  # (..., A, 1, 1)
    return (c.view(bins, 1) * torch.cos(theta) + c.view(1, bins) * torch.sin(theta)).flatten(-2)


def _bin_index(floor: torch.Tensor, k: int) -> torch.Tensor:
    """Lower bin ``(long)`` of a linear vote into ``k`` bins, kept inside ``[0, k - 2]``.

    A no-op for finite angles (the projections always fall inside); with the value checks off, a NaN or Inf
    angle would otherwise give an index of ``-2**63`` (an out-of-bounds scatter, a device assert on CUDA).
    """
    return torch.nan_to_num(floor, nan=0.0, posinf=0.0, neginf=0.0).clamp(0, k - 2).long()


def _project(mass: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """Radon transform of the 2-D histograms: ``(B, G, G)`` masses, ``(A,)``/``(B, A)`` degrees -> ``(B, A, K)``
    (:func:`projection_bins`)."""
    b, g = mass.shape[0], mass.shape[1]
    half, k = projection_bins(g)
    q = cell_projections(g, grid) + half  # (..., A, G^2)
    i0 = q.detach().floor()
    f = q - i0
    i0 = _bin_index(i0, k)
    a = grid.shape[-1]
    m = mass.reshape(b, 1, g * g)
    if i0.ndim == 2:
        i0 = i0.unsqueeze(0).expand(b, a, g * g)
    src_hi = m * f
    src_lo = m - src_hi
    out = torch.zeros(b, a, k, dtype=mass.dtype, device=mass.device)
    out = out.scatter_add(2, i0, src_lo).scatter_add(2, i0 + 1, src_hi)
    return out


def _safe_total(total: torch.Tensor) -> torch.Tensor:
    """``total`` with its zeros replaced by 1, as a divisor.

    An empty histogram (no chromatic pixel: a black, white or night frame) then normalises to zeros with a
    finite gradient; clamping at ``finfo.tiny`` instead gives a ``1 / tiny`` gradient that overflows to Inf
    (and NaN once multiplied by the zero weights behind it).
    """
    return torch.where(total > 0, total, torch.ones_like(total))


def _xlogx(p: torch.Tensor) -> torch.Tensor:
    """``p log p`` with a finite gradient at ``p = 0`` (log is floored at the dtype's smallest normal)."""
    return p * p.clamp_min(torch.finfo(p.dtype).tiny).log()


def _finlayson(mass: torch.Tensor, grid: torch.Tensor, proj: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """Finlayson et al. 2009: middle 90 % of the mass, Scott's-rule bins, discrete Shannon entropy (nats)."""
    b, g = mass.shape[0], mass.shape[1]
    k = proj.shape[-1]
    half = (k - 1) // 2
    total = _safe_total(proj.sum(dim=-1, keepdim=True))
    cdf = (proj / total).cumsum(dim=-1).detach().contiguous()
    probs = (
        torch.tensor([0.05, 0.95], dtype=mass.dtype, device=mass.device).expand(*cdf.shape[:-1], 2).contiguous()
    )
    lo_hi = torch.searchsorted(cdf, probs).to(mass.dtype) - half  # (B, A, 2) in cell units
    lo, hi = lo_hi[..., :1], lo_hi[..., 1:]
    p = cell_projections(g, grid)  # (..., A, G^2)
    p = p.expand(b, grid.shape[-1], g * g) if p.ndim == 2 else p
    m = mass.reshape(b, 1, g * g) * ((p >= lo) & (p <= hi))
    n = _safe_total(m.sum(dim=-1, keepdim=True))
    mean = (m * p).sum(dim=-1, keepdim=True) / n
    sigma = torch.sqrt(((p - mean) ** 2 * m).sum(dim=-1, keepdim=True) / n + 1e-12)
    n_pixels = (0.9 * count).clamp_min(1.0).view(b, 1, 1)
    width = 3.5 * sigma * n_pixels.pow(-1.0 / 3.0)
    n_bins = _FINLAYSON_MAX_BINS
    t = (p - lo) / width - 0.5
    i0 = t.detach().floor()
    f = t - i0
    i0 = (i0.long() + 1).clamp(0, n_bins - 2)
    src_hi = m * f
    hist = torch.zeros(b, grid.shape[-1], n_bins, dtype=mass.dtype, device=mass.device)
    hist = hist.scatter_add(2, i0, m - src_hi).scatter_add(2, i0 + 1, src_hi)
    prob = hist / _safe_total(hist.sum(dim=-1, keepdim=True))
    return -_xlogx(prob).sum(dim=-1)


def entropy_from_histogram(
    hist: ChromaHistogram, angles: torch.Tensor | float, estimator: str = "fixed"
) -> torch.Tensor:
    """Entropy of the projection (eq. 13) of 2-D chromaticity histograms onto each angle.

    Args:
        hist: histograms from :func:`chroma_histogram`.
        angles: candidate ``theta`` in degrees (module convention, see
            :mod:`illuminv_torch.chromaticity.projection`): shared ``(A,)`` or per image ``(B, A)``.
        estimator: ``"fixed"`` (default; differential entropy in nats with one bin width per image) or
            ``"finlayson"`` (90 % trimming, Scott's-rule bin width, discrete entropy in nats).

    Returns:
        The entropy for each image and angle; 0 for an image whose mask is empty with ``"finlayson"``,
        ``log(cell width)`` with ``"fixed"`` (constant over the angles in both cases).

    Shape:
        - angles: :math:`(A,)` or :math:`(B, A)`
        - output: :math:`(B, A)`
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    mass = hist.mass
    grid = check_angles(angles, mass.shape[0], mass)
    proj = _project(mass, grid)
    if estimator == "finlayson":
        return _finlayson(mass, grid, proj, hist.count)
    return _fixed_entropy(proj, hist)


def _fixed_entropy(proj: torch.Tensor, hist: ChromaHistogram) -> torch.Tensor:
    """``-sum p log p + log(cell)`` of ``(B, A, K)`` projected histograms with 1-D bins as wide as the cells."""
    prob = proj / _safe_total(proj.sum(dim=-1, keepdim=True))
    cell = 2.0 * hist.half_width / hist.mass.shape[1]
    return -_xlogx(prob).sum(dim=-1) + cell.log().unsqueeze(1)


@tensor_cache(maxsize=8)
def _radon_operator(
    bins: int, n_angles: int, device: torch.device, dtype: torch.dtype, first: int | None = None
) -> torch.Tensor:
    """The Radon transform of :func:`_project` for the uniform grid ``k * 180 / n_angles`` as a sparse CSR
    matrix ``(n_angles * K, bins^2)`` (2 non-zeros per cell and angle), built once per setting and cached;
    ``first``: only the grid's first ``first`` angles (``(first * K, bins^2)``)."""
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
        # int32 indices (see docs/performance.md)
        return torch.sparse_csr_tensor(
            csr.crow_indices().to(torch.int32), csr.col_indices().to(torch.int32), csr.values(), csr.shape
        ).to(device=device, dtype=dtype)


@tensor_cache(maxsize=8)
def _symmetric_sources(n_angles: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """``(view, angle)`` indices ``(n_angles,)``: grid angle ``p`` of ``k * 180 / n_angles`` (``n_angles`` even) is
    the projection at angle ``angle[p] <= 45`` deg of the mass seen in view ``view[p]`` (see
    :func:`sweep_entropy`)."""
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


def sweep_entropy(hist: ChromaHistogram, n_angles: int) -> torch.Tensor:
    r"""``"fixed"`` entropy on the uniform grid ``k * 180 / n_angles`` with the cached sparse Radon operator
    (same values as :func:`entropy_from_histogram`, up to rounding; no gradient: it serves the coarse sweep).

    The cell centres :math:`c_i = i - (G - 1)/2` are symmetric, so the projection of a cell onto
    :math:`\phi = 90° - \theta`, :math:`180° - \theta` or :math:`90° + \theta` is its projection onto
    :math:`\theta` in the transposed, flipped (:math:`c_i \to -c_i`) or flipped-and-transposed histogram. For an
    even ``n_angles`` and batch 1, the operator therefore holds the angles up to 45° only (a quarter of the rows)
    and is applied to the four views of the histogram at once; larger batches use the full operator (the
    measured trade-off: ``docs/performance.md``, "Angle search").

    Args:
        hist: histograms with their mass.
        n_angles: angles of the uniform grid.

    Returns:
        ``(B, n_angles)`` entropies in nats.
    """
    mass = hist.mass.detach()
    b, g = mass.shape[0], mass.shape[1]
    with torch.autocast(mass.device.type, enabled=False):  # no bf16 sparse-CSR matmul exists; the mass is float32+
        if n_angles % 2 or b != 1:
            op = _radon_operator(g, n_angles, mass.device, mass.dtype)
            proj = (op @ mass.reshape(b, g * g).T.contiguous()).T.reshape(b, n_angles, op.shape[0] // n_angles)
            return _fixed_entropy(proj.clamp_min(0.0), hist)
        base = n_angles // 4 + 1  # the grid angles 0 .. 45 deg
        op = _radon_operator(g, n_angles, mass.device, mass.dtype, base)
        m, flipped = mass[0], mass[0].flip(0)
        # the four views as the columns of one row-major (G^2, 4) operand (a transposed one is copied first)
        views = torch.stack((m, m.T, flipped, flipped.T), dim=-1).reshape(g * g, 4)
        proj = op @ views  # (base * K, 4)
        view, angle = _symmetric_sources(n_angles, mass.device)
        proj = proj.view(base, op.shape[0] // base, 4, b).permute(2, 0, 3, 1)[view, angle]  # (n_angles, B, K)
    return _fixed_entropy(proj.transpose(0, 1).clamp_min(0.0), hist)


def entropy_curve(
    image: torch.Tensor,
    angles: torch.Tensor | float,
    method: str = "histogram",
    chromaticity: str = "band_ratio",
    histogram: Histogram = Histogram(),
) -> torch.Tensor:
    """Shannon entropy of the shadow-free image ``I'(theta)`` (eq. 13) for each image and candidate angle.

    A soft-histogram estimate, differentiable w.r.t. the image and the angles (see the module docstring for
    the two methods and estimators). Only pixels kept by
    :func:`~illuminv_torch.chromaticity.chromaticity_mask` contribute; single pixels are used
    (``histogram.chroma_pool`` is the search's).

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        angles: candidate ``theta`` in degrees, shared ``(A,)`` or per image ``(B, A)``.
        method: ``"histogram"`` (default, cost ``bins^2 x A``) or ``"pixels"`` (cost ``pixels x A``, the
            ``"fixed"`` estimator only).
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        histogram: the :class:`~illuminv_torch.angle.Histogram` settings (the estimator, the bins, the
            subsampling and the mask); ``bins`` also fixes the frame of ``"pixels"``.

    Returns:
        Entropy in nats, in the dtype of ``image``.

    Shape:
        - image: :math:`(B, 3, H, W)`
        - angles: :math:`(A,)` or :math:`(B, A)`
        - output: :math:`(B, A)`

    Example:
        >>> x = torch.rand(2, 3, 16, 16)
        >>> entropy_curve(x, torch.arange(0.0, 180.0, 10.0)).shape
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
    """Differential entropy of the per-pixel projections (the ``"fixed"`` estimator), ``(B, A)``.

    1-D linear binning of every point's ``I'`` with bins of ``2 half_width / bins`` over the projection of
    the histogram's square (points beyond it are dropped); cost ``pixels x angles``. The point weights are the
    0/1 mask of :class:`ChromaPoints`. Large batches run in chunks (:func:`~illuminv_torch._chunks.chunk_sizes`)
    so that the ``(B, A, N)`` temporaries stay small.

    Args:
        points: the points and their 0/1 weights.
        hist: their histogram, or its frame (``mass`` may be ``None``).
        grid: angles in degrees, ``(A,)`` or ``(B, A)``, in the points' dtype.
        bins: 1-D bins across the histogram's width (:attr:`~illuminv_torch.angle.Histogram.fine_bins`).

    Returns:
        The entropy in nats.
    """
    chi, weight = points.chi, points.weight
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
    center, half_width = hist.center, hist.half_width
    half = math.ceil(bins / math.sqrt(2.0)) + 1
    k = 2 * half + 2
    # A NaN/Inf angle (possible only with the value checks off) is mapped to 0 here, on the small (B, A)
    # tensor, so that every index below stays in range.
    theta = torch.nan_to_num(torch.deg2rad(grid), nan=0.0, posinf=0.0, neginf=0.0)
    if theta.ndim == 1:
        theta = theta.unsqueeze(0).expand(b, -1)
    # q = half + direction . dev as ONE product with a constant third coordinate (a broadcast baddbmm input
    # would first be copied into the (B, A, N) output)
    direction = torch.stack([torch.cos(theta), torch.sin(theta), torch.full_like(theta, float(half))], dim=-1)
    dev = chi - center.unsqueeze(-1)
    used = (dev.abs() <= half_width.view(b, 1, 1)).all(dim=1, keepdim=True) & (weight.unsqueeze(1) > 0)
    dev = torch.where(used, dev, torch.zeros_like(dev)) * (bins / (2.0 * half_width)).view(b, 1, 1)
    dev = torch.cat([dev, torch.ones_like(dev[:, :1])], dim=1)
    # |direction . dev| <= sqrt(2) bins / 2 <= half - 1, so q lies in [1, 2 half - 1] and bins i0, i0 + 1 exist;
    # an unused point has dev = 0, so q = half exactly: its fraction is 0 and it adds 1 to bin `half` of the
    # counts, taken off below (exact: integers). The lower vote 1 - frac(q) of a point is its count minus its
    # upper vote, so two scatters at the same index i0 (q > 0: truncation is the floor) give both votes:
    # no weight, `1 - frac` or `i0 + 1` pass over the (B, A, N) tensors (docs/performance.md).
    q = torch.bmm(direction, dev)  # (B, A, N)
    i0 = q.detach().long()
    upper = torch.zeros(b, a, k, dtype=chi.dtype, device=chi.device).scatter_add(2, i0, torch.frac(q))
    count = torch.zeros_like(upper).scatter_add(2, i0, torch.ones_like(q))
    unused = (n - used.sum(dim=(1, 2))).to(chi.dtype).view(b, 1, 1)
    count = count - F.pad(unused, (half, k - half - 1))
    out = count - upper + F.pad(upper[..., :-1], (1, 0))
    prob = out / _safe_total(out.sum(dim=-1, keepdim=True))
    cell = 2.0 * half_width / bins
    return -_xlogx(prob).sum(dim=-1) + cell.log().unsqueeze(1)
