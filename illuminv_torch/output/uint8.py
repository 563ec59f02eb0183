r"""The 8-bit output stage for keypoint pipelines: :func:`to_uint8`.

A representation such as :math:`I''` is a float image of free scale (log units, or standardised). SIFT,
ORB and image files need 8 bits. :func:`to_uint8` maps each image in up to four steps, all relative to the
image:

1. (``highpass``) subtract a Gaussian blur that halves at ``highpass`` cycles per image width
   (:math:`\sigma = 0.187\,w / c`);
2. a robust min-max to the codes 0..255 (the ``low``-th percentile to 0, the ``high``-th to 255, clipped,
   rounded): independent of the scale and offset and of a few extreme pixels;
3. (``equalize``) global histogram equalisation of those codes: the code :math:`v` of a pixel becomes
   :math:`\mathrm{round}(255\,(C(v) - C(v_0)) / (N - C(v_0)))` with :math:`C` the cumulative histogram,
   :math:`v_0` the lowest code present and :math:`N` the pixel count (OpenCV's ``equalizeHist``), the histogram
   being that of the percentiles' regular subsample (every pixel up to :data:`PERCENTILE_SAMPLES` pixels; on
   480 x 640 frames the codes are within 3 of those of the whole image's histogram, 1 on average). With ``clip``
   the histogram is first contrast-limited as CLAHE does it in each tile, here once for the whole image: every
   bin is cut at ``clip`` times the mean bin count :math:`N / 256` and the excess spread evenly over the 256
   bins (a lower ``clip`` stays closer to the min-max codes, ``None`` is the full equalisation). A monotone map:
   the output hardly depends on an increasing function of the input (gain, offset, gamma of :math:`I''`);
4. (``smooth``) a binomial smoothing of the codes, along rows and then columns: ``[1, 2, 1] / 4`` (``smooth=3``,
   :math:`\sigma = 0.71` px) or ``[1, 4, 6, 4, 1] / 16`` (``smooth=5``, :math:`\sigma = 1` px), mirrored at
   the borders without repeating the edge pixel, in integers rounded half up (OpenCV's ``GaussianBlur`` of that
   size with :math:`\sigma = 0`, to the bit). Equalisation stretches the noise of flat regions into
   code-scale speckle; smoothing it after the last stretch keeps SIFT's and ORB's keypoints on the scene.

The defaults (no high-pass, contrast-limited equalisation with clip 3, the binomial smoothing of size 3) are the
8-bit stage of the keypoint output chosen by leave-one-camera-out on the TILDE fixed cameras for SIFT and ORB,
whose input is :math:`\nu` at a keypoint cut-off (:func:`~illuminv_torch.keypoint_image`; ``docs/results.md``,
"Keypoint output across light"; ``benchmarks/keypoints_loco.py``). ``equalize=False, smooth=None`` is the plain
conversion the evaluation applies to every representation before matching and into image files.

CPU tensors without grad take an OpenCV path (``cv2.GaussianBlur`` on the area-downsampled image for the
high-pass, ``cv2.addWeighted`` to 8 bits, ``np.bincount`` of the subsample and ``cv2.LUT``, ``cv2.GaussianBlur`` of
the binomial's size for the smoothing; the percentiles from ``np.sort`` of the subsample; its cost against OpenCV's CLAHE:
``benchmarks/uint8_cost.py``); CUDA tensors, and tensors that require grad, take the torch path. Both take the
percentiles of the same regular subsample (every :math:`k`-th pixel in raster order, at most
:data:`PERCENTILE_SAMPLES` of them) and compute the same codes, except where :math:`a x + b` lies within float
rounding of a half code (tested: at most 1 in 10\ :sup:`4` pixels differ, by at most 2 codes); their smoothings
are equal to the bit.
"""

from __future__ import annotations

import math

import torch

from .._checks import check_image
from ..fusion.mask import downsample_factor, gaussian_blur_large, residual_sigma

__all__ = [
    "BINOMIAL_KERNELS",
    "DEFAULT_CLIP",
    "DEFAULT_EQUALIZE",
    "DEFAULT_HIGHPASS",
    "DEFAULT_SMOOTH",
    "PERCENTILE_SAMPLES",
    "to_uint8",
]

