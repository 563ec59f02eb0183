"""Every user-triggerable error message that no other test file asserts, each shown once with its text.

``test_raise_audit.py`` lists every ``raise`` in the package and fails for a message that no test asserts; the
contract messages of ``_checks.py`` are asserted for every entry point in ``test_robustness.py`` (and in full,
once, in ``test_checks.py``). The applications' messages (command line, config, data, evaluation, front ends,
training) are in the per-function classes of their own test files.
"""

from __future__ import annotations

import pytest
import torch

import illuminv_torch as iv

X = torch.rand(2, 3, 6, 6)


# ---------------------------------------------------------------- angle search


def test_angle_argument_messages() -> None:
    # the angle stage's own messages are asserted in tests/test_angle_search.py and tests/test_tracking.py
    with pytest.raises(ValueError, match=r"min_fraction must be in \(0, 1\], got 0"):
        iv.is_achromatic(X, min_fraction=0)
    with pytest.raises(ValueError, match=r"angle must be finite, got nan"):
        iv.shadow_free(X, float("nan"))




# ---------------------------------------------------------------- Wiener (the chromaticity and fusion messages
# are asserted in the test_errors of their classes in test_chromaticity.py and test_fusion.py)


def test_wiener_messages() -> None:
    with pytest.raises(
        ValueError,
        match="method='tridiagonal' solves eq. 7, which is gamma = 2; use method='spectral' for gamma != 2",
    ):
        iv.wiener_decompose(X, gamma=1.5, method="tridiagonal")


# ---------------------------------------------------------------- tridiagonal solver


def test_tridiagonal_messages() -> None:
    d, b, r = torch.full((4,), 3.0), torch.ones(3), torch.ones(4)
    with pytest.raises(ValueError, match="solve_tridiagonal: lower must have at least one dimension"):
        iv.solve_tridiagonal(torch.tensor(1.0), d, b, r)
    with pytest.raises(
        TypeError,
        match="solve_tridiagonal: all inputs must share one dtype, got lower=torch.float32, diag=torch.float64, "
        "upper=torch.float32, rhs=torch.float32",
    ):
        iv.solve_tridiagonal(b, d.double(), b, r)
    # the "meta" device stands in for a second device on a machine with only a CPU
    with pytest.raises(
        TypeError, match="solve_tridiagonal: all inputs must be on one device, got lower=cpu, diag=meta, upper=cpu"
    ):
        iv.solve_tridiagonal(b, d.to("meta"), b, r)
    with pytest.raises(ValueError, match=r"solve_tridiagonal: diag is empty \(n = 0\)"):
        iv.solve_tridiagonal(torch.ones(0), torch.ones(0), torch.ones(0), torch.ones(0))
    with pytest.raises(
        ValueError,
        match=r"solve_tridiagonal: upper must have n - 1 = 3 entries in its last dimension \(diag has n = 4\), "
        r"got shape \(4,\)",
    ):
        iv.solve_tridiagonal(b, d, torch.ones(4), r)
    with pytest.raises(
        ValueError, match=r"solve_tridiagonal: rhs must have n = 4 entries in its last dimension, got shape \(5,\)"
    ):
        iv.solve_tridiagonal(b, d, b, torch.ones(5))
    with pytest.raises(
        ValueError,
        match=r"solve_tridiagonal: batch dimensions do not broadcast: lower=\(3,\), diag=\(2, 4\), upper=\(3,\), "
        r"rhs=\(3, 4\)",
    ):
        iv.solve_tridiagonal(b, d.expand(2, 4), b, torch.ones(3, 4))
    with pytest.raises(
        ValueError,
        match=r"solve_tridiagonal: the matrix is singular \(a zero or non-finite pivot in elimination\)",
    ):
        iv.solve_tridiagonal(torch.ones(1), torch.zeros(2), torch.ones(1), torch.ones(2))


def test_more_evaluation_and_stage_messages() -> None:
    with pytest.raises(TypeError, match="lam must be a floating-point tensor, got torch.int64"):
        iv.wiener_decompose(X, lam=torch.tensor(1))
    with pytest.raises(ValueError, match=r"lam must be a float, a 0-d tensor or a \(2,\) tensor, got \(3,\)"):
        iv.wiener_decompose(X, lam=torch.ones(3))


# ---------------------------------------------------------------- training
