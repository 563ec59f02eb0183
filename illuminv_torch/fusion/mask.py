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

Speed (same result up to rounding, ~2x faster forward and ~4x faster forward + backward on the CPU): the grey
conversion and the area average are both linear, so :func:`brightness_mask` averages the RGB image down first
(a GEMV over ``s``-sample windows when ``s`` divides the image) and converts the *small* image to grey (one read
of the input, no full-resolution grey plane, and a backward that never builds full-size zero tensors per
channel); the clamp is applied to the small blurred image; the bilinear upsampling is two GEMMs with the
interpolation matrices, forward and backward (PyTorch's CPU backward of ``upsample_bilinear2d`` is a slow
scatter loop, ~45 ms for (8, 1, 480, 640) against ~2 ms).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .._cache import tensor_cache
from .._checks import check_image, checks_enabled, compute_dtype
from .._color import to_grey

__all__ = ["brightness_mask", "gaussian_blur_large"]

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


@tensor_cache(maxsize=32)
def _interpolation_matrix(n_in: int, n_out: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``(n_out, n_in)`` matrix of 1-D linear interpolation, exactly as ``F.interpolate(mode="bilinear",
    align_corners=False)`` computes it for an output size (source ``(i + 0.5) n_in / n_out - 0.5``, clamped at 0,
    upper neighbour clamped at ``n_in - 1``)."""
    scale = n_in / n_out
    m = torch.zeros(n_out, n_in, dtype=torch.float64)
    for i in range(n_out):
        src = max((i + 0.5) * scale - 0.5, 0.0)
        i0 = int(src)
        i1 = i0 + (1 if i0 < n_in - 1 else 0)
        frac = src - i0
        m[i, i0] += 1.0 - frac
        m[i, i1] += frac
    return m.to(dtype=dtype, device=device)


class _BilinearUp(torch.autograd.Function):
    """Bilinear upsampling (``align_corners=False``); with ``clamp``, of a mask in ``[0, 1]``, clamped in place.

    Both directions are GEMMs with the 1-D interpolation matrices (exactly PyTorch's weights, see
    :func:`_interpolation_matrix`): forward ``U_h small U_w^T`` (~3x faster on the CPU than
    ``F.interpolate``, which it equals up to rounding), backward the adjoint ``U_h^T g U_w``, written with
    matmuls of the incoming gradient so that it is differentiable (double backward) and multi-threaded --
    PyTorch's own CPU backward of ``upsample_bilinear2d`` is a single scatter loop, ~20x slower at
    (8, 1, 30, 40) -> (8, 1, 480, 640). Bilinear interpolation is a convex combination, so the output is in
    ``[0, 1]`` in exact arithmetic; the in-place clamp only removes a rounding excess (at most one ulp) and the
    derivative is that of the interpolation alone (no full-size comparison masks are built).
    """

    @staticmethod
    def forward(ctx, small, size, clamp=True):  # type: ignore[override]
        (h, w), (big_h, big_w) = small.shape[-2:], size
        ctx.small_size = (h, w)
        u_h = _interpolation_matrix(h, big_h, small.dtype, small.device)  # (H, h)
        u_w = _interpolation_matrix(w, big_w, small.dtype, small.device)  # (W, w)
        out = torch.matmul(u_h, torch.matmul(small, u_w.t()))
        return out.clamp_(0.0, 1.0) if clamp else out

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        (h, w), (H, W) = ctx.small_size, grad.shape[-2:]
        u_h = _interpolation_matrix(h, H, grad.dtype, grad.device)  # (H, h)
        u_w = _interpolation_matrix(w, W, grad.dtype, grad.device)  # (W, w)
        return torch.matmul(u_h.t(), torch.matmul(grad, u_w)), None, None


def _downsample_factor(sigma: float) -> int:
    """``floor(sigma / 3 px)``, at least 1. The factor is discrete, so the mask is discontinuous in ``sigma`` where
    it switches; a ``sigma`` within 1e-3 below a multiple of 3 px counts as that multiple, so that round values
    (e.g. 6 px) sit safely inside a branch rather than on the switch (where a finite-difference check fails)."""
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


def _small_size(h: int, w: int, s: int) -> tuple[int, int]:
    return math.ceil(h / s), math.ceil(w / s)


def _grey_area_down(x: torch.Tensor, s: int) -> torch.Tensor:
    """``to_grey(F.interpolate(x, size=_small_size(h, w, s), mode="area"))``, faster when ``s`` divides H and W.

    Speed: with exact ``s x s`` windows the area average is separable; the first (innermost, full-size) stage is
    a GEMV of the ``(B*C*H*W/s, s)`` view with ``1/s`` weights (one read of the input, ~2x faster than the
    adaptive-pooling kernel or a ``.mean`` over a size-``s`` innermost axis), then the grey conversion and the
    second stage run on the ``s``-times smaller tensor. Same windows and weights, only the summation order
    differs.
    """
    b, c, h, w = x.shape
    if h % s or w % s or not x.is_contiguous():
        return to_grey(F.interpolate(x, size=_small_size(h, w, s), mode="area"))
    weights = torch.full((s, 1), 1.0 / s, dtype=x.dtype, device=x.device)
    rows = to_grey(torch.mm(x.view(-1, s), weights).view(b, c, h, w // s))  # (B, 1, H, w)
    return rows.view(b, 1, h // s, s, w // s).mean(dim=-2)


def gaussian_blur_large(x: torch.Tensor, sigma_px: float | torch.Tensor) -> torch.Tensor:
    r"""Gaussian blur of a :math:`(B, 1, H, W)` tensor with a (large) :math:`\sigma` in pixels, via downsampling.

    Args:
        x: input, shape :math:`(B, 1, H, W)`.
        sigma_px: :math:`\sigma > 0` in pixels of ``x``, a float or a 0-d tensor (may require grad).

    Returns:
        The blurred tensor, shape :math:`(B, 1, H, W)`.
    """
    h, w = x.shape[-2:]
    if isinstance(sigma_px, torch.Tensor):
        sigma = sigma_px.to(x.dtype)
        s = _downsample_factor(float(sigma.detach()))  # a tensor sigma is read once (a host sync on CUDA)
    else:
        sigma = float(sigma_px)
        s = _downsample_factor(sigma)
    small = F.interpolate(x, size=_small_size(h, w, s), mode="area") if s > 1 else x
    small = _blur_small(small, sigma, s)
    if s == 1:
        return small
    return _BilinearUp.apply(small, (h, w), False)


def brightness_mask(image: torch.Tensor, sigma: float | torch.Tensor = 0.1) -> torch.Tensor:
    r"""Smooth brightness mask :math:`M = G_\sigma * \mathrm{grey}(I)` in :math:`[0, 1]` (eq. 14).

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        sigma: Gaussian :math:`\sigma` as a fraction of the shorter image side (default 0.1: 36 px at 360 px),
            a float or a 0-d tensor (learnable). Must be > 0.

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
    if isinstance(sigma, torch.Tensor):
        if sigma.numel() != 1:
            raise ValueError(f"sigma must be a float or a one-element tensor, got shape {tuple(sigma.shape)}")
        if checks_enabled() and not bool(torch.isfinite(sigma).all() & (sigma > 0).all()):
            raise ValueError(f"sigma must be finite and > 0, got {float(sigma):g}")
        sigma = sigma.reshape(())
    elif not (isinstance(sigma, (int, float)) and 0 < sigma < float("inf")):
        raise ValueError(f"sigma must be finite and > 0, got {sigma!r}")
    return _brightness_mask(image.to(compute_dtype(image.dtype)), sigma).to(image.dtype)


def _brightness_mask(
    x: torch.Tensor, sigma: float | torch.Tensor, keep: torch.Tensor | None = None
) -> torch.Tensor:
    """:func:`brightness_mask` of a checked RGB or grey ``x`` in its compute dtype (``sigma`` checked, 0-d).

    ``keep`` (``(B,)`` bool): the mask of the images where it is false is 0, applied on the small image (no
    full-size pass); the layer uses it for its achromatic images, whose fused output is then :math:`\nu` alone.
    """
    h, w = x.shape[-2:]
    if isinstance(sigma, torch.Tensor):
        sigma_px = sigma.to(x.dtype) * min(h, w)
        s = _downsample_factor(float(sigma_px.detach()))  # the factor is discrete: read once (sync on CUDA)
    else:
        sigma_px = float(sigma) * min(h, w)  # a float sigma never becomes a tensor: no host-device copy
        s = _downsample_factor(sigma_px)
    if s > 1:
        # Speed: area-average the RGB image first and take the grey of the small image (both maps are linear,
        # so this equals gaussian_blur_large(to_grey(x)) up to rounding); clamp there (the blur is where
        # rounding can leave [0, 1]), then upsample (a convex combination, clamped in place, see _BilinearUp).
        small = _blur_small(_grey_area_down(x, s), sigma_px, s).clamp(0.0, 1.0)
        if keep is not None:
            small = small * keep.to(small.dtype).view(-1, 1, 1, 1)
        return _BilinearUp.apply(small, (h, w), True)
    mask = _blur_small(to_grey(x), sigma_px, 1).clamp(0.0, 1.0)
    return mask if keep is None else mask * keep.to(mask.dtype).view(-1, 1, 1, 1)
