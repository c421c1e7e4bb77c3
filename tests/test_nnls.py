"""qp's own non-negative least squares (Lawson & Hanson) against scipy.optimize.nnls, the same
algorithm: the residuals agree to rounding on random, rank-deficient and exactly solvable
problems."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import nnls

from azimuthsim.dp.allocation.qp import nnls_residual


@settings(max_examples=300, deadline=None, derandomize=True)
@given(m=st.integers(1, 8), n=st.integers(1, 11), seed=st.integers(0, 2**32 - 1),
       kind=st.sampled_from(["random", "zero column", "repeated column", "integer",
                             "solvable"]),
       scale=st.floats(1e-3, 1e3))
def test_the_residual_is_scipys(m: int, n: int, seed: int, kind: str, scale: float) -> None:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    if kind == "zero column":
        A[:, rng.integers(0, n)] = 0.0
    elif kind == "repeated column" and n > 1:
        A[:, 1] = A[:, 0]
    elif kind == "integer":
        A = np.round(A)
    b = (A @ np.abs(rng.normal(size=n)) if kind == "solvable" else rng.normal(size=m)) * scale
    expected = float(nnls(A, b)[1])
    got = nnls_residual(A, b)
    assert got >= 0.0
    # both minimise the same convex problem: equal optima to rounding (1e-10 of ||b||)
    assert abs(got - expected) <= 1e-10 * (1.0 + float(np.linalg.norm(b)))
    if kind == "solvable":
        assert got <= 1e-9 * (1.0 + float(np.linalg.norm(b)))
