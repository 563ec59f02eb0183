r"""Wiener reflectance :math:`\nu` (Shakeri & Zhang, IROS 2016, Section III-A).

The log image :math:`f = \log(\mathrm{grey}(I) + \epsilon)` is split into illuminance :math:`\mu` and
reflectance :math:`\nu = f - \mu` (eq. 2) by the Wiener filter of eq. 4, solved in the spatial domain along
every row (:math:`\mu_x`) and every column (:math:`\mu_y`) by eq. 7, and the two 1-D reflectances are summed
(Section III-C): :math:`\nu = (f - \mu_x) + (f - \mu_y)`.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import kornia
import torch
from torch import nn

from .._checks import check_image, checks_enabled, compute_dtype
from .._color import channel_mix, grey_weights
from .spectral_path import solve_axis_spectral
from .tridiagonal_path import _BlockedNu, _nu_map, blocked_operators, decompose_blocked, solve_axis_tridiagonal

__all__ = ["WienerReflectance", "WienerResult", "log_image", "wiener_decompose", "wiener_reflectance"]

Method = Literal["auto", "tridiagonal", "spectral"]


class WienerResult(NamedTuple):
    """Output of :func:`wiener_decompose`; every field has shape :math:`(B, 1, H, W)`.

    Attributes:
        f: the log image :math:`f = \\log(\\mathrm{grey} + \\epsilon)`.
        mu_x: illuminance estimated along rows (eq. 7 on each row).
        mu_y: illuminance estimated along columns (eq. 7 on each column).
        nu: reflectance :math:`\\nu = (f - \\mu_x) + (f - \\mu_y)`.
    """

    f: torch.Tensor
    mu_x: torch.Tensor
    mu_y: torch.Tensor
    nu: torch.Tensor


def log_image(image: torch.Tensor, eps: float = 1.0 / 255.0, linearize: bool = False) -> torch.Tensor:
    r"""The log grey image :math:`f` of eq. 2 (grey: Rec. 601 luma weights 0.299, 0.587, 0.114).

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        eps: added before the log, :math:`f = \log(g + \epsilon)`. The default, one 8-bit step (1/255), bounds
            :math:`f` below by :math:`\log \epsilon \approx -5.5` and keeps the quantisation noise of black
            pixels from being amplified; it must be positive so that black input stays finite.
        linearize: undo the sRGB transfer curve (``kornia.color.rgb_to_linear_rgb``) before the grey
            conversion, so that :math:`g` is proportional to scene radiance, as eq. 1 assumes.

    Returns:
        :math:`f`, shape :math:`(B, 1, H, W)`, in the compute dtype (float32 for half inputs).

    Raises:
        TypeError, ValueError: see :func:`~illuminv_torch._checks.check_image`; ``eps`` not finite and > 0.
    """
    image = check_image(image, "image", channels=(1, 3))
    _check_eps(eps)
    return _log_image(image, eps, linearize)


def _check_eps(eps: float) -> None:
    if not (isinstance(eps, (int, float)) and 0 < eps < float("inf")):
        raise ValueError(f"eps must be finite and > 0, got {eps!r}")


def _log_image(image: torch.Tensor, eps: float, linearize: bool) -> torch.Tensor:
    """:func:`log_image` without the input checks (the caller has made them)."""
    x = image.to(compute_dtype(image.dtype))
    if linearize:
        x = kornia.color.rgb_to_linear_rgb(x) if x.shape[1] == 3 else _srgb_to_linear(x)
    if x.shape[1] == 3:
        grey = channel_mix(x, grey_weights(x.dtype, x.device), eps)  # one GEMM, see channel_mix
    else:
        grey = x + eps
    if torch.is_grad_enabled() and grey.requires_grad:
        return torch.log(grey)
    return grey.log_()  # no graph: the log in place, no second buffer


def _srgb_to_linear(x: torch.Tensor) -> torch.Tensor:
    """The sRGB decoding curve for one channel (kornia's conversion expects three)."""
    return torch.where(x > 0.04045, ((x + 0.055) / 1.055) ** 2.4, x / 12.92)


def _check_parameter(value: float | torch.Tensor, name: str, batch: int) -> None:
    if isinstance(value, torch.Tensor):
        if value.ndim > 1 or (value.ndim == 1 and value.shape[0] not in (1, batch)):
            raise ValueError(
                f"{name} must be a float, a 0-d tensor or a ({batch},) tensor, got {tuple(value.shape)}"
            )
        if not value.dtype.is_floating_point:
            raise TypeError(f"{name} must be a floating-point tensor, got {value.dtype}")
        if not checks_enabled():  # reading the values is a host sync on CUDA (off with set_checks(False))
            return
        bad = ~torch.isfinite(value) | (value <= 0)
        if bool(bad.any()):
            raise ValueError(f"{name} must be finite and > 0, got {value.detach().cpu().tolist()}")
    elif not isinstance(value, (int, float)) or not (value > 0 and value < float("inf")):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def _resolve_method(method: str, gamma: float | torch.Tensor, device: torch.device) -> str:
    if method not in ("auto", "tridiagonal", "spectral"):
        raise ValueError(f"method must be 'auto', 'tridiagonal' or 'spectral', got {method!r}")
    gamma_is_two = not isinstance(gamma, torch.Tensor) and float(gamma) == 2.0
    if method == "tridiagonal" and not gamma_is_two:
        raise ValueError(
            "method='tridiagonal' solves eq. 7, which is gamma = 2; use method='spectral' for gamma != 2"
        )
    if method != "auto":
        return method
    # Measured (benchmarks/run.py): on the CPU the tridiagonal path (blocked GEMMs for a float lambda, see
    # tridiagonal_path) beats the FFT path; on CUDA the sweep fallback and the per-image-lambda solver are one
    # kernel launch per step, so the FFT path is kept there (benchmarks/cuda_check.py compares both on a GPU);
    # torch.compile traces FFTs, not loops.
    if gamma_is_two and device.type == "cpu" and not torch.compiler.is_compiling():
        return "tridiagonal"
    return "spectral"


def wiener_decompose(
    image: torch.Tensor,
    lam: float | torch.Tensor = 0.5,
    gamma: float | torch.Tensor = 2.0,
    eps: float = 1.0 / 255.0,
    linearize: bool = False,
    method: Method = "auto",
) -> WienerResult:
    r"""Decompose an image into log illuminance and log reflectance with the Wiener filter.

    For each row and each column of :math:`f = \log(\mathrm{grey}(I) + \epsilon)` solve (eq. 7)

    .. math::
        (\lambda I + D^\top D)\,\mu = \lambda f,

    with :math:`D` the :math:`(n-1) \times n` forward difference (Neumann ends), and return
    :math:`\nu = (f - \mu_x) + (f - \mu_y)`. In the frequency domain this is eq. 4,
    :math:`\mu = \mathcal{F}^{-1}[\lambda / (\lambda + \omega^\gamma)\, \mathcal{F} f]` with
    :math:`\omega_k = 2 \sin(\pi k / 2n)`; :math:`\gamma = 2` is eq. 7 exactly.

    The filter has unit DC gain, so :math:`\nu(kI) = \nu(I)` for a global intensity scale :math:`k` (exactly
    when :math:`\epsilon \ll kI`).

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        lam: :math:`\lambda > 0` (paper: 0.5), a float or a per-image :math:`(B,)` tensor, may require grad.
            It is a squared cut-off frequency in cycles per pixel, so it depends on the resolution.
        gamma: :math:`\gamma > 0` (paper: 2), a float or a :math:`(B,)` tensor; :math:`\gamma \ne 2` or a
            tensor needs the spectral path.
        eps: offset inside the log, see :func:`log_image`.
        linearize: undo the sRGB curve before the grey conversion, see :func:`log_image`.
        method: ``"tridiagonal"`` (batched banded solves of eq. 7), ``"spectral"`` (exact DCT-domain eq. 4)
            or ``"auto"``: tridiagonal on the CPU for :math:`\gamma = 2`, spectral otherwise.

    Returns:
        :class:`WienerResult` ``(f, mu_x, mu_y, nu)``, each :math:`(B, 1, H, W)` in the input dtype.

    Shape:
        - Input: :math:`(B, 3, H, W)` or :math:`(B, 1, H, W)`.
        - Output: four tensors of shape :math:`(B, 1, H, W)`.

    Example:
        >>> out = wiener_decompose(torch.rand(2, 3, 32, 48))
        >>> out.nu.shape
        torch.Size([2, 1, 32, 48])
    """
    _check_arguments(image, lam, gamma, eps)
    f = _log_image(image, eps, linearize)
    mu_x, mu_y, nu = decompose_log(f, lam, gamma, method)
    out_dtype = image.dtype
    if out_dtype != f.dtype:
        return WienerResult(*(t.to(out_dtype) for t in (f, mu_x, mu_y, nu)))
    return WienerResult(f, mu_x, mu_y, nu)


def _check_arguments(
    image: torch.Tensor, lam: float | torch.Tensor, gamma: float | torch.Tensor, eps: float
) -> None:
    image = check_image(image, "image", channels=(1, 3))
    _check_parameter(lam, "lam", image.shape[0])
    _check_parameter(gamma, "gamma", image.shape[0])
    _check_eps(eps)


def wiener_reflectance(
    image: torch.Tensor,
    lam: float | torch.Tensor = 0.5,
    gamma: float | torch.Tensor = 2.0,
    eps: float = 1.0 / 255.0,
    linearize: bool = False,
    method: Method = "auto",
) -> torch.Tensor:
    r"""The reflectance :math:`\nu = (f - \mu_x) + (f - \mu_y)` alone (Sec. III-C), see :func:`wiener_decompose`.

    The same :math:`\nu` as ``wiener_decompose(...).nu`` (equal up to rounding), for callers that need no
    illuminance: on the blocked tridiagonal path (float :math:`\lambda`, :math:`\gamma = 2`, CPU) the map
    :math:`f \mapsto 2f - M_x f - M_y f` is applied without materialising :math:`\mu_x, \mu_y` (the column
    solve is accumulated into the row result), one full-size pass and two buffers less.

    Args:
        image: RGB :math:`(B, 3, H, W)` or grey :math:`(B, 1, H, W)` in :math:`[0, 1]`.
        lam: :math:`\lambda > 0` (paper: 0.5), a float or a per-image :math:`(B,)` tensor, may require grad.
        gamma: :math:`\gamma > 0` (paper: 2), a float or a :math:`(B,)` tensor.
        eps: offset inside the log, see :func:`log_image`.
        linearize: undo the sRGB curve before the grey conversion, see :func:`log_image`.
        method: ``"auto"``, ``"tridiagonal"`` or ``"spectral"``, see :func:`wiener_decompose`.

    Returns:
        :math:`\nu`, shape :math:`(B, 1, H, W)`, in the input dtype.

    Shape:
        - Input: :math:`(B, 3, H, W)` or :math:`(B, 1, H, W)`.
        - Output: :math:`(B, 1, H, W)`.

    Example:
        >>> wiener_reflectance(torch.rand(2, 3, 32, 48)).shape
        torch.Size([2, 1, 32, 48])
    """
    _check_arguments(image, lam, gamma, eps)
    fused = _rgb_reflectance(image, lam, gamma, eps, linearize, method)
    if fused is not None:
        return fused
    f = _log_image(image, eps, linearize)
    return decompose_log(f, lam, gamma, method, nu_only=True)[2].to(image.dtype)


def _rgb_reflectance(
    image: torch.Tensor,
    lam: float | torch.Tensor,
    gamma: float | torch.Tensor,
    eps: float,
    linearize: bool,
    method: str,
) -> torch.Tensor | None:
    """:func:`wiener_reflectance` of an RGB batch that requires grad, as one Function (:class:`_RGBReflectance`),
    when the blocked path applies (float ``lam``, ``gamma = 2``, CPU, blockable sizes); None otherwise."""
    if image.shape[1] != 3 or linearize or isinstance(lam, torch.Tensor):
        return None
    if not (torch.is_grad_enabled() and image.requires_grad):
        return None
    if _resolve_method(method, gamma, image.device) != "tridiagonal":
        return None
    x = image.to(compute_dtype(image.dtype)).contiguous()
    ops = blocked_operators(x.shape[-2], x.shape[-1], float(lam), x.dtype, x.device)
    if ops is None:
        return None
    return _RGBReflectance.apply(x, float(eps), *ops).to(image.dtype)


class _RGBReflectance(torch.autograd.Function):
    r"""``nu`` of a contiguous RGB batch: ``g = w . x + eps``, ``f = log g``, ``nu = 2f - M_x f - M_y f``.

    Speed (forward + backward; the forward is that of :func:`_log_image` and the nu-only map): the input
    gradient is ``w (x) (N g_nu / g)`` with ``N`` the (symmetric) nu map, written by the map into one buffer,
    divided in place and expanded to the three channels by one GEMM: one full-size buffer and one autograd node
    less than the chain of the grey GEMM, the log and the map (measured 15.2 vs 16.5 ms for (8, 3, 480, 640),
    fwd+bwd). Under ``create_graph=True`` the same is built from differentiable operations.
    """

    @staticmethod
    def forward(ctx, x, eps, op_x, op_y):  # type: ignore[override]
        grey = channel_mix(x, grey_weights(x.dtype, x.device), eps)  # g = w . x + eps, kept for the backward
        ctx.eps, ctx.ops = eps, (op_x, op_y)
        ctx.save_for_backward(x, grey)
        return _nu_map(torch.log(grey), op_x, op_y)

    @staticmethod
    def backward(ctx, g_nu):  # type: ignore[override]
        x, grey = ctx.saved_tensors
        op_x, op_y = ctx.ops
        weights = grey_weights(x.dtype, x.device)
        if torch.is_grad_enabled():  # create_graph=True: differentiable pieces (grey recomputed from x)
            t = _BlockedNu.apply(g_nu, op_x, op_y) / channel_mix(x, weights, ctx.eps)
            return t * weights.view(1, 3, 1, 1), None, None, None
        t = _nu_map(g_nu, op_x, op_y).div_(grey)
        b, _, h, w = t.shape
        grad_x = torch.bmm(weights.view(1, 3, 1).expand(b, 3, 1), t.view(b, 1, h * w)).view(b, 3, h, w)
        return grad_x, None, None, None


def decompose_log(
    f: torch.Tensor,
    lam: float | torch.Tensor,
    gamma: float | torch.Tensor,
    method: Method = "auto",
    nu_only: bool = False,
) -> tuple[torch.Tensor | None, torch.Tensor | None, torch.Tensor]:
    """``(mu_x, mu_y, nu)`` of a log image ``f`` ``(B, 1, H, W)`` (eq. 7; arguments already checked).

    The part of :func:`wiener_decompose` after the log, for callers that computed ``f`` themselves (the layer
    computes it together with the other per-pixel logs). Every result is contiguous. ``nu_only``: the caller
    needs ``nu`` alone; on the blocked path ``mu_x`` and ``mu_y`` are then not materialised (returned as None).
    """
    solver = _resolve_method(method, gamma, f.device)
    fused = decompose_blocked(f, lam, nu_only) if solver == "tridiagonal" else None
    if fused is not None:
        return fused  # exact blocked GEMMs + fused nu, see tridiagonal_path
    if solver == "tridiagonal":
        mu_x = solve_axis_tridiagonal(f, lam, dim=-1)
        mu_y = solve_axis_tridiagonal(f, lam, dim=-2)
    else:
        mu_x = solve_axis_spectral(f, lam, gamma, dim=-1)
        mu_y = solve_axis_spectral(f, lam, gamma, dim=-2)
    # Speed: nu = 2f - (mu_x + mu_y) in two passes instead of three: lerp(t, f, 2) = t + 2 (f - t) = 2f - t,
    # in place on the sum (its backward needs no saved tensor, so the in-place op is autograd-safe).
    nu = torch.add(mu_x, mu_y).lerp_(f, 2.0)
    return mu_x.contiguous(), mu_y.contiguous(), nu


class WienerReflectance(nn.Module):
    r"""Module form of :func:`wiener_reflectance` (:math:`\nu`), or of :func:`wiener_decompose` (``return_all``).

    Args:
        lam: :math:`\lambda` of eq. 7 (paper: 0.5).
        gamma: :math:`\gamma` of eq. 4 (paper: 2).
        eps: offset inside the log.
        linearize: undo the sRGB curve first.
        method: solver, see :func:`wiener_decompose`.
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
        method: Method = "auto",
        return_all: bool = False,
    ) -> None:
        super().__init__()
        self.lam = lam
        self.gamma = gamma
        self.eps = eps
        self.linearize = linearize
        self.method = method
        self.return_all = return_all

    def forward(self, image: torch.Tensor) -> torch.Tensor | WienerResult:
        if self.return_all:
            return wiener_decompose(image, self.lam, self.gamma, self.eps, self.linearize, self.method)
        return wiener_reflectance(image, self.lam, self.gamma, self.eps, self.linearize, self.method)

    def extra_repr(self) -> str:
        return f"lam={self.lam}, gamma={self.gamma}, eps={self.eps:.4g}, linearize={self.linearize}, method={self.method!r}"
