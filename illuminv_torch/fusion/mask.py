r"""The smooth brightness mask :math:`M` of eq. 14.

The paper builds :math:`M` "from the original image with a large Gaussian filter" so that dim regions, where
the chromaticity of :math:`I'` carries no information, are represented by :math:`\nu`. It gives no
:math:`\sigma`. Here :math:`M = G_\sigma * \mathrm{grey}(I)` with :math:`\sigma` given *relative to the image*
(a fraction of the shorter side, default 0.1), so the mask looks the same at every resolution.

A Gaussian of tens of pixels is applied by blurring a downsampled copy: the grey image is area-averaged by an
integer factor :math:`s` chosen so that the residual blur is about 3 px, blurred there with a separable
Gaussian of :math:`\sigma_s = \sqrt{\sigma^2 - (s^2 - 1)/12}\,/\,s` (the area average already contributes a box of
variance :math:`(s^2 - 1)/12`), and upsampled bilinearly. Borders are half-sample symmetric (OpenCV's ``BORDER_REFLECT``). The cost is a few
operations per *pixel of the small image*, whatever :math:`\sigma`; the result differs from a full-resolution
Gaussian (``cv2.GaussianBlur`` with ``BORDER_REFLECT``) by at most about 1 % of the dynamic range (tested: < 1.5 % on noise, less on photos).
:math:`\sigma` may be a tensor that requires grad (the kernel is built from it).

:math:`\sigma` as a tensor is read once per call to choose the (discrete) factor and radius, which is a host sync
on CUDA; a float :math:`\sigma` causes no host-device traffic at all.

The fast paths (the RGB image area-averaged before its grey conversion, the GEMM backward of the
upsampling) are in :mod:`illuminv_torch.fusion._resample`, tested equal to the reference. Fast path; see
docs/performance.md, Fusion and chromaticity.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .._cache import tensor_cache
from .._checks import check_image, check_sigma, compute_dtype
from .._color import to_grey
from .._shapes import static_sizes
from ._resample import BilinearUp, grey_area_down, small_size

__all__ = [
    "brightness_mask",
    "downsample_factor",
    "gaussian_blur",
    "gaussian_blur_gemm",
    "gaussian_blur_large",
]

_TARGET_SIGMA_PX = 3.0


def _gaussian_kernel(sigma: float | torch.Tensor, radius: int, like: torch.Tensor) -> torch.Tensor:
    x = torch.arange(-radius, radius + 1, dtype=like.dtype, device=like.device)
    w = torch.exp(-0.5 * (x / sigma) ** 2)
    return w / w.sum()


def _pad_symmetric(x: torch.Tensor, radius: int, dim: int) -> torch.Tensor:
    """Half-sample symmetric padding (``cba|abcd|dcb``, OpenCV's BORDER_REFLECT); replicate past one period."""
    n = x.shape[dim]
    r = min(radius, n)
    out = torch.cat([x.narrow(dim, 0, r).flip(dim), x, x.narrow(dim, n - r, r).flip(dim)], dim)
    if radius > r:
        extra = radius - r
        out = F.pad(out, (extra, extra, 0, 0) if dim == -1 else (0, 0, extra, extra), mode="replicate")
    return out


def downsample_factor(sigma: float) -> int:
    r"""The area-averaging factor :math:`s` for a blur of ``sigma`` pixels: ``floor(sigma / 3 px)``, at least 1.

    The factor is discrete, so the mask is discontinuous in ``sigma`` where it switches; a ``sigma`` within 1e-3
    below a multiple of 3 px counts as that multiple, so that round values (e.g. 6 px) sit safely inside a branch
    rather than on the switch (where a finite-difference check fails).

    Args:
        sigma: the Gaussian :math:`\sigma` in pixels of the full image.

    Returns:
        :math:`s \ge 1`.

    Example:
        >>> downsample_factor(2.0), downsample_factor(6.0), downsample_factor(9.6)
        (1, 2, 3)
    """
    return max(1, int(sigma / _TARGET_SIGMA_PX + 1e-3))


def _blur_small(small: torch.Tensor, sigma: float | torch.Tensor, s: int) -> torch.Tensor:
    """The residual separable Gaussian on the image already area-averaged by ``s``.

    ``sigma`` (pixels of the full image) is a Python float (no tensor is made from it: no host-device traffic
    on CUDA) or a 0-d tensor that may require grad (its value is read once for the kernel radius).
    """
    if isinstance(sigma, torch.Tensor):
        sigma_s = torch.sqrt(torch.clamp(sigma**2 - (s * s - 1) / 12.0, min=0.25)) / s
        radius = max(1, math.ceil(3.0 * float(sigma_s.detach())))
    else:
        sigma_s = math.sqrt(max(sigma**2 - (s * s - 1) / 12.0, 0.25)) / s
        radius = max(1, math.ceil(3.0 * sigma_s))
    kernel = _gaussian_kernel(sigma_s, radius, small)
    small = F.conv2d(_pad_symmetric(small, radius, -1), kernel.view(1, 1, 1, -1))
    return F.conv2d(_pad_symmetric(small, radius, -2), kernel.view(1, 1, -1, 1))


def gaussian_blur(x: torch.Tensor, sigma_px: float) -> torch.Tensor:
    r"""Separable Gaussian blur of a :math:`(N, 1, H, W)` tensor at full resolution (a small :math:`\sigma`).

    The kernel has radius :math:`\lceil 3\sigma \rceil` and weights summing to 1; borders are half-sample
    symmetric (OpenCV's ``BORDER_REFLECT``). :math:`\sigma` is floored at 0.5 px.

    Args:
        x: input, shape :math:`(N, 1, H, W)`.
        sigma_px: :math:`\sigma > 0` in pixels.

    Returns:
        The blurred tensor, shape :math:`(N, 1, H, W)`.

    Example:
        >>> x = torch.ones(1, 1, 5, 6)
        >>> torch.allclose(gaussian_blur(x, 1.5), x)
        True
    """
    return _blur_small(x, float(sigma_px), 1)


@tensor_cache(maxsize=16)
def _blur_matrix(n: int, sigma_px: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``(n, n)`` matrix ``G`` with ``x @ G`` the 1-D :func:`gaussian_blur` (same kernel, half-sample symmetric
    borders) along the last axis."""
    eye = torch.eye(n, dtype=torch.float64).view(n, 1, 1, n)
    return gaussian_blur(eye, sigma_px).view(n, n).t().contiguous().to(dtype=dtype, device=device)


def gaussian_blur_gemm(maps: torch.Tensor, sigma_px: float) -> torch.Tensor:
    r""":func:`gaussian_blur` of :math:`(B, C, H, W)` maps (rows and columns), as two matrix products with cached
    blur matrices: faster than the convolution for many small maps (fast path, tested equal; see
    docs/performance.md, Fusion and chromaticity).

    Args:
        maps: input, shape :math:`(B, C, H, W)`.
        sigma_px: :math:`\sigma > 0` in pixels (floored at 0.5 px, as :func:`gaussian_blur`).

    Returns:
        The blurred maps, shape :math:`(B, C, H, W)`.

    Example:
        >>> x = torch.rand(2, 3, 9, 11, dtype=torch.float64)
        >>> ref = torch.cat([gaussian_blur(x[:, i : i + 1], 1.5) for i in range(3)], 1)
        >>> torch.allclose(gaussian_blur_gemm(x, 1.5), ref)
        True
    """
    h, w = maps.shape[-2:]
    g_h = _blur_matrix(h, float(sigma_px), maps.dtype, maps.device)
    g_w = _blur_matrix(w, float(sigma_px), maps.dtype, maps.device)
    return torch.matmul(g_h.t(), torch.matmul(maps, g_w))


def gaussian_blur_large(x: torch.Tensor, sigma_px: float | torch.Tensor) -> torch.Tensor:
    r"""Gaussian blur of a :math:`(B, 1, H, W)` tensor with a (large) :math:`\sigma` in pixels, via downsampling.

    Area-average by :math:`s = \lfloor \sigma / 3 \rfloor`, blur with the residual
    :math:`\sigma_s = \sqrt{\sigma^2 - (s^2 - 1)/12}\,/\,s`, upsample bilinearly (see the module doc).

    Args:
        x: input, shape :math:`(B, 1, H, W)`.
        sigma_px: :math:`\sigma > 0` in pixels of ``x``, a float or a 0-d tensor (may require grad).

    Returns:
        The blurred tensor, shape :math:`(B, 1, H, W)`.

    Example:
        >>> x = torch.full((1, 1, 64, 80), 0.3)
        >>> torch.allclose(gaussian_blur_large(x, 12.0), x)
        True
    """
    h, w = x.shape[-2:]
    if isinstance(sigma_px, torch.Tensor):
        sigma = sigma_px.to(x.dtype)
        s = downsample_factor(float(sigma.detach()))  # a tensor sigma is read once (a host sync on CUDA)
    else:
        sigma = float(sigma_px)
        s = downsample_factor(sigma)
    small = F.interpolate(x, size=small_size(h, w, s), mode="area") if s > 1 else x
    small = _blur_small(small, sigma, s)
    if s == 1:
        return small
    return BilinearUp.apply(small, (h, w), False)


def brightness_mask(
    image: torch.Tensor, sigma: float | torch.Tensor = 0.1, *, keep: torch.Tensor | None = None
) -> torch.Tensor:
    r"""Smooth brightness mask :math:`M = G_\sigma * \mathrm{grey}(I)` in :math:`[0, 1]` (eq. 14).

    Computed as :func:`gaussian_blur_large` of the grey image, clamped to :math:`[0, 1]`; the RGB image is
    area-averaged before its grey conversion (both maps are linear; equal up to rounding, see
    :mod:`~illuminv_torch.fusion._resample`) and the clamp is applied to the small blurred image.

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        sigma: Gaussian :math:`\sigma` as a fraction of the shorter image side (default 0.1: 36 px at 360 px),
            a float or a one-element tensor (learnable). Must be > 0.
        keep: optional ``(B,)`` bool; the mask of the images where it is false is 0 (applied on the small
            image, no full-size pass; the layer's achromatic images, whose :math:`I''` is then :math:`\nu`).

    Returns:
        :math:`M`, shape :math:`(B, 1, H, W)`, high where the neighbourhood is bright.

    Shape:
        - Input: :math:`(B, 3, H, W)` or :math:`(B, 1, H, W)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> brightness_mask(torch.rand(2, 3, 64, 80)).shape
        torch.Size([2, 1, 64, 80])
    """
    image = check_image(image, "image", channels=(1, 3))
    sigma = check_sigma(sigma)
    x = image.to(compute_dtype(image.dtype))
    h, w = static_sizes(x)
    if isinstance(sigma, torch.Tensor):
        sigma_px = sigma.to(x.dtype) * min(h, w)
        s = downsample_factor(float(sigma_px.detach()))  # the factor is discrete: read once (sync on CUDA)
    else:
        sigma_px = float(sigma) * min(h, w)  # a float sigma never becomes a tensor: no host-device copy
        s = downsample_factor(sigma_px)
    small = _blur_small(grey_area_down(x, s) if s > 1 else to_grey(x), sigma_px, s).clamp(0.0, 1.0)
    if keep is not None:
        small = small * keep.to(small.dtype).view(-1, 1, 1, 1)
    mask = BilinearUp.apply(small, (h, w), True) if s > 1 else small
    return mask.to(image.dtype)
