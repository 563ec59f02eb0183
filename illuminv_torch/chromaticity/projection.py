"""Projection of log-chromaticity onto the illumination-invariant direction (Shakeri & Zhang 2016, eq. 13).

Angle convention (every function of this package): ``theta`` is in **degrees** and is the direction of the
projection that **removes** illumination, ``I' = chi' . (cos theta, sin theta)`` (eq. 13, ``e_perp`` at ``theta``
from the ``chi_1`` axis); the illumination direction ``e`` of eq. 12 is ``theta +- 90 deg``. ``theta + 180``
gives ``-I'``, so the search space is ``[0, 180)``. For band ratios and narrow-band sensors, Wien's approximation
(eq. 10) gives ``chi' = s + (c2 / T) e`` with ``e = (1/lambda_B - 1/lambda_R, 1/lambda_B - 1/lambda_G)`` in the
first quadrant (minus the often quoted form, the same line), so ``theta`` lies in ``(90, 180)``.
"""

from __future__ import annotations

import torch

from .._checks import check_chromaticity, check_eps, check_image, check_per_image, compute_dtype
from .._color import channel_mix
from .log_chromaticity import DEFAULT_EPS, GEOMETRIC_MEAN_BASIS

__all__ = ["projection_weights", "shadow_free"]


def shadow_free(
    image_or_chroma: torch.Tensor,
    angle: float | torch.Tensor,
    chromaticity: str = "band_ratio",
    eps: float = DEFAULT_EPS,
    *,
    keep: torch.Tensor | None = None,
) -> torch.Tensor:
    r"""The 1-D shadow-free image :math:`I' = \chi' \cdot (\cos\theta, \sin\theta)` (eq. 13).

    ``theta``: the module's convention. The result is the log-domain ``I'`` (the paper's ``I`` is its ``exp``),
    differentiable in the input and the angle. An RGB input is projected as ``I' = a . log max(rho, eps)`` with
    ``a`` = :func:`projection_weights` (:math:`\chi'` is never built).

    Args:
        image_or_chroma: an RGB batch in ``[0, 1]`` (3 channels) or a log-chromaticity batch (2 channels, any
            finite values; ``chromaticity`` and ``eps`` are then unused).
        angle: ``theta`` in degrees: a float for the whole batch or a tensor of shape ``(B,)``.
        chromaticity: chromaticity of a 3-channel input, ``"band_ratio"`` (eq. 11, default) or
            ``"geometric_mean"``.
        eps: floor before the logarithm, see :func:`log_chromaticity`.
        keep: optional ``(B,)`` bool (RGB input); ``I'`` is 0 where it is false (the layer's achromatic images).

    Returns:
        ``I'`` in the dtype of the input.

    Shape:
        - image_or_chroma: :math:`(B, 3, H, W)` or :math:`(B, 2, H, W)`
        - angle: float or :math:`(B,)`
        - output: :math:`(B, 1, H, W)`

    Example:
        >>> from illuminv_torch.chromaticity import log_chromaticity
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
    angle_b = check_per_image(angle, "angle", x.shape[0], x)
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

    With :math:`d = (\cos\theta, \sin\theta)`: band ratios give
    :math:`I' = d_1 \log R + d_2 \log G - (d_1 + d_2) \log B`, the geometric mean :math:`I' = (d^\top U) \log\rho`.

    Args:
        angle: ``(B,)`` angles in degrees.
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        keep: optional ``(B,)`` bool; zeroes the weights where it is false.

    Returns:
        The ``(B, 3)`` weights, in the dtype of ``angle``.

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

