"""Log-chromaticity coordinates (Shakeri & Zhang 2016, eq. 11-12) and the mask of pixels that carry them.

Two 2-D spaces: ``"band_ratio"`` (eq. 11-12), ``chi' = (log R/B, log G/B)``; ``"geometric_mean"`` (Finlayson,
Drew & Lu, IJCV 2009), ``r_k = log(rho_k / (rho_R rho_G rho_B)^(1/3))`` in the orthonormal basis
:data:`GEOMETRIC_MEAN_BASIS` of the plane orthogonal to ``(1, 1, 1)``. Under the paper's model (narrow-band
sensors, Wien's approximation, eq. 9-10) both are a surface term plus ``(1/T) e`` with a camera-dependent
direction ``e``: a change of colour temperature moves a pixel along a line of direction ``e``, a change of
intensity or shading does not move it.
"""

from __future__ import annotations

import math

import torch

from .._checks import (
    CHROMATICITY_KINDS,
    check_achromatic_args,
    check_chromaticity,
    check_eps,
    check_image,
    check_thresholds,
    compute_dtype,
)

__all__ = [
    "CHROMATICITY_KINDS", "DEFAULT_ACHROMATIC_TOL", "DEFAULT_DARK", "DEFAULT_EPS",
    "DEFAULT_MIN_CHROMATIC_FRACTION", "DEFAULT_SATURATED", "GEOMETRIC_MEAN_BASIS", "chromatic_pixels",
    "chromaticity_mask", "is_achromatic", "log_chromaticity", "mask_and_achromatic",
]  # fmt: skip

DEFAULT_EPS = 1e-3
"""Floor of every channel before the logarithm, a quarter of one 8-bit level: it only touches masked-out pixels."""
DEFAULT_DARK = 0.02
"""Below this darkest channel (about 5 of 255) one 8-bit level of noise is 20 % of the ratio: no chromaticity."""
DEFAULT_SATURATED = 0.98
"""Above this brightest channel (about 250 of 255) a pixel is clipped: its ratios are wrong."""
DEFAULT_ACHROMATIC_TOL = 0.01
"""A pixel counts as grey when ``max_k rho_k - min_k rho_k <= tol`` (2.5 levels of 8 bits)."""
DEFAULT_MIN_CHROMATIC_FRACTION = 0.01
"""An image is achromatic when fewer than this fraction of its pixels are chromatic (masked in and not grey)."""

GEOMETRIC_MEAN_BASIS = torch.tensor(
    [
        [1.0 / math.sqrt(2.0), -1.0 / math.sqrt(2.0), 0.0],
        [1.0 / math.sqrt(6.0), 1.0 / math.sqrt(6.0), -2.0 / math.sqrt(6.0)],
    ],
    dtype=torch.float64,
)
"""The (2, 3) orthonormal basis ``U`` of ``"geometric_mean"``, rows ``u1 = (1, -1, 0)/sqrt(2)`` and
``u2 = (1, 1, -2)/sqrt(6)``: ``chi = U log(rho)`` (the geometric mean drops out, ``U (1, 1, 1) = 0``)."""


def log_chromaticity(
    image: torch.Tensor, chromaticity: str = "band_ratio", eps: float = DEFAULT_EPS
) -> torch.Tensor:
    r"""Map an RGB image to 2-D log-chromaticity coordinates (eq. 11-12).

    ``"band_ratio"``: :math:`\chi' = (\log(\rho_1/\rho_3), \log(\rho_2/\rho_3))`, i.e. ``(log R/B, log G/B)``;
    ``"geometric_mean"``: :math:`\chi = U \log\rho`, ``U`` = :data:`GEOMETRIC_MEAN_BASIS`. Every channel is
    floored at ``eps`` (``log(max(rho, eps))``), so black pixels give ``(0, 0)`` and the output is finite.

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        chromaticity: ``"band_ratio"`` (default, eq. 11) or ``"geometric_mean"``.
        eps: floor applied before the logarithm, finite and ``> 0`` (default :data:`DEFAULT_EPS` = 1e-3).

    Returns:
        The log-chromaticity (``log R/B``, ``log G/B`` or ``u1 . log rho``, ``u2 . log rho``), dtype of ``image``.

    Shape:
        - image: :math:`(B, 3, H, W)`; output :math:`(B, 2, H, W)`

    Example:
        >>> log_chromaticity(torch.rand(2, 3, 4, 5)).shape
        torch.Size([2, 2, 4, 5])
    """
    image = check_image(image)
    check_chromaticity(chromaticity)
    check_eps(eps)
    x = image.to(compute_dtype(image.dtype))
    log_rho = x.clamp_min(eps).log()
    if chromaticity == "band_ratio":
        chi = log_rho[:, :2] - log_rho[:, 2:3]  # eq. 11: (log R/B, log G/B)
    else:
        chi = torch.einsum("kc,bchw->bkhw", GEOMETRIC_MEAN_BASIS.to(device=x.device, dtype=x.dtype), log_rho)
    return chi.to(image.dtype)


