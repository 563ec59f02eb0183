r"""The Wiener :math:`\lambda` of eq. 7 from a cut-off in cycles per image width (a scale-free parameter).

The low-pass :math:`\lambda / (\lambda + \omega^\gamma)`, :math:`\omega = 2 \sin(\pi \kappa)` at :math:`\kappa`
cycles per pixel, halves at :math:`\kappa_c = \arcsin(\lambda^{1/\gamma} / 2) / \pi`. For a cut-off :math:`c` in
cycles per image width, an image :math:`w` pixels wide (both axes use the width) needs

.. math:: \lambda(c, w) = \bigl(2 \sin(\pi \min(c / w, 1/2))\bigr)^{\gamma}.
"""

from __future__ import annotations

import math

import torch

from .._cache import eager_under_compile

__all__ = ["DEFAULT_CUTOFF", "lambda_for_cutoff", "resolution_aware_lambda", "wiener_cutoff"]

#: Default Wiener cut-off in cycles per image width (chosen in docs/results.md, "How the defaults were chosen").
DEFAULT_CUTOFF: float = 2.3


def wiener_cutoff(lam: float, gamma: float = 2.0) -> float:
    """Half-gain frequency :math:`\\kappa_c` of the Wiener low-pass in cycles per pixel (0.5 beyond Nyquist).

    Raises:
        ValueError: ``lam`` or ``gamma`` not > 0.

    Example:
        >>> round(wiener_cutoff(0.5), 3)
        0.115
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
        >>> round(lambda_for_cutoff(2.28, 320), 5)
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


@eager_under_compile
def _float_lambda(cutoff: float, width: int, gamma: float) -> float:
    """The float case of :func:`lambda_for_cutoff`, eager under ``torch.compile`` (inductor cannot ``math.sin`` a
    symbolic width)."""
    return (2.0 * math.sin(math.pi * min(cutoff / width, 0.5))) ** gamma


def resolution_aware_lambda(
    width: int, reference_width: int = 320, reference_lambda: float = 0.5, gamma: float = 2.0
) -> float:
    r""":math:`\lambda_\mathrm{ref} (w_\mathrm{ref}/w)^\gamma`: the cut-off of ``reference_lambda`` at
    ``reference_width`` kept in cycles per image width (small-angle form; the ``resolution_aware`` preset).

    Raises:
        ValueError: a width or ``reference_lambda`` not > 0.

    Example:
        >>> resolution_aware_lambda(640)
        0.125
    """
    if width <= 0 or reference_width <= 0 or reference_lambda <= 0:
        raise ValueError(
            f"width, reference_width and reference_lambda must be positive, "
            f"got {width}, {reference_width}, {reference_lambda}"
        )
    return reference_lambda * (reference_width / width) ** gamma
