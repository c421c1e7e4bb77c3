"""Elementary functions that numba can vectorize across a batch of thrusters.

LLVM vectorizes a loop only when every call in its body has a vector form; ``math.tanh`` has
none here (the PyPI llvmlite carries no SVML), so one ``tanh`` in the friction law (eq. 6,
smoothed sign) kept the whole batch kernel scalar. :func:`tanh` is therefore

* from Python: ``math.tanh`` itself (the readable path, the scipy reference, the tests);
* inside numba code: :func:`tanh_poly`, a branch-free evaluation of the same function from
  additions, multiplications, one division and a table look-up, which LLVM turns into SIMD code.

Both are tanh to within a few units in the last place (``tests/test_mathfn.py`` measures the
largest difference over the whole double range); the physics is written once, in the element
functions, and only the evaluation of this library function differs between the two paths,
exactly as it would with an SVML build of numba.

tanh_poly, for t = |x|:

* t < 0.625: the rational form of the Cephes library (S. L. Moshier, ``tanh.c``),
  tanh t = t + t z P(z) / Q(z), z = t^2, written as one quotient t (Q + z P) / Q;
* t >= 0.625: tanh t = (e - 1) / (e + 1), e = exp(2 min(t, 20)) (tanh 20 = 1 to double precision),
  with exp(y) = 2^n exp(r), n = round(y / ln 2), r = y - n ln 2 in [-ln2/2, ln2/2] (Cody-Waite
  split of ln 2, also Cephes ``exp.c``) and exp(r) by its Taylor series to r^13 (remainder below
  0.35^14 / 14! = 4e-18).

Both branches are computed and one is selected, so there is no branch for the vectorizer to
stumble on; the sign is restored with a select as well.
"""

from __future__ import annotations

import math

import numpy as np

from azimuthsim.jit import when_numba_loads

# Cephes tanh.c coefficients, |x| < 0.625 (Moshier, Cephes Mathematical Library).
_P0, _P1, _P2 = -9.64399179425052238628e-1, -9.92877231001918586564e1, -1.61468768441708447952e3
_Q0, _Q1, _Q2 = 1.12811678491632931402e2, 2.23548839060100448583e3, 4.84406305325125486048e3
_SMALL = 0.625
_CLAMP = 20.0
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93145751953125e-1  # Cody-Waite split of ln 2 (Cephes exp.c)
_LN2_LO = 1.42860682030941723212e-6
_POW2 = np.array([2.0**k for k in range(64)])  # 2^n, n = 0 .. 63 (n <= 58 is reached)
_INV_FACT = tuple(1.0 / math.factorial(k) for k in range(14))


def tanh_poly(x: float) -> float:
    """tanh(x) without calls to libm (module docstring); also runs as plain Python."""
    t = abs(x)
    z = t * t
    p = (_P0 * z + _P1) * z + _P2
    q = ((z + _Q0) * z + _Q1) * z + _Q2
    y = 2.0 * t if t < _CLAMP else 2.0 * _CLAMP  # NaN takes the clamp: n stays in the table
    n = int(y * _LOG2E + 0.5)
    r = (y - n * _LN2_HI) - n * _LN2_LO
    f = _INV_FACT
    er = f[13]  # Horner, exp(r) = sum r^k / k!, k <= 13
    er = er * r + f[12]
    er = er * r + f[11]
    er = er * r + f[10]
    er = er * r + f[9]
    er = er * r + f[8]
    er = er * r + f[7]
    er = er * r + f[6]
    er = er * r + f[5]
    er = er * r + f[4]
    er = er * r + f[3]
    er = er * r + f[2]
    er = er * r + f[1]
    er = er * r + f[0]
    e = er * _POW2[n]
    small = t < _SMALL
    num = t * (q + z * p) if small else e - 1.0
    den = q if small else e + 1.0
    v = num / den
    if x >= 0.0:
        return v
    return -v if x < 0.0 else x  # NaN in, NaN out


def tanh(x: float) -> float:
    """Hyperbolic tangent: ``math.tanh`` from Python, :func:`tanh_poly` in numba code."""
    return math.tanh(x)


def _tanh_in_numba(x: float) -> object:
    return tanh_poly


def _register_tanh() -> None:
    from numba.extending import overload

    overload(tanh, inline="always")(_tanh_in_numba)


when_numba_loads(_register_tanh)  # at once if numba is imported, else right after its import
