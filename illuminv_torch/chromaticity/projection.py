"""Projection of log-chromaticity onto the illumination-invariant direction (Shakeri & Zhang 2016, eq. 13).

Angle convention (used by every function of this package): ``theta`` is in **degrees** and is the direction of
the projection that **removes** illumination, ``I' = chi' . (cos theta, sin theta)`` (eq. 13, ``e_perp`` at
angle ``theta`` from the ``chi_1`` axis). The illumination direction ``e`` of eq. 12 is ``theta +- 90 deg``.
``theta`` and ``theta + 180`` give ``I'`` and ``-I'``, so the search space is ``[0, 180)``.

For ``chromaticity="band_ratio"`` and narrow-band sensors peaking at ``lambda_R, lambda_G, lambda_B``, Wien's
approximation (eq. 10) gives ``chi' = s + (c2 / T) e`` with
``e = (1/lambda_B - 1/lambda_R, 1/lambda_B - 1/lambda_G)`` (both components positive; a warmer light, smaller
``T``, moves ``chi'`` along ``+e``; this is minus the ``(1/lambda_R - 1/lambda_B, 1/lambda_G - 1/lambda_B)``
often quoted, the same line). So ``e`` points into the first quadrant and the invariant ``theta`` lies in
``(90, 180)``; for typical cameras about 120-130 deg.

The fixed-direction invariants of Maddern et al. (ICRA-W 2014) and Corke et al. (IROS 2013),
``I = 0.5 + log G - alpha log B - (1 - alpha) log R``, are the same projection: ``log G - alpha log B -
(1 - alpha) log R = chi_2 - (1 - alpha) chi_1``, i.e. ``sqrt(1 + (1 - alpha)^2) * I'`` at
``theta = atan2(1, alpha - 1)`` (:func:`maddern_angle`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from .._checks import check_chromaticity, check_eps, check_finite, check_image, compute_dtype
from .._color import channel_mix
from .log_chromaticity import DEFAULT_EPS, GEOMETRIC_MEAN_BASIS, log_chromaticity

__all__ = [
    "invariant_angle_from_wavelengths",
    "maddern_alpha",
    "maddern_angle",
    "maddern_invariant",
    "projection_weights",
    "shadow_free",
]


def _as_per_image(value: float | torch.Tensor, name: str, batch: int, like: torch.Tensor) -> torch.Tensor:
    """A float, 0-d, (1,) or (B,) value as a (B,) tensor of ``like``'s dtype and device."""
    if isinstance(value, torch.Tensor):
        if value.ndim > 1 or (value.ndim == 1 and value.shape[0] not in (1, batch)):
            raise ValueError(
                f"{name} must be a float or a tensor of shape (B,) = ({batch},), got {tuple(value.shape)}"
            )
        if not value.dtype.is_floating_point:
            value = value.to(like.dtype)
        check_finite(value, name)
        return value.to(device=like.device, dtype=like.dtype).reshape(-1).expand(batch)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a float or a torch.Tensor, got {type(value).__name__}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return torch.full((batch,), float(value), dtype=like.dtype, device=like.device)


