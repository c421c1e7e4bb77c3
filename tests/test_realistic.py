"""fs3510-realistic: the FS-3510 as a machine someone could build (issue: a real FS-3510 in the
DP loop). One test per required number, measured as `azimuthsim step --params
fs3510-realistic` measures it: a step from rest, no load, the optimizer on, 100 Hz / 1 Hz."""

from __future__ import annotations

import itertools
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from azimuthsim.analysis.linear import hydraulic_mode
from azimuthsim.analysis.metrics import max_reversals_in_window
from azimuthsim.analysis.reference import simulate_reference
from azimuthsim.cosim.scheduler import SlewingRun, StepScenario, simulate_step
from azimuthsim.params import load_params

NAME = "fs3510-realistic"
TURNS_DEG = (10.0, 30.0, 90.0, 180.0)
LIMIT_S = {10.0: 3.0, 30.0: 4.5, 90.0: 9.0, 180.0: 16.0}  # the "complete within 1 deg"
RPM = 60.0 / (2.0 * math.pi)


@cache
def run_of(turn_deg: float) -> SlewingRun:
    return simulate_step(load_params(NAME),
                         StepScenario(target_rad=math.radians(turn_deg), duration_s=30.0))


def completion_time_s(run: SlewingRun, turn_deg: float, band_deg: float = 1.0) -> float:
    """First time after which the azimuth stays within ``band_deg`` of the commanded turn."""
    outside = np.abs(np.degrees(run.azimuth_rad) - turn_deg) > band_deg
    assert not outside[-1]
    idx = np.nonzero(outside)[0]
    return float(run.time_s[idx[-1] + 1]) if idx.size else 0.0


@pytest.mark.parametrize("turn_deg", TURNS_DEG)
def test_turn_completes_in_time(turn_deg: float) -> None:
    t = completion_time_s(run_of(turn_deg), turn_deg)
    assert t <= LIMIT_S[turn_deg]
    # and not by an impossible machine: the turn cannot beat the speed ceiling (1700 rpm / k)
    p = load_params(NAME)
    ceiling = p.controller.motor_speed_limit_rad_per_s / p.motor.gear_ratio
    assert t >= (math.radians(turn_deg) - math.radians(1.0)) / ceiling


@pytest.mark.parametrize("turn_deg", TURNS_DEG)
def test_overshoot_within_one_degree(turn_deg: float) -> None:
    assert np.max(np.degrees(run_of(turn_deg).azimuth_rad)) - turn_deg <= 1.0


def test_peak_slew_rate_of_a_half_turn_is_a_real_fs3510s() -> None:
    peak_rpm = np.max(np.abs(run_of(180.0).slew_rate_rad_per_s)) * RPM
    assert 2.0 <= peak_rpm <= 3.0


@pytest.mark.parametrize("turn_deg", TURNS_DEG)
def test_peak_motor_speed_at_most_1800_rpm(turn_deg: float) -> None:
    assert np.max(np.abs(run_of(turn_deg).motor_speed_rad_per_s)) * RPM <= 1800.0


def test_no_ringing_after_the_first_second() -> None:
    """The pressure reverses by more than 1 MPa at most 3 times within any 1 s (the physical
    set with the paper's gains does it 31 times: the metric itself is checked there)."""
    run = run_of(180.0)
    assert max_reversals_in_window(run.time_s, run.pressure_Pa, threshold=1e6, window_s=1.0,
                                   after_s=1.0) <= 3
    phys = simulate_step(load_params("fs3510-physical"),
                         StepScenario(target_rad=math.pi, duration_s=30.0), engine="compiled")
    assert max_reversals_in_window(phys.time_s, phys.pressure_Pa, threshold=1e6, window_s=1.0,
                                   after_s=1.0) > 20


def test_no_ringing_in_the_reference_either() -> None:
    """The same count on the DOP853 reference: the L-stable integrator does not hide a ringing
    the physics has."""
    ref = simulate_reference(load_params(NAME),
                             StepScenario(target_rad=math.pi, duration_s=20.0))
    assert max_reversals_in_window(ref.time_s, ref.pressure_Pa, threshold=1e6, window_s=1.0,
                                   after_s=1.0) <= 3


