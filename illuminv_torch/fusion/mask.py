r"""The brightness mask :math:`M` of eq. 14 and the Gaussian blurs it is built with (half-sample symmetric
borders, OpenCV's ``BORDER_REFLECT``)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .. import compiled
from .._cache import tensor_cache
from .._checks import check_image, check_sigma, compute_dtype
from .._color import to_grey
from .._shapes import static_sizes
from ._resample import BilinearUp, small_size, two_sided_product

__all__ = [
    "brightness_mask",
    "downsample_factor",
    "gaussian_blur",
    "gaussian_blur_gemm",
    "gaussian_blur_large",
]

_TARGET_SIGMA_PX = 3.0


def downsample_factor(sigma: float) -> int:
    r"""The area-averaging factor :math:`s = \max(1, \lfloor \sigma / 3\,\mathrm{px} + 10^{-3} \rfloor)` of a blur of
    ``sigma`` pixels.

    Example:
        >>> downsample_factor(2.0), downsample_factor(6.0), downsample_factor(9.6)
        (1, 2, 3)
    """
    return max(1, int(sigma / _TARGET_SIGMA_PX + 1e-3))


def residual_sigma(sigma: float, s: int) -> float:
    r"""The Gaussian :math:`\sigma_s = \sqrt{\max(\sigma^2 - (s^2 - 1)/12,\ 1/4)}\,/\,s` that, after an area average
    by ``s``, completes a blur of ``sigma`` pixels (the average is a box of variance :math:`(s^2 - 1)/12`)."""
    return math.sqrt(max(sigma**2 - (s * s - 1) / 12.0, 0.25)) / s


def _kernel(
    sigma: float | torch.Tensor, radius: int, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """The normalised Gaussian of ``sigma`` and ``radius`` as a row and a column conv2d weight."""
    x = torch.arange(-radius, radius + 1, dtype=dtype, device=device)
    weight = torch.exp(-0.5 * (x / sigma) ** 2)
    weight = weight / weight.sum()
    return weight.view(1, 1, 1, -1), weight.view(1, 1, -1, 1)


_cached_kernel = tensor_cache(maxsize=32)(_kernel)


@tensor_cache(maxsize=32)
def _pad_index(n: int, radius: int, device: torch.device) -> torch.Tensor:
    """The source indices of the half-sample symmetric padding (``cba|abcd|dcb``) of ``n`` samples by ``radius``."""
    p = torch.arange(-radius, n + radius, device=device)
    return torch.where(p < 0, -1 - p, torch.where(p >= n, 2 * n - 1 - p, p)).clamp(0, n - 1)


def _blur_kernel(
    sigma: float | torch.Tensor, s: int, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    r"""The row and column weights of :func:`_blur`: the Gaussian of :math:`\sigma_s`, radius
    :math:`\max(1, \lceil 3 \sigma_s \rceil)`."""
    if isinstance(sigma, torch.Tensor):
        sigma_s = torch.sqrt(torch.clamp(sigma**2 - (s * s - 1) / 12.0, min=0.25)) / s
        return _kernel(sigma_s, max(1, math.ceil(3.0 * float(sigma_s.detach()))), dtype, device)
    sigma_s = residual_sigma(sigma, s)
    return _cached_kernel(sigma_s, max(1, math.ceil(3.0 * sigma_s)), dtype, device)


def _blur(x: torch.Tensor, sigma: float | torch.Tensor, s: int) -> torch.Tensor:
    r"""The separable Gaussian of :math:`\sigma_s` (``sigma`` in pixels before the area average by ``s``)."""
    row, column = _blur_kernel(sigma, s, x.dtype, x.device)
    radius = row.shape[-1] // 2
    x = F.conv2d(x.index_select(-1, _pad_index(x.shape[-1], radius, x.device)), row)
    return F.conv2d(x.index_select(-2, _pad_index(x.shape[-2], radius, x.device)), column)


def gaussian_blur(x: torch.Tensor, sigma_px: float) -> torch.Tensor:
    r"""Separable Gaussian blur :math:`y = G_\sigma * x` at full resolution, :math:`G_\sigma(k) \propto
    e^{-k^2 / 2\sigma^2}` for :math:`|k| \le \lceil 3\sigma \rceil`, weights summing to 1.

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
    return _blur(x, float(sigma_px), 1)


