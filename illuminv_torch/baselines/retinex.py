r"""Multi-scale retinex (Jobson, Rahman & Woodell, IEEE TIP 1997), on the grey image.

.. math:: R(x, y) = \sum_{n=1}^{N} w_n \left[\log I(x, y) - \log\bigl(F_n * I\bigr)(x, y)\right]

with Gaussian surrounds :math:`F_n` of :math:`\sigma_n` = 15, 80 and 250 px and equal weights
:math:`w_n = 1/3`, the paper's settings (Sec. IV; its images were about 256-512 px across). :math:`I` is the
Rec. 601 luma offset by one 8-bit step (:math:`\log(g + 1/255)`, finite on black pixels). The paper's final
gain/offset for display is an affine map, irrelevant to the zero-mean descriptors and to
:func:`illuminv_torch.to_uint8`, and is left out.
"""

from __future__ import annotations

import torch
from torch import nn

from .._checks import check_image
from .._color import to_grey
from ..fusion.mask import gaussian_blur_large

__all__ = ["MultiScaleRetinex", "multiscale_retinex"]

#: The surround scales of Jobson et al. (1997), in pixels.
MSR_SIGMAS: tuple[float, ...] = (15.0, 80.0, 250.0)


def multiscale_retinex(
    image: torch.Tensor, sigmas: tuple[float, ...] = MSR_SIGMAS, eps: float = 1.0 / 255.0
) -> torch.Tensor:
    r"""Multi-scale retinex of an RGB or grey batch (Jobson et al. 1997), equal weights.

    Args:
        image: :math:`(B, 3, H, W)` RGB or :math:`(B, 1, H, W)` grey in :math:`[0, 1]`.
        sigmas: surround :math:`\sigma_n` in pixels (default 15, 80, 250).
        eps: offset before the logs.

    Returns:
        :math:`R`, shape :math:`(B, 1, H, W)` (log units).

    Example:
        >>> multiscale_retinex(torch.rand(2, 3, 32, 48)).shape
        torch.Size([2, 1, 32, 48])
    """
    image = check_image(image, "image", channels=(1, 3))
    if not sigmas or min(sigmas) <= 0:
        raise ValueError(f"sigmas must be one or more positive numbers, got {sigmas!r}")
    grey = to_grey(image) if image.shape[1] == 3 else image
    grey = grey + eps
    log_grey = grey.log()
    surround = sum(gaussian_blur_large(grey, s).clamp_min(eps).log() for s in sigmas)
    return log_grey - surround / len(sigmas)


class MultiScaleRetinex(nn.Module):
    """:func:`multiscale_retinex` as a module.

    Args:
        sigmas: surround :math:`\\sigma_n` in pixels.
        eps: offset before the logs.
    """

    def __init__(self, sigmas: tuple[float, ...] = MSR_SIGMAS, eps: float = 1.0 / 255.0) -> None:
        super().__init__()
        self.sigmas, self.eps = tuple(float(s) for s in sigmas), float(eps)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return multiscale_retinex(image, self.sigmas, self.eps)
