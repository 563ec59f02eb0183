r"""The Wiener :math:`\lambda` of eq. 7 from a cut-off in cycles per image width (scale-free parameter).

:math:`\lambda` multiplies the identity against the second-difference operator :math:`D^\top D` (eq. 7), so the
low-pass :math:`\lambda / (\lambda + \omega^\gamma)` with :math:`\omega = 2 \sin(\pi \kappa)` at :math:`\kappa`
cycles per pixel halves the signal at :math:`\omega_c = \lambda^{1/\gamma}`, i.e. at

.. math:: \kappa_c = \frac{1}{\pi} \arcsin\!\left(\frac{\lambda^{1/\gamma}}{2}\right) \text{ cycles per pixel.}

A :math:`\lambda` in pixels (the paper's 0.5) therefore cuts at a different part of the *scene* at every
resolution. Given the cut-off :math:`c` in cycles per image width instead, an image :math:`w` pixels wide needs

.. math:: \lambda(c, w) = \bigl(2 \sin(\pi \min(c / w, 1/2))\bigr)^{\gamma},

the inverse of the relation above, so the same :math:`c` keeps the same band of the scene at 160 px and at
1920 px. Both image axes use the width (the same physical scale along rows and columns).

:func:`resolution_aware_lambda` keeps a :math:`\lambda` given at one width in the small-angle form,
:math:`\lambda(w) = \lambda_\mathrm{ref} (w_\mathrm{ref} / w)^\gamma` (exact for :math:`\omega \ll 2`): the rule of
the ``resolution_aware`` preset, for a :math:`\lambda` chosen in pixels at a known width.
"""

from __future__ import annotations

import math

import torch

__all__ = ["DEFAULT_CUTOFF", "lambda_for_cutoff", "resolution_aware_lambda", "wiener_cutoff"]

#: Default Wiener cut-off in cycles per image width (how it was chosen: ``docs/results.md``, "How the defaults
#: were chosen"). Keypoints want more high-pass; :func:`illuminv_torch.to_uint8` adds it (its ``highpass``).
DEFAULT_CUTOFF: float = 2.3


def wiener_cutoff(lam: float, gamma: float = 2.0) -> float:
    """Half-gain frequency of the Wiener low-pass in cycles per pixel (0.5 when it lies beyond Nyquist).

    Args:
        lam: :math:`\\lambda > 0`.
        gamma: :math:`\\gamma > 0`.

    Returns:
        :math:`\\kappa_c` in cycles per pixel.
    """
    if lam <= 0 or gamma <= 0:
        raise ValueError(f"lam and gamma must be positive, got {lam}, {gamma}")
    half = lam ** (1.0 / gamma) / 2.0
    return 0.5 if half >= 1.0 else math.asin(half) / math.pi


def lambda_for_cutoff(
    cutoff: float | torch.Tensor, width: int, gamma: float | torch.Tensor = 2.0
) -> float | torch.Tensor:
    r""":math:`\lambda` whose Wiener low-pass halves at ``cutoff`` cycles per image width on a ``width``-pixel image.

    Args:
        cutoff: :math:`c > 0`, cycles per image width (a float, or a tensor that may require grad).
        width: the image width :math:`w` in pixels.
        gamma: :math:`\gamma > 0` of eq. 4 (a float or a tensor).

    Returns:
        :math:`(2 \sin(\pi \min(c/w, 1/2)))^\gamma`, a float for float arguments, else a tensor.

    Example:
        >>> round(lambda_for_cutoff(2.28, 320), 5)  # the lambda = 0.002 tuned at 320 px (docs/results.md)
        0.002
    """
    if width <= 0:
        raise ValueError(f"width must be positive, got {width}")
    if isinstance(cutoff, torch.Tensor) or isinstance(gamma, torch.Tensor):
        kappa = torch.clamp(torch.as_tensor(cutoff) / width, max=0.5)
        return (2.0 * torch.sin(math.pi * kappa)) ** gamma
    if not (cutoff > 0 and gamma > 0):
        raise ValueError(f"cutoff and gamma must be positive, got {cutoff}, {gamma}")
    return _float_lambda(cutoff, width, gamma)


@torch.compiler.disable
def _float_lambda(cutoff: float, width: int, gamma: float) -> float:
    """The float case of :func:`lambda_for_cutoff`, run eagerly under ``torch.compile``: with dynamic shapes the
    width is symbolic there, and inductor's C++ code cannot evaluate ``math.sin`` of a symbolic size (torch 2.13:
    "'math' was not declared in this scope" when the layer meets a second input size)."""
    return (2.0 * math.sin(math.pi * min(cutoff / width, 0.5))) ** gamma


def resolution_aware_lambda(
    width: int, reference_width: int = 320, reference_lambda: float = 0.5, gamma: float = 2.0
) -> float:
    r""":math:`\lambda` for images ``width`` pixels wide that keeps the cut-off of ``reference_lambda`` at
    ``reference_width`` fixed in cycles per image width: :math:`\lambda_\mathrm{ref} (w_\mathrm{ref}/w)^\gamma`.

    The defaults are the paper's :math:`\lambda = 0.5` taken at a 320-pixel working width (the layer's own
    default is a cut-off per image width instead, :data:`DEFAULT_CUTOFF`; ``docs/results.md``).

    Args:
        width: working image width in pixels.
        reference_width: the width at which ``reference_lambda`` applies.
        reference_lambda: :math:`\lambda` at ``reference_width``.
        gamma: the filter exponent :math:`\gamma` (the paper's 2).

    Returns:
        :math:`\lambda` for ``width``.
    """
    if width <= 0 or reference_width <= 0 or reference_lambda <= 0:
        raise ValueError(
            f"width, reference_width and reference_lambda must be positive, "
            f"got {width}, {reference_width}, {reference_lambda}"
        )
    return reference_lambda * (reference_width / width) ** gamma
