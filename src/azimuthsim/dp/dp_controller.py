"""DP controller: third-order reference model, nonlinear PID, reference and wind feed-forward.

Runs at the DP outer rate (``DEFAULT_DP_PERIOD_S`` = 1 s) as a pure function
``dp_update(state, measurements, setpoint, wind estimate, dt, gains, params) -> (state, tau)``;
it never mutates its inputs (the state's arrays are read-only copies). Frames: n = North-East-Down,
b = body (x forward, y starboard); eta_n = (north_m, east_m, heading_rad), nu_b = (u, v, r);
tau_b = (X_N, Y_N, N_Nm). See docs/dp-controller.md for the derivations and the tuning.

Sources
-------
[F21] T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., Wiley
      2021: the third-order reference model with velocity saturation (Sec. 12.1.1, the MSS /
      PythonVehicleSimulator ``refModel3``), the PID pole-placement rules Kp = M w_n^2,
      Kd = 2 zeta w_n M - D, Ki = (w_n/10) Kp, and the nonlinear (rotation-compensated) PID for
      DP (the MSS ``DPpolePlacement``). Section numbers differ between the 1st (2011) and 2nd
      editions; the equations are cited by content, numbered R1..R4 and C1..C6 below.
[S11] A. J. Sørensen, "A survey of dynamic positioning control systems", Annual Reviews in
      Control 35 (2011) 123-136: DP controller structure (reference model, PID on the body-frame
      error, wind feed-forward), the low bandwidth of the positioning loop.

Reference model (n frame, per DOF i, [F21] Sec. 12.1.1)::

    eta_d''' + (2 zeta_i + 1) w_i eta_d'' + (2 zeta_i + 1) w_i^2 eta_d' + w_i^3 eta_d = w_i^3 r (R1)

realised as the cascade of its two factors, a first-order prefilter and a mass-spring-damper
(the same transfer function w^3 / ((s + w)(s^2 + 2 zeta w s + w^2)))::

    r_f' = w (r - r_f)                                                          (R2)
    eta_d'' = w^2 (r_f - eta_d) - 2 zeta w eta_d'                               (R3)

with the velocity eta_d' held inside its limit (R4): the horizontal speed |(N', E')| <= v_max and
|psi_d'| <= r_max; at the limit the outward part of eta_d'' is removed (clamping anti-windup), so
the reference never overshoots for zeta >= 1 and its acceleration is the one actually applied.
Discretisation: classical RK4 with ``reference_substeps`` substeps per call, the setpoint held
(zero-order hold), the velocity projected onto its limit after each substep.

Control law (body frame, [F21] nonlinear PID for DP, [S11] Sec. 4)::

    e = eta - eta_d, e_psi wrapped to [-pi, pi)                                 (C1)
    nu_d = R(psi)^T eta_d',  nu_d' = R(psi)^T eta_d'' - r_d S R(psi)^T eta_d'   (C2)
    z_{k+1} = clamp(z_k + dt e_k)   (integral of the n-frame error, backward rectangle) (C3)
    tau = -Kp R^T e - Kd (nu - nu_d) - Ki R^T z_{k+1}                           (C4)
          + [M nu_d' + D nu_d]      (reference feed-forward, optional)          (C5)
          - tau_wind_hat            (wind feed-forward, optional)               (C6)

R(psi) is the yaw rotation b -> n, S = [[0,-1,0],[1,0,0],[0,0,0]]. The wind feed-forward
*cancels* the wind force estimate passed in (``wind_feedforward_b_N`` is the force the wind puts
on the vessel, so the command subtracts it). Anti-windup (C3): the integral action Ki R^T z is
clamped per body DOF to the limits and z is back-calculated so that it produces exactly the
clamped action at the current heading.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from azimuthsim.errors import InputError, ParameterError
from azimuthsim.jit import cached_kernel, jitable
from azimuthsim.params.fields import (
    Edge,
    Validated,
    flag,
    integer,
    quantity,
    read_table,
    table_keys,
)
from azimuthsim.slewing.azimuth_optimizer import shortest_rotation
from azimuthsim.units import RAD_PER_DEG, Floats, deg

DEFAULT_DP_PERIOD_S = 1.0
"""The DP outer period the defaults are tuned for (the scheduler's outer rate)."""

SECTION = "controller"

# --- default tuning of a ~140 m offshore construction vessel (docs/dp-controller.md) ---------
DEFAULT_REFERENCE_NATURAL_FREQUENCY_RAD_PER_S = 0.04
DEFAULT_REFERENCE_DAMPING = 1.0
DEFAULT_REFERENCE_MAX_SPEED_M_PER_S = 0.3
DEFAULT_REFERENCE_MAX_YAW_RATE_RAD_PER_S = deg(0.5)
DEFAULT_REFERENCE_SUBSTEPS = 5
DEFAULT_PID_NATURAL_FREQUENCY_RAD_PER_S = 0.06
DEFAULT_PID_DAMPING = 0.9
DEFAULT_INTEGRAL_TIME_RATIO = 10.0
DEFAULT_INTEGRAL_LIMIT_SURGE_N = 5.0e5
DEFAULT_INTEGRAL_LIMIT_SWAY_N = 5.0e5
DEFAULT_INTEGRAL_LIMIT_YAW_NM = 3.0e7

_TWO_PI = 2.0 * math.pi
_S = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


@dataclass(frozen=True, kw_only=True, slots=True)
class DPControllerParams(Validated):
    """Tuning of the DP controller (SI). Defaults: a ~140 m offshore construction vessel."""

    SECTION = SECTION

    reference_position_natural_frequency_rad_per_s: float = quantity(
        "rad/s", "w of the reference model (R1) for north and east (shared: straight-line "
        "moves)", 0.0, 1.0, default=DEFAULT_REFERENCE_NATURAL_FREQUENCY_RAD_PER_S)
    reference_position_damping: float = quantity(
        "-", "zeta of (R1) for north and east (>= 1: no overshoot)", 0.0, 10.0,
        default=DEFAULT_REFERENCE_DAMPING)
    reference_heading_natural_frequency_rad_per_s: float = quantity(
        "rad/s", "w of (R1) for the heading", 0.0, 1.0,
        default=DEFAULT_REFERENCE_NATURAL_FREQUENCY_RAD_PER_S)
    reference_heading_damping: float = quantity(
        "-", "zeta of (R1) for the heading", 0.0, 10.0, default=DEFAULT_REFERENCE_DAMPING)
    reference_max_speed_m_per_s: float = quantity(
        "m/s", "limit of the reference's horizontal speed |(N', E')| (R4)", 0.0, 20.0,
        default=DEFAULT_REFERENCE_MAX_SPEED_M_PER_S)
    reference_max_yaw_rate_rad_per_s: float = quantity(
        "rad/s", "limit of the reference's rate of turn |psi_d'| (R4)", 0.0, 1.0,
        default=DEFAULT_REFERENCE_MAX_YAW_RATE_RAD_PER_S,
        edge=Edge("reference_max_yaw_rate_deg_per_s", RAD_PER_DEG, "deg/s"))
    reference_substeps: int = integer(
        "-", "RK4 substeps of the reference model per dp_update", 1, 10_000,
        default=DEFAULT_REFERENCE_SUBSTEPS)
    surge_natural_frequency_rad_per_s: float = quantity(
        "rad/s", "w_n of the PID in surge", 0.0, 2.0,
        default=DEFAULT_PID_NATURAL_FREQUENCY_RAD_PER_S)
    sway_natural_frequency_rad_per_s: float = quantity(
        "rad/s", "w_n of the PID in sway", 0.0, 2.0,
        default=DEFAULT_PID_NATURAL_FREQUENCY_RAD_PER_S)
    yaw_natural_frequency_rad_per_s: float = quantity(
        "rad/s", "w_n of the PID in yaw", 0.0, 2.0,
        default=DEFAULT_PID_NATURAL_FREQUENCY_RAD_PER_S)
    surge_damping: float = quantity("-", "zeta of the PID in surge", 0.0, 10.0,
                                    default=DEFAULT_PID_DAMPING)
    sway_damping: float = quantity("-", "zeta of the PID in sway", 0.0, 10.0,
                                   default=DEFAULT_PID_DAMPING)
    yaw_damping: float = quantity("-", "zeta of the PID in yaw", 0.0, 10.0,
                                  default=DEFAULT_PID_DAMPING)
    integral_time_ratio: float = quantity(
        "-", "T_i * w_n: Ki = Kp w_n / ratio ([F21]: 10)", 1.0, 1e6, low_open=False,
        default=DEFAULT_INTEGRAL_TIME_RATIO)
    integral_limit_surge_N: float = quantity(
        "N", "anti-windup clamp of the integral action in surge", 0.0, 1e10, low_open=False,
        default=DEFAULT_INTEGRAL_LIMIT_SURGE_N)
    integral_limit_sway_N: float = quantity(
        "N", "anti-windup clamp of the integral action in sway", 0.0, 1e10, low_open=False,
        default=DEFAULT_INTEGRAL_LIMIT_SWAY_N)
    integral_limit_yaw_Nm: float = quantity(
        "N*m", "anti-windup clamp of the integral action in yaw", 0.0, 1e13, low_open=False,
        default=DEFAULT_INTEGRAL_LIMIT_YAW_NM)
    wind_feedforward: bool = flag("cancel the wind force estimate (C6)", default=True)
    reference_feedforward: bool = flag("add M nu_d' + D nu_d from the reference model (C5)",
                                       default=True)

    @property
    def natural_frequencies_rad_per_s(self) -> Floats:
        """Omega of the PID: (surge, sway, yaw)."""
        return np.array([self.surge_natural_frequency_rad_per_s,
                         self.sway_natural_frequency_rad_per_s,
                         self.yaw_natural_frequency_rad_per_s])

    @property
    def dampings(self) -> Floats:
        """Zeta of the PID: (surge, sway, yaw)."""
        return np.array([self.surge_damping, self.sway_damping, self.yaw_damping])

    @property
    def integral_limits_b(self) -> Floats:
        """Clamp of |Ki R^T z| per body DOF: (N, N, N*m)."""
        return np.array([self.integral_limit_surge_N, self.integral_limit_sway_N,
                         self.integral_limit_yaw_Nm])


def controller_keys() -> tuple[str, ...]:
    """The keys a scenario's [controller] table may hold (edge units)."""
    return tuple(sorted(table_keys(DPControllerParams)))


def controller_from_table(table: dict[str, Any]) -> DPControllerParams:
    """Build :class:`DPControllerParams` from a scenario file's ``[controller]`` table.

    Keys are the field names, except angles, which are in degrees at the edge
    (``reference_max_yaw_rate_deg_per_s``); missing keys keep their default; unknown keys and
    bad values raise :class:`ParameterError` (field, unit, allowed range).
    """
    return DPControllerParams(**read_table(DPControllerParams, table, SECTION))


# --- gains ------------------------------------------------------------------------------------


def _readonly(x: Any, shape: tuple[int, ...], name: str, err: type[Exception]) -> Floats:
    try:
        a = np.array(x, dtype=float)  # a copy
    except (TypeError, ValueError):
        raise err(f"{name} must be an array of numbers of shape {shape}") from None
    if a.shape != shape:
        raise err(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise err(f"{name} must be finite, got {a.tolist()}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, slots=True)
class PIDGains:
    """PID gains (body frame, 3x3) and the model matrices used by the reference feed-forward."""

    Kp: Floats
    Kd: Floats
    Ki: Floats
    mass_matrix: Floats
    linear_damping: Floats

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _readonly(getattr(self, f.name), (3, 3),
                                                       f"gains.{f.name}", ParameterError))


def design_gains(mass_matrix: np.ndarray, linear_damping: np.ndarray,
                 p: DPControllerParams) -> PIDGains:
    """PID pole placement on the linear low-speed model M nu' + D nu = tau ([F21]).

    With Omega = diag(w_n), Z = diag(zeta) (surge, sway, yaw)::

        Kp = M Omega^2,   Kd = 2 M Z Omega - D,   Ki = Kp Omega / ratio   (ratio = 10: [F21])

    so that the closed loop M e'' + (D + Kd) e' + Kp e + Ki int(e) = 0 factors into
    M (e'' + 2 Z Omega e' + Omega^2 e + Omega^3/ratio int(e)) = 0: each DOF gets the poles of
    s^3 + 2 zeta w s^2 + w^2 s + w^3/ratio even for a non-diagonal (sway-yaw coupled) M. (Fossen's
    MSS writes Omega^2 M; the two agree for diagonal M.) Raises :class:`ParameterError` if M is
    not symmetric positive definite or a diagonal of Kd would be negative (the plant's own damping
    already exceeds the designed damping: raise w_n or zeta).
    """
    M = _readonly(mass_matrix, (3, 3), "mass_matrix", ParameterError)
    D = _readonly(linear_damping, (3, 3), "linear_damping", ParameterError)
    if not np.allclose(M, M.T, rtol=1e-9, atol=0.0):
        raise ParameterError("mass_matrix must be symmetric (M = M^T > 0, Fossen 2021 ch. 6)")
    if not np.all(np.linalg.eigvalsh(M) > 0.0):
        raise ParameterError("mass_matrix must be positive definite (kg, kg*m, kg*m^2)")
    W = np.diag(p.natural_frequencies_rad_per_s)
    Z = np.diag(p.dampings)
    Kp = M @ W @ W
    Kd = 2.0 * M @ Z @ W - D
    Ki = Kp @ W / p.integral_time_ratio
    dofs = ("surge", "sway", "yaw")
    for i in range(3):
        if Kd[i, i] < 0.0:
            raise ParameterError(
                f"{SECTION}.{dofs[i]}_natural_frequency_rad_per_s / {dofs[i]}_damping too low for "
                f"this plant: Kd[{i},{i}] = 2 zeta w_n M - D = {Kd[i, i]:.3g} < 0 "
                "(the linear damping alone exceeds the designed damping)"
            )
    return PIDGains(Kp, Kd, Ki, M, D)


# --- state ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DPControllerState:
    """Reference model (n frame) and integral state at the current DP tick (read-only arrays).

    ``setpoint_filtered_n`` is r_f of the prefilter (R2), ``integral_error_n`` the integral z of
    the n-frame pose error (m*s, m*s, rad*s) after the anti-windup clamp. Headings of the
    reference are continuous (not wrapped) between calls and shifted by whole turns to stay
    near [-pi, pi].
    """

    eta_d_n: Floats
    eta_d_dot_n: Floats
    eta_d_ddot_n: Floats
    setpoint_filtered_n: Floats
    integral_error_n: Floats

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _readonly(getattr(self, f.name), (3,),
                                                       f"state.{f.name}", InputError))


def initial_state(eta_n_now: np.ndarray) -> DPControllerState:
    """Reference at the current pose, at rest, with an empty integrator."""
    eta = _readonly(eta_n_now, (3,), "eta_n_now", InputError).copy()
    eta[2] = shortest_rotation(float(eta[2]))
    z = np.zeros(3)
    return DPControllerState(eta, z, z, eta, z)


# --- helpers ----------------------------------------------------------------------------------


def rotation_b_to_n(psi_rad: float) -> Floats:
    """R(psi) of the 3-DOF kinematics eta' = R(psi) nu (Fossen 2021, ch. 2)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ref_limits(p: DPControllerParams) -> tuple[Floats, Floats]:
    w = np.array([p.reference_position_natural_frequency_rad_per_s,
                  p.reference_position_natural_frequency_rad_per_s,
                  p.reference_heading_natural_frequency_rad_per_s])
    z = np.array([p.reference_position_damping, p.reference_position_damping,
                  p.reference_heading_damping])
    return w, z


@jitable
def _limit_acceleration(v: Floats, a: Floats, vmax: float, rmax: float) -> Floats:
    """(R4): at the velocity limit drop the part of the acceleration that points outward."""
    a = a.copy()
    speed2 = float(v[0] * v[0] + v[1] * v[1])
    if speed2 >= (vmax * (1.0 - 1e-9)) ** 2 and speed2 > 0.0:
        radial = float(v[0] * a[0] + v[1] * a[1])
        if radial > 0.0:
            a[0:2] -= radial / speed2 * v[0:2]
    if abs(v[2]) >= rmax * (1.0 - 1e-9) and v[2] * a[2] > 0.0:
        a[2] = 0.0
    return a


@jitable
def _project_velocity(v: Floats, vmax: float, rmax: float) -> Floats:
    v = v.copy()
    speed = math.hypot(float(v[0]), float(v[1]))
    if speed > vmax:
        v[0:2] *= vmax / speed
    v[2] = min(max(float(v[2]), -rmax), rmax)
    return v


@jitable
def _ref_rhs(y: Floats, r: Floats, w: Floats, z: Floats, vmax: float, rmax: float) -> Floats:
    """y = (r_f, eta_d, eta_d') stacked (9,): (R2), (R3), (R4)."""
    rf, x, v = y[0:3], y[3:6], y[6:9]
    a = w * w * (rf - x) - 2.0 * z * w * v
    a = _limit_acceleration(v, a, vmax, rmax)
    return np.concatenate((w * (r - rf), v, a))


def _reference_rk4(y: Floats, r: Floats, w: Floats, z: Floats, vmax: float, rmax: float,
                   h: float, n: int) -> Floats:
    """n classical RK4 steps of length h of (R2)-(R4), the velocity projected after each."""
    for _ in range(n):
        k1 = _ref_rhs(y, r, w, z, vmax, rmax)
        k2 = _ref_rhs(y + 0.5 * h * k1, r, w, z, vmax, rmax)
        k3 = _ref_rhs(y + 0.5 * h * k2, r, w, z, vmax, rmax)
        k4 = _ref_rhs(y + h * k3, r, w, z, vmax, rmax)
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        y[6:9] = _project_velocity(y[6:9], vmax, rmax)
    return y


_reference_rk4_compiled = cached_kernel(_reference_rk4)
"""The same function compiled: called at every outer tick, it was a fifth of a DP run's time
as numpy code on 9-vectors (docs/performance.md)."""


def _reference_step(state: DPControllerState, setpoint_n: Floats, dt_s: float,
                    p: DPControllerParams) -> tuple[Floats, Floats, Floats, Floats]:
    """Advance (R1)-(R4) by dt_s (RK4 substeps, setpoint held). Returns (eta_d, v, a, r_f)."""
    w, zeta = _ref_limits(p)
    vmax, rmax = p.reference_max_speed_m_per_s, p.reference_max_yaw_rate_rad_per_s
    r = setpoint_n.copy()
    # Shortest turn: the setpoint heading unwrapped relative to the reference heading.
    psi_d = float(state.eta_d_n[2])
    r[2] = psi_d + shortest_rotation(float(setpoint_n[2]) - psi_d)
    y = np.concatenate([state.setpoint_filtered_n, state.eta_d_n,
                        _project_velocity(state.eta_d_dot_n, vmax, rmax)])
    n = p.reference_substeps
    y = _reference_rk4_compiled(y, r, w, zeta, vmax, rmax, dt_s / n, n)
    a = _ref_rhs(y, r, w, zeta, vmax, rmax)[6:9]
    rf, x, v = y[0:3].copy(), y[3:6].copy(), y[6:9].copy()
    turns = round(float(x[2]) / _TWO_PI)
    if turns:
        x[2] -= turns * _TWO_PI
        rf[2] -= turns * _TWO_PI
    return x, v, a, rf


# --- the controller ---------------------------------------------------------------------------


def dp_update(
    state: DPControllerState,
    eta_n_meas: np.ndarray,
    nu_b_meas: np.ndarray,
    setpoint_n: np.ndarray,
    wind_feedforward_b_N: np.ndarray,
    dt_s: float,
    gains: PIDGains,
    p: DPControllerParams,
) -> tuple[DPControllerState, Floats]:
    """One DP tick: (C1)-(C6) with the reference at this tick, then (R1)-(R4) to the next.

    Arguments: the measured pose eta_n (m, m, rad) and body velocity nu_b (m/s, m/s, rad/s), the
    operator setpoint (north_m, east_m, heading_rad; any heading, the shortest turn is taken), the
    wind force estimate acting on the vessel in b (N, N, N*m; cancelled when
    ``p.wind_feedforward``), the DP period dt_s (s; ``DEFAULT_DP_PERIOD_S``). Returns the new state
    (reference at t + dt_s) and the commanded generalized force tau_cmd_b (N, N, N*m), held by the
    caller over the next period.
    """
    eta = _readonly(eta_n_meas, (3,), "eta_n_meas", InputError)
    nu = _readonly(nu_b_meas, (3,), "nu_b_meas", InputError)
    sp = _readonly(setpoint_n, (3,), "setpoint_n", InputError)
    wind = _readonly(wind_feedforward_b_N, (3,), "wind_feedforward_b_N", InputError)
    if isinstance(dt_s, bool) or not isinstance(dt_s, numbers.Real) \
            or not math.isfinite(dt_s) or not dt_s > 0.0:
        raise InputError(f"dt_s = {dt_s!r} s is out of range: allowed 0 < x (finite)")
    dt = float(dt_s)

    # (C1) pose error in n, heading by the shortest angle; (C2) desired body velocity/accel.
    e = eta - state.eta_d_n
    e[2] = shortest_rotation(float(e[2]))
    R = rotation_b_to_n(float(eta[2]))
    Rt = R.T
    nu_d = Rt @ state.eta_d_dot_n
    nu_d_dot = Rt @ state.eta_d_ddot_n - float(state.eta_d_dot_n[2]) * (_S @ nu_d)

    # (C3) integral with clamping anti-windup on the body-frame integral action.
    z = state.integral_error_n + dt * e
    tau_i = gains.Ki @ (Rt @ z)
    limits = p.integral_limits_b
    if np.any(np.abs(tau_i) > limits):
        tau_i = np.clip(tau_i, -limits, limits)
        z = R @ (np.linalg.pinv(gains.Ki) @ tau_i)
        tau_i = gains.Ki @ (Rt @ z)

    # (C4) nonlinear PID, (C5) reference feed-forward, (C6) wind feed-forward.
    tau = -gains.Kp @ (Rt @ e) - gains.Kd @ (nu - nu_d) - tau_i
    if p.reference_feedforward:
        tau = tau + gains.mass_matrix @ nu_d_dot + gains.linear_damping @ nu_d
    if p.wind_feedforward:
        tau = tau - wind

    eta_d, eta_d_dot, eta_d_ddot, rf = _reference_step(state, sp, dt, p)
    new_state = DPControllerState(eta_d, eta_d_dot, eta_d_ddot, rf, z)
    if not np.all(np.isfinite(tau)):
        raise InputError("dp_update: the commanded force is not finite (inputs too large)")
    return new_state, tau


def add_measurement_noise(
    eta_n: np.ndarray,
    nu_b: np.ndarray,
    rng: np.random.Generator,
    position_std_m: float,
    heading_std_rad: float,
    velocity_std_m_per_s: float = 0.0,
    yaw_rate_std_rad_per_s: float = 0.0,
) -> tuple[Floats, Floats]:
    """White Gaussian noise on a measured pose and velocity; new arrays, inputs untouched.

    Standard deviations: position (m, north and east each), heading (rad), velocity (m/s, u and
    v each) and yaw rate (rad/s); the velocity ones default to 0 (a position-reference system
    and gyro only).
    """
    stds = {"position_std_m": position_std_m, "heading_std_rad": heading_std_rad,
            "velocity_std_m_per_s": velocity_std_m_per_s,
            "yaw_rate_std_rad_per_s": yaw_rate_std_rad_per_s}
    for name, s in stds.items():
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) \
                or s < 0.0:
            raise ParameterError(f"{name} = {s!r} is out of range: allowed 0 <= x (finite)")
    eta = np.array(_readonly(eta_n, (3,), "eta_n", InputError))
    nu = np.array(_readonly(nu_b, (3,), "nu_b", InputError))
    eta = eta + rng.normal(0.0, 1.0, 3) * np.array([position_std_m, position_std_m,
                                                    heading_std_rad])
    nu = nu + rng.normal(0.0, 1.0, 3) * np.array([velocity_std_m_per_s, velocity_std_m_per_s,
                                                  yaw_rate_std_rad_per_s])
    return eta, nu
