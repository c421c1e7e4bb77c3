"""The DP fleet's slewing and ``simulate_step`` run the same schedule: a hydraulic azimuth of a
Fleet, given a constant azimuth setpoint at every outer tick, follows the same trajectory as
``simulate_step`` of the same set and step (to rounding: the fleet writes the setpoint as the
present azimuth plus the chosen rotation, which can differ from eq. 10's rotation in the last
bit).

docs/architecture.md gives the tick order both follow: outer update on outer ticks (eqs. 13, 10,
14, 12), held; the PD (eq. 11) every inner tick; the plant over the inner period with the
inputs held.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.dp import thrusters as thr
from azimuthsim.dp.layout import ThrusterSpec
from azimuthsim.params import load_params

INNER_S, RATIO, DURATION_S = 0.01, 100, 40.0


def fleet_azimuths(params: str, target_rad: float, ticks: int, *, motors_lost: int = 0,
                   load_torque_Nm: float = 0.0) -> np.ndarray:
    """A one-thruster Fleet advanced tick by tick as dp.simulator drives it."""
    spec = ThrusterSpec(name="AZ", kind="azimuth", x_m=0.0, y_m=0.0, max_thrust_N=5e5,
                        slewing_params=params)
    fleet = thr.Fleet.build([thr.thruster_model(spec, "hydraulic")], 0.0)
    if motors_lost:
        fleet.lose_motors(0, motors_lost)
    fleet.load_torque_Nm[0] = load_torque_Nm
    decay = np.array([math.exp(-INNER_S / spec.thrust_time_constant_s)])
    arrays = thr.fleet_arrays(fleet, decay)
    out = np.empty(ticks + 1)
    for k in range(ticks + 1):
        if k % RATIO == 0:
            fleet.outer_step(np.array([target_rad]), np.zeros(1))
        out[k] = fleet.azimuth_rad[0]
        if k == ticks:
            break
        assert thr.advance_fleet(arrays, k, 1, round(INNER_S * 1e9)) == -1
    return out


@pytest.mark.parametrize("params", ["fs3510-realistic", "fs3510-paper", "fs3510-physical"])
@pytest.mark.parametrize("target_deg", [10.0, 90.0, 180.0, -135.0])
def test_a_fleet_thruster_follows_simulate_step(params: str, target_deg: float) -> None:
    target = math.radians(target_deg)
    run = simulate_step(load_params(params), StepScenario(
        target_rad=target, duration_s=DURATION_S, outer_period_s=RATIO * INNER_S,
        inner_period_s=INNER_S))
    fleet = fleet_azimuths(params, target, run.time_s.size - 1)
    # the paths are the same to rounding (measured: bit for bit); 1e-9 rad (2e-4 arc-seconds)
    # leaves room for a last-bit difference of the rotation growing through the closed loop
    np.testing.assert_allclose(fleet, run.azimuth_rad, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("params", ["fs3510-realistic", "fs3510-paper"])
def test_with_lost_motors_and_a_load_torque(params: str) -> None:
    target = math.radians(120.0)
    run = simulate_step(load_params(params), StepScenario(
        target_rad=target, duration_s=DURATION_S, outer_period_s=RATIO * INNER_S,
        inner_period_s=INNER_S, healthy_motors=4, load_torque_Nm=30.0))
    fleet = fleet_azimuths(params, target, run.time_s.size - 1, motors_lost=2,
                           load_torque_Nm=30.0)
    np.testing.assert_allclose(fleet, run.azimuth_rad, rtol=0.0, atol=1e-9)


def test_the_fleets_plant_constants_row_round_trips() -> None:
    """The fleet stores each thruster's PlantConstants as a row and the kernels read it back by
    position: every field comes back in its place (distinct values, so a swap would show)."""
    from azimuthsim.slewing.plant import PlantConstants

    c = PlantConstants(*(float(i + 1) * 1.5 for i in range(len(PlantConstants._fields))))
    back = thr._plant_constants_row(np.array(c))
    assert back == c
    assert back._fields == c._fields


def test_a_diverging_fleet_slewing_stops_with_a_diagnosis() -> None:
    """The DP fleet's slewing runs step_loop's divergence check: a load torque far beyond what
    the motors hold (1e7 N m at the motor shaft against a stall torque of a few hundred N m)
    drives the motor speed past the bound, advance_fleet reports the tick, and the DP's
    diagnosis names the thruster."""
    from azimuthsim.dp.engine import _diverged

    spec = ThrusterSpec(name="AZ", kind="azimuth", x_m=0.0, y_m=0.0, max_thrust_N=5e5,
                        slewing_params="fs3510-realistic")
    fleet = thr.Fleet.build([thr.thruster_model(spec, "hydraulic")], 0.0)
    arrays = thr.fleet_arrays(fleet, np.ones(1))
    assert thr.advance_fleet(arrays, 0, 10, round(INNER_S * 1e9)) == -1  # at rest: no alarm
    fleet.load_torque_Nm[0] = 1e7
    bad = thr.advance_fleet(arrays, 10, 2000, round(INNER_S * 1e9))
    assert 10 <= bad < 2010
    assert abs(fleet.slewing[0, 2]) > fleet.speed_bound_rad_per_s[0]
    message = str(_diverged(bad * INNER_S, np.zeros(6), fleet, ("AZ",)))
    assert "slewing of AZ" in message