def chromaticity_mask(
    image: torch.Tensor, dark: float = DEFAULT_DARK, saturated: float = DEFAULT_SATURATED
) -> torch.Tensor:
    """Float mask of the pixels that carry chromaticity: no channel below ``dark``, none above ``saturated``.

    The paper does not say which pixels the entropy search uses; dark pixels have ratios dominated by noise
    and saturated ones have clipped ratios, so both are excluded (weight 0), never silently used.

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        dark: a pixel is kept only if ``min_k rho_k >= dark`` (default :data:`DEFAULT_DARK`).
        saturated: a pixel is kept only if ``max_k rho_k <= saturated`` (default :data:`DEFAULT_SATURATED`).

    Returns:
        1.0 where the pixel is kept, 0.0 elsewhere, in the dtype of ``image`` (a mask, not differentiable).

    Shape:
        - image: :math:`(B, 3, H, W)`; output :math:`(B, 1, H, W)`

    Example:
        >>> chromaticity_mask(torch.tensor([0.5, 0.01, 0.99]).view(1, 3, 1, 1).expand(1, 3, 1, 2)).flatten()
        tensor([0., 0.])
    """
    image = check_image(image)
    check_thresholds(dark, saturated)
    x = image.detach()
    kept = (x.amin(dim=1, keepdim=True) >= dark) & (x.amax(dim=1, keepdim=True) <= saturated)
    return kept.to(image.dtype)


def chromatic_pixels(
    image: torch.Tensor,
    dark: float = DEFAULT_DARK,
    saturated: float = DEFAULT_SATURATED,
    tol: float = DEFAULT_ACHROMATIC_TOL,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(kept, chromatic)`` ``(B, H, W)`` bool: the pixels :func:`chromaticity_mask` keeps and, of those, the
    chromatic ones (channel spread ``> tol``, the rule of :func:`is_achromatic`), from one min/max pass.

    Example:
        >>> kept, chromatic = chromatic_pixels(torch.full((2, 3, 4, 4), 0.5))
        >>> bool(kept.all()), bool(chromatic.any())
        (True, False)
    """
    image = check_image(image)
    check_thresholds(dark, saturated)
    check_achromatic_args(tol, 1.0)
    x = image.detach()
    lo, hi = x.amin(dim=1), x.amax(dim=1)
    kept = (lo >= dark) & (hi <= saturated)
    return kept, kept & (hi - lo > tol)


def is_achromatic(
    image: torch.Tensor,
    tol: float = DEFAULT_ACHROMATIC_TOL,
    min_fraction: float = DEFAULT_MIN_CHROMATIC_FRACTION,
    dark: float = DEFAULT_DARK,
    saturated: float = DEFAULT_SATURATED,
) -> torch.Tensor:
    """Detect images that carry no chromaticity to search an invariant direction in.

    A pixel is *chromatic* when :func:`chromaticity_mask` keeps it and ``max_k rho_k - min_k rho_k > tol``; an
    image is achromatic when fewer than ``min_fraction`` of its pixels are. This flags grey frames stored as RGB
    (R = G = B), black, white and constant-grey images, and images almost entirely too dark or saturated.

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        tol: largest channel spread of a grey pixel, ``>= 0`` (default :data:`DEFAULT_ACHROMATIC_TOL`).
        min_fraction: smallest fraction of chromatic pixels of a chromatic image, in ``(0, 1]``
            (default :data:`DEFAULT_MIN_CHROMATIC_FRACTION`).
        dark: see :func:`chromaticity_mask`.
        saturated: see :func:`chromaticity_mask`.

    Returns:
        ``True`` for each achromatic image (on the device, no host sync).

    Shape:
        - image: :math:`(B, 3, H, W)`; output :math:`(B,)`, bool

    Example:
        >>> is_achromatic(torch.stack([torch.full((3, 4, 4), 0.5), torch.rand(3, 4, 4)])).tolist()
        [True, False]
    """
    return mask_and_achromatic(image, dark, saturated, tol, min_fraction)[1]


def mask_and_achromatic(
    image: torch.Tensor,
    dark: float = DEFAULT_DARK,
    saturated: float = DEFAULT_SATURATED,
    tol: float = DEFAULT_ACHROMATIC_TOL,
    min_fraction: float = DEFAULT_MIN_CHROMATIC_FRACTION,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(kept, achromatic)``, ``(B, H, W)`` and ``(B,)`` bool: :func:`chromaticity_mask` and :func:`is_achromatic`
    from one min/max pass over the channels (:func:`chromatic_pixels`).

    Example:
        >>> kept, achromatic = mask_and_achromatic(torch.full((2, 3, 4, 4), 0.5))
        >>> bool(kept.all()), achromatic.tolist()
        (True, [True, True])
    """
    check_achromatic_args(tol, min_fraction)
    kept, chromatic = chromatic_pixels(image, dark, saturated, tol)
    return kept, chromatic.to(torch.float32).mean(dim=(1, 2)) < min_fraction  # a float mean: ONNX has no bool one