_HALF_GAIN = math.sqrt(math.log(2.0) / 2.0) / math.pi  # a Gaussian of sigma px halves at this / sigma cycles/px

#: High-pass in cycles per image width (``None``: none, as leave-one-camera-out chose).
DEFAULT_HIGHPASS: float | None = None

#: Global histogram equalisation of the 8-bit codes, chosen by leave-one-camera-out (against the min-max alone
#: at the 0.5th, 2nd and 5th percentiles).
DEFAULT_EQUALIZE: bool = True

#: Clip limit of the equalisation's histogram in multiples of the mean bin count (``None``: no limit), chosen by
#: leave-one-camera-out.
DEFAULT_CLIP: float | None = 3.0

#: Size of the binomial smoothing of the codes (``None``: none), chosen by leave-one-camera-out with the keypoint
#: image's cut-off (against none and the size 5).
DEFAULT_SMOOTH: int | None = 3

#: The percentiles are those of a regular subsample of at most this many pixels per image.
PERCENTILE_SAMPLES = 1 << 14

#: The integer weights of the binomial smoothing of step 4, by kernel size (each sums to a power of two).
BINOMIAL_KERNELS: dict[int, tuple[int, ...]] = {3: (1, 2, 1), 5: (1, 4, 6, 4, 1)}


def check_smooth(smooth: object) -> int | None:
    """``smooth`` as a kernel size of :data:`BINOMIAL_KERNELS` or ``None``; ``ValueError`` for anything else."""
    if smooth is not None and smooth not in tuple(BINOMIAL_KERNELS):
        raise ValueError(f"smooth must be 3, 5 or None, got {smooth!r}")
    return None if smooth is None else int(smooth)


