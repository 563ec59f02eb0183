r"""Elementary functions for the compiled kernels that LLVM vectorises: :func:`vector_log`.

numba compiles ``np.log`` of a float32 to a call of the C library's ``logf`` per element, which LLVM cannot
vectorise. :func:`vector_log` of a float32 is written out in arithmetic and integer operations instead, so that a loop
calling it runs 8 elements per AVX2 instruction. With :math:`x = 2^e m`, :math:`m \in [\sqrt{1/2}, \sqrt 2)`
(read from the float's bits) and :math:`z = m - 1`,

.. math::
    \log x = e \log 2 + z + z^2 \bigl(z P(z) - \tfrac12\bigr),

:math:`P` a degree-8 polynomial. Error: under 1 ulp for every positive float32, subnormals included
(``tests/test_compiled_logs.py`` measures it); :math:`\log 0 = -\infty`, :math:`\log(x < 0) = \mathrm{NaN}`, :math:`\log\infty = \infty`,
:math:`\log\mathrm{NaN} = \mathrm{NaN}`, as ``torch.log``. The kernels call it on values floored at
:math:`\epsilon = 1/255` and :data:`~illuminv_torch.chromaticity.DEFAULT_EPS`, inside that domain. A float64 is
passed to ``np.log`` (float64 is not the compiled backend's speed target).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

__all__ = ["vector_log"]

_F = np.float32

# P: a minimax fit of (log1p(z) - z + z^2 / 2) / z^3 on [sqrt(1/2) - 1, sqrt(2) - 1], weighted to the relative
# error of log1p (iteratively reweighted least squares), each coefficient rounded to float32 before the higher
# ones are refitted; the fit's own error is 8e-10 relative, 0.013 ulp.
_P0, _P1, _P2, _P3, _P4, _P5, _P6, _P7, _P8 = (
    _F(c)
    for c in (
        "0.333333135", "-0.250000089", "0.200020716", "-0.166679889", "0.142203584",
        "-0.124062337", "0.118835486", "-0.116700992", "0.067492716",
    )
)  # fmt: skip
_LN2_HI = _F(0.693359375)  # 9 significant bits: e * _LN2_HI is exact for every float32 exponent
_LN2_LO = _F(np.log(2.0) - 0.693359375)
_SQRT_HALF_BITS = 0x3F3504F3  # the bits of float32(sqrt(1/2))
_NORMAL = _F(2.0**-126)  # the smallest normal float32
_TO_NORMAL, _TO_NORMAL_EXPONENT = _F(2.0**23), _F(-23.0)
_ZERO, _HALF, _ONE, _INF, _NAN = _F(0.0), _F(0.5), _F(1.0), _F(np.inf), _F(np.nan)


@intrinsic
def _exponent_mantissa(typingctx, x):
    """``(e, m)`` with ``x = 2**e * m``, ``m`` in ``[sqrt(1/2), sqrt(2))``, both float32, of a normal positive
    float32, by integer operations on its bits (LLVM vectorises them)."""
    if x != types.float32:
        return None

    def codegen(context, builder, signature, args):
        i32, f32 = ir.IntType(32), ir.FloatType()
        # bits - bits(sqrt(1/2)): the exponent field counts binades from sqrt(1/2) on, the mantissa field
        # plus bits(sqrt(1/2)) is m's bits (the carry into the exponent field lands m in [1, sqrt(2)))
        shifted = builder.sub(builder.bitcast(args[0], i32), ir.Constant(i32, _SQRT_HALF_BITS))
        e = builder.sitofp(builder.ashr(shifted, ir.Constant(i32, 23)), f32)
        m = builder.add(builder.and_(shifted, ir.Constant(i32, 0x007FFFFF)), ir.Constant(i32, _SQRT_HALF_BITS))
        return context.make_tuple(builder, signature.return_type, [e, builder.bitcast(m, f32)])

    return types.UniTuple(types.float32, 2)(types.float32), codegen


def _log32(x):
    # mirrors torch.log (float32)
    e_shift = _ZERO
    normal = x
    if x < _NORMAL:  # subnormal (or not positive; fixed below): scale into the normal range
        normal = x * _TO_NORMAL
        e_shift = _TO_NORMAL_EXPONENT
    e, m = _exponent_mantissa(normal)
    e = e + e_shift
    z = m - _ONE  # exact
    p = _P8 * z + _P7
    p = p * z + _P6
    p = p * z + _P5
    p = p * z + _P4
    p = p * z + _P3
    p = p * z + _P2
    p = p * z + _P1
    p = p * z + _P0
    tail = z * z * (z * p - _HALF)
    # e log 2 + z with its rounding error kept (|e log2_hi| > |z| unless e = 0), then the small terms
    high = e * _LN2_HI
    head = high + z
    error = z - (head - high)
    r = head + (error + (e * _LN2_LO + tail))
    if not (x < _INF):  # inf, NaN
        r = x
    if x == _ZERO:
        r = -_INF
    if x < _ZERO:
        r = _NAN
    return r


def _log64(x):
    # mirrors torch.log (float64)
    return np.log(x)


def vector_log(x: float) -> float:
    """Natural logarithm of a float32 or float64 scalar, for the compiled kernels (see the module doc).

    Args:
        x: the value.

    Returns:
        :math:`\\log x` in the dtype of ``x``.

    Example:
        >>> import numba, numpy as np
        >>> float(numba.njit(lambda v: vector_log(v))(np.float32(1.0)))
        0.0
    """
    return np.log(x)


# fastmath "contract" (and no other flag): the polynomial's multiply-adds may become FMA where the CPU has it,
# fewer instructions and one rounding a step; the flag stays on this function's operations when it is inlined
# into a kernel, so the kernel's own sums keep torch's rounding
@overload(vector_log, jit_options={"fastmath": {"contract"}})
def _log_overload(x):
    if x == types.float32:
        return _log32
    if x == types.float64:
        return _log64
    return None
