"""The fusion settings of :class:`~illuminv_torch.IlluminationInvariant`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .._checks import check_positive
from .trust import DEFAULT_SHADOW_FREE_WEIGHT

__all__ = ["FusionSettings"]


@dataclass(frozen=True)
class FusionSettings:
    r"""How the layer builds :math:`M` and fuses :math:`\nu` with :math:`I'` (each setting documented here once).

    Args:
        mask_sigma: :math:`\sigma` of the brightness mask :math:`M` as a fraction of the shorter image side
            (default 0.1; :func:`~illuminv_torch.fusion.brightness_mask`).
        weights: :math:`(w_\nu, w_{I'})`, two numbers >= 0; ``None`` (default): ``(1, 0.25)`` for the trust
            fusion (:data:`~illuminv_torch.fusion.DEFAULT_SHADOW_FREE_WEIGHT`), ``(1, 1)`` for eq. 14.
        normalize: ``"output"`` (default): the trust fusion (:func:`~illuminv_torch.fusion.trust_fuse`);
            ``True``: eq. 14 on per-image standardised :math:`\nu, I'` (the paper preset,
            :func:`~illuminv_torch.fusion.fuse`); ``False``: eq. 14 on the terms as they are.
        shadow_compensation: weight :math:`w \in [0, 1]`: :math:`\nu` is the reflectance of
            :math:`\tilde f = f - w\, t\, g\, u` (:func:`~illuminv_torch.fusion.compensate_shadows`) and the trust
            fusion mixes in :math:`I'` with :math:`t g`. ``None`` (default): 1 for the trust fusion, 0 for eq. 14.

    Raises:
        ValueError: ``mask_sigma`` not finite and > 0, ``weights`` not two numbers >= 0, ``normalize`` not
            ``"output"``, ``True`` or ``False``, or ``shadow_compensation`` outside ``[0, 1]``.

    Example:
        >>> FusionSettings().resolved_weights, FusionSettings(normalize=True).resolved_weights
        ((1.0, 0.25), (1.0, 1.0))
        >>> FusionSettings().resolved_shadow_compensation, FusionSettings(normalize=True).resolved_shadow_compensation
        (1.0, 0.0)
    """

    mask_sigma: float = 0.1
    weights: tuple[float, float] | None = None
    normalize: bool | Literal["output"] = "output"
    shadow_compensation: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.normalize, str) and self.normalize != "output":
            raise ValueError(f"normalize must be 'output', True or False, got {self.normalize!r}")
        check_positive(self.mask_sigma, "mask_sigma")
        if self.weights is not None:
            weights = tuple(float(w) for w in self.weights)
            if len(weights) != 2 or min(weights) < 0:
                raise ValueError(f"fusion_weights must be two numbers >= 0, got {self.weights!r}")
            object.__setattr__(self, "weights", weights)
        compensation = self.shadow_compensation
        if compensation is not None:
            if isinstance(compensation, bool) or not (isinstance(compensation, (int, float)) and 0 <= compensation <= 1):
                raise ValueError(f"shadow_compensation must be a number in [0, 1] or None, got {compensation!r}")
            object.__setattr__(self, "shadow_compensation", float(compensation))
        object.__setattr__(self, "mask_sigma", float(self.mask_sigma))
        if not isinstance(self.normalize, str):
            object.__setattr__(self, "normalize", bool(self.normalize))

    @property
    def trust(self) -> bool:
        """Whether the layer uses the trust fusion (``normalize="output"``) rather than eq. 14."""
        return self.normalize == "output"

    @property
    def resolved_weights(self) -> tuple[float, float]:
        r""":math:`(w_\nu, w_{I'})`: ``weights``, or the default of the chosen fusion when ``weights`` is ``None``."""
        if self.weights is not None:
            return self.weights
        return (1.0, DEFAULT_SHADOW_FREE_WEIGHT) if self.trust else (1.0, 1.0)

    @property
    def resolved_shadow_compensation(self) -> float:
        """``shadow_compensation``, or the default of the chosen fusion when it is ``None``."""
        if self.shadow_compensation is not None:
            return self.shadow_compensation
        return 1.0 if self.trust else 0.0
