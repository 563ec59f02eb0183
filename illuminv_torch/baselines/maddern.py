r"""Maddern et al. (2014) / Corke et al. (2013): the fixed-direction log-chromaticity invariant of a camera whose
sensor peak wavelengths are known, and the closed-form invariant angle of an ideal narrow-band camera.

Both follow from Wien's approximation (eq. 10-12): :math:`\log\rho_k = \text{surface} - c_2/(T\lambda_k)`.
``I = 0.5 + log G - alpha log B - (1 - alpha) log R`` is the projection of eq. 13: ``log G - alpha log B -
(1 - alpha) log R = chi_2 - (1 - alpha) chi_1``, i.e. ``sqrt(1 + (1 - alpha)^2) * I'`` at
``theta = atan2(1, alpha - 1)`` (:func:`maddern_angle`).
Angles follow :mod:`illuminv_torch.chromaticity.projection`'s convention (the direction that removes
illumination, degrees).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from .._checks import check_chromaticity, check_finite, check_per_image, compute_dtype
from ..chromaticity.log_chromaticity import DEFAULT_EPS, GEOMETRIC_MEAN_BASIS, log_chromaticity

__all__ = ["invariant_angle_from_wavelengths", "maddern_alpha", "maddern_angle", "maddern_invariant"]


def _peaks_tensor(peaks: Sequence[float] | torch.Tensor) -> torch.Tensor:
    lam = peaks if isinstance(peaks, torch.Tensor) else torch.tensor(peaks, dtype=torch.float64)
    if not lam.dtype.is_floating_point:
        lam = lam.to(torch.float64)
    if lam.ndim < 1 or lam.shape[-1] != 3:
        raise ValueError(f"peak wavelengths must have a last dimension of 3 (R, G, B), got {tuple(lam.shape)}")
    check_finite(lam, "peak wavelengths")
    if not bool((lam > 0).all()):
        raise ValueError("peak wavelengths must be positive (nanometres)")
    if not bool(((lam[..., 0] > lam[..., 1]) & (lam[..., 1] > lam[..., 2])).all()):
        raise ValueError("peak wavelengths must be ordered lambda_R > lambda_G > lambda_B")
    return lam


def maddern_alpha(peak_wavelengths_nm: Sequence[float] | torch.Tensor) -> torch.Tensor:
    r"""The one parameter of the Maddern et al. (2014) / Corke et al. (2013) invariant from the sensor peaks.

    :math:`\alpha` solves :math:`1/\lambda_G = \alpha/\lambda_B + (1 - \alpha)/\lambda_R`, i.e.
    :math:`\alpha = \lambda_B(\lambda_R - \lambda_G) / (\lambda_G(\lambda_R - \lambda_B))`, which cancels the
    :math:`1/T` term of Wien's approximation (eq. 10) in :func:`maddern_invariant`.

    Args:
        peak_wavelengths_nm: peak wavelengths ``(lambda_R, lambda_G, lambda_B)`` in nm, ordered
            ``R > G > B``; a sequence of three floats or a tensor whose last dimension is 3.

    Returns:
        ``alpha`` (float64 for a sequence input, the input's dtype for a tensor).

    Shape:
        - peak_wavelengths_nm: :math:`(3,)` or :math:`(*, 3)`
        - output: :math:`()` or :math:`(*)`
    """
    lam = _peaks_tensor(peak_wavelengths_nm)
    inv = lam.reciprocal()
    return (inv[..., 1] - inv[..., 0]) / (inv[..., 2] - inv[..., 0])


def maddern_angle(alpha: float | torch.Tensor) -> torch.Tensor:
    """The angle ``theta`` (degrees, module convention) of the Maddern/Corke projection with parameter ``alpha``.

    ``chi_2 - (1 - alpha) chi_1`` projects the band-ratio chromaticity onto ``(alpha - 1, 1)``, so
    ``theta = atan2(1, alpha - 1)`` in ``(0, 180)``.

    Args:
        alpha: the Maddern parameter, a float or a tensor.

    Returns:
        ``theta`` in degrees (float64 for a float input).

    Shape:
        - alpha: float or :math:`(*)`
        - output: :math:`()` or :math:`(*)`
    """
    a = alpha if isinstance(alpha, torch.Tensor) else torch.tensor(float(alpha), dtype=torch.float64)
    return torch.rad2deg(torch.atan2(torch.ones_like(a), a - 1.0))


def maddern_invariant(image: torch.Tensor, alpha: float | torch.Tensor, eps: float = DEFAULT_EPS) -> torch.Tensor:
    r"""Fixed-direction invariant of Maddern et al. (2014): :math:`I = 0.5 + \log G - \alpha\log B - (1-\alpha)\log R`.

    Corke et al. (2013) use the same one-parameter form. It equals ``0.5 + sqrt(1 + (1 - alpha)^2) *
    shadow_free(image, maddern_angle(alpha))`` (the band-ratio projection of eq. 13, unnormalised); logs are
    taken of ``max(rho, eps)`` as in :func:`log_chromaticity`. Differentiable in the image and ``alpha``.

    Args:
        image: RGB image batch with values in ``[0, 1]``.
        alpha: a float for the batch or a tensor of shape ``(B,)`` (e.g. from :func:`maddern_alpha`).
        eps: floor before the logarithm (default :data:`DEFAULT_EPS`).

    Returns:
        The invariant image in the dtype of ``image``.

    Shape:
        - image: :math:`(B, 3, H, W)`
        - output: :math:`(B, 1, H, W)`
    """
    chi = log_chromaticity(image, chromaticity="band_ratio", eps=eps)
    dtype = compute_dtype(image.dtype)
    chi_c = chi.to(dtype)
    a = check_per_image(alpha, "alpha", image.shape[0], chi_c).view(-1, 1, 1)
    out = 0.5 + chi_c[:, 1] - (1.0 - a) * chi_c[:, 0]
    return out.unsqueeze(1).to(image.dtype)


def invariant_angle_from_wavelengths(
    peaks: Sequence[float] | torch.Tensor, chromaticity: str = "band_ratio"
) -> torch.Tensor:
    r"""Closed-form invariant angle of an ideal narrow-band camera (Wien's approximation, eq. 10-12).

    With :math:`\log\rho_k = \text{surface} - c_2/(T\lambda_k)`, the illumination direction is
    ``e = (1/lambda_B - 1/lambda_R, 1/lambda_B - 1/lambda_G)`` for ``"band_ratio"`` and
    ``e = -U (1/lambda_R, 1/lambda_G, 1/lambda_B)`` for ``"geometric_mean"`` (``U`` =
    :data:`~illuminv_torch.chromaticity.GEOMETRIC_MEAN_BASIS`); the returned angle is
    ``theta = atan2(e_2, e_1) + 90`` reduced to ``[0, 180)``, the projection that removes illumination.

    Args:
        peaks: peak wavelengths ``(lambda_R, lambda_G, lambda_B)`` in nm, ordered ``R > G > B``.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.

    Returns:
        ``theta`` in degrees, in ``[0, 180)``.

    Shape:
        - peaks: :math:`(3,)` or :math:`(*, 3)`
        - output: :math:`()` or :math:`(*)`
    """
    check_chromaticity(chromaticity)
    lam = _peaks_tensor(peaks)
    inv = lam.reciprocal()
    if chromaticity == "band_ratio":
        e1, e2 = inv[..., 2] - inv[..., 0], inv[..., 2] - inv[..., 1]
    else:
        e = -(inv @ GEOMETRIC_MEAN_BASIS.to(dtype=lam.dtype, device=lam.device).T)
        e1, e2 = e[..., 0], e[..., 1]
    return torch.remainder(torch.rad2deg(torch.atan2(e2, e1)) + 90.0, 180.0)
