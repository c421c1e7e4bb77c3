"""The linear model of eqs. (4), (7)-(9), (16), (11) and its check against the nonlinear plant."""

from __future__ import annotations

import csv
import math
from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest

from azimuthsim.analysis import linear
from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.errors import InputError
from azimuthsim.params import SlewingParams, load_params
from azimuthsim.reports.linear import LinearReport, linear_report
from azimuthsim.slewing.stability import hydraulic_natural_frequency_rad_per_s, jacobian

SETS = ("fs3510-paper", "fs3510-physical")

# Tolerance of |nonlinear(C_f = 0) - linear| for a 1 deg step, in degrees (1 ppm of the step).
# With C_f = 0 and no limit reached, the nonlinear plant is exactly the linear ODE of eq. (8)
# plus the lag (16); the discrete loop integrates it exactly for the held PD output (ZOH), so the
# only difference is the RK4 truncation error of the scheduler's integrator (measured: 3.5e-9 deg
# on fs3510-paper, 3.0e-8 deg on fs3510-physical; test_residual_is_rk4_truncation_error shows it
# falls ~h^4). 1e-6 deg leaves a factor >= 30 over that error, and is still 100x (physical) and
# 3900x (paper) below the effect of the sets' Coulomb friction (~1.1e-4 and ~3.9e-3 deg), so a
# mismatch in any plant term, gain, sampling or hold convention would fail it.
NO_COULOMB_TOL_DEG = 1e-6


@pytest.fixture(scope="module", params=SETS)
def params(request: pytest.FixtureRequest) -> SlewingParams:
    return load_params(request.param)


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, LinearReport]:
    return {
        name: linear_report(load_params(name), tmp_path_factory.mktemp(name), step_deg=1.0)
        for name in SETS
    }


def _constants(p: SlewingParams) -> tuple[float, float, float, float, float, float, float]:
    D = p.total_displacement_m3_per_rad(p.motor.motors_installed)
    return (p.pump_gain_m3_per_s_per_rad, D, p.motor.shaft_inertia_kg_m2,
            p.motor.viscous_damping_Nm_s_per_rad, p.circuit.chamber_volume_m3,
            p.circuit.bulk_modulus_Pa, p.circuit.leakage_coefficient_m3_per_s_per_Pa)


def test_dc_gains_match_steady_state(params: SlewingParams) -> None:
    # At s = 0, eq. (4): n_p k_p alpha = D omega + C_t p and eq. (7): p D = B omega, so
    # omega = n_p k_p D alpha / (D^2 + C_t B) and p = B omega / D = n_p k_p B alpha / (D^2 + C_t B).
    g, D, _J, B, _V0, _beta, Ct = _constants(params)
    speed = linear.speed_per_swash(params, leakage=True)
    pressure = linear.pressure_per_swash(params, leakage=True)
    assert control.dcgain(speed) == pytest.approx(g * D / (D**2 + Ct * B), rel=1e-12)
    assert control.dcgain(pressure) == pytest.approx(g * B / (D**2 + Ct * B), rel=1e-12)
    # Without leakage (eq. 9) the speed is the pump flow over the displacement.
    assert control.dcgain(linear.speed_per_swash(params)) == pytest.approx(g / D, rel=1e-12)
    assert control.dcgain(linear.pressure_per_swash(params)) == pytest.approx(
        g * B / D**2, rel=1e-12)


def test_eq9_is_the_papers_expression(params: SlewingParams) -> None:
    g, D, J, B, V0, beta, Ct = _constants(params)
    tf9 = linear.pressure_per_swash(params)
    tf8 = linear.plant_transfer_functions(params)
    for s in (0.1j, 1.0j, 3.0 + 4.0j, 50.0j, 1000.0j):
        paper = g * beta * (J * s + B) / (D**2 * beta + V0 * (J * s**2 + B * s))
        assert complex(tf9(s)) == pytest.approx(paper, rel=1e-10)
        # Eq. (8) from (4) and (7) directly: omega = s theta, p = (J s + B) omega / D.
        omega = g * D * beta / (V0 * J * s**2 + (V0 * B + beta * Ct * J) * s
                                + beta * (D**2 + Ct * B))
        assert complex(tf8.speed(s)) == pytest.approx(omega, rel=1e-10)
        assert complex(tf8.pressure(s)) == pytest.approx((J * s + B) * omega / D, rel=1e-10)
        assert complex(tf8.motor_angle(s)) == pytest.approx(omega / s, rel=1e-10)
    assert np.min(np.abs(control.poles(tf8.motor_angle))) == 0.0  # the integrator


def test_poles_match_numerics_natural_frequency(params: SlewingParams) -> None:
    w_h = hydraulic_natural_frequency_rad_per_s(params)
    lam = linear.poles(params)
    assert lam.shape == (2,)
    np.testing.assert_allclose(np.abs(lam), w_h, rtol=1e-12)
    np.testing.assert_allclose(lam, np.sort_complex(control.poles(linear.pressure_per_swash(
        params)))[::-1], rtol=1e-9)
    mode = linear.hydraulic_mode(params)
    assert mode.natural_frequency_rad_per_s == pytest.approx(w_h, rel=1e-12)
    _g, _D, J, B, _V0, _beta, _Ct = _constants(params)
    assert mode.damping_ratio == pytest.approx(B / J / (2.0 * w_h), rel=1e-12)
    assert -lam[0].real == pytest.approx(mode.damping_ratio * w_h, rel=1e-9)


