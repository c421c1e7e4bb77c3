"""The paper's linear model of the slewing drive, eqs. (4), (7)-(9), and its check against the
nonlinear plant.

Laplace form of the pressure continuity (4) and of the motor torque balance (7):

    n_p k_p alpha = D_M s theta_M + C_t p + (V_0/beta_e) s p                        (4)
    p D_M         = J s^2 theta_M + B_M s theta_M + T_L                             (7)

With T_L = 0 they combine to eq. (8); keeping the leakage C_t,

    omega/alpha   = n_p k_p D_M beta_e / (V_0 J s^2 + (V_0 B_M + beta_e C_t J) s
                                           + beta_e (D_M^2 + C_t B_M))
    p/alpha       = (J s + B_M)/D_M * omega/alpha
    theta_M/alpha = omega/alpha / s

and with C_t = 0 (the paper's eq. 9)

    p/alpha = n_p k_p beta_e (J s + B_M) / (D_M^2 beta_e + V_0 (J s^2 + B_M s)).     (9)

The quadratic denominator is the hydraulic mode: w_n^2 = beta_e (D_M^2 + C_t B_M)/(V_0 J),
which without leakage is w_h = sqrt(beta_e D_M^2/(V_0 J)) of
:func:`azimuthsim.slewing.stability.hydraulic_natural_frequency_rad_per_s`, and
2 zeta w_n = B_M/J + beta_e C_t/V_0.

The closed loop adds the swash lag 1/(T_1 s + 1) of eq. (16) and the PD of eq. (11) sampled at
the inner period with zero-order hold; the plant is discretised exactly for a held input
(``control.c2d(..., "zoh")``), so the discrete closed loop is the linear image of what
:func:`azimuthsim.cosim.scheduler.simulate_step` computes. Coulomb friction C_f |p| D_M
tanh(omega/w_s) of eq. (6) is a product of two small quantities at rest: its linearisation is
zero, so the linear model has no C_f term at all. With C_f = 0 and no limit reached, the
nonlinear plant *is* this linear ODE and the two runs differ only by the RK4 truncation error.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, NamedTuple

import control
import numpy as np
from numpy.typing import NDArray

from azimuthsim.errors import InputError
from azimuthsim.params.schema import SlewingParams
from azimuthsim.slewing.azimuth_optimizer import shortest_rotation
from azimuthsim.slewing.linearization import (
    only_viscous_friction,
    plant_jacobian,
    without_pressure_limiter,
)
from azimuthsim.slewing.pd_controller import Gains
from azimuthsim.slewing.plant import plant_constants

Complexes = NDArray[np.complex128]
Floats = NDArray[np.float64]

INNER_PERIOD_S = 0.01
OUTER_PERIOD_S = 1.0
DEFAULT_DURATION_S = 60.0

# Names of the outputs of plant_state_space / closed_loop_discrete, in order.
STATE_NAMES = ("alpha", "p", "omega_M", "theta_M")
OUTPUT_NAMES = ("theta_M", "omega_M", "p", "alpha")


# --------------------------------------------------------------------------------------------
# Transfer functions
# --------------------------------------------------------------------------------------------


class _Coefficients(NamedTuple):
    """SI constants of eqs. (4), (7) for one healthy-motor count."""

    pump_gain: float  # n_p k_p [m^3/s/rad]
    displacement: float  # D_M of the healthy set [m^3/rad]
    inertia: float  # J [kg m^2]
    damping: float  # B_M [N m s/rad]
    volume: float  # V_0 [m^3]
    bulk: float  # beta_e [Pa]
    leakage: float  # C_t [(m^3/s)/Pa]


def _coefficients(p: SlewingParams, healthy_motors: int | None, leakage: bool) -> _Coefficients:
    n = p.motor.motors_installed if healthy_motors is None else healthy_motors
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= p.motor.motors_installed:
        raise InputError(
            f"healthy motors must be an integer in 1..{p.motor.motors_installed} for the linear "
            f"model, got {n!r}"
        )
    return _Coefficients(
        pump_gain=p.pump_gain_m3_per_s_per_rad,
        displacement=p.total_displacement_m3_per_rad(n),
        inertia=p.motor.shaft_inertia_kg_m2,
        damping=p.motor.viscous_damping_Nm_s_per_rad,
        volume=p.circuit.chamber_volume_m3,
        bulk=p.circuit.bulk_modulus_Pa,
        leakage=p.circuit.leakage_coefficient_m3_per_s_per_Pa if leakage else 0.0,
    )


def hydraulic_denominator(
    p: SlewingParams, *, leakage: bool = False, healthy_motors: int | None = None
) -> tuple[float, float, float]:
    """(a2, a1, a0) of the hydraulic quadratic a2 s^2 + a1 s + a0 (SI, unnormalised).

    ``leakage=False``: eq. (9), V_0 J s^2 + V_0 B_M s + beta_e D_M^2.
    ``leakage=True``: eq. (8), V_0 J s^2 + (V_0 B_M + beta_e C_t J) s + beta_e (D_M^2 + C_t B_M).
    """
    c = _coefficients(p, healthy_motors, leakage)
    a2 = c.volume * c.inertia
    a1 = c.volume * c.damping + c.bulk * c.leakage * c.inertia
    a0 = c.bulk * (c.displacement**2 + c.leakage * c.damping)
    return a2, a1, a0


def _eq(leakage: bool) -> str:
    return "eq8" if leakage else "eq9"


def _monic_denominator(c: _Coefficients) -> list[float]:
    a2 = c.volume * c.inertia
    return [
        1.0,
        (c.volume * c.damping + c.bulk * c.leakage * c.inertia) / a2,
        c.bulk * (c.displacement**2 + c.leakage * c.damping) / a2,
    ]


def speed_per_swash(
    p: SlewingParams, *, leakage: bool = False, healthy_motors: int | None = None
) -> Any:
    """omega_M/alpha [(rad/s)/rad] from eqs. (4) and (7) with T_L = 0.

    ``leakage=False`` (default): the paper's eq. (9) form, C_t dropped,
    n_p k_p beta_e D_M / (V_0 J s^2 + V_0 B_M s + beta_e D_M^2).
    ``leakage=True``: eq. (8) with C_t, n_p k_p beta_e D_M / (V_0 J s^2 + (V_0 B_M +
    beta_e C_t J) s + beta_e (D_M^2 + C_t B_M)); DC gain n_p k_p D_M / (D_M^2 + C_t B_M).
    Input is the swash angle alpha (after the lag of eq. 16), not the command.
    """
    c = _coefficients(p, healthy_motors, leakage)
    gain = c.pump_gain * c.bulk * c.displacement / (c.volume * c.inertia)
    return control.tf([gain], _monic_denominator(c), inputs="alpha", outputs="omega_M",
                      name=f"omega_M_per_alpha_{_eq(leakage)}")


def pressure_per_swash(
    p: SlewingParams, *, leakage: bool = False, healthy_motors: int | None = None
) -> Any:
    """p/alpha [Pa/rad]: the paper's eq. (9) (default), or eq. (8) with C_t (``leakage=True``).

    Eq. (9): n_p k_p beta_e (J s + B_M) / (D_M^2 beta_e + V_0 (J s^2 + B_M s)).
    Eq. (8): n_p k_p beta_e (J s + B_M) / (V_0 J s^2 + (V_0 B_M + beta_e C_t J) s
    + beta_e (D_M^2 + C_t B_M)).
    """
    c = _coefficients(p, healthy_motors, leakage)
    k = c.pump_gain * c.bulk / c.volume
    return control.tf([k, k * c.damping / c.inertia], _monic_denominator(c), inputs="alpha",
                      outputs="p", name=f"p_per_alpha_{_eq(leakage)}")


def motor_angle_per_swash(
    p: SlewingParams, *, leakage: bool = False, healthy_motors: int | None = None
) -> Any:
    """theta_M/alpha [rad/rad] = (omega_M/alpha)/s: eq. (9) form (default) or eq. (8) with C_t.

    One pole at s = 0 (the motor angle integrates the speed) besides the hydraulic pair.
    """
    c = _coefficients(p, healthy_motors, leakage)
    gain = c.pump_gain * c.bulk * c.displacement / (c.volume * c.inertia)
    den = [*_monic_denominator(c), 0.0]
    return control.tf([gain], den, inputs="alpha", outputs="theta_M",
                      name=f"theta_M_per_alpha_{_eq(leakage)}")


class PlantTransferFunctions(NamedTuple):
    """The three outputs of eq. (8) (or eq. 9) per radian of swash angle."""

    pressure: Any  # p/alpha [Pa/rad]
    speed: Any  # omega_M/alpha [(rad/s)/rad]
    motor_angle: Any  # theta_M/alpha [rad/rad]


def plant_transfer_functions(
    p: SlewingParams, *, leakage: bool = True, healthy_motors: int | None = None
) -> PlantTransferFunctions:
    """General eq. (8), leakage C_t included by default (the form before the paper drops it)."""
    kw: dict[str, Any] = {"leakage": leakage, "healthy_motors": healthy_motors}
    return PlantTransferFunctions(
        pressure_per_swash(p, **kw), speed_per_swash(p, **kw), motor_angle_per_swash(p, **kw)
    )


def swash_lag(p: SlewingParams) -> Any:
    """Eq. (16): alpha/alpha_d = 1/(T_1 s + 1)."""
    return control.tf([1.0], [p.pump.swash_time_constant_s, 1.0], inputs="alpha_d",
                      outputs="alpha", name="swash_lag_eq16")


# --------------------------------------------------------------------------------------------
# Poles, natural frequency, damping
# --------------------------------------------------------------------------------------------


class HydraulicMode(NamedTuple):
    natural_frequency_rad_per_s: float
    damping_ratio: float


def poles(
    p: SlewingParams, *, leakage: bool = False, healthy_motors: int | None = None
) -> Complexes:
    """Roots of the hydraulic quadratic [1/s]: eq. (9) (default) or eq. (8) with C_t.

    These are the poles of p/alpha and omega_M/alpha; theta_M/alpha has a further pole at 0.
    """
    a2, a1, a0 = hydraulic_denominator(p, leakage=leakage, healthy_motors=healthy_motors)
    roots = np.roots([1.0, a1 / a2, a0 / a2]).astype(np.complex128)
    return roots[np.argsort(roots.imag)[::-1]]


def hydraulic_mode(
    p: SlewingParams, *, leakage: bool = False, healthy_motors: int | None = None
) -> HydraulicMode:
    """w_n = sqrt(a0/a2) and zeta = a1/(2 sqrt(a0 a2)) of the hydraulic quadratic.

    Without leakage w_n is w_h of :func:`~azimuthsim.slewing.stability.
    hydraulic_natural_frequency_rad_per_s` (all motors healthy).
    """
    a2, a1, a0 = hydraulic_denominator(p, leakage=leakage, healthy_motors=healthy_motors)
    return HydraulicMode(math.sqrt(a0 / a2), a1 / (2.0 * math.sqrt(a0 * a2)))


# --------------------------------------------------------------------------------------------
# State space, sampled closed loop
# --------------------------------------------------------------------------------------------


def plant_state_space(p: SlewingParams, *, healthy_motors: int | None = None) -> Any:
    """Continuous plant of eqs. (16), (4), (7) with C_t: input alpha_d [rad].

    States (alpha [rad], p [Pa], omega_M [rad/s], theta_M [rad]); outputs, in order,
    (theta_M, omega_M, p, alpha). A and B are the Jacobian of ``slewing.plant.derivatives``
    (slewing.linearization.plant_jacobian) at rest, with the pressure limiter out and without
    the friction the paper's linear model leaves out (C_f of eq. 6, the constant T_c; B_M
    stays): in closed form

        A = [[-1/T1, 0, 0, 0], [(beta/V0) n_p k_p, -(beta/V0) C_t, -(beta/V0) D_M, 0],
             [0, D_M/J, -B_M/J, 0], [0, 0, 1, 0]],   B = (1/T1, 0, 0, 0)

    (tests/test_linear.py checks the two, and the transfer functions of eqs. 8, 9, agree).
    """
    disp = _coefficients(p, healthy_motors, leakage=True).displacement  # checks the count
    c = only_viscous_friction(without_pressure_limiter(plant_constants(p)))
    A, b = plant_jacobian(c, disp)
    B = b.reshape(4, 1)
    C = np.array([
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
    ])
    return control.ss(A, B, C, np.zeros((4, 1)), inputs="alpha_d", outputs=list(OUTPUT_NAMES),
                      states=list(STATE_NAMES), name="plant_eq16_eq8")


def _state_scales(p: SlewingParams, healthy_motors: int | None) -> Floats:
    """Typical magnitudes of the states per radian of swash, to balance the matrix exponential."""
    c = _coefficients(p, healthy_motors, leakage=True)
    w_speed = c.pump_gain / c.displacement  # steady motor speed per rad of swash
    w_n = hydraulic_mode(p, leakage=True, healthy_motors=healthy_motors).natural_frequency_rad_per_s
    return np.array([1.0, c.inertia * w_speed * w_n / c.displacement, w_speed, w_speed / w_n])


def plant_discrete(
    p: SlewingParams, *, period_s: float = INNER_PERIOD_S, healthy_motors: int | None = None
) -> Any:
    """:func:`plant_state_space` discretised for a held input: ``control.c2d(..., "zoh")``.

    The discretisation is done in diagonally scaled coordinates (alpha, p and omega differ by
    ~10 orders of magnitude) and mapped back, so the states stay physical.
    """
    ct = plant_state_space(p, healthy_motors=healthy_motors)
    s = _state_scales(p, healthy_motors)
    A = np.asarray(ct.A)
    B = np.asarray(ct.B)
    C = np.asarray(ct.C)
    scaled = control.ss((A * s[None, :]) / s[:, None], B / s[:, None], C * s[None, :],
                        np.zeros((4, 1)))
    d = control.c2d(scaled, period_s, "zoh")
    Ad = (np.asarray(d.A) * s[:, None]) / s[None, :]
    Bd = np.asarray(d.B) * s[:, None]
    return control.ss(Ad, Bd, C, np.zeros((4, 1)), period_s, inputs="alpha_d",
                      outputs=list(OUTPUT_NAMES), states=list(STATE_NAMES),
                      name="plant_zoh")


def near_gains(p: SlewingParams) -> Gains:
    """The eq. (12) gains for |delta beta| <= threshold (those of a small step)."""
    return Gains(p.controller.kp_near_rad_per_rad, p.controller.kd_near_rad_s_per_rad)


def closed_loop_discrete(
    p: SlewingParams, *, gains: Gains | None = None, period_s: float = INNER_PERIOD_S,
    healthy_motors: int | None = None,
) -> Any:
    """Sampled closed loop: input the held motor-angle target phi* [rad], outputs as the plant.

    alpha_d[k] = K_P (phi* - theta_M[k]) - K_D omega_M[k] (eq. 11, derivative on the measured
    speed, no computation delay: the scheduler samples, computes and applies at the same tick),
    held over [t_k, t_k+1). Near gains unless ``gains`` is given. No swash saturation.
    """
    g = near_gains(p) if gains is None else gains
    plant = plant_discrete(p, period_s=period_s, healthy_motors=healthy_motors)
    feedback_gain = np.array([[g.kp_rad_per_rad, g.kd_rad_s_per_rad, 0.0, 0.0]])
    loop = control.feedback(plant, feedback_gain, sign=-1)
    return control.series(g.kp_rad_per_rad, loop)


def closed_loop_poles(
    p: SlewingParams, *, gains: Gains | None = None, period_s: float = INNER_PERIOD_S,
    healthy_motors: int | None = None,
) -> Complexes:
    """Poles of :func:`closed_loop_discrete` mapped to the s-plane, s = ln(z)/T [1/s]."""
    z = np.asarray(control.poles(closed_loop_discrete(
        p, gains=gains, period_s=period_s, healthy_motors=healthy_motors)), dtype=np.complex128)
    s = np.asarray(np.log(z) / period_s, dtype=np.complex128)
    order = np.lexsort((-s.imag, -s.real))
    return np.asarray(s[order], dtype=np.complex128)


def linear_step_response(
    p: SlewingParams, step_rad: float, duration_s: float = DEFAULT_DURATION_S, *,
    gains: Gains | None = None, period_s: float = INNER_PERIOD_S,
) -> tuple[Floats, Floats]:
    """(time [s], azimuth [rad]) of the sampled linear loop after an azimuth step from rest at 0.

    The 1 Hz outer loop asks for the motor rotation k * delta_beta (eqs. 10, 14) and holds it; for
    a constant setpoint it asks for the same target at every outer tick, so the target is constant.
    """
    n = round(duration_s / period_s)
    t: Floats = np.arange(n + 1, dtype=np.float64) * period_s
    k = p.motor.gear_ratio
    target = k * shortest_rotation(step_rad)
    resp = control.forced_response(closed_loop_discrete(p, gains=gains, period_s=period_s), t,
                                   np.full(n + 1, target))
    theta: Floats = np.asarray(resp.outputs, dtype=np.float64)[0]
    return t, theta / k


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def _poly_text(coeffs: Any, var: str = "s") -> str:
    c = [float(x) for x in np.atleast_1d(np.asarray(coeffs, dtype=float))]
    order = len(c) - 1
    out = ""
    for i, a in enumerate(c):
        if a == 0.0:
            continue
        power = order - i
        mag = f"{abs(a):.6g}"
        monomial = "" if power == 0 else (var if power == 1 else f"{var}^{power}")
        body = mag if not monomial else (monomial if mag == "1" else f"{mag} {monomial}")
        if not out:
            out = f"-{body}" if a < 0 else body
        else:
            out += f" {'-' if a < 0 else '+'} {body}"
    return out or "0"


def tf_text(tf: Any) -> str:
    """One-line rendering ``(num) / (den)`` of a SISO transfer function."""
    return f"({_poly_text(tf.num[0][0])}) / ({_poly_text(tf.den[0][0])})"


def complex_text(z: complex) -> str:
    if abs(z.imag) <= 1e-12 * max(abs(z.real), 1e-300):
        return f"{z.real:.5g}"
    return f"{z.real:.5g}{z.imag:+.5g}j"


def without_coulomb_friction(p: SlewingParams) -> SlewingParams:
    """The set with C_f = 0 (everything else unchanged)."""
    return replace(p, motor=replace(p.motor, coulomb_friction_coefficient=0.0))