def _step(n: int) -> int:
    return max(1, -(-n // PERCENTILE_SAMPLES))


def _scale(lo: float, hi: float) -> tuple[float, float]:
    """``(a, b)`` with ``a * lo + b = 0`` and ``a * hi + b = 255``; ``(0, 0)`` for a constant image."""
    if not hi - lo > 1e-12:
        return 0.0, 0.0
    a = 255.0 / (hi - lo)
    return a, -lo * a


def _torch_codes(x: torch.Tensor, low: float, high: float, highpass: float | None) -> torch.Tensor:
    """Steps 1-2 in torch: the ``(B, 1, H, W)`` uint8 codes."""
    if highpass is not None:
        x = x - gaussian_blur_large(x, _HALF_GAIN * x.shape[-1] / highpass)
    flat = x.flatten(1)
    q = torch.tensor([low / 100.0, high / 100.0], dtype=torch.float64, device=x.device)
    lo, hi = torch.quantile(flat[:, :: _step(flat.shape[1])].double(), q, dim=1).cpu().tolist()
    codes = []
    for i in range(x.shape[0]):
        a, b = _scale(lo[i], hi[i])
        codes.append(torch.round(x[i] * a + b).clamp_(0, 255).to(torch.uint8))
    return torch.stack(codes)


def _equalize_lut(hist, clip: float | None):
    """The 8-bit LUT of step 3 from one 256-bin NumPy histogram. ``clip=None``: OpenCV's ``equalizeHist`` map
    (float32 as OpenCV computes it; a histogram of one code keeps that code). Otherwise bins cut at ``clip`` times
    the mean bin count, the excess spread evenly, then the cumulative map (float64, rounded half to even)."""
    import numpy as np

    n = float(hist.sum())
    first = int(np.argmax(hist > 0))  # v0, the lowest code present
    if clip is None:
        cum = np.cumsum(hist)
        if cum[first] == n:
            return np.full(256, first, dtype=np.uint8)
        scale = np.float32(255.0) / np.float32(n - cum[first])
        return np.rint((cum - cum[first]).astype(np.float32) * scale).clip(0, 255).astype(np.uint8)
    limit = clip * n / 256.0
    limited = np.minimum(hist, limit) + np.maximum(hist - limit, 0.0).sum() / 256.0
    cum = np.cumsum(limited)
    return np.rint(255.0 * (cum - cum[first]) / max(n - cum[first], 1e-12)).clip(0, 255).astype(np.uint8)


def _torch_equalize(codes: torch.Tensor, clip: float | None) -> torch.Tensor:
    """Step 3 in torch per image of ``(B, 1, H, W)`` uint8 codes: the histogram of the percentiles' subsample, its
    LUT built on the host (256 numbers per image), applied on the codes' device."""
    flat = codes.flatten(1).long()
    sample = flat[:, :: _step(flat.shape[1])]
    hist = torch.zeros(codes.shape[0], 256, dtype=torch.float64, device=codes.device)
    hist.scatter_add_(1, sample, torch.ones_like(sample, dtype=torch.float64))
    lut = torch.stack([torch.from_numpy(_equalize_lut(h.numpy(), clip)) for h in hist.cpu()])
    return lut.to(codes.device).gather(1, flat).view_as(codes)


def _mirror_index(n: int, radius: int, device: torch.device) -> torch.Tensor:
    """The source indices of ``n`` samples padded by ``radius`` on each side, mirrored without repeating the edge
    sample (``dcb|abcd|cba``, OpenCV's ``BORDER_REFLECT_101``), folded again where ``radius >= n``."""
    p = torch.arange(-radius, n + radius, device=device)
    if n == 1:
        return torch.zeros_like(p)
    q = p.remainder(2 * (n - 1))
    return torch.where(q < n, q, 2 * (n - 1) - q)


def _torch_smooth(codes: torch.Tensor, size: int) -> torch.Tensor:
    """Step 4 in torch: the binomial smoothing of ``(B, 1, H, W)`` uint8 codes in int32 (exact on every device)."""
    weights = BINOMIAL_KERNELS[size]
    radius = size // 2
    x = codes.to(torch.int32)
    for dim in (-1, -2):
        n = x.shape[dim]
        x = x.index_select(dim, _mirror_index(n, radius, x.device))
        x = sum(w * x.narrow(dim, k, n) for k, w in enumerate(weights))
    total = sum(weights) ** 2
    return torch.div(x + total // 2, total, rounding_mode="floor").to(torch.uint8)


def _cv_image(
    x, low: float, high: float, highpass: float | None, equalize: bool, clip: float | None, smooth: int | None
):
    """Steps 1-4 of one ``(H, W)`` float32 NumPy image with OpenCV (the CPU path)."""
    import cv2
    import numpy as np

    blur = x
    if highpass is not None:
        sigma = _HALF_GAIN * x.shape[-1] / highpass
        s = downsample_factor(sigma)
        h, w = x.shape
        small = cv2.resize(x, (w // s, h // s), interpolation=cv2.INTER_AREA) if s > 1 else x
        sigma_s = residual_sigma(sigma, s)  # the blur gaussian_blur_large applies after the area average
        radius = max(1, math.ceil(3.0 * sigma_s))
        blur = cv2.GaussianBlur(small, (2 * radius + 1, 2 * radius + 1), sigma_s, borderType=cv2.BORDER_REFLECT)
        if s > 1:
            blur = cv2.resize(blur, (w, h), interpolation=cv2.INTER_LINEAR)
    step = _step(x.size)
    sample = np.sort(x.ravel()[::step] - blur.ravel()[::step] if highpass is not None else x.ravel()[::step])
    m = sample.size

    def percentile(q: float) -> float:  # torch.quantile's linear interpolation between order statistics
        p = q / 100.0 * (m - 1)
        f, c = math.floor(p), math.ceil(p)
        t, vf, vc = p - f, float(sample[f]), float(sample[c])
        return vf + (vc - vf) * t if t < 0.5 else vc - (vc - vf) * (1.0 - t)

    a, b = _scale(percentile(low), percentile(high))
    if highpass is None:
        codes = cv2.addWeighted(x, a, x, 0.0, b, dtype=cv2.CV_8U)
    else:
        codes = cv2.addWeighted(x, a, blur, -a, b, dtype=cv2.CV_8U)
    if equalize:
        hist = np.bincount(codes.ravel()[::step], minlength=256).astype(np.float64)
        codes = cv2.LUT(codes, _equalize_lut(hist, clip))
    return codes if smooth is None else cv2.GaussianBlur(codes, (smooth, smooth), 0)


def _cv_path_exact(image: torch.Tensor, highpass: float | None) -> bool:
    """Whether the OpenCV path computes the torch path's codes: a CPU tensor without grad whose sides the
    high-pass's area factor divides (OpenCV's and torch's area averages differ on partial windows)."""
    if image.device.type != "cpu" or image.requires_grad:
        return False
    if highpass is None:
        return True
    s = downsample_factor(_HALF_GAIN * image.shape[-1] / highpass)
    return image.shape[-2] % s == 0 and image.shape[-1] % s == 0


def to_uint8(
    image: torch.Tensor,
    equalize: bool = DEFAULT_EQUALIZE,
    clip: float | None = DEFAULT_CLIP,
    low: float = 0.5,
    high: float = 99.5,
    highpass: float | None = DEFAULT_HIGHPASS,
    smooth: int | None = DEFAULT_SMOOTH,
) -> torch.Tensor:
    r"""8-bit images of a single-channel batch: (``highpass``) high-pass, robust min-max, (``equalize``)
    global histogram equalisation, (``smooth``) binomial smoothing.

    :math:`u = B_k * \mathrm{eq}(\mathrm{round}(a x + b))`, :math:`a x + b` mapping the ``low``-th percentile
    of the (high-passed) image to 0 and the ``high``-th to 255, clipped, and :math:`B_k` the binomial kernel of
    size ``smooth`` (steps 1-4 of the module). :func:`~illuminv_torch.keypoint_image` is this conversion of
    :math:`\nu` as SIFT and ORB take it.

    Args:
        image: float :math:`(B, 1, H, W)` of any scale (e.g. ``IlluminationInvariant()(x)``); finite.
        equalize: apply the global histogram equalisation to the codes.
        clip: with ``equalize``, cut the histogram at ``clip`` times its mean bin count first (>= 1; ``None``: no
            limit, OpenCV's ``equalizeHist``).
        low: percentile (0..100) mapped to 0.
        high: percentile (0..100) mapped to 255.
        highpass: first subtract a Gaussian blur that halves at ``highpass`` cycles per image width (> 0;
            ``None``: no high-pass).
        smooth: size of the binomial smoothing of the codes, 3 or 5 (``None``: none).

    Returns:
        ``torch.uint8`` :math:`(B, 1, H, W)` on the input's device; a constant image gives all zeros.

    Raises:
        ValueError: not one channel (the message names the conversion to make first), not 4-D, non-finite
            values, or a bad ``low`` / ``high`` / ``highpass`` / ``clip`` / ``smooth``.
        TypeError: not a floating-point tensor.

    Example:
        >>> to_uint8(torch.randn(2, 1, 32, 48)).dtype
        torch.uint8
    """
    if isinstance(image, torch.Tensor) and image.ndim == 4 and image.shape[1] != 1:
        raise ValueError(
            f"to_uint8 takes one channel (B, 1, H, W); got {image.shape[1]} channels (shape {tuple(image.shape)}): "
            "convert first, e.g. IlluminationInvariant()(x) or kornia.color.rgb_to_grayscale(x)"
        )
    image = check_image(image, "image", channels=(1,), value_range=None)
    if not 0 <= low < high <= 100:
        raise ValueError(f"need 0 <= low < high <= 100, got low={low}, high={high}")
    if highpass is not None and not highpass > 0:
        raise ValueError(f"highpass must be > 0 or None, got {highpass}")
    if clip is not None and not clip >= 1:
        raise ValueError(f"clip must be >= 1 or None, got {clip}")
    smooth = check_smooth(smooth)
    if image.shape[0] == 0:
        return torch.zeros(image.shape, dtype=torch.uint8, device=image.device)
    if _cv_path_exact(image, highpass):
        import numpy as np

        x = image.float().contiguous().numpy()
        images = [_cv_image(x[i, 0], low, high, highpass, equalize, clip, smooth) for i in range(x.shape[0])]
        return torch.from_numpy(images[0][None, None] if len(images) == 1 else np.stack(images)[:, None])
    codes = _torch_codes(image.detach().float(), low, high, highpass)
    codes = _torch_equalize(codes, clip) if equalize else codes
    return codes if smooth is None else _torch_smooth(codes, smooth)
