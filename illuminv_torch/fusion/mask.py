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
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .._checks import check_image, compute_dtype
from .._color import to_grey

__all__ = ["brightness_mask", "gaussian_blur_large"]

_TARGET_SIGMA_PX = 3.0


def _gaussian_kernel(sigma: torch.Tensor, radius: int) -> torch.Tensor:
    x = torch.arange(-radius, radius + 1, dtype=sigma.dtype, device=sigma.device)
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


def gaussian_blur_large(x: torch.Tensor, sigma_px: float | torch.Tensor) -> torch.Tensor:
    r"""Gaussian blur of a :math:`(B, 1, H, W)` tensor with a (large) :math:`\sigma` in pixels, via downsampling.

    Args:
        x: input, shape :math:`(B, 1, H, W)`.
        sigma_px: :math:`\sigma > 0` in pixels of ``x``, a float or a 0-d tensor (may require grad).

    Returns:
        The blurred tensor, shape :math:`(B, 1, H, W)`.
    """
    h, w = x.shape[-2:]
    sigma = torch.as_tensor(sigma_px, dtype=x.dtype, device=x.device)
    s = max(1, int(float(sigma.detach()) // _TARGET_SIGMA_PX))
    small = F.interpolate(x, size=(math.ceil(h / s), math.ceil(w / s)), mode="area") if s > 1 else x
    sigma_s = torch.sqrt(torch.clamp(sigma**2 - (s * s - 1) / 12.0, min=0.25)) / s
    radius = max(1, math.ceil(3.0 * float(sigma_s.detach())))
    kernel = _gaussian_kernel(sigma_s, radius)
    small = F.conv2d(_pad_symmetric(small, radius, -1), kernel.view(1, 1, 1, -1))
    small = F.conv2d(_pad_symmetric(small, radius, -2), kernel.view(1, 1, -1, 1))
    if s == 1:
        return small
    return F.interpolate(small, size=(h, w), mode="bilinear", align_corners=False)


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
    check_image(image, "image", channels=(1, 3))
    if isinstance(sigma, torch.Tensor):
        if sigma.numel() != 1:
            raise ValueError(f"sigma must be a float or a one-element tensor, got shape {tuple(sigma.shape)}")
        if not torch.compiler.is_compiling() and not bool(torch.isfinite(sigma).all() & (sigma > 0).all()):
            raise ValueError(f"sigma must be finite and > 0, got {float(sigma):g}")
        sigma = sigma.reshape(())
    elif not (isinstance(sigma, (int, float)) and 0 < sigma < float("inf")):
        raise ValueError(f"sigma must be finite and > 0, got {sigma!r}")
    x = image.to(compute_dtype(image.dtype))
    sigma_px = sigma * min(x.shape[-2:])
    return gaussian_blur_large(to_grey(x), sigma_px).clamp(0.0, 1.0).to(image.dtype)
