r"""The per-pixel front end as one compiled pass: grey, :math:`f` (eq. 2) and :math:`I'` (eq. 13).

.. math::
    g = w^\top x, \qquad f = \log(g + \epsilon), \qquad I' = a^\top \log\max(x, \epsilon_\chi),

the no-grad CPU paths of :func:`~illuminv_torch.chromaticity._image_logs.image_logs` (all three) and of
:func:`~illuminv_torch.wiener.log_image` (:math:`f` alone), tested equal to them. Both read :math:`f` with the same
log (:func:`~illuminv_torch.compiled._math.vector_log`), so every path of the layer sees the same :math:`f`.
"""

from __future__ import annotations

import numba
import torch

from .._color import grey_weights
from ._math import vector_log
from ._threads import split

__all__ = ["image_logs", "log_image"]


@numba.njit(cache=True, nogil=True)
def _mix(w0, w1, w2, c0, c1, c2):
    # mirrors _color.channel_mix: torch.bmm sums the three products in this order, without FMA
    return (w0 * c0 + w1 * c1) + w2 * c2


@numba.njit(cache=True, nogil=True)
def _image_logs_rows(start, stop, x, grey_w, weights, eps, chroma_eps, grey, f, sf):
    # mirrors chromaticity._image_logs._ImageLogs.forward
    height, width = x.shape[2], x.shape[3]
    w0, w1, w2 = grey_w[0], grey_w[1], grey_w[2]
    for row in range(start, stop):
        b, y = row // height, row % height
        a0, a1, a2 = weights[b, 0], weights[b, 1], weights[b, 2]
        for j in range(width):
            red, green, blue = x[b, 0, y, j], x[b, 1, y, j], x[b, 2, y, j]
            g = _mix(w0, w1, w2, red, green, blue)
            grey[b, 0, y, j] = g
            f[b, 0, y, j] = vector_log(g + eps)
            # clamp_min: numba's max keeps a NaN first argument, as torch
            red, green, blue = max(red, chroma_eps), max(green, chroma_eps), max(blue, chroma_eps)
            sf[b, 0, y, j] = _mix(a0, a1, a2, vector_log(red), vector_log(green), vector_log(blue))


@numba.njit(cache=True, nogil=True)
def _log_image_rows(start, stop, x, grey_w, eps, f):
    # mirrors wiener.decompose.log_image after its checks and sRGB curve: log(to_grey(x) + eps)
    height, width = x.shape[2], x.shape[3]
    w0, w1, w2 = grey_w[0], grey_w[1], grey_w[2]
    rgb = x.shape[1] == 3
    for row in range(start, stop):
        b, y = row // height, row % height
        if rgb:
            for j in range(width):
                f[b, 0, y, j] = vector_log(_mix(w0, w1, w2, x[b, 0, y, j], x[b, 1, y, j], x[b, 2, y, j]) + eps)
        else:
            for j in range(width):
                f[b, 0, y, j] = vector_log(x[b, 0, y, j] + eps)


def image_logs(
    x: torch.Tensor, weights: torch.Tensor, eps: float, chroma_eps: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    r"""Grey, log grey and projected log-chromaticity of an RGB batch in one pass over it.

    .. math::
        g = w^\top x, \qquad f = \log(g + \epsilon), \qquad I' = a^\top \log\max(x, \epsilon_\chi)

    (:math:`w`: Rec. 601 weights). The rows of all images are split over ``torch.get_num_threads()`` threads.

    Args:
        x: RGB batch, a float32 or float64 CPU tensor.
        weights: the per-image projection :math:`a`.
        eps: :math:`\epsilon` inside the log of :math:`f`.
        chroma_eps: :math:`\epsilon_\chi`, the floor of the channels before their log.

    Returns:
        ``(grey, f, shadow_free)`` in the dtype of ``x``.

    Raises:
        ValueError: ``x`` not :math:`(B, 3, H, W)` or ``weights`` not :math:`(B, 3)`.

    Shape:
        - x: :math:`(B, 3, H, W)`; weights: :math:`(B, 3)`.
        - Outputs: :math:`(B, 1, H, W)` each.

    Example:
        >>> grey, f, sf = image_logs(torch.ones(1, 3, 2, 2), torch.tensor([[1.0, 0.0, -1.0]]), 1 / 255, 1e-3)
        >>> sf.abs().max().item(), round(f.max().item(), 6)
        (0.0, 0.003914)
    """
    if x.ndim != 4 or x.shape[1] != 3 or weights.shape != (x.shape[0], 3):
        raise ValueError(f"expected x (B, 3, H, W) and weights (B, 3), got {tuple(x.shape)} and {tuple(weights.shape)}")
    x = x.detach().contiguous()
    weights = weights.detach().to(x.dtype).contiguous()
    b, _, h, w = x.shape
    grey, f, sf = (torch.empty(b, 1, h, w, dtype=x.dtype) for _ in range(3))
    scalar = x.numpy().dtype.type  # eps and chroma_eps in x's dtype, as torch casts them
    split(
        _image_logs_rows, b * h, x.numpy(), grey_weights(x.dtype, x.device).numpy(), weights.numpy(),
        scalar(eps), scalar(chroma_eps), grey.numpy(), f.numpy(), sf.numpy(),
    )  # fmt: skip
    return grey, f, sf


def log_image(x: torch.Tensor, eps: float) -> torch.Tensor:
    r"""The log grey image of an RGB or grey batch in one pass over it.

    .. math::
        f = \log(w^\top x + \epsilon) \ \text{(RGB)}, \qquad f = \log(x + \epsilon) \ \text{(grey)}

    (:math:`w`: Rec. 601 weights). The rows of all images are split over ``torch.get_num_threads()`` threads.

    Args:
        x: RGB or grey batch, a float32 or float64 CPU tensor.
        eps: :math:`\epsilon` inside the log.

    Returns:
        :math:`f` in the dtype of ``x``.

    Raises:
        ValueError: ``x`` not :math:`(B, 1, H, W)` or :math:`(B, 3, H, W)`.

    Shape:
        - x: :math:`(B, 3, H, W)` or :math:`(B, 1, H, W)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> log_image(torch.zeros(1, 1, 2, 2), 1.0).abs().max().item()
        0.0
    """
    if x.ndim != 4 or x.shape[1] not in (1, 3):
        raise ValueError(f"expected x (B, 1, H, W) or (B, 3, H, W), got {tuple(x.shape)}")
    x = x.detach().contiguous()
    b, _, h, w = x.shape
    f = torch.empty(b, 1, h, w, dtype=x.dtype)
    grey_w = grey_weights(x.dtype, x.device).numpy()
    split(_log_image_rows, b * h, x.numpy(), grey_w, x.numpy().dtype.type(eps), f.numpy())
    return f
