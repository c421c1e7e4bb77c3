"""Loads on the slewing in DP, forbidden sectors in motion, the allocation's slew window, shaft
power, and the slewing set one flag away (issue: a real FS-3510 in the DP loop)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.dp.kernels import fleet_slew_windows, fleet_slew_windows_compiled
from azimuthsim.dp.layout import rotation_avoiding, sweeps_sector
from azimuthsim.dp.metrics import thrust_inside_sectors
from azimuthsim.dp.scenario import load_scenario
from azimuthsim.dp.simulator import simulate_dp
from azimuthsim.dp.steering_load import disc_mass_flow, motor_load_torque, steering_torque
from azimuthsim.dp.thrusters import shaft_power
from azimuthsim.params import load_params
from azimuthsim.slewing.reach import slew_window_from_rest

RHO = 1025.0
D = 3.5


# --------------------------------------------------------------------------- steering load


def test_zero_thrust_and_zero_inflow_give_zero_torque() -> None:
    assert steering_torque(0.0, 0.7, 0.0, 0.0, D, -1.2, RHO) == 0.0
    # thrust alone (bollard, no inflow): no transverse momentum to take, no torque
    assert steering_torque(5e5, 0.7, 0.0, 0.0, D, -1.2, RHO) == 0.0


def test_bollard_mass_flow_is_momentum_theory() -> None:
    """At V_a = 0: T = 2 rho A u_i^2, m_dot = rho A u_i (Rankine-Froude)."""
    area = math.pi * D**2 / 4
    m = disc_mass_flow(5e5, 0.0, area, RHO)
    u_i = m / (RHO * area)
    assert 2 * RHO * area * u_i**2 == pytest.approx(5e5, rel=1e-12)


@given(st.floats(0.0, 5e5), st.floats(-math.pi, math.pi), st.floats(-2.0, 2.0),
       st.floats(-2.0, 2.0), st.floats(-1.5, 1.5))
def test_torque_is_lever_times_side_momentum_flux(thrust: float, a: float, wu: float, wv: float,
                                                  lever: float) -> None:
    """tau = d m_dot v_perp; odd in the transverse flow, linear in the lever; the axial inflow
    only raises the mass flow (momentum theory), never reverses the torque."""
    tau = steering_torque(thrust, a, wu, wv, D, lever, RHO)
    v_perp = -wu * math.sin(a) + wv * math.cos(a)
    v_ax = -(wu * math.cos(a) + wv * math.sin(a))
    m = disc_mass_flow(thrust, v_ax, math.pi * D**2 / 4, RHO)
    assert tau == pytest.approx(lever * m * v_perp, rel=1e-9, abs=1e-9)
    # the transverse flow mirrored about the thrust axis: the torque reverses
    wu2 = wu + 2.0 * v_perp * math.sin(a)
    wv2 = wv - 2.0 * v_perp * math.cos(a)
    assert steering_torque(thrust, a, wu2, wv2, D, lever, RHO) == pytest.approx(
        -tau, rel=1e-9, abs=1e-6)


def test_motor_load_is_the_ring_torque_through_the_gear() -> None:
    """Eq. (15): a torque that turns the azimuth forward helps positive motor rotation."""
    assert motor_load_torque(6950.0, 695.0) == pytest.approx(-10.0)


def test_dp_records_a_steering_load_that_follows_the_model() -> None:
    """In the beam current the stern azimuths carry a load torque of the model's size:
    |T_L| <= d m_dot(T_max) v_max / k, and not zero."""
    sc = load_scenario("current-only")
    run = simulate_dp(sc, duration_s=200.0)
    c = run.columns
    for name in ("AZ1-port", "AZ2-stbd"):
        tl = np.abs(c[f"{name}_load_torque_Nm"][c["time_s"] > 100.0])
        bound = 1.2 * disc_mass_flow(5e5, 1.0, math.pi * D**2 / 4, RHO) * 1.0 / 695.0
        assert 0.0 < np.max(tl) <= bound


# --------------------------------------------------------------------------- sectors


SECTOR = ((math.radians(255.0), math.radians(285.0)),)


def test_shortest_path_yields_to_the_sector() -> None:
    """250 -> 290 deg: eq. (10) says +40 deg through 255-285; the other way is -320 deg."""
    turn = rotation_avoiding(math.radians(250.0), math.radians(290.0), SECTOR)
    assert math.degrees(turn) == pytest.approx(-320.0)
    # a turn that does not meet the sector stays the shortest one
    assert math.degrees(rotation_avoiding(0.0, math.radians(90.0), SECTOR)) == pytest.approx(90)


@given(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0))
def test_rotation_reaches_the_target_and_avoids_the_sector_when_it_can(a: float, b: float
                                                                         ) -> None:
    turn = rotation_avoiding(a, b, SECTOR)
    assert abs(turn) <= 2 * math.pi
    assert math.remainder(a + turn - b, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    outside = not any(0 < (x - SECTOR[0][0]) % (2 * math.pi) < SECTOR[0][1] - SECTOR[0][0]
                      for x in (a, b))
    if outside:
        assert not sweeps_sector(a, turn, SECTOR)


@pytest.mark.parametrize("scenario", ["weather-reversal", "motors-lost"])
def test_the_squall_keeps_the_wakes_off_with_the_realistic_thrusters(scenario: str) -> None:
    """No recorded tick where a stern azimuth inside its active sector delivers more than 5 %
    of its rated thrust (the default run: fs3510-realistic, qp-slew). motors-lost needs the
    clearance outside the sector edges: a wanted direction 0.07 deg outside AZ1's edge let the
    overshoot carry 96 kN in before it was widened."""
    run = simulate_dp(load_scenario(scenario))
    worst = thrust_inside_sectors(run)
    assert set(worst) == {"AZ1-port", "AZ2-stbd"}
    for spec in run.scenario.thrusters:
        if spec.name in worst:
            assert worst[spec.name] <= 0.05 * spec.max_thrust_N


def test_thrust_inside_sectors_sees_a_violation() -> None:
    """The check itself: a run with the sector rule defeated (the sectors dropped from the
    layout the simulator uses, kept in the one the check reads) is caught."""
    from dataclasses import replace

    sc = load_scenario("weather-reversal")
    free = replace(sc, thrusters=tuple(replace(s, forbidden_sectors_rad=(), sector_protects=())
                                       for s in sc.thrusters))
    run = simulate_dp(free, allocator="pinv")
    caught = thrust_inside_sectors(replace(run, scenario=sc))
    assert max(caught.values()) > 0.05 * 5e5


# --------------------------------------------------------------------------- slew window


@pytest.mark.parametrize("name", ["fs3510-realistic", "fs3510-paper", "fs3510-physical"])
def test_slew_window_is_monotone_over_load_and_motors(name: str) -> None:
    """Never larger loaded or degraded than intact and unloaded, and non-increasing as the
    load grows and as motors are lost."""
    p = load_params(name)

    def ahead(n: int, load: float) -> float:
        return slew_window_from_rest(p, healthy_motors=n, load_torque_Nm=load,
                                     outer_period_s=1.0, inner_period_s=0.01)[1]

    grid = {(n, t): ahead(n, t) for n in (6, 5, 4, 3) for t in (0.0, 30.0, 60.0, 90.0)}
    intact = grid[(6, 0.0)]
    assert intact > 0
    for (n, t), v in grid.items():
        assert v <= intact * (1 + 1e-12)
        if t > 0:
            assert v <= grid[(n, t - 30.0)] * (1 + 1e-12)
        if n < 6:
            assert v <= grid[(n + 1, t)] * (1 + 1e-12)


def test_slew_window_from_rest_is_what_the_thruster_does() -> None:
    """The window's far edge is the azimuth a half-turn command reaches after one outer
    period in simulate_step (the same PD and plant; far gains)."""
    p = load_params("fs3510-realistic")
    lo, hi = slew_window_from_rest(p, healthy_motors=6, load_torque_Nm=0.0, outer_period_s=1.0,
                                   inner_period_s=0.01)
    run = simulate_step(p, StepScenario(target_rad=math.radians(179.0), duration_s=2.0))
    assert hi == pytest.approx(float(run.azimuth_rad[100]), rel=1e-9)
    assert lo == pytest.approx(-hi, rel=1e-9)  # symmetric (the FD Jacobian: not to the bit)


def test_fleet_windows_compiled_match_the_readable_function() -> None:
    """The DP loop's compiled window kernel and the readable one agree (a thruster slewing at
    speed gets an asymmetric window: it cannot reverse within a period)."""
    from azimuthsim.dp import thrusters as thr

    sc = load_scenario("weather-reversal")
    models = [thr.thruster_model(s, "hydraulic") for s in sc.thrusters]
    f = thr.Fleet.build(models, 0.0)
    f.slewing[0] = (0.1, 1e6, 150.0, 0.0)  # AZ1 slewing forward at ~1400 rpm
    out = [np.zeros((5, 2)), np.zeros((5, 2))]
    for fn, o in zip((fleet_slew_windows, fleet_slew_windows_compiled), out, strict=True):
        fn(f.kind, f.available, f.slewing, f.plant, f.gear_ratio, f.kp_far_rad_per_rad,
           f.kd_far_rad_s_per_rad, f.swash_limit_rad, f.displacement_m3_per_rad,
           f.intact_swash_limit_rad, f.intact_displacement_m3_per_rad, f.load_torque_Nm,
           f.substeps, 100, 0.01, o)
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9, atol=1e-12)
    lo, hi = out[0][0]
    assert lo > -math.radians(12.0) and hi > abs(lo)  # moving ahead: more room ahead
    assert out[0][3, 0] == out[0][3, 1] == 0.0  # a tunnel has no window


# --------------------------------------------------------------------------- power


def test_shaft_power_is_ideal_power_over_the_figure_of_merit() -> None:
    area = math.pi * D**2 / 4
    ideal = 5e5**1.5 / math.sqrt(2 * RHO * area)
    assert shaft_power(5e5, D, 0.7) == pytest.approx(ideal / 0.7, rel=1e-12)
    assert shaft_power(-5e5, D, 0.7) == shaft_power(5e5, D, 0.7)


# --------------------------------------------------------------------------- the flag


def test_slewing_params_reaches_every_hydraulic_azimuth() -> None:
    """--slewing-params fs3510-paper runs the paper's machine: the azimuth pressures hit the
    paper's ideal 21 MPa clamp exactly, which the realistic set's override band never does."""
    sc = load_scenario("heading-change")
    paper = simulate_dp(sc, duration_s=120.0, slewing_params="fs3510-paper").columns
    real = simulate_dp(sc, duration_s=120.0).columns
    for name in ("AZ1-port", "AZ2-stbd", "AZ3-bow"):
        assert np.max(np.abs(paper[f"{name}_pressure_Pa"])) <= 21e6
        assert not np.array_equal(paper[f"{name}_azimuth_rad"], real[f"{name}_azimuth_rad"])