def shadow_free(
    image_or_chroma: torch.Tensor,
    angle: float | torch.Tensor,
    chromaticity: str = "band_ratio",
    eps: float = DEFAULT_EPS,
    *,
    keep: torch.Tensor | None = None,
) -> torch.Tensor:
    r"""The 1-D shadow-free image :math:`I' = \chi' \cdot (\cos\theta, \sin\theta)` (eq. 13).

    ``theta`` is the projection direction that removes illumination (module convention; the illumination
    direction ``e`` is ``theta +- 90 deg``). The result is the log-domain invariant ``I'``; the paper's
    ``I = exp(I')`` is ``shadow_free(...).exp()``. Differentiable with respect to the image (or chromaticity)
    and the angle.

    A log-chromaticity input is projected as eq. 13 reads. An RGB input takes the same projection as one
    per-image combination of the channel logs, ``I' = a . log max(rho, eps)`` with ``a`` =
    :func:`projection_weights` (the 2-channel :math:`\chi'` is never built; equal to projecting
    :func:`log_chromaticity` up to rounding, tested). Fast path; see docs/performance.md, Fusion and
    chromaticity.

    Args:
        image_or_chroma: an RGB image batch in ``[0, 1]`` (3 channels; converted with
            :func:`log_chromaticity` of ``chromaticity`` and ``eps``) or a log-chromaticity batch (2 channels,
            any finite values; ``chromaticity`` and ``eps`` are then unused).
        angle: ``theta`` in degrees: a float for the whole batch or a tensor of shape ``(B,)``.
        chromaticity: chromaticity of a 3-channel input, ``"band_ratio"`` (eq. 11, default) or
            ``"geometric_mean"``.
        eps: floor before the logarithm, see :func:`log_chromaticity`.
        keep: optional ``(B,)`` bool (RGB input); ``I'`` is 0 for the images where it is false (the layer's
            achromatic images), at no extra pass.

    Returns:
        ``I'`` in the dtype of the input.

    Shape:
        - image_or_chroma: :math:`(B, 3, H, W)` or :math:`(B, 2, H, W)`
        - angle: float or :math:`(B,)`
        - output: :math:`(B, 1, H, W)`

    Example:
        >>> x = torch.rand(2, 3, 4, 5, dtype=torch.float64)
        >>> torch.allclose(shadow_free(x, 120.0), shadow_free(log_chromaticity(x), 120.0))
        True
    """
    t = image_or_chroma
    is_image = isinstance(t, torch.Tensor) and t.ndim == 4 and t.shape[1] == 3
    value_range = (0.0, 1.0) if is_image else None  # an image in [0, 1], a chromaticity any finite value
    image_or_chroma = check_image(image_or_chroma, "image_or_chroma", channels=(2, 3), value_range=value_range)
    check_chromaticity(chromaticity)
    x = image_or_chroma.to(compute_dtype(image_or_chroma.dtype))
    angle_b = _as_per_image(angle, "angle", x.shape[0], x)
    if not is_image:
        return channel_mix(x, _direction(angle_b)).to(image_or_chroma.dtype)  # eq. 13: chi' . (cos, sin)
    check_eps(eps)
    log_rho = x.clamp_min(eps)
    log_rho = log_rho.log() if torch.is_grad_enabled() and log_rho.requires_grad else log_rho.log_()
    weights = projection_weights(angle_b, chromaticity, keep=keep)
    return channel_mix(log_rho, weights.to(x.dtype)).to(image_or_chroma.dtype)


def _direction(angle: torch.Tensor) -> torch.Tensor:
    """``(B, 2)`` unit vectors ``(cos theta, sin theta)`` of ``(B,)`` angles in degrees."""
    theta = torch.deg2rad(angle)
    return torch.stack([torch.cos(theta), torch.sin(theta)], dim=-1)


def projection_weights(
    angle: torch.Tensor, chromaticity: str = "band_ratio", keep: torch.Tensor | None = None
) -> torch.Tensor:
    r"""``(B, 3)`` weights ``a`` with :math:`I' = a \cdot \log\rho` (eq. 13 as one channel combination).

    :math:`I' = \chi' \cdot d` with :math:`d = (\cos\theta, \sin\theta)` is linear in
    :math:`\log\rho = \log\max(\rho, \epsilon)`: for band ratios
    :math:`I' = d_1 \log R + d_2 \log G - (d_1 + d_2) \log B`, for the geometric mean
    :math:`I' = (d^\top U) \log\rho`. So :math:`I'` is one per-image channel combination of the logs (one
    GEMM, :func:`~illuminv_torch._color.channel_mix`) and the 2-channel :math:`\chi'` is never built.
    ``keep`` (``(B,)`` bool) zeroes the weights of the images where it is false (the layer's achromatic
    images), so their :math:`I'` is 0 at no extra pass.

    Args:
        angle: ``(B,)`` angles in degrees.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        keep: optional ``(B,)`` bool.

    Returns:
        The weights, in the dtype of ``angle``.

    Shape:
        - angle: :math:`(B,)`
        - output: :math:`(B, 3)`

    Example:
        >>> projection_weights(torch.tensor([0.0]))
        tensor([[ 1.,  0., -1.]])
    """
    check_chromaticity(chromaticity)
    d = _direction(angle)
    if chromaticity == "band_ratio":
        weights = torch.cat([d, -d.sum(dim=-1, keepdim=True)], dim=-1)
    else:
        weights = d @ GEOMETRIC_MEAN_BASIS.to(device=angle.device, dtype=angle.dtype)
    if keep is not None:
        weights = weights * keep.to(weights.dtype).unsqueeze(-1)
    return weights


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
    a = _as_per_image(alpha, "alpha", image.shape[0], chi_c).view(-1, 1, 1)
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
