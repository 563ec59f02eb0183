r"""Wiener reflectance :math:`\nu` (Shakeri & Zhang, IROS 2016, Section III-A).

The log image :math:`f = \log(\mathrm{grey}(I) + \epsilon)` is split into illuminance :math:`\mu` and reflectance
:math:`\nu = f - \mu` (eq. 2) by the Wiener filter, solved along every row (:math:`\mu_x`) and every column
(:math:`\mu_y`) by eq. 7 (:mod:`~illuminv_torch.wiener.tridiagonal_path`) or eq. 4 in the cosine basis
(:mod:`~illuminv_torch.wiener.spectral_path`); Section III-C sums the two: :math:`\nu = (f - \mu_x) + (f - \mu_y)`.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from .. import compiled
from .._checks import check_eps, check_image, check_solver, check_wiener_parameter, compute_dtype
from .._color import to_grey
from ._blocked import blocked_reflectance
from .settings import Solver
from .spectral_path import solve_axis_spectral, spectral_reflectance
from .tridiagonal_path import solve_axis_tridiagonal

__all__ = [
    "WienerReflectance",
    "WienerResult",
    "decompose_log",
    "log_image",
    "reflectance_log",
    "wiener_decompose",
]


class WienerResult(NamedTuple):
    r"""Output of :func:`wiener_decompose`: ``f``, ``mu_x`` (eq. 7 on rows), ``mu_y`` (on columns) and
    :math:`\nu = (f - \mu_x) + (f - \mu_y)`, each :math:`(B, 1, H, W)`."""

    f: torch.Tensor
    mu_x: torch.Tensor
    mu_y: torch.Tensor
    nu: torch.Tensor


def log_image(image: torch.Tensor, eps: float = 1.0 / 255.0, linearize: bool = False) -> torch.Tensor:
    r"""The log grey image :math:`f = \log(g + \epsilon)` of eq. 2 (grey :math:`g`: Rec. 601 weights).

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        eps: :math:`\epsilon > 0`; the default, one 8-bit step, bounds :math:`f` below by :math:`\log\epsilon`.
        linearize: undo the sRGB transfer curve before the grey conversion (eq. 1 assumes linear radiance).

    Returns:
        :math:`f`, shape :math:`(B, 1, H, W)`, in the compute dtype (float32 for half inputs).

    Raises:
        TypeError, ValueError: see :func:`~illuminv_torch._checks.check_image`; ``eps`` not finite and > 0.

    Example:
        >>> log_image(torch.ones(1, 3, 2, 2)).shape
        torch.Size([1, 1, 2, 2])
    """
    image = check_image(image, "image", channels=(1, 3))
    check_eps(eps)
    x = image.to(compute_dtype(image.dtype))
    if linearize:
        x = torch.where(x > 0.04045, ((x + 0.055) / 1.055) ** 2.4, x / 12.92)  # kornia's rgb_to_linear_rgb
    if compiled.usable(x):
        from ..compiled import logs as compiled_logs

        return compiled_logs.log_image(x, eps)
    grey = to_grey(x)
    if torch.is_grad_enabled() and grey.requires_grad:
        return torch.log(grey + eps)
    return (grey + eps if grey is x else grey.add_(eps)).log_()  # no graph: in place (a copy for grey input)


def _resolve_solver(solver: str, gamma: float | torch.Tensor, device: torch.device) -> str:
    """``"tridiagonal"`` or ``"spectral"`` for ``solver`` (``"auto"``: tridiagonal on the CPU for gamma = 2)."""
    check_solver(solver, gamma)
    if solver != "auto":
        return solver
    # torch.export takes the spectral path: the tridiagonal operators are built with torch.linalg.inv (no ONNX op)
    gamma_is_two = not isinstance(gamma, torch.Tensor) and float(gamma) == 2.0
    if gamma_is_two and device.type == "cpu" and not torch.compiler.is_exporting():
        return "tridiagonal"
    return "spectral"


def decompose_log(
    f: torch.Tensor, lam: float | torch.Tensor, gamma: float | torch.Tensor = 2.0, solver: Solver = "auto"
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    r"""``(mu_x, mu_y, nu)`` of a log image :math:`f`: :func:`wiener_decompose` after the log.

    Args:
        f: log image, shape :math:`(B, 1, H, W)`.
        lam, gamma, solver: as in :func:`wiener_decompose` (a tensor ``lam`` may also be :math:`()` or :math:`(1,)`).

    Returns:
        ``(mu_x, mu_y, nu)``, each contiguous, shape :math:`(B, 1, H, W)`.

    Raises:
        ValueError: an unknown ``solver``, or ``"tridiagonal"`` with :math:`\gamma \ne 2`.

    Example:
        >>> mu_x, mu_y, nu = decompose_log(torch.zeros(1, 1, 4, 5), 0.5)
        >>> float(nu.abs().max())
        0.0
    """
    if _resolve_solver(solver, gamma, f.device) == "tridiagonal":
        mu_x = solve_axis_tridiagonal(f, lam, dim=-1)
        mu_y = solve_axis_tridiagonal(f, lam, dim=-2)
    else:
        mu_x = solve_axis_spectral(f, lam, gamma, dim=-1)
        mu_y = solve_axis_spectral(f, lam, gamma, dim=-2)
    # nu = lerp(mu_x + mu_y, f, 2) = 2f - mu_x - mu_y, in place (lerp's backward saves no tensor)
    nu = torch.add(mu_x, mu_y).lerp_(f, 2.0)
    return mu_x.contiguous(), mu_y.contiguous(), nu


def reflectance_log(
    f: torch.Tensor, lam: float | torch.Tensor, gamma: float | torch.Tensor = 2.0, solver: Solver = "auto"
) -> torch.Tensor:
    r""":math:`\nu` alone of a log image :math:`f`: ``decompose_log(f, lam, gamma, solver)[2]``.

    :math:`\mu_x, \mu_y` are not materialised where the blocked operator
    (:func:`~illuminv_torch.wiener._blocked.blocked_reflectance`) or the spectral path applies.

    Args:
        f, lam, gamma, solver: as in :func:`decompose_log`.

    Returns:
        :math:`\nu`, shape :math:`(B, 1, H, W)`.

    Raises:
        ValueError: see :func:`decompose_log`.

    Example:
        >>> f = torch.rand(1, 1, 16, 40, dtype=torch.float64)
        >>> torch.allclose(reflectance_log(f, 0.5), decompose_log(f, 0.5)[2])
        True
    """
    if _resolve_solver(solver, gamma, f.device) == "spectral":
        return spectral_reflectance(f, lam, gamma)
    nu = blocked_reflectance(f, lam)
    if nu is not None:
        return nu
    return decompose_log(f, lam, gamma, solver)[2]


def wiener_decompose(
    image: torch.Tensor,
    lam: float | torch.Tensor = 0.5,
    gamma: float | torch.Tensor = 2.0,
    eps: float = 1.0 / 255.0,
    linearize: bool = False,
    solver: Solver = "auto",
) -> WienerResult:
    r"""Decompose an image into log illuminance and log reflectance with the Wiener filter.

    For each row and each column of :math:`f = \log(\mathrm{grey}(I) + \epsilon)` solve (eq. 7)

    .. math::
        (\lambda I + D^\top D)\,\mu = \lambda f,

    with :math:`D` the :math:`(n-1) \times n` forward difference (Neumann ends), and return
    :math:`\nu = (f - \mu_x) + (f - \mu_y)`. In the frequency domain this is eq. 4,
    :math:`\mu = \mathcal{F}^{-1}[\lambda / (\lambda + \omega^\gamma)\, \mathcal{F} f]` with
    :math:`\omega_k = 2 \sin(\pi k / 2n)`; :math:`\gamma = 2` is eq. 7 exactly. The filter has unit DC gain, so
    :math:`\nu(kI) = \nu(I)` for a global scale :math:`k` (when :math:`\epsilon \ll kI`).

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        lam: :math:`\lambda > 0` (paper: 0.5; a squared cut-off frequency in cycles per pixel), a float or a
            per-image :math:`(B,)` tensor, may require grad.
        gamma: :math:`\gamma > 0` (paper: 2), a float or a :math:`(B,)` tensor; :math:`\gamma \ne 2` or a
            tensor needs the spectral path.
        eps: offset inside the log, see :func:`log_image`.
        linearize: undo the sRGB curve before the grey conversion, see :func:`log_image`.
        solver: ``"tridiagonal"`` (banded solves of eq. 7), ``"spectral"`` (exact DCT-domain eq. 4) or
            ``"auto"``: tridiagonal on the CPU for :math:`\gamma = 2`, spectral otherwise.

    Returns:
        :class:`WienerResult` ``(f, mu_x, mu_y, nu)`` in the input dtype.

    Raises:
        TypeError, ValueError: a bad image (see :func:`log_image`); ``lam``, ``gamma``, ``eps`` not finite and
            > 0 or a tensor of the wrong shape or dtype; a bad ``solver`` (see :func:`decompose_log`).

    Shape:
        - Input: :math:`(B, 3, H, W)` or :math:`(B, 1, H, W)`.
        - Output: four tensors of shape :math:`(B, 1, H, W)`.

    Example:
        >>> out = wiener_decompose(torch.rand(2, 3, 32, 48))
        >>> out.nu.shape
        torch.Size([2, 1, 32, 48])
    """
    image = check_image(image, "image", channels=(1, 3))
    check_wiener_parameter(lam, "lam", image.shape[0])
    check_wiener_parameter(gamma, "gamma", image.shape[0])
    f = log_image(image, eps, linearize)
    result = WienerResult(f, *decompose_log(f, lam, gamma, solver))
    if image.dtype != f.dtype:
        return WienerResult(*(t.to(image.dtype) for t in result))
    return result


class WienerReflectance(nn.Module):
    r"""Module form of :func:`wiener_decompose`: :math:`\nu` alone, or with ``return_all`` the :class:`WienerResult`.

    Args:
        lam, gamma, eps, linearize, solver: as in :func:`wiener_decompose`.
        return_all: return the :class:`WienerResult` instead of :math:`\nu` alone.

    Shape:
        - Input: :math:`(B, 3, H, W)` or :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> WienerReflectance()(torch.rand(1, 3, 16, 16)).shape
        torch.Size([1, 1, 16, 16])
    """

    def __init__(
        self,
        lam: float = 0.5,
        gamma: float = 2.0,
        eps: float = 1.0 / 255.0,
        linearize: bool = False,
        solver: Solver = "auto",
        return_all: bool = False,
    ) -> None:
        super().__init__()
        self.lam = lam
        self.gamma = gamma
        self.eps = eps
        self.linearize = linearize
        self.solver = solver
        self.return_all = return_all

    def forward(self, image: torch.Tensor) -> torch.Tensor | WienerResult:
        if self.return_all:
            return wiener_decompose(image, self.lam, self.gamma, self.eps, self.linearize, self.solver)
        image = check_image(image, "image", channels=(1, 3))
        check_wiener_parameter(self.lam, "lam", image.shape[0])
        check_wiener_parameter(self.gamma, "gamma", image.shape[0])
        f = log_image(image, self.eps, self.linearize)
        return reflectance_log(f, self.lam, self.gamma, self.solver).to(image.dtype)

    def extra_repr(self) -> str:
        return f"lam={self.lam}, gamma={self.gamma}, eps={self.eps:.4g}, linearize={self.linearize}, solver={self.solver!r}"