@tensor_cache(maxsize=16)
def _blur_matrix(n: int, sigma_px: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``(n, n)`` matrix ``G`` with ``x @ G`` the 1-D :func:`gaussian_blur` along the last axis."""
    eye = torch.eye(n, dtype=torch.float64).view(n, 1, 1, n)
    return gaussian_blur(eye, sigma_px).view(n, n).t().contiguous().to(dtype=dtype, device=device)


def gaussian_blur_gemm(maps: torch.Tensor, sigma_px: float) -> torch.Tensor:
    r""":func:`gaussian_blur` of :math:`(B, C, H, W)` maps as :math:`Y = G_H^\top X G_W` with cached blur matrices.

    Example:
        >>> x = torch.rand(2, 3, 9, 11, dtype=torch.float64)
        >>> ref = torch.cat([gaussian_blur(x[:, i : i + 1], 1.5) for i in range(3)], 1)
        >>> torch.allclose(gaussian_blur_gemm(x, 1.5), ref)
        True
    """
    h, w = maps.shape[-2:]
    g_h = _blur_matrix(h, float(sigma_px), maps.dtype, maps.device)
    g_w = _blur_matrix(w, float(sigma_px), maps.dtype, maps.device)
    return two_sided_product(g_h.t(), maps, g_w)


def gaussian_blur_large(x: torch.Tensor, sigma_px: float | torch.Tensor) -> torch.Tensor:
    r"""Gaussian blur with a large :math:`\sigma`: area average by :func:`downsample_factor` :math:`s`, blur with
    :math:`\sigma_s = \sqrt{\sigma^2 - (s^2 - 1)/12}\,/\,s` (the area average is a box of variance
    :math:`(s^2 - 1)/12`), upsample bilinearly.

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
        s = downsample_factor(float(sigma.detach()))
    else:
        sigma = float(sigma_px)
        s = downsample_factor(sigma)
    if s == 1:
        return _blur(x, sigma, 1)
    return BilinearUp.apply(_blur(F.interpolate(x, size=small_size(h, w, s), mode="area"), sigma, s), (h, w), False)


def brightness_mask(
    image: torch.Tensor, sigma: float | torch.Tensor = 0.1, *, keep: torch.Tensor | None = None
) -> torch.Tensor:
    r"""Smooth brightness mask :math:`M = [G_\sigma * \mathrm{grey}(I)]_0^1` (eq. 14; the paper gives no
    :math:`\sigma`, here a fraction of the shorter image side), with :func:`gaussian_blur_large`.

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        sigma: :math:`\sigma > 0` as a fraction of the shorter image side (a float or a one-element tensor, may
            require grad); see :class:`~illuminv_torch.fusion.FusionSettings`.
        keep: optional ``(B,)`` bool; the mask of the images where it is false is 0.

    Returns:
        :math:`M`, :math:`(B, 1, H, W)`.

    Example:
        >>> brightness_mask(torch.rand(2, 3, 64, 80)).shape
        torch.Size([2, 1, 64, 80])
    """
    image = check_image(image, "image", channels=(1, 3))
    sigma = check_sigma(sigma)
    x = image.to(compute_dtype(image.dtype))
    b, c = x.shape[:2]
    h, w = static_sizes(x)
    if isinstance(sigma, torch.Tensor):
        sigma_px = sigma.to(x.dtype) * min(h, w)
        s = downsample_factor(float(sigma_px.detach()))  # the factor is discrete: read once (sync on CUDA)
    else:
        sigma_px = float(sigma) * min(h, w)  # a float sigma never becomes a tensor: no host-device copy
        s = downsample_factor(sigma_px)
    if compiled.usable(x, *[t for t in (sigma,) if isinstance(t, torch.Tensor)]):
        from ..compiled import fusion as compiled_fusion  # lazy: numba is imported only when used

        row, _ = _blur_kernel(sigma_px, s, x.dtype, x.device)
        sh, sw = small_size(h, w, s)
        radius = row.shape[-1] // 2
        pads = _pad_index(sh, radius, x.device), _pad_index(sw, radius, x.device)
        return compiled_fusion.brightness_mask(x, s, row, *pads, keep).to(image.dtype)
    if s == 1:
        small = to_grey(x)
    elif h % s or w % s or not x.is_contiguous():
        small = to_grey(F.interpolate(x, size=small_size(h, w, s), mode="area"))
    else:  # the area average along W as one GEMV of the full image, the grey and H on the s-times smaller one
        box = torch.full((s, 1), 1.0 / s, dtype=x.dtype, device=x.device)
        small = to_grey(torch.mm(x.view(-1, s), box).view(b, c, h, w // s)).view(b, 1, h // s, s, w // s).mean(-2)
    small = _blur(small, sigma_px, s).clamp(0.0, 1.0)
    if keep is not None:
        small = small * keep.view(-1, 1, 1, 1)
    mask = BilinearUp.apply(small, (h, w), True) if s > 1 else small
    return mask.to(image.dtype)
