"""The paper's scenarios with the default set: the fidelity targets of the core issue, and the
physics that explains them (these numbers are the paper's, not the model's)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from azimuthsim import units
from azimuthsim.analysis.calibration import paper_peak_targets, residuals, with_values
from azimuthsim.analysis.comparison import compare, fidelity_passed, run_paper_scenarios
from azimuthsim.analysis.metrics import settling_time_s, signed_peak
from azimuthsim.cosim.scheduler import SlewingRun
from azimuthsim.params import load_params
from azimuthsim.scenarios import paper


@pytest.fixture(scope="module")
def runs() -> dict[str, SlewingRun]:
    return run_paper_scenarios(load_params("fs3510-paper"))


def test_all_fidelity_targets(runs: dict[str, SlewingRun]) -> None:
    rows = compare(runs)
    missed = [(r.metric, r.paper, r.model) for r in rows if r.passed is False]
    assert not missed
    assert fidelity_passed(rows)
    # 3 final angles + 12 peaks + 6 pressure + 6 torque limits + sync/async = 28 targets
    assert sum(r.passed is not None for r in rows) == 28


@pytest.mark.parametrize(("target", "final"), [(90.0, 90.0), (175.0, 175.0), (185.0, -175.0),
                                                (270.0, -90.0)])
def test_final_angles_with_optimization(runs: dict[str, SlewingRun], target: float,
                                        final: float) -> None:
    run = runs[paper.scenario_key(target, True)]
    assert float(units.rad_to_deg(run.azimuth_rad[-1])) == pytest.approx(final, abs=0.5)


def test_pressure_and_torque_limits(runs: dict[str, SlewingRun]) -> None:
    """Fig. 5i/5j: +-21 MPa and +-250 N*m. The recorded torque is the one that accelerates the
    motors: the angular-momentum balance of eq. (7), J (omega(t) - omega(0)) = int (T - B_M omega
    - C_f |p| D_M tanh(omega / w_s)) dt (T_L = 0), holds on the recorded series to 1e-3 of
    J max|omega| (trapezoidal rule on the 10 ms ticks: 1e-4 measured; a torque 3 % off
    breaks it by 4e-2)."""
    p = load_params("fs3510-paper")
    m = p.motor
    d = p.total_displacement_m3_per_rad(m.motors_installed)
    for t in (90.0, 180.0, 270.0):
        run = runs[paper.scenario_key(t, False)]
        assert run.pressure_Pa.max() == pytest.approx(21e6, rel=0.03)
        assert run.pressure_Pa.min() == pytest.approx(-21e6, rel=0.03)
        assert run.motor_torque_Nm.max() == pytest.approx(250.0, rel=0.03)
        w = run.motor_speed_rad_per_s
        net = (run.motor_torque_Nm - m.viscous_damping_Nm_s_per_rad * w
               - m.coulomb_friction_coefficient * np.abs(run.pressure_Pa) * d
               * np.tanh(w / m.friction_smoothing_speed_rad_per_s))
        impulse = np.concatenate([[0.0], np.cumsum(0.5 * (net[1:] + net[:-1])
                                                   * np.diff(run.time_s))])
        momentum = m.shaft_inertia_kg_m2 * (w - w[0])
        assert np.max(np.abs(momentum - impulse)) <= 1e-3 * m.shaft_inertia_kg_m2 * np.max(
            np.abs(w))


@pytest.mark.parametrize("target", [90.0, 180.0, 270.0])
def test_peaks_within_20_percent(runs: dict[str, SlewingRun], target: float) -> None:
    run = runs[paper.scenario_key(target, False)]
    paper_rpm = {90.0: 1110.0, 180.0: 1700.0, 270.0: 2300.0}[target]
    paper_flow = {90.0: 1.21, 180.0: 2.12, 270.0: 2.65}[target]
    paper_slew = {90.0: 1.5, 180.0: 2.4, 270.0: 3.2}[target]
    assert units.rad_per_s_to_rpm(signed_peak(run.motor_speed_rad_per_s)) == pytest.approx(
        paper_rpm, rel=0.2)
    assert units.m3_per_s_to_l_per_s(signed_peak(run.pump_flow_m3_per_s)) == pytest.approx(
        paper_flow, rel=0.2)
    assert units.rad_per_s_to_rpm(signed_peak(run.slew_rate_rad_per_s)) == pytest.approx(
        paper_slew, rel=0.2)


def test_optimization_turns_the_short_way_and_is_faster(runs: dict[str, SlewingRun]) -> None:
    raw = runs[paper.scenario_key(270.0, False)]
    opt = runs[paper.scenario_key(270.0, True)]
    assert raw.azimuth_rad.min() >= -1e-12  # turns positive all the way
    assert opt.azimuth_rad.max() <= 1e-12  # turns negative all the way
    # same absolute band (1 deg) for both: the short way finishes first
    band = {"band_fraction": 0.0, "min_band_rad": math.radians(1.0)}
    assert settling_time_s(opt, **band) < settling_time_s(raw, **band)
    # a -90 deg turn is the mirror image of the +90 deg one
    mirror = runs[paper.scenario_key(90.0, False)]
    assert np.allclose(opt.azimuth_rad, -mirror.azimuth_rad, rtol=0, atol=1e-9)


def test_peaks_grow_with_turn_but_never_pass_flow_limit(runs: dict[str, SlewingRun]) -> None:
    p = load_params("fs3510-paper")
    peaks = [abs(signed_peak(runs[paper.scenario_key(t, False)].pump_flow_m3_per_s))
             for t in (90.0, 175.0, 180.0, 185.0, 270.0)]
    assert all(b >= a for a, b in itertools.pairwise(peaks))
    assert max(peaks) <= p.pump.flow_limit_m3_per_s * (1 + 1e-12)


def test_sync_and_async_settle_within_30_percent(runs: dict[str, SlewingRun]) -> None:
    sync = settling_time_s(runs[paper.scenario_key(180.0, True, "sync")])
    asyn = settling_time_s(runs[paper.scenario_key(180.0, True, "async")])
    assert math.isfinite(sync) and math.isfinite(asyn)
    assert abs(asyn - sync) / sync <= 0.30


def test_shipped_values_are_a_calibration_optimum() -> None:
    """Perturbing a calibrated unknown by 30 % makes the fit worse: the shipped set is the
    optimum. The fit is nearly flat in the swash time constant (its effect on the peaks is a
    few per mille), so for it only "not better by more than 0.5 %" is asserted."""
    p = load_params("fs3510-paper")
    targets = paper_peak_targets()
    base = float(np.sum(residuals(p, targets) ** 2))
    from azimuthsim.analysis.calibration import PAPER_UNKNOWNS

    for u in PAPER_UNKNOWNS[:4]:
        value = float(getattr(getattr(p, u.section), u.field))
        for f in (0.7, 1.3):
            q = with_values(p, [u], [value * f])
            cost = float(np.sum(residuals(q, targets) ** 2))
            if u.field == "swash_time_constant_s":
                assert cost > 0.995 * base, (u.field, f)
            else:
                assert cost > base, (u.field, f)


def test_physical_set_differs_only_in_inertia_and_numerics() -> None:
    a, b = load_params("fs3510-paper"), load_params("fs3510-physical")
    assert a.pump == b.pump and a.circuit == b.circuit and a.controller == b.controller
    assert b.motor.shaft_inertia_kg_m2 == pytest.approx(1e4 / 695.0**2)
    assert a.motor.shaft_inertia_kg_m2 == pytest.approx(1e4 / 695.0)