def test_hydraulic_mode_is_damped_as_real_circuits_are() -> None:
    """Eq. (8) with leakage (the cross-port damping orifice): zeta between 0.1 and 0.5."""
    mode = hydraulic_mode(load_params(NAME), leakage=True)
    assert 0.1 <= mode.damping_ratio <= 0.5


@pytest.mark.parametrize("turn_deg", (90.0, 180.0))
def test_pump_feeds_the_motors_at_the_speed_peak(turn_deg: float) -> None:
    """At the speed peak the delivery is D_M omega within 20 %: the motors do not outrun the
    pump on the oil's compressibility."""
    run = run_of(turn_deg)
    p = load_params(NAME)
    i = int(np.argmax(np.abs(run.motor_speed_rad_per_s)))
    ratio = run.pump_flow_m3_per_s[i] / (p.total_displacement_m3_per_rad(6)
                                         * run.motor_speed_rad_per_s[i])
    assert 0.8 <= ratio <= 1.2


@pytest.mark.parametrize("turn_deg", (10.0, 180.0))
def test_numerics_within_0_05_deg_of_dop853(turn_deg: float) -> None:
    s = StepScenario(target_rad=math.radians(turn_deg), duration_s=20.0)
    p = load_params(NAME)
    ref = simulate_reference(p, s)
    run = simulate_step(p, s)
    assert np.max(np.abs(np.degrees(run.azimuth_rad - ref.azimuth_rad))) < 0.05


def test_ros2_converges_to_the_reference_at_second_order() -> None:
    """Halving the substep of ROS2 cuts the azimuth error against DOP853, by a factor that
    approaches 4 (second order) as the substep shrinks: measured 1.6, 2.2, 3.2 from 1 -> 2 -> 4
    -> 8 substeps; the kinks of the saturations keep the first halvings below 4."""
    from dataclasses import replace

    p = load_params(NAME)
    s = StepScenario(target_rad=math.radians(90.0), duration_s=8.0)
    ref = simulate_reference(p, s)
    errs = []
    for n in (1, 2, 4, 8):
        q = replace(p, numerics=replace(p.numerics, substeps=n))
        errs.append(float(np.max(np.abs(simulate_step(q, s).azimuth_rad - ref.azimuth_rad))))
    ratios = [a / b for a, b in itertools.pairwise(errs)]
    assert all(r > 1.3 for r in ratios), (errs, ratios)
    assert 2.5 < ratios[-1] < 6.0, (errs, ratios)


def test_the_relief_is_not_the_normal_operating_mode() -> None:
    """On a 180 deg turn from rest the realistic drive never reaches its 21 MPa cut-off (the
    paper set sits on +-21 MPa for 18 s of it): the drive is speed-limited, not torque-limited,
    and the starting pressure is that of the friction and the rotors' acceleration."""
    p = load_params(NAME)
    run = run_of(180.0)
    assert np.max(np.abs(run.pressure_Pa)) < 0.25 * p.circuit.pressure_limit_Pa
    paper = simulate_step(load_params("fs3510-paper"),
                          StepScenario(target_rad=math.pi, duration_s=45.0), engine="compiled")
    at_limit = np.abs(paper.pressure_Pa) >= 21e6 * (1 - 1e-9)
    assert np.count_nonzero(at_limit) * 0.01 > 10.0


def test_the_cli_runs_the_realistic_set(tmp_path: Path) -> None:
    """`azimuthsim step --params fs3510-realistic` is the run measured above: its CSV has the
    90 deg turn complete (within 1 deg and staying) by 9 s, at no more than 3 rpm of slew."""
    from typer.testing import CliRunner

    from azimuthsim.cli import app

    out = tmp_path / "run.csv"
    res = CliRunner().invoke(app, ["step", "--params", NAME, "--target-deg", "90",
                                   "--duration-s", "20", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = np.genfromtxt(out, delimiter=",", names=True, comments="#")
    outside = np.abs(rows["azimuth_deg"] - 90.0) > 1.0
    assert not outside[-1]
    assert rows["time_s"][np.nonzero(outside)[0][-1] + 1] <= 9.0
    assert np.max(np.abs(rows["slew_rate_rpm"])) <= 3.0
