"""A front end as a transform for ``torchvision.transforms.v2``-style pipelines (torchvision is not needed).

It follows torchvision's conventions: a callable ``nn.Module`` that takes one image :math:`(C, H, W)` or a
batch :math:`(B, C, H, W)`, ``uint8`` (0-255, divided by 255) or floating point (in :math:`[0, 1]`), and
keeps the leading shape. Being an ``nn.Module`` it moves to the GPU with ``.to(device)`` and runs there on a
batch; on the CPU it can run per sample in a ``Dataset`` or on the stacked batch in a ``DataLoader``'s
``collate_fn``.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .._checks import check_image
from .frontend import Frontend

__all__ = ["FrontendTransform"]


class FrontendTransform(nn.Module):
    """:class:`~illuminv_torch.frontend.Frontend` for data pipelines: uint8 or float, one image or a batch.

    Args:
        frontend: a front end name (see :class:`~illuminv_torch.frontend.Frontend`; ``"default"`` is the default
            layer ``IlluminationInvariant()``) or a built :class:`~illuminv_torch.frontend.Frontend`.
        **kwargs: passed to :class:`~illuminv_torch.frontend.Frontend` with a name (``layer_kwargs``,
            ``channels``).

    Raises:
        TypeError: the image is not a tensor, or an integer tensor other than ``uint8`` (also ``bool``).
        ValueError: the image is neither :math:`(C, H, W)` nor :math:`(B, C, H, W)`, has neither 1 nor 3
            channels, or float values outside :math:`[0, 1]` (see :func:`~illuminv_torch._checks.check_image`).

    Shape:
        - Input: :math:`(C, H, W)` or :math:`(B, C, H, W)`, :math:`C \\in \\{1, 3\\}` (grey is repeated to RGB).
        - Output: :math:`(C', H, W)` or :math:`(B, C', H, W)` float32, :math:`C'` the front end's channels (3).

    Example:
        >>> image = torch.randint(0, 256, (3, 32, 48), dtype=torch.uint8)
        >>> FrontendTransform("clahe")(image).shape
        torch.Size([3, 32, 48])
    """

    def __init__(self, frontend: str | Frontend = "default", **kwargs: Any) -> None:
        super().__init__()
        self.frontend = frontend if isinstance(frontend, Frontend) else Frontend(frontend, **kwargs)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        if not isinstance(image, torch.Tensor):
            raise TypeError(f"image must be a torch.Tensor, got {type(image).__name__}")
        if image.ndim not in (3, 4):
            raise ValueError(f"image must have shape (C, H, W) or (B, C, H, W), got {tuple(image.shape)}")
        if image.dtype == torch.uint8:
            image = image.float() / 255.0
        elif not image.is_floating_point():
            raise TypeError(f"image must be uint8 (0-255) or floating point (0-1), got {image.dtype}")
        batch = image if image.ndim == 4 else image.unsqueeze(0)
        batch = check_image(batch.float(), "image", channels=(1, 3))
        out = self.frontend(batch.expand(-1, 3, -1, -1))
        return out if image.ndim == 4 else out[0]
