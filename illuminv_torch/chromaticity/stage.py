r"""The layer's shadow-free stage: :math:`I'` at the invariant angle (eq. 11-13), with the log image :math:`f`."""

from __future__ import annotations

import torch
from torch import nn

from .._checks import check_chromaticity
from ..wiener.decompose import log_image
from ._image_logs import image_logs
from .log_chromaticity import DEFAULT_EPS
from .projection import projection_weights, shadow_free

__all__ = ["ShadowFree"]


class ShadowFree(nn.Module):
    r"""The shadow-free :math:`I' = \chi' \cdot (\cos\theta, \sin\theta)` (eq. 13) of an RGB batch, and the
    log grey image :math:`f = \log(g + \epsilon)` (eq. 2) and grey :math:`g` read in the same pass.

    :math:`\chi'` is the log-chromaticity of eq. 11 (band ratios) or of the geometric mean (Finlayson 2009),
    each channel floored at :data:`~illuminv_torch.chromaticity.DEFAULT_EPS` before the log. :math:`I'` is 0
    for the images where ``keep`` is false (no trusted angle) and for grey input. The RGB path computes the
    three maps in one pass with one fused backward (:func:`~illuminv_torch.chromaticity._image_logs.image_logs`,
    tested equal to :func:`~illuminv_torch.wiener.log_image` and
    :func:`~illuminv_torch.chromaticity.shadow_free`); with ``linearize`` they are computed apart.

    Args:
        chromaticity: ``"band_ratio"`` (default) or ``"geometric_mean"``.
        eps: :math:`\epsilon` of :math:`f` (the Wiener settings' ``eps``).
        linearize: undo the sRGB curve before :math:`g` (the Wiener settings' ``linearize``).

    Returns:
        ``(grey, f, shadow_free)``, each :math:`(B, 1, H, W)`.

    Example:
        >>> grey, f, sf = ShadowFree()(torch.rand(1, 3, 8, 8), torch.tensor([120.0]), torch.tensor([True]))
        >>> sf.shape
        torch.Size([1, 1, 8, 8])
    """

    def __init__(self, chromaticity: str = "band_ratio", eps: float = 1.0 / 255.0, linearize: bool = False) -> None:
        super().__init__()
        check_chromaticity(chromaticity)
        self.chromaticity, self.eps, self.linearize = chromaticity, eps, linearize

    def forward(
        self, x: torch.Tensor, angle: torch.Tensor, keep: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if x.shape[1] == 3 and not self.linearize:
            weights = projection_weights(angle, self.chromaticity, keep=keep)
            return image_logs(x, weights, self.eps, DEFAULT_EPS)
        f = log_image(x, self.eps, self.linearize)
        if x.shape[1] == 1:
            return x, f, x.new_zeros(x.shape[0], 1, *x.shape[2:])
        return x, f, shadow_free(x, angle, self.chromaticity, DEFAULT_EPS, keep=keep)
