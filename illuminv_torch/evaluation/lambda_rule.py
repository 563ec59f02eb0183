r"""Choosing the Wiener :math:`\lambda` for a working resolution.

:math:`\lambda` multiplies the identity against the second-difference operator :math:`D^\top D` (eq. 7), so
the filter :math:`\lambda / (\lambda + \omega^\gamma)` with :math:`\omega = 2 \sin(\pi \kappa)` at
:math:`\kappa` cycles per pixel halves the signal at :math:`\omega_c = \lambda^{1/\gamma}`, i.e. at

.. math:: \kappa_c = \frac{1}{\pi} \arcsin\!\left(\frac{\lambda^{1/\gamma}}{2}\right)
   \approx \frac{\lambda^{1/\gamma}}{2\pi} \text{ cycles per pixel.}

The paper's :math:`\lambda = 0.5` puts the cut at about 0.11 cycles per pixel (a period of ~9 px) at an
unstated resolution. Downscaling an image by :math:`s = w / w_\mathrm{ref}` multiplies every spatial
frequency in cycles per pixel by :math:`1/s`; keeping the cut at the same frequency *in cycles per image
width* therefore needs :math:`\omega_c \to \omega_c / s`, i.e. (small-angle form, exact for
:math:`\omega \ll 2`)

.. math:: \lambda(w) = \lambda_\mathrm{ref} \, (w_\mathrm{ref} / w)^{\gamma}.

The layer itself takes this scale-free form directly: ``IlluminationInvariant(WienerSettings(cutoff=...))`` in
cycles per image width (:func:`illuminv_torch.wiener.cutoff.lambda_for_cutoff`, the exact inverse of :func:`wiener_cutoff`).
"""

from __future__ import annotations

from ..wiener.cutoff import wiener_cutoff

__all__ = ["resolution_aware_lambda", "wiener_cutoff"]


def resolution_aware_lambda(
    width: int, reference_width: int = 320, reference_lambda: float = 0.5, gamma: float = 2.0
) -> float:
    r""":math:`\lambda` for images ``width`` pixels wide that keeps the cut-off of ``reference_lambda`` at
    ``reference_width`` fixed in cycles per image width: :math:`\lambda_\mathrm{ref} (w_\mathrm{ref}/w)^\gamma`.

    The defaults are the paper's :math:`\lambda = 0.5` taken at a 320-pixel working width. For whole-image
    place recognition (64 x 32 ZNCC thumbnails, Gardens Point night vs day) the measured optimum is far lower,
    ``reference_lambda=0.002`` at 320 px (a cut at ~2.3 cycles per image width), and the optimum moved with
    the width as this rule predicts; see ``docs/results.md``.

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
