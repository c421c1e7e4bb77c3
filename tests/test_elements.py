"""The physical elements of the slewing chain against exact solutions (eqs. 1-3, 6, 11-12, 15-19).

Where a closed-form solution needs a simpler machine, the test builds a variant of a reference set
with ``dataclasses.replace`` (through the ``with_section`` fixture) and says why.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.params import SlewingParams
from azimuthsim.slewing import gear, motors, pressure, pump
from azimuthsim.slewing.pd_controller import Gains, scheduled_gains, swash_command
from azimuthsim.slewing.plant import (
    REST,
    PlantState,
    derivatives,
    flows,
    plant_constants,
    rk4_advance,
)
from azimuthsim.slewing.swash_plate import saturate, swash_rate

WithSection = Callable[..., SlewingParams]


def integrate(
    p: SlewingParams, swash_command_rad: float, load_torque_Nm: float, duration_s: float, *,
    healthy: int | None = None, period_s: float = 0.01, substeps: int = 4,
    x0: PlantState = REST,
) -> np.ndarray:
    """States (N+1, 4) of the open-loop plant with a constant swash command and load torque."""
    n = p.motor.motors_installed if healthy is None else healthy
    c = plant_constants(p)
    disp = p.total_displacement_m3_per_rad(n)
    steps = round(duration_s / period_s)
    out = np.empty((steps + 1, 4))
    x = x0
    out[0] = x
    for k in range(steps):
        x = rk4_advance(x, swash_command_rad, load_torque_Nm, disp, c, period_s, substeps)
        out[k + 1] = x
    return out


# --------------------------------------------------------------------------- swash plate (16)


@pytest.mark.parametrize("fraction", [0.5, -0.8, 1.0])
def test_swash_lag_is_the_exact_first_order_response(
    paper_params: SlewingParams, fraction: float
) -> None:
    # Eq. (16): T1 alpha' + alpha = alpha_d, from rest: alpha(t) = alpha_d (1 - exp(-t/T1)).
    # The swash state does not depend on p or omega, so the rest of the plant can do what it likes.
    T1 = paper_params.pump.swash_time_constant_s
    alpha_d = fraction * paper_params.pump.swash_limit_rad
    period, substeps = 0.01, 8
    states = integrate(paper_params, alpha_d, 0.0, 0.5, period_s=period, substeps=substeps)
    t = period * np.arange(states.shape[0])
    exact = alpha_d * (1.0 - np.exp(-t / T1))
    # RK4 on x' = -x/T1 has a relative error per step of ~ z^5/120, z = h/T1 = 0.033 here, so
    # the accumulated error is far below 1e-7 of the command.
    np.testing.assert_allclose(states[:, 0], exact, rtol=0, atol=1e-7 * abs(alpha_d))
    # first-order lag: monotone approach, never past the command
    assert np.all(np.diff(states[:, 0]) * np.sign(alpha_d) >= 0)
    assert np.all(np.abs(states[:, 0]) <= abs(alpha_d) * (1 + 1e-12))


def test_swash_rate_is_eq_16() -> None:
    assert swash_rate(0.01, 0.03, 0.04) == pytest.approx((0.03 - 0.01) / 0.04, rel=1e-15)
    assert swash_rate(0.02, 0.02, 0.04) == 0.0


@given(st.floats(-1e3, 1e3), st.floats(0.0, 1e3))
def test_saturate_clips_symmetrically(value: float, limit: float) -> None:
    out = saturate(value, limit)
    assert -limit <= out <= limit
    assert saturate(-value, limit) == -out
    if abs(value) <= limit:
        assert out == value


# --------------------------------------------------------------------------- pump (2, 17)


def test_pump_flow_is_linear_in_swash_below_the_limit(paper_params: SlewingParams) -> None:
    c = plant_constants(paper_params)
    # eq. (17): Q_p = n_p k_p alpha with k_p = D_p,max / alpha_max
    kp = paper_params.pump.max_displacement_m3_per_rad / paper_params.pump.swash_limit_rad
    alpha = 0.3 * paper_params.pump.swash_limit_rad
    q = pump.commanded_flow(alpha, c.pump_speed_rad_per_s, c.pump_gain_m3_per_rad2,
                            c.flow_limit_m3_per_s)
    assert q == pytest.approx(paper_params.pump.speed_rad_per_s * kp * alpha, rel=1e-14)
    assert q < paper_params.pump.flow_limit_m3_per_s


@given(swash_fraction=st.floats(-1.0, 1.0))
def test_pump_flow_saturates_at_the_flow_limit(
    paper_params: SlewingParams, swash_fraction: float
) -> None:
    p = paper_params
    c = plant_constants(p)
    alpha = swash_fraction * p.pump.swash_limit_rad
    q = pump.commanded_flow(alpha, c.pump_speed_rad_per_s, c.pump_gain_m3_per_rad2,
                            c.flow_limit_m3_per_s)
    linear = p.pump.speed_rad_per_s * p.pump.max_displacement_m3_per_rad * swash_fraction
    assert abs(q) <= p.pump.flow_limit_m3_per_s
    assert q == pytest.approx(math.copysign(min(abs(linear), p.pump.flow_limit_m3_per_s), linear),
                              rel=1e-12, abs=1e-18)


def test_full_swash_hits_the_flow_limit(paper_params: SlewingParams) -> None:
    # the shipped flow limit (163 L/min) is below the full-stroke flow n_p D_p,max (~270 L/min)
    p = paper_params
    assert p.pump.flow_limit_m3_per_s < p.full_stroke_flow_m3_per_s
    c = plant_constants(p)
    for sign in (1.0, -1.0):
        f = flows(sign * p.pump.swash_limit_rad, 0.0, 0.0, 1.2e-5, c)
        assert f.pump_delivery_m3_per_s == sign * p.pump.flow_limit_m3_per_s
        assert f.chamber_inflow_m3_per_s == sign * p.pump.flow_limit_m3_per_s


P_MAX = 21e6


@pytest.mark.parametrize(
    ("command", "holding", "p", "expected"),
    [
        # below the limit the command passes, whatever the holding flow
        (1e-3, 2e-4, 0.5 * P_MAX, 1e-3),
        (-1e-3, 2e-4, -0.5 * P_MAX, -1e-3),
        # at +p_max, pushing more than the holding flow: only the holding flow enters (dp/dt = 0)
        (1e-3, 2e-4, P_MAX, 2e-4),
        (1e-3, -5e-4, P_MAX, -5e-4),  # over-running motor: relief by-passes the difference
        # at +p_max with less than the holding flow: the pressure may fall, command passes
        (1e-4, 2e-4, P_MAX, 1e-4),
        (-1e-3, 2e-4, P_MAX, -1e-3),
        # mirror image at -p_max
        (-1e-3, -2e-4, -P_MAX, -2e-4),
        (-1e-4, -2e-4, -P_MAX, -1e-4),
        (1e-3, -2e-4, -P_MAX, 1e-3),
        # beyond the limit (inside an RK4 stage) the same logic holds
        (1e-3, 2e-4, 1.1 * P_MAX, 2e-4),
    ],
)
def test_cut_off_flow_cases(command: float, holding: float, p: float, expected: float) -> None:
    assert pump.cut_off_flow(command, holding, p, P_MAX) == expected


def test_delivered_flow_cases() -> None:
    # cut-off de-strokes a pump pushing against its own pressure: it delivers what enters
    assert pump.delivered_flow(1e-3, 2e-4, P_MAX) == 2e-4
    assert pump.delivered_flow(-1e-3, -2e-4, -P_MAX) == -2e-4
    # unchanged command: delivers the command
    assert pump.delivered_flow(1e-3, 1e-3, 0.3 * P_MAX) == 1e-3
    # relief valve by-passes an over-running motor: the pump delivers its own command
    assert pump.delivered_flow(-1e-3, 2e-4, P_MAX) == -1e-3


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_cut_off_never_strokes_the_pump_past_zero(sign: float) -> None:
    # Pump pushing at +p_max while the load drives the motor backwards: the chamber's holding
    # flow is negative (oil comes back from the motor, the relief valve passes it). A pressure
    # cut-off de-strokes the pump towards zero; it cannot turn it into a motor at full pressure,
    # so what the pump delivers lies between zero and its command.
    command, holding = sign * 1e-3, -sign * 5e-4
    chamber = pump.cut_off_flow(command, holding, sign * P_MAX, P_MAX)
    assert chamber == holding  # dp/dt = 0 at the limit
    delivered = pump.delivered_flow(command, chamber, sign * P_MAX)
    assert 0.0 <= delivered * sign <= abs(command)


# --------------------------------------------------------------------------- chamber (1, 3)


def test_pressure_rate_is_eq_3() -> None:
    beta, V0, Ct, D = 7e8, 0.38e-3, 2e-12, 1.2e-5
    p, w, q = 5e6, 40.0, 1e-3
    hold = pressure.holding_flow(p, w, D, Ct)
    assert hold == pytest.approx(Ct * p + D * w, rel=1e-15)
    # (V0/beta) dp/dt = Q - C_t p - D omega
    assert pressure.pressure_rate(q, hold, V0, beta) == pytest.approx(
        beta / V0 * (q - Ct * p - D * w), rel=1e-12
    )


def test_steady_flow_and_torque_balance_with_leakage(
    physical_params: SlewingParams, with_section: WithSection
) -> None:
    # Constant swash, no load, no Coulomb friction (C_f = 0): the steady state solves the two
    # linear balances  Q_p = C_t p + D omega  (eq. 3, dp/dt = 0)  and  p D = B omega  (eq. 6).
    # Leakage and damping are raised so that both terms of each balance matter
    # (C_t B / D^2 ~ 0.7), and V_0 is raised 100x so that the (p, omega) mode is well damped
    # (eigenvalues ~ -11.6 +- 9j 1/s): after 6 s the transient is ~ e^-70 of the step.
    p = with_section(physical_params, "motor", coulomb_friction_coefficient=0.0,
                     viscous_damping_Nm_s_per_rad=0.1)
    p = with_section(p, "circuit", leakage_coefficient_m3_per_s_per_Pa=1e-9,
                     chamber_volume_m3=100 * physical_params.circuit.chamber_volume_m3)
    D = p.total_displacement_m3_per_rad(6)
    B, Ct = p.motor.viscous_damping_Nm_s_per_rad, p.circuit.leakage_coefficient_m3_per_s_per_Pa
    alpha_d = 0.5 * p.pump.swash_limit_rad
    q_pump = p.pump.speed_rad_per_s * p.pump.max_displacement_m3_per_rad * 0.5  # eq. (17)
    assert q_pump < p.pump.flow_limit_m3_per_s  # the flow limiter stays out of it
    p_ss, w_ss = np.linalg.solve(np.array([[Ct, D], [D, -B]]), np.array([q_pump, 0.0]))
    assert 0 < p_ss < p.circuit.pressure_limit_Pa  # and so does the pressure limiter
    assert Ct * p_ss > 0.3 * q_pump  # leakage takes a real share of the flow

    states = integrate(p, alpha_d, 0.0, 6.0)
    a, pr, w, _ = states[-1]
    assert a == pytest.approx(alpha_d, rel=1e-12)
    assert pr == pytest.approx(p_ss, rel=1e-9)
    assert w == pytest.approx(w_ss, rel=1e-9)
    # the motor angle then grows at exactly omega_ss
    assert (states[-1, 3] - states[-101, 3]) / 1.0 == pytest.approx(w_ss, rel=1e-9)


@pytest.mark.parametrize("healthy", [6, 3])
def test_load_held_at_standstill_creeps_with_the_leakage(
    physical_params: SlewingParams, with_section: WithSection, healthy: int
) -> None:
    # Swash at zero (Q_p = 0) and a load torque T_L: the motor settles where the leakage is
    # replaced by the motor turning backwards, C_t p + D omega = 0, and p D = T_L + B omega.
    # C_f = 0 makes the balance linear. Decay rate of the hydraulic mode ~2 1/s: 25 s is e^-50.
    p = with_section(physical_params, "motor", coulomb_friction_coefficient=0.0)
    D = p.total_displacement_m3_per_rad(healthy)
    B, Ct = p.motor.viscous_damping_Nm_s_per_rad, p.circuit.leakage_coefficient_m3_per_s_per_Pa
    T_L = 0.5 * p.circuit.pressure_limit_Pa * 1.2e-5 * healthy / 6  # half of what p_max holds
    p_ss, w_ss = np.linalg.solve(np.array([[Ct, D], [D, -B]]), np.array([0.0, T_L]))
    assert w_ss < 0 < p_ss < p.circuit.pressure_limit_Pa
    states = integrate(p, 0.0, T_L, 25.0, healthy=healthy)
    assert states[-1, 1] == pytest.approx(p_ss, rel=1e-9)
    assert states[-1, 2] == pytest.approx(w_ss, rel=1e-6)
    # torque scales with the healthy count: the same pressure holds 1/6 of the torque per motor
    assert states[-1, 1] * D == pytest.approx(T_L + B * w_ss, rel=1e-9)


def test_pressure_limit_holds_against_an_overrunning_load(
    physical_params: SlewingParams, with_section: WithSection
) -> None:
    # Full swash against a load twice what p_max can hold: the pressure rises to the limit and
    # stays exactly there (ideal cut-off / relief, dp/dt = 0), the load drives the motor back,
    # and the speed settles where J omega' = 0: p_max D - B omega - T_L = 0.
    B = 2.0  # damping large enough for a moderate steady speed; J/B = 10 ms
    p = with_section(physical_params, "motor", coulomb_friction_coefficient=0.0,
                     viscous_damping_Nm_s_per_rad=B)
    p_max = p.circuit.pressure_limit_Pa
    D = p.total_displacement_m3_per_rad(6)
    T_L = 2.0 * p_max * D
    states = integrate(p, p.pump.swash_limit_rad, T_L, 1.0, substeps=16)
    assert np.all(np.abs(states[:, 1]) <= p_max)
    assert states[-1, 1] == pytest.approx(p_max, rel=1e-12)
    assert states[-1, 2] == pytest.approx((p_max * D - T_L) / B, rel=1e-9)
    assert states[-1, 2] < 0
    # the oil the motor pushes back passes the relief valve; the pump is de-stroked, not reversed
    a, pr, w, _ = states[-1]
    f = flows(a, pr, w, D, plant_constants(p))
    assert 0.0 <= f.pump_delivery_m3_per_s <= p.pump.flow_limit_m3_per_s


def test_pressure_limit_in_a_closed_loop_run(reference_params: SlewingParams) -> None:
    # A 180 deg step drives both sets to the limit; the limiter must never be exceeded.
    run = simulate_step(reference_params, StepScenario(target_rad=math.pi, duration_s=30.0,
                                                       optimize=False))
    p_max = reference_params.circuit.pressure_limit_Pa
    assert np.max(np.abs(run.pressure_Pa)) <= p_max
    assert np.max(np.abs(run.pressure_Pa)) == pytest.approx(p_max, rel=1e-9)  # reached
    assert np.max(np.abs(run.pump_flow_m3_per_s)) <= reference_params.pump.flow_limit_m3_per_s


def test_derivatives_at_rest_are_zero(paper_params: SlewingParams) -> None:
    # rest with no command and no load is an equilibrium of eqs. (16), (3), (6)
    c = plant_constants(paper_params)
    assert derivatives(0.0, 0.0, 0.0, 0.0, 0.0, 1.2e-5, c) == (0.0, 0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- motors (6)


settings_speed = st.floats(-1e3, 1e3, allow_nan=False)
settings_pressure = st.floats(-3e7, 3e7, allow_nan=False)


@given(settings_pressure, settings_speed)
def test_friction_is_odd_in_speed_and_even_in_pressure(p: float, w: float) -> None:
    args = (1.2e-5, 0.01, 0.3, 5.0, 0.0)
    f = motors.friction_torque(p, w, *args)
    assert motors.friction_torque(p, -w, *args) == pytest.approx(-f, rel=1e-15, abs=1e-300)
    assert motors.friction_torque(-p, w, *args) == f
    # always opposes the motion, and never more than viscous + full Coulomb
    assert f * w >= 0
    assert abs(f) <= 0.01 * abs(w) + 0.3 * abs(p) * 1.2e-5 * (1 + 1e-12)


def test_friction_approaches_eq_6_away_from_zero_speed() -> None:
    # far above the smoothing speed tanh -> sign: B omega + C_f |p| D sign(omega)
    p, D, B, Cf, ws = 1e7, 1.2e-5, 0.01, 0.3, 5.0
    w = 40 * ws  # tanh(40) = 1 - 4e-35
    assert motors.friction_torque(p, w, D, B, Cf, ws, 0.0) == pytest.approx(
        B * w + Cf * p * D, rel=1e-14)
    assert motors.friction_torque(p, 0.0, D, B, Cf, ws, 0.0) == 0.0
    # the constant bearing/seal term T_c adds with the sign of the motion, at any pressure
    Tc = 10.0
    assert motors.friction_torque(p, w, D, B, Cf, ws, Tc) == pytest.approx(
        B * w + Cf * p * D + Tc, rel=1e-14)
    assert motors.friction_torque(0.0, -w, D, B, Cf, ws, Tc) == pytest.approx(-B * w - Tc,
                                                                              rel=1e-14)
    assert motors.friction_torque(p, 0.0, D, B, Cf, ws, Tc) == 0.0


def test_torque_balance_is_eq_6() -> None:
    D, p = 1.2e-5, 1e7
    assert motors.theoretical_torque(p, D) == pytest.approx(120.0, rel=1e-15)
    # J omega' = T_g - T_f - T_L
    assert motors.angular_acceleration(120.0, 20.0, 40.0, 2.0) == pytest.approx(30.0)


@pytest.mark.parametrize("healthy", [6, 5, 3, 1])
def test_motor_torque_scales_with_the_healthy_count(
    paper_params: SlewingParams, healthy: int
) -> None:
    run = simulate_step(paper_params, StepScenario(target_rad=math.radians(30), duration_s=5.0,
                                                   optimize=False, healthy_motors=healthy))
    D_M = paper_params.motor.displacement_per_motor_m3_per_rad
    np.testing.assert_allclose(run.motor_torque_Nm, run.pressure_Pa * healthy * D_M,
                               rtol=1e-12, atol=0)
    assert np.max(np.abs(run.motor_torque_Nm)) > 0


def test_no_healthy_motor_builds_pressure_but_does_not_turn(paper_params: SlewingParams) -> None:
    run = simulate_step(paper_params, StepScenario(target_rad=math.radians(30), duration_s=5.0,
                                                   optimize=False, healthy_motors=0))
    assert np.all(run.azimuth_rad == 0.0)
    assert np.all(run.motor_torque_Nm == 0.0)
    assert np.max(run.pressure_Pa) == pytest.approx(paper_params.circuit.pressure_limit_Pa)


# --------------------------------------------------------------------------- gear (14, 15, 19)


@given(st.floats(1.0, 1e3), st.floats(1.0, 1e3))
def test_total_ratio_is_the_product(i1: float, i2: float) -> None:
    assert gear.total_reduction_ratio(i1, i2) == i1 * i2


@given(st.floats(-1e3, 1e3), st.floats(1.0, 1e5))
def test_gear_maps_are_inverse(azimuth: float, k: float) -> None:
    motor = gear.motor_angle_from_azimuth(azimuth, k)
    assert motor == azimuth * k  # eq. (14)
    assert gear.azimuth_from_motor_angle(motor, k) == pytest.approx(azimuth, rel=1e-15,
                                                                    abs=1e-300)  # eq. (15)


def test_one_azimuth_turn_is_k_motor_turns(paper_params: SlewingParams) -> None:
    k = paper_params.motor.gear_ratio
    assert gear.motor_angle_from_azimuth(2 * math.pi, k) == pytest.approx(695 * 2 * math.pi)
    assert gear.azimuth_from_motor_angle(695 * 2 * math.pi, k) == pytest.approx(2 * math.pi)


# --------------------------------------------------------------------------- PD (11, 12)


def test_gain_schedule_switches_at_the_threshold(paper_params: SlewingParams) -> None:
    c = paper_params.controller
    near = Gains(c.kp_near_rad_per_rad, c.kd_near_rad_s_per_rad)
    far = Gains(c.kp_far_rad_per_rad, c.kd_far_rad_s_per_rad)
    th = c.schedule_threshold_rad
    assert scheduled_gains(0.0, c) == near
    assert scheduled_gains(th, c) == near  # "<=" in eq. (12)
    assert scheduled_gains(-th, c) == near
    assert scheduled_gains(math.nextafter(th, 4.0), c) == far
    assert scheduled_gains(-math.nextafter(th, 4.0), c) == far


@given(st.floats(-1e4, 1e4), st.floats(-300.0, 300.0))
def test_pd_law_is_eq_11_saturated(error: float, speed: float) -> None:
    g = Gains(2e-5, 5e-6)
    limit = 0.04
    out = swash_command(error + 10.0, 10.0, speed, g, limit)
    raw = g.kp_rad_per_rad * error - g.kd_rad_s_per_rad * speed  # de/dt = -omega
    assert abs(out) <= limit
    assert out == pytest.approx(max(-limit, min(limit, raw)), rel=1e-9, abs=1e-15)
