"""Loads on the slewing in DP, forbidden sectors in motion, the allocation's slew window, shaft
power, and the slewing set one flag away (issue: a real FS-3510 in the DP loop)."""

from __future__ import annotations

import itertools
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
    assert steering_torque(0.0, 0.7, 0.0, 0.0, 0.0, D, -1.2, RHO) == 0.0
    # slewing without thrust: no stream to turn, no torque
    assert steering_torque(0.0, 0.7, 0.05, 0.0, 0.0, D, -1.2, RHO) == 0.0
    # thrust alone (bollard, no inflow, not slewing): no transverse momentum, no torque
    assert steering_torque(5e5, 0.7, 0.0, 0.0, 0.0, D, -1.2, RHO) == 0.0


def test_bollard_mass_flow_is_momentum_theory() -> None:
    """At V_a = 0: T = 2 rho A u_i^2, m_dot = rho A u_i (Rankine-Froude)."""
    area = math.pi * D**2 / 4
    m = disc_mass_flow(5e5, 0.0, area, RHO)
    u_i = m / (RHO * area)
    assert 2 * RHO * area * u_i**2 == pytest.approx(5e5, rel=1e-12)


@given(st.floats(1e3, 5e5), st.floats(-math.pi, math.pi), st.floats(-2.0, 2.0),
       st.floats(-1.5, 1.5))
def test_cross_flow_torque_is_odd_and_linear_in_the_cross_flow(thrust: float, a: float,
                                                                v_perp: float, lever: float
                                                                ) -> None:
    """With no axial inflow the mass flow is the bollard one, so the torque is linear in the
    transverse flow (doubling it doubles the torque), odd in it, and odd in the lever."""
    n = (-math.sin(a), math.cos(a))  # the cross-flow direction of this azimuth

    def tau(v: float, d: float) -> float:
        return steering_torque(thrust, a, 0.0, v * n[0], v * n[1], D, d, RHO)

    t1 = tau(v_perp, lever)
    assert tau(2 * v_perp, lever) == pytest.approx(2 * t1, rel=1e-9, abs=1e-6)
    assert tau(-v_perp, lever) == pytest.approx(-t1, rel=1e-9, abs=1e-6)
    assert tau(v_perp, -lever) == pytest.approx(-t1, rel=1e-9, abs=1e-6)


@given(st.floats(1e3, 5e5), st.floats(-math.pi, math.pi), st.floats(-0.3, 0.3),
       st.floats(0.1, 1.5))
def test_slewing_under_thrust_is_damped(thrust: float, a: float, slew: float, d: float
                                        ) -> None:
    """In still water the disc's own sideways motion d omega gives tau = -d^2 m_dot omega:
    it always opposes the slewing (dissipates), for a pulling or a pushing unit."""
    for lever in (d, -d):
        tau = steering_torque(thrust, a, slew, 0.0, 0.0, D, lever, RHO)
        assert tau * slew <= 0.0
        m = disc_mass_flow(thrust, 0.0, math.pi * D**2 / 4, RHO)
        assert tau == pytest.approx(-lever * lever * m * slew, rel=1e-12, abs=1e-9)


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
def test_slew_window_never_grows_with_load_or_lost_motors(name: str) -> None:
    """Each side of the window (back and ahead), for loads of either sign and 6 down to 1
    motors: never wider than the same thruster unloaded, than the intact thruster under the
    same load, or than the intact, unloaded thruster; and, with the load's magnitude, never
    wider as it grows."""
    p = load_params(name)

    def window(n: int, load: float) -> tuple[float, float]:
        return slew_window_from_rest(p, healthy_motors=n, load_torque_Nm=load,
                                     outer_period_s=1.0, inner_period_s=0.01)

    loads = (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)
    w = {(n, t): window(n, t) for n in range(6, 0, -1) for t in loads}
    tol = 1e-9
    for (n, t), (lo, hi) in w.items():
        assert lo <= hi
        for ref in ((n, 0.0), (6, t), (6, 0.0)):
            r_lo, r_hi = w[ref]
            # the side towards +: no further than the reference's, unless the window is the
            # single point of a back-driven drive (then it lies beyond every reference)
            if lo < hi:
                assert hi <= r_hi + tol and lo >= r_lo - tol, ((n, t), ref)
        if abs(t) > 0 and lo < hi:
            smaller = (n, math.copysign(abs(t) - 30.0, t))
            s_lo, s_hi = w[smaller]
            assert hi - lo <= s_hi - s_lo + tol, ((n, t), smaller)


@pytest.mark.parametrize("name", ["fs3510-realistic", "fs3510-paper"])
def test_slew_window_shrinks_as_motors_are_lost(name: str) -> None:
    """Between degraded levels nothing is forced by the clamp: this is the model's own
    behaviour for the shipped sets (unloaded and at 30 N*m)."""
    p = load_params(name)
    for load in (0.0, 30.0):
        widths = []
        for n in range(6, 0, -1):
            lo, hi = slew_window_from_rest(p, healthy_motors=n, load_torque_Nm=load,
                                           outer_period_s=1.0, inner_period_s=0.01)
            widths.append(hi - lo)
        assert all(b <= a + 1e-9 for a, b in itertools.pairwise(widths)), widths


def test_a_back_driven_thruster_gets_the_point_it_is_pushed_to() -> None:
    """One motor left against 90 N*m: the load back-drives the drive; the window is the one
    position of the thruster's own prediction nearest the references, not a point no case
    reaches."""
    p = load_params("fs3510-realistic")
    lo, hi = slew_window_from_rest(p, healthy_motors=1, load_torque_Nm=90.0, outer_period_s=1.0,
                                   inner_period_s=0.01)
    assert lo == hi < 0.0  # pushed back
    run = simulate_step(p, StepScenario(target_rad=math.radians(179.0), duration_s=2.0,
                                        healthy_motors=1, load_torque_Nm=90.0))
    assert hi == pytest.approx(float(run.azimuth_rad[100]), rel=1e-6)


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
        fn(f=thr.fleet_arrays(f, np.ones(5)), n_ticks=100, inner_period_s=0.01, out=o)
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
