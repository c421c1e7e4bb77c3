"""mathfn.tanh: math.tanh from Python, the vectorizable tanh_poly inside numba code.

The friction law (eq. 6) evaluates tanh four times per RK4 substep; the batch kernel is only
vectorized because tanh_poly has no libm call. These tests bound its error against libm's tanh
(correctly rounded to within 1 ulp itself). Whether the batch kernel vectorizes depends on the
CPU's cost model (on AVX-512 Xeons it does; on a Zen 2 EPYC LLVM keeps it scalar):
``benchmarks/run.py`` reports it, no test asserts it.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from azimuthsim.mathfn import tanh, tanh_poly

MAX_ULP = 4.0
"""Cephes's rational form is good to ~2 ulp; the exp branch adds the Taylor remainder (4e-18)
and the roundings of (e - 1) / (e + 1): measured 3 ulp at worst on the grid below."""


@numba.njit(error_model="numpy")
def _tanh_loop(x: np.ndarray, out: np.ndarray) -> None:
    for i in range(x.size):
        out[i] = tanh(x[i])


def _ulp_error(x: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    _tanh_loop(x, out)
    ref = np.tanh(x)
    return np.asarray(np.abs(out - ref) / np.spacing(np.abs(ref)))


def test_python_calls_libm() -> None:
    for x in (-3.0, -0.1, 0.0, 1e-300, 0.7, 25.0):
        assert tanh(x) == math.tanh(x)


def test_compiled_tanh_within_a_few_ulp_over_the_double_range() -> None:
    grid = np.concatenate([
        np.linspace(-25.0, 25.0, 400_001),
        np.logspace(-320, 1.5, 40_000), -np.logspace(-320, 1.5, 40_000),
        0.625 + np.arange(-200, 200) * 1e-16,  # the branch switch
        [0.0, -0.0, 19.999999, 20.0, 20.000001, 1e300, -1e300],
    ])
    assert float(np.max(_ulp_error(grid))) <= MAX_ULP


def test_compiled_tanh_equals_tanh_poly_run_as_python() -> None:
    x = np.linspace(-22.0, 22.0, 2001)
    out = np.empty_like(x)
    _tanh_loop(x, out)
    assert out.tolist() == [tanh_poly(float(v)) for v in x]


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_tanh_poly_is_odd_bounded_and_close_to_libm(x: float) -> None:
    y = tanh_poly(x)
    assert -1.0 <= y <= 1.0
    assert tanh_poly(-x) == -y
    assert abs(y - math.tanh(x)) <= MAX_ULP * math.ulp(abs(math.tanh(x)))


def test_special_values() -> None:
    assert tanh_poly(math.inf) == 1.0
    assert tanh_poly(-math.inf) == -1.0
    assert math.isnan(tanh_poly(math.nan))
    out = np.empty(1)
    _tanh_loop(np.array([math.nan]), out)
    assert math.isnan(out[0])
