"""Eigenvalue analysis of the plant and the choice of integrator and substeps.

The plant (slewing.plant) linearised about rest (omega = 0) at a pressure p0 has, in the
coordinates (alpha, p, omega), the Jacobian

    [ -1/T1                0                  0                                ]
    [ (beta/V0) n_p k_p   -(beta/V0) C_t     -(beta/V0) D_M                    ]
    [  0                   D_M / J           -(B_M + (C_f |p0| D_M + T_c)/w_s)/J ]

(theta_M only integrates omega: eigenvalue 0; T_c is the constant friction torque). It is
computed, not typed in: slewing.linearization differentiates plant.derivatives. The (p, omega)
block is the hydraulic pressure mode with natural frequency w_h = sqrt(beta D_M^2 / (V0 J))
(Merritt, Hydraulic Control Systems, 1967, sec. 6.4). A one-step method with amplification
R(z) is stable for the mode when |R(lambda h)| <= 1; for explicit Euler R(z) = 1 + z, which is
> 1 on the whole imaginary axis, so a lightly damped pressure mode is always unstable with
explicit Euler; for classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, stable up to
|z| ~ 2.8 along the imaginary axis.
docs/numerics.md gives the numbers for the shipped sets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from azimuthsim.params.schema import SlewingParams
from azimuthsim.slewing.linearization import plant_jacobian, without_pressure_limiter
from azimuthsim.slewing.plant import plant_constants

# Accuracy margin for the recommended substep: |lambda| h <= this (phase error of RK4 ~ z^5/120).
ACCURACY_Z = 1.0


def jacobian(p: SlewingParams, pressure_Pa: float, healthy_motors: int | None = None,
             *, limiter_active: bool = False) -> np.ndarray:
    """Jacobian of (alpha, p, omega) at rest and pressure ``pressure_Pa``: the (alpha, p, omega)
    block of :func:`azimuthsim.slewing.linearization.plant_jacobian` of the plant without its
    pressure limiter (the limiter not yet acting). The module docstring writes it out
    (tests/test_numerics.py checks the two agree); with a constant friction torque T_c the
    motor row's friction slope is (B_M + (C_f |p0| D_M + T_c) / w_s) / J.

    With ``limiter_active`` the pressure is held at the limit (dp/dt = 0): its row is zero and
    the motor row keeps only the friction slope there.
    """
    n = p.motor.motors_installed if healthy_motors is None else healthy_motors
    c = without_pressure_limiter(plant_constants(p))
    A, _ = plant_jacobian(c, p.total_displacement_m3_per_rad(n), pressure_Pa=pressure_Pa)
    J = A[:3, :3].copy()
    if limiter_active:
        J[1, :] = 0.0
    return J


def eigenvalues(p: SlewingParams, healthy_motors: int | None = None) -> np.ndarray:
    """Eigenvalues at rest: at p = 0, and at the pressure limit both with the limiter not yet
    acting and acting (the stiffest friction slope; the pressure then held)."""
    limit = p.circuit.pressure_limit_Pa
    lam = [np.linalg.eigvals(jacobian(p, p0, healthy_motors, limiter_active=act))
           for p0, act in ((0.0, False), (limit, False), (limit, True))]
    return np.concatenate(lam)


def hydraulic_natural_frequency_rad_per_s(p: SlewingParams) -> float:
    """w_h = sqrt(beta_e D_M^2 / (V_0 J)) with all motors healthy."""
    D = p.total_displacement_m3_per_rad(p.motor.motors_installed)
    c, m = p.circuit, p.motor
    return math.sqrt(c.bulk_modulus_Pa * D**2 / (c.chamber_volume_m3 * m.shaft_inertia_kg_m2))


def euler_amplification(z: complex) -> float:
    return abs(1.0 + z)


def rk4_amplification(z: complex) -> float:
    return abs(1.0 + z + z**2 / 2.0 + z**3 / 6.0 + z**4 / 24.0)


@dataclass(frozen=True, slots=True)
class StabilityReport:
    period_s: float
    substeps: int
    eigenvalues: np.ndarray
    euler_amplification: float
    rk4_amplification: float
    recommended_substeps: int
    explanation: str


def recommended_substeps(lam: np.ndarray, period_s: float) -> int:
    """Smallest substep count with RK4 stable and max |lambda| h <= ACCURACY_Z."""
    n = 1
    while n < 100_000:
        h = period_s / n
        if max(abs(lam)) * h <= ACCURACY_Z and max(rk4_amplification(z * h) for z in lam) <= 1.0:
            return n
        n += 1
    return n


def rk4_stability_report(p: SlewingParams, period_s: float) -> StabilityReport:
    lam = eigenvalues(p)
    n = p.numerics.substeps
    h = period_s / n
    euler = max(euler_amplification(z * period_s) for z in lam)
    rk4 = max(rk4_amplification(z * h) for z in lam)
    rec = recommended_substeps(lam, period_s)
    fastest = lam[np.argmax(abs(lam))]
    text = (
        f"fastest plant eigenvalue {fastest.real:.4g}{fastest.imag:+.4g}j 1/s; with RK4 and "
        f"{n} substep(s) of {h:g} s the largest amplification is {rk4:.4g} "
        f"({'stable' if rk4 <= 1.0 else 'UNSTABLE'}); explicit Euler at {period_s:g} s would "
        f"have {euler:.4g}; recommended numerics.substeps >= {rec}"
    )
    return StabilityReport(period_s, n, lam, euler, rk4, rec, text)
