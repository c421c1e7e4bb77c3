"""DP controller: reference model, heading wrap, pole placement, closed loop, feed-forward,
anti-windup, robustness and purity (azimuthsim.dp.dp_controller).

The closed-loop plant is the linear low-speed model of Fossen (2021, ch. 6/7)
M nu' + D nu = tau + tau_dist, eta' = R(psi) nu, of a ~140 m offshore construction vessel:
m = 1.2e7 kg, Iz = 1.5e10 kg m^2, added mass 10 % (surge), 80 % (sway), 50 % (yaw);
D = diag(1e5 N s/m, 5e5 N s/m, 1e9 N m s/rad). RK4 at 0.1 s, controller at 1 s (ZOH).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from azimuthsim.dp.dp_controller import (
    DEFAULT_DP_PERIOD_S,
    DPControllerParams,
    DPControllerState,
    PIDGains,
    add_measurement_noise,
    controller_from_table,
    design_gains,
    dp_update,
    initial_state,
    rotation_b_to_n,
)
from azimuthsim.errors import InputError, ParameterError
from azimuthsim.slewing.azimuth_optimizer import shortest_rotation

MASS_KG = 1.2e7
IZ_KG_M2 = 1.5e10
M_PLANT = np.diag([1.1 * MASS_KG, 1.8 * MASS_KG, 1.5 * IZ_KG_M2])
D_PLANT = np.diag([1.0e5, 5.0e5, 1.0e9])
PLANT_DT_S = 0.1
PLANT_SUBSTEPS = 10  # 10 x 0.1 s per 1 s DP tick
ZERO3 = np.zeros(3)

Vec = np.ndarray


def _rotation(psi: float) -> Vec:
    return rotation_b_to_n(psi)


def _reference_run(p: DPControllerParams, eta0: Vec, setpoint: Vec, ticks: int,
                   dt: float = 1.0) -> tuple[Vec, Vec]:
    """The reference model alone (measurement = the reference: no feedback involved)."""
    etas, vels, _ = _reference_run_acc(p, eta0, setpoint, ticks, dt)
    return etas, vels


def _reference_run_acc(p: DPControllerParams, eta0: Vec, setpoint: Vec, ticks: int,
                       dt: float = 1.0) -> tuple[Vec, Vec, Vec]:
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(eta0)
    etas, vels, accs = [s.eta_d_n], [s.eta_d_dot_n], [s.eta_d_ddot_n]
    for _ in range(ticks):
        s, _tau = dp_update(s, s.eta_d_n, ZERO3, setpoint, ZERO3, dt, g, p)
        etas.append(s.eta_d_n)
        vels.append(s.eta_d_dot_n)
        accs.append(s.eta_d_ddot_n)
    return np.array(etas), np.array(vels), np.array(accs)


def _closed_loop(
    p: DPControllerParams,
    setpoint: Callable[[float], Vec],
    duration_s: float,
    *,
    dist_n: Vec = ZERO3,
    wind_b: Vec = ZERO3,
    wind_estimate_b: Vec = ZERO3,
    eta0: Vec = ZERO3,
) -> tuple[Vec, Vec, Vec, DPControllerState, PIDGains]:
    """Plant at 0.1 s (RK4), DP at 1 s. dist_n: (F_N, F_E, N_z) constant in n; wind_b: in b."""
    g = design_gains(M_PLANT, D_PLANT, p)
    m_inv = 1.0 / np.diag(M_PLANT)
    d = np.diag(D_PLANT)
    x = np.concatenate([eta0, ZERO3])
    s = initial_state(eta0)
    ts, xs, taus = [0.0], [x.copy()], []

    def f(y: Vec, tau: Vec) -> Vec:
        c, sn = math.cos(y[2]), math.sin(y[2])
        u, v, r = y[3], y[4], y[5]
        fx = c * dist_n[0] + sn * dist_n[1]  # R^T F_n
        fy = -sn * dist_n[0] + c * dist_n[1]
        total = tau + wind_b + np.array([fx, fy, dist_n[2]])
        return np.array([c * u - sn * v, sn * u + c * v, r,
                         *(m_inv * (total - d * y[3:6]))])

    h = PLANT_DT_S
    for k in range(round(duration_s)):
        t = k * DEFAULT_DP_PERIOD_S
        s, tau = dp_update(s, x[:3], x[3:], setpoint(t), wind_estimate_b,
                           DEFAULT_DP_PERIOD_S, g, p)
        for _ in range(PLANT_SUBSTEPS):
            k1 = f(x, tau)
            k2 = f(x + 0.5 * h * k1, tau)
            k3 = f(x + 0.5 * h * k2, tau)
            k4 = f(x + h * k3, tau)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        ts.append(t + DEFAULT_DP_PERIOD_S)
        xs.append(x.copy())
        taus.append(tau)
    return np.array(ts), np.array(xs), np.array(taus), s, g


def _settling_time(t: Vec, err: Vec, tol: float) -> float:
    """First time after which |err| stays within tol."""
    outside = np.nonzero(np.abs(err) > tol)[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] + 1 >= t.size:
        return math.inf
    return float(t[outside[-1] + 1])


# --- reference model --------------------------------------------------------------------------


@pytest.mark.parametrize("zeta", [1.0, 1.5, 3.0])
def test_reference_step_no_overshoot_and_speed_limit(zeta: float) -> None:
    vmax = 0.2
    p = DPControllerParams(reference_position_damping=zeta, reference_max_speed_m_per_s=vmax,
                           reference_heading_damping=zeta)
    target = np.array([60.0, 80.0, 0.0])  # 100 m diagonal: saturates the speed
    etas, vels = _reference_run(p, ZERO3, target, 1800)
    speed = np.hypot(vels[:, 0], vels[:, 1])
    assert speed.max() <= vmax * (1 + 1e-9)
    assert speed.max() >= 0.999 * vmax  # the limit was actually reached
    assert etas[:, 0].max() <= 60.0 + 1e-9
    assert etas[:, 1].max() <= 80.0 + 1e-9
    assert np.all(np.diff(etas[:, 0]) >= -1e-12)  # monotone: no overshoot, no backtracking
    # straight line: north/east stay in the ratio 3:4
    assert np.allclose(etas[1:, 0] * 4.0, etas[1:, 1] * 3.0, atol=1e-9)
    assert np.allclose(etas[-1], target, atol=0.02)


@pytest.mark.parametrize("zeta", [1.0, 2.0])
def test_reference_small_step_unsaturated_no_overshoot(zeta: float) -> None:
    p = DPControllerParams(reference_position_damping=zeta, reference_heading_damping=zeta)
    target = np.array([1.0, 0.0, math.radians(5.0)])
    etas, vels = _reference_run(p, ZERO3, target, 1200)
    assert np.abs(vels[:, 0]).max() < p.reference_max_speed_m_per_s  # linear regime
    assert etas[:, 0].max() <= 1.0 + 1e-12
    assert etas[:, 2].max() <= math.radians(5.0) + 1e-12
    assert abs(etas[-1, 0] - 1.0) < 1e-3


def test_reference_matches_the_exact_linear_step_response() -> None:
    """Unsaturated, zeta = 1: (R1) is a triple pole at -w, so the step response is
    1 - exp(-w t) (1 + w t + (w t)^2 / 2); the RK4 substeps reproduce it."""
    p = DPControllerParams()
    w = p.reference_position_natural_frequency_rad_per_s
    etas, vels, accs = _reference_run_acc(p, ZERO3, np.array([2.0, 0.0, 0.0]), 300)
    wt = w * np.arange(301)
    exact = 2.0 * (1.0 - np.exp(-wt) * (1.0 + wt + wt**2 / 2.0))
    exact_v = 2.0 * w * np.exp(-wt) * wt**2 / 2.0
    exact_a = 2.0 * w**2 * np.exp(-wt) * (wt - wt**2 / 2.0)
    assert np.allclose(etas[:, 0], exact, atol=1e-8)
    assert np.allclose(vels[:, 0], exact_v, atol=1e-9)
    assert np.allclose(accs[:, 0], exact_a, atol=1e-10)


def test_reference_acceleration_is_zero_while_cruising_at_the_limit() -> None:
    """(R4) drops the outward acceleration at the speed limit: the reported eta_d'' is the one
    applied (what the model feed-forward uses), not a wound-up value."""
    vmax = 0.2
    p = DPControllerParams(reference_max_speed_m_per_s=vmax)
    _, vels, accs = _reference_run_acc(p, ZERO3, np.array([60.0, 80.0, 0.0]), 500)
    speed = np.hypot(vels[:, 0], vels[:, 1])
    cruising = speed >= vmax * (1 - 1e-12)
    assert cruising.sum() > 100
    assert np.abs(accs[cruising, :2]).max() < 1e-6


def test_reference_underdamped_overshoots() -> None:
    """The overshoot check detects overshoot (so the zeta >= 1 tests can fail)."""
    p = DPControllerParams(reference_position_damping=0.3)
    etas, _ = _reference_run(p, ZERO3, np.array([1.0, 0.0, 0.0]), 400)
    assert etas[:, 0].max() > 1.05


def test_reference_yaw_rate_limit() -> None:
    rmax = math.radians(0.3)
    p = DPControllerParams(reference_max_yaw_rate_rad_per_s=rmax)
    etas, vels = _reference_run(p, ZERO3, np.array([0.0, 0.0, math.radians(150.0)]), 900)
    assert np.abs(vels[:, 2]).max() <= rmax * (1 + 1e-9)
    assert np.abs(vels[:, 2]).max() >= 0.999 * rmax
    psi = np.unwrap(etas[:, 2])
    assert psi.max() <= math.radians(150.0) + 1e-9
    assert abs(psi[-1] - math.radians(150.0)) < math.radians(0.1)


@pytest.mark.parametrize("setpoint_deg", [10.0, 370.0, -350.0])
def test_heading_wrap_350_to_10_turns_plus_20(setpoint_deg: float) -> None:
    p = DPControllerParams()
    etas, _ = _reference_run(p, np.array([0.0, 0.0, math.radians(350.0)]),
                             np.array([0.0, 0.0, math.radians(setpoint_deg)]), 600)
    psi = np.unwrap(etas[:, 2])
    turn_deg = np.degrees(psi - psi[0])
    assert np.all(np.diff(turn_deg) >= -1e-9)  # only ever turns to starboard (+)
    assert turn_deg.max() <= 20.0 + 1e-9
    assert abs(turn_deg[-1] - 20.0) < 0.01
    assert abs(shortest_rotation(float(etas[-1, 2]) - math.radians(10.0))) < math.radians(0.01)
    assert np.all(np.abs(etas[:, 2]) <= math.pi + 1e-9)  # stored heading stays near [-pi, pi]


def test_heading_error_is_wrapped_in_pid() -> None:
    """Vessel at 359 deg, reference at 1 deg: the error is -2 deg, the yaw moment positive."""
    p = DPControllerParams()
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(np.array([0.0, 0.0, math.radians(1.0)]))
    _, tau = dp_update(s, np.array([0.0, 0.0, math.radians(359.0)]), ZERO3,
                       np.array([0.0, 0.0, math.radians(1.0)]), ZERO3, 1.0, g, p)
    e = math.radians(-2.0)
    expected = -(g.Kp[2, 2] * e + g.Ki[2, 2] * 1.0 * e)
    assert tau[2] > 0.0
    assert tau[2] == pytest.approx(expected, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-4 * math.pi, 4 * math.pi))
def test_reference_takes_shortest_turn(psi0: float, psi_sp: float) -> None:
    short = shortest_rotation(psi_sp - psi0)
    if abs(short) > math.pi - 0.05 or abs(short) < 1e-3:
        return  # ambiguous (near 180 deg) or no turn
    etas, _ = _reference_run(DPControllerParams(), np.array([0.0, 0.0, psi0]),
                             np.array([0.0, 0.0, psi_sp]), 30, dt=5.0)
    psi = np.unwrap(etas[:, 2])
    turned = float(psi[-1] - psi[0])
    assert math.copysign(1.0, turned) == math.copysign(1.0, short)
    assert abs(turned) <= abs(short) + 1e-9


# --- gains --------------------------------------------------------------------------------------


def test_design_gains_places_the_poles_with_coupled_mass() -> None:
    """Linear closed loop (R = I) has exactly the designed poles per DOF, even with sway-yaw
    coupling in M and D."""
    p = DPControllerParams(surge_natural_frequency_rad_per_s=0.05,
                           sway_natural_frequency_rad_per_s=0.06,
                           yaw_natural_frequency_rad_per_s=0.07,
                           surge_damping=0.8, sway_damping=1.0, yaw_damping=0.9)
    M = M_PLANT.copy()
    M[1, 2] = M[2, 1] = -3.0e8
    D = D_PLANT.copy()
    D[1, 2] = D[2, 1] = 2.0e6
    g = design_gains(M, D, p)
    assert np.allclose(g.Kp, M @ np.diag(p.natural_frequencies_rad_per_s) ** 2)
    Mi = np.linalg.inv(M)
    eye, zero = np.eye(3), np.zeros((3, 3))
    A = np.block([[zero, eye, zero], [zero, zero, eye],
                  [-Mi @ g.Ki, -Mi @ g.Kp, -Mi @ (D + g.Kd)]])
    got = np.sort_complex(np.linalg.eigvals(A))
    want = np.sort_complex(np.concatenate([
        np.roots([1.0, 2 * z * w, w * w, w**3 / p.integral_time_ratio])
        for w, z in zip(p.natural_frequencies_rad_per_s, p.dampings, strict=True)]))
    assert np.allclose(got, want, rtol=1e-6, atol=1e-9)
    assert np.all(got.real < 0)


def test_design_gains_rejects_bad_models() -> None:
    p = DPControllerParams()
    with pytest.raises(ParameterError, match="positive definite"):
        design_gains(np.diag([1.0, -1.0, 1.0]), D_PLANT, p)
    with pytest.raises(ParameterError, match="symmetric"):
        design_gains(M_PLANT + np.triu(np.ones((3, 3)), 1) * 1e6, D_PLANT, p)
    with pytest.raises(ParameterError, match="shape"):
        design_gains(np.eye(2), D_PLANT, p)
    slow = DPControllerParams(yaw_natural_frequency_rad_per_s=0.01)
    with pytest.raises(ParameterError, match=r"yaw_natural_frequency.*Kd\[2,2\]"):
        design_gains(M_PLANT, D_PLANT, slow)


# --- closed loop --------------------------------------------------------------------------------

HOLD_S = 1200.0  # station keeping under the disturbance before the move
MOVE = np.array([10.0, 0.0, math.radians(30.0)])
DISTURBANCE_N = np.array([5.0e4, -3.0e4, 2.0e6])  # current-like force (N, N, N m), fixed in n


def _move_setpoint(t: float) -> Vec:
    return ZERO3 if t < HOLD_S else MOVE


def test_closed_loop_move_and_turn_under_disturbance() -> None:
    p = DPControllerParams()
    t, x, taus, s, g = _closed_loop(p, _move_setpoint, 2 * HOLD_S, dist_n=DISTURBANCE_N)
    before = np.searchsorted(t, HOLD_S)
    # station keeping: the integrator has taken up the disturbance before the move
    assert np.abs(x[before, :2]).max() < 1e-3
    after = t >= HOLD_S
    ta, xa = t[after] - HOLD_S, x[after]
    ts_north = _settling_time(ta, xa[:, 0] - MOVE[0], 0.02 * MOVE[0])
    ts_psi = _settling_time(ta, np.degrees(xa[:, 2] - MOVE[2]), 0.02 * 30.0)
    print(f"\nsettling (2 %) after the move, with disturbance: north {ts_north:.0f} s, "
          f"heading {ts_psi:.0f} s; east excursion {np.abs(xa[:, 1]).max():.3f} m")
    assert ts_north < 300.0
    assert ts_psi < 300.0
    assert xa[:, 0].max() < MOVE[0] + 0.05  # essentially no overshoot
    # zero steady-state error (integral action) and at rest
    assert np.abs(x[-1, :2] - MOVE[:2]).max() < 1e-3
    assert abs(x[-1, 2] - MOVE[2]) < math.radians(1e-3)
    assert np.abs(x[-1, 3:]).max() < 1e-5
    # the integral action equals the disturbance in b
    psi = float(x[-1, 2])
    dist_b = _rotation(psi).T @ np.array([DISTURBANCE_N[0], DISTURBANCE_N[1], 0.0])
    dist_b[2] = DISTURBANCE_N[2]
    tau_i = g.Ki @ _rotation(psi).T @ s.integral_error_n
    assert np.allclose(tau_i, dist_b, rtol=1e-3)
    assert np.all(np.isfinite(taus))


def test_closed_loop_settling_without_disturbance_and_feedforward_effect() -> None:
    def step(_t: float) -> Vec:
        return MOVE

    with_ff = _closed_loop(DPControllerParams(), step, 600.0)
    without = _closed_loop(DPControllerParams(reference_feedforward=False), step, 600.0)
    out = []
    for t, x, *_ in (with_ff, without):
        out.append((_settling_time(t, x[:, 0] - MOVE[0], 0.2),
                    _settling_time(t, np.degrees(x[:, 2] - MOVE[2]), 0.6),
                    x[:, 0].max() - MOVE[0], np.degrees(x[:, 2].max() - MOVE[2])))
    print(f"\nno disturbance, reference feed-forward on: north {out[0][0]:.0f} s, heading "
          f"{out[0][1]:.0f} s; off: north {out[1][0]:.0f} s, heading {out[1][1]:.0f} s "
          f"(overshoot {out[1][2]:.3f} m, {out[1][3]:.2f} deg)")
    assert out[0][0] < 250.0
    assert out[0][1] < 250.0
    assert out[0][2] < 1e-3  # with the model feed-forward the vessel follows the reference
    assert out[0][3] < 1e-3
    assert out[1][3] > 10 * max(out[0][3], 1e-6)  # the feed-forward matters


def test_wind_feedforward_cancels_known_wind() -> None:
    wind_b = np.array([8.0e4, 1.2e5, -4.0e6])
    eta0 = np.array([3.0, -2.0, math.radians(40.0)])

    def hold(_t: float) -> Vec:
        return eta0

    _, x, _, s, g = _closed_loop(DPControllerParams(), hold, 900.0, wind_b=wind_b,
                                 wind_estimate_b=wind_b, eta0=eta0)
    assert np.abs(s.integral_error_n).max() < 1e-9  # nothing left for the integrator
    assert np.abs(x[:, :3] - eta0).max() < 1e-9
    # without the feed-forward the integrator has to carry the wind instead
    _, x, _, s, g = _closed_loop(DPControllerParams(wind_feedforward=False), hold, 900.0,
                                 wind_b=wind_b, wind_estimate_b=wind_b, eta0=eta0)
    tau_i = g.Ki @ _rotation(float(x[-1, 2])).T @ s.integral_error_n
    assert np.allclose(tau_i, wind_b, rtol=0.05)


def test_wind_feedforward_sign_is_cancellation() -> None:
    p = DPControllerParams()
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(ZERO3)
    wind = np.array([1.0e5, -2.0e5, 3.0e6])
    _, tau = dp_update(s, ZERO3, ZERO3, ZERO3, wind, 1.0, g, p)
    assert np.array_equal(tau, -wind)
    _, tau = dp_update(s, ZERO3, ZERO3, ZERO3, wind, 1.0, g,
                       DPControllerParams(wind_feedforward=False))
    assert np.array_equal(tau, ZERO3)


# --- anti-windup --------------------------------------------------------------------------------


def test_integrator_clamp_and_immediate_unwind() -> None:
    p = DPControllerParams(integral_limit_surge_N=2.0e5, integral_limit_sway_N=1.0e5,
                           integral_limit_yaw_Nm=5.0e6)
    g = design_gains(M_PLANT, D_PLANT, p)
    limits = p.integral_limits_b
    s = initial_state(ZERO3)
    meas = np.array([40.0, -25.0, math.radians(20.0)])  # held off the reference
    for _ in range(3000):
        s, tau = dp_update(s, meas, ZERO3, ZERO3, ZERO3, 1.0, g, p)
    R = _rotation(float(meas[2]))
    tau_i = g.Ki @ R.T @ s.integral_error_n
    assert np.all(np.abs(tau_i) <= limits * (1 + 1e-9))
    assert np.abs(tau_i).max() / limits[np.argmax(np.abs(tau_i) / limits)] > 0.999
    e = meas - s.eta_d_n
    e[2] = shortest_rotation(float(e[2]))
    # the output uses exactly the clamped integral action
    assert np.allclose(tau, -g.Kp @ R.T @ e - tau_i, rtol=1e-9)
    # reversing the position error unwinds at once: per DOF (Ki diagonal here) the new action
    # is clip(old + Ki R^T dt e), i.e. nothing was stored beyond the clamp
    back = np.array([-meas[0], -meas[1], meas[2]])
    s1, _ = dp_update(s, back, ZERO3, ZERO3, ZERO3, 1.0, g, p)
    tau_i1 = g.Ki @ R.T @ s1.integral_error_n
    expected = np.clip(tau_i + g.Ki @ R.T @ (back - s.eta_d_n), -limits, limits)
    assert np.allclose(tau_i1, expected, rtol=1e-9, atol=1e-6)
    assert np.all(np.abs(tau_i1[:2]) < np.abs(tau_i[:2]))
    # without the clamp the same run winds far beyond the limits (the clamp did the work)
    loose = DPControllerParams(integral_limit_surge_N=1e10, integral_limit_sway_N=1e10,
                               integral_limit_yaw_Nm=1e13)
    s2 = initial_state(ZERO3)
    for _ in range(3000):
        s2, _ = dp_update(s2, meas, ZERO3, ZERO3, ZERO3, 1.0, g, loose)
    assert np.abs(g.Ki @ R.T @ s2.integral_error_n).max() > 10 * limits.max()


def test_zero_integral_limit_disables_integral_action() -> None:
    p = DPControllerParams(integral_limit_surge_N=0.0, integral_limit_sway_N=0.0,
                           integral_limit_yaw_Nm=0.0)
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(ZERO3)
    for _ in range(5):
        s, _ = dp_update(s, np.array([1.0, 2.0, 0.1]), ZERO3, ZERO3, ZERO3, 1.0, g, p)
    assert np.allclose(s.integral_error_n, 0.0, atol=1e-12)


# --- robustness and purity ----------------------------------------------------------------------


def test_zero_inputs_give_zero_output() -> None:
    p = DPControllerParams()
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(ZERO3)
    for _ in range(10):
        s, tau = dp_update(s, ZERO3, ZERO3, ZERO3, ZERO3, 1.0, g, p)
        assert np.array_equal(tau, ZERO3)
    for a in (s.eta_d_n, s.eta_d_dot_n, s.eta_d_ddot_n, s.setpoint_filtered_n,
              s.integral_error_n):
        assert np.array_equal(a, ZERO3)


def test_huge_inputs_stay_finite() -> None:
    p = DPControllerParams()
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(np.array([-1e9, 1e9, 1e5]))
    for _ in range(200):
        s, tau = dp_update(s, np.array([-1e9, 1e9, -1e5]), np.array([1e3, -1e3, 10.0]),
                           np.array([1e9, -1e9, 1e6]), np.array([1e9, -1e9, 1e12]),
                           DEFAULT_DP_PERIOD_S, g, p)
        assert np.all(np.isfinite(tau))
    for a in (s.eta_d_n, s.eta_d_dot_n, s.eta_d_ddot_n, s.setpoint_filtered_n,
              s.integral_error_n):
        assert np.all(np.isfinite(a))
    assert math.hypot(*s.eta_d_dot_n[:2]) <= p.reference_max_speed_m_per_s * (1 + 1e-9)
    assert abs(s.eta_d_dot_n[2]) <= p.reference_max_yaw_rate_rad_per_s * (1 + 1e-9)
    # a tiny period works too
    s, tau = dp_update(s, ZERO3, ZERO3, ZERO3, ZERO3, 1e-9, g, p)
    assert np.all(np.isfinite(tau))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_are_rejected(bad: float) -> None:
    p = DPControllerParams()
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(ZERO3)
    with pytest.raises(InputError, match="eta_n_meas"):
        dp_update(s, np.array([0.0, bad, 0.0]), ZERO3, ZERO3, ZERO3, 1.0, g, p)
    with pytest.raises(InputError, match="setpoint_n"):
        dp_update(s, ZERO3, ZERO3, np.array([bad, 0.0, 0.0]), ZERO3, 1.0, g, p)
    with pytest.raises(InputError, match="dt_s"):
        dp_update(s, ZERO3, ZERO3, ZERO3, ZERO3, bad, g, p)
    with pytest.raises(InputError, match="dt_s"):
        dp_update(s, ZERO3, ZERO3, ZERO3, ZERO3, 0.0, g, p)
    with pytest.raises(InputError, match="shape"):
        dp_update(s, np.zeros(2), ZERO3, ZERO3, ZERO3, 1.0, g, p)


def test_dp_update_does_not_mutate_inputs() -> None:
    p = DPControllerParams()
    g = design_gains(M_PLANT, D_PLANT, p)
    s = initial_state(np.array([1.0, 2.0, 0.5]))
    s, _ = dp_update(s, np.array([1.5, 2.5, 0.6]), np.array([0.1, 0.0, 0.001]),
                     np.array([10.0, 20.0, 2.0]), np.array([1e4, 2e4, 3e5]), 1.0, g, p)
    args = [np.array([1.2, 2.1, 0.55]), np.array([0.05, -0.02, 0.002]),
            np.array([10.0, 20.0, 2.0]), np.array([1e4, 2e4, 3e5])]
    copies = [a.copy() for a in args]
    state_copy = [a.copy() for a in (s.eta_d_n, s.eta_d_dot_n, s.eta_d_ddot_n,
                                     s.setpoint_filtered_n, s.integral_error_n)]
    gains_copy = [g.Kp.copy(), g.Kd.copy(), g.Ki.copy()]
    s_new, tau = dp_update(s, args[0], args[1], args[2], args[3], 1.0, g, p)
    for a, c in zip(args, copies, strict=True):
        assert np.array_equal(a, c)
    for a, c in zip((s.eta_d_n, s.eta_d_dot_n, s.eta_d_ddot_n, s.setpoint_filtered_n,
                     s.integral_error_n), state_copy, strict=True):
        assert np.array_equal(a, c)
    for a, c in zip((g.Kp, g.Kd, g.Ki), gains_copy, strict=True):
        assert np.array_equal(a, c)
    assert s_new is not s
    assert not np.array_equal(s_new.eta_d_n, s.eta_d_n)
    with pytest.raises(ValueError):
        s.eta_d_n[0] = 99.0  # the state's arrays are read-only
    # the output is the caller's own array; the same call gives the same answer
    tau_orig = tau.copy()
    tau[0] += 1.0
    s_again, tau_again = dp_update(s, args[0], args[1], args[2], args[3], 1.0, g, p)
    assert np.array_equal(s_again.eta_d_n, s_new.eta_d_n)
    assert np.array_equal(tau_again, tau_orig)


def test_initial_state_is_at_rest_at_the_pose() -> None:
    s = initial_state(np.array([5.0, -3.0, math.radians(370.0)]))
    assert np.allclose(s.eta_d_n, [5.0, -3.0, math.radians(10.0)])
    assert np.allclose(s.setpoint_filtered_n, s.eta_d_n)
    for a in (s.eta_d_dot_n, s.eta_d_ddot_n, s.integral_error_n):
        assert np.array_equal(a, ZERO3)
    with pytest.raises(InputError):
        initial_state(np.array([0.0, math.nan, 0.0]))


# --- parameters ---------------------------------------------------------------------------------


def test_defaults_and_bandwidth() -> None:
    p = DPControllerParams()
    w, z = p.natural_frequencies_rad_per_s, p.dampings
    # Fossen's bandwidth of the PD loop: w_b = w_n sqrt(1 - 2 z^2 + sqrt(4 z^4 - 4 z^2 + 2))
    wb = w * np.sqrt(1 - 2 * z**2 + np.sqrt(4 * z**4 - 4 * z**2 + 2))
    assert np.all((wb >= 0.03) & (wb <= 0.06))
    assert p.reference_position_natural_frequency_rad_per_s < w.min()  # reference slower
    assert p.reference_position_damping >= 1.0
    assert p.reference_max_yaw_rate_rad_per_s == pytest.approx(math.radians(0.5))


def test_params_validation_messages() -> None:
    with pytest.raises(ParameterError, match=r"controller\.surge_damping.*allowed 0 < x"):
        DPControllerParams(surge_damping=0.0)
    with pytest.raises(ParameterError, match=r"rad/s.*out of range"):
        DPControllerParams(yaw_natural_frequency_rad_per_s=-0.1)
    with pytest.raises(ParameterError, match="integer"):
        DPControllerParams(reference_substeps=2.5)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="true or false"):
        DPControllerParams(wind_feedforward=1)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="finite"):
        DPControllerParams(integral_limit_yaw_Nm=math.inf)


def test_controller_from_table() -> None:
    assert controller_from_table({}) == DPControllerParams()
    p = controller_from_table({"reference_max_yaw_rate_deg_per_s": 0.25,
                               "surge_natural_frequency_rad_per_s": 0.05,
                               "wind_feedforward": False, "reference_substeps": 8})
    assert p.reference_max_yaw_rate_rad_per_s == pytest.approx(math.radians(0.25))
    assert p.surge_natural_frequency_rad_per_s == 0.05
    assert p.wind_feedforward is False
    assert p.reference_substeps == 8
    with pytest.raises(ParameterError, match=r"unknown key controller\.kp_typo"):
        controller_from_table({"kp_typo": 1.0})
    with pytest.raises(ParameterError, match="unknown key"):  # SI angle keys: edge only
        controller_from_table({"reference_max_yaw_rate_rad_per_s": 0.01})
    with pytest.raises(ParameterError, match=r"deg_per_s = -1 deg/s is out of range"):
        controller_from_table({"reference_max_yaw_rate_deg_per_s": -1})
    with pytest.raises(ParameterError, match=r"must be a number \(deg/s\)"):
        controller_from_table({"reference_max_yaw_rate_deg_per_s": "fast"})
    with pytest.raises(ParameterError, match="must be a number"):
        controller_from_table({"sway_damping": "high"})
    with pytest.raises(ParameterError, match="table"):
        controller_from_table([1, 2])  # type: ignore[arg-type]


# --- measurement noise --------------------------------------------------------------------------


def test_add_measurement_noise() -> None:
    eta, nu = np.array([1.0, 2.0, 0.3]), np.array([0.1, 0.2, 0.01])
    eta_c, nu_c = eta.copy(), nu.copy()
    rng = np.random.default_rng(7)
    e0, n0 = add_measurement_noise(eta, nu, rng, 0.0, 0.0, 0.0, 0.0)
    assert np.array_equal(e0, eta) and np.array_equal(n0, nu)
    assert e0 is not eta and n0 is not nu
    samples = [add_measurement_noise(eta, nu, rng, 0.5, 0.01, 0.05, 0.001) for _ in range(4000)]
    es = np.array([s[0] for s in samples])
    ns = np.array([s[1] for s in samples])
    assert np.allclose(es.std(axis=0), [0.5, 0.5, 0.01], rtol=0.08)
    assert np.allclose(ns.std(axis=0), [0.05, 0.05, 0.001], rtol=0.08)
    assert np.allclose(es.mean(axis=0), eta, atol=0.05)
    assert np.array_equal(eta, eta_c) and np.array_equal(nu, nu_c)
    e1, n1 = add_measurement_noise(eta, nu, rng, 0.5, 0.01)  # velocity noise defaults to 0
    assert np.array_equal(n1, nu) and not np.array_equal(e1, eta)
    with pytest.raises(ParameterError, match="position_std_m"):
        add_measurement_noise(eta, nu, rng, -1.0, 0.0, 0.0, 0.0)