def test_eq8_poles_are_the_jacobian_eigenvalues(params: SlewingParams) -> None:
    # The (p, omega) block of the numerics Jacobian at rest and p0 = 0 is eq. (8)'s quadratic.
    eig = np.linalg.eigvals(jacobian(params, 0.0))
    hydraulic = eig[np.abs(eig.imag) > 0]
    np.testing.assert_allclose(np.sort_complex(hydraulic),
                               np.sort_complex(linear.poles(params, leakage=True)), rtol=1e-9)
    _g, _D, J, B, V0, beta, Ct = _constants(params)
    mode = linear.hydraulic_mode(params, leakage=True)
    assert 2 * mode.damping_ratio * mode.natural_frequency_rad_per_s == pytest.approx(
        B / J + beta * Ct / V0, rel=1e-12)


def test_state_space_is_lag_times_eq8(params: SlewingParams) -> None:
    ss = linear.plant_state_space(params)
    chain = linear.swash_lag(params) * linear.motor_angle_per_swash(params, leakage=True)
    for w in (0.05, 1.0, 10.0, 100.0):
        h_ss = complex(np.asarray(ss(1j * w))[0, 0])
        assert h_ss == pytest.approx(complex(chain(1j * w)), rel=1e-9)


def test_healthy_motor_count(params: SlewingParams) -> None:
    four = linear.hydraulic_mode(params, healthy_motors=4).natural_frequency_rad_per_s
    six = linear.hydraulic_mode(params).natural_frequency_rad_per_s
    assert four == pytest.approx(six * 4 / 6, rel=1e-12)
    with pytest.raises(InputError):
        linear.poles(params, healthy_motors=0)


def test_linear_matches_nonlinear_without_coulomb(reports: dict[str, LinearReport]) -> None:
    for name, r in reports.items():
        assert not r.limits_reached, name
        assert r.limits.peak_pressure_Pa < 0.5 * r.limits.pressure_limit_Pa
        assert r.limits.peak_pump_flow_m3_per_s < 0.05 * r.limits.flow_limit_m3_per_s
        assert r.max_difference_no_coulomb_deg < NO_COULOMB_TOL_DEG, name
        # The check discriminates: Coulomb friction is well above the tolerance.
        assert r.max_difference_deg > 50 * NO_COULOMB_TOL_DEG, name
        assert r.final_linear_azimuth_deg == pytest.approx(1.0, abs=1e-3)
        assert r.natural_frequency_rad_per_s == pytest.approx(
            r.numerics_natural_frequency_rad_per_s, rel=1e-12)
        # The sampled loop is stable and its slowest pole sets the ~25 s settling.
        assert all(z.real < 0 for z in r.closed_loop_poles_per_s)


def test_residual_is_rk4_truncation_error(params: SlewingParams) -> None:
    # Halving the RK4 step shrinks the C_f = 0 residual by ~2^4: it is integration error, not a
    # modelling difference between the two.
    step = math.radians(1.0)
    _t, lin = linear.linear_step_response(params, step, 20.0)
    base = linear.without_coulomb_friction(params)
    finer = replace(base, numerics=replace(base.numerics, substeps=2 * base.numerics.substeps))
    scenario = StepScenario(target_rad=step, duration_s=20.0)
    err = [float(np.max(np.abs(simulate_step(q, scenario).azimuth_rad - lin))) for q in (base,
                                                                                       finer)]
    assert err[1] < err[0] / 8.0


def test_negative_step_is_symmetric() -> None:
    p = linear.without_coulomb_friction(load_params("fs3510-paper"))
    step = math.radians(-1.0)
    _t, lin = linear.linear_step_response(p, step, 30.0)
    run = simulate_step(p, StepScenario(target_rad=step, duration_s=30.0))
    assert float(np.max(np.abs(np.degrees(run.azimuth_rad - lin)))) < NO_COULOMB_TOL_DEG
    _t, lin_pos = linear.linear_step_response(p, -step, 30.0)
    np.testing.assert_allclose(lin, -lin_pos, rtol=0, atol=1e-15)


def test_files_written(reports: dict[str, LinearReport]) -> None:
    for r in reports.values():
        for path in (r.bode_png, r.comparison_png):
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        with r.comparison_csv.open(newline="") as fh:
            rows = list(csv.reader(fh))
        assert rows[0][:3] == ["time_s", "linear_azimuth_deg", "nonlinear_azimuth_deg"]
        data = np.array(rows[1:], dtype=float)
        assert data.shape == (6001, 4)
        np.testing.assert_allclose(data[:, 0], np.arange(6001) * 0.01, atol=1e-12)
        assert float(np.max(np.abs(data[:, 2] - data[:, 1]))) == pytest.approx(
            r.max_difference_deg, rel=1e-12)
        assert float(np.max(np.abs(data[:, 3] - data[:, 1]))) == pytest.approx(
            r.max_difference_no_coulomb_deg, rel=1e-9)
        out_dir = r.bode_png.parent
        assert sorted(f.name for f in out_dir.iterdir()) == [
            "bode.png", "linear_vs_nonlinear.csv", "linear_vs_nonlinear.png"]  # no temp files


def test_report_text(reports: dict[str, LinearReport]) -> None:
    for name, r in reports.items():
        text = r.to_text()
        assert name in text
        assert "limits not reached" in text
        assert f"{r.natural_frequency_rad_per_s:.6g}" in text
        assert "p/alpha" in text and "theta_M/alpha" in text
        with pytest.raises(AttributeError):
            r.step_deg = 2.0  # type: ignore[misc]


def test_rejects_bad_steps(tmp_path: Path) -> None:
    p = load_params("fs3510-paper")
    for bad in (0.0, math.nan, 120.0):
        with pytest.raises(InputError):
            linear_report(p, tmp_path, step_deg=bad)
