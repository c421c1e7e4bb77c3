"""Numerics of the plant: eigenvalue analysis and the RK4 path against the DOP853 reference.

The numbers behind these tests, and why the tolerances are what they are, are in
docs/numerics.md. The reference (azimuthsim.analysis.reference) integrates the same right-hand
side with the same controller ticks, so any difference is integration error of the RK4 path.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from azimuthsim.analysis.metrics import signed_peak
from azimuthsim.analysis.reference import (
    ReferenceStats,
    simulate_reference,
    simulate_reference_with,
)
from azimuthsim.cosim.scheduler import SlewingRun, simulate_step
from azimuthsim.params import SlewingParams
from azimuthsim.scenarios.paper import step_scenario
from azimuthsim.slewing import stability as numerics

INNER_PERIOD_S = 0.01  # the paper's inner period (Section 4.3)
AZIMUTH_TOLERANCE_DEG = 0.05  # the acceptance check
PEAK_TOLERANCE = 0.01
PEAKS = ("motor_speed_rad_per_s", "slew_rate_rad_per_s", "pump_flow_m3_per_s")


def _with_substeps(p: SlewingParams, n: int) -> SlewingParams:
    return dataclasses.replace(p, numerics=dataclasses.replace(p.numerics, substeps=n))


def _max_azimuth_error_deg(run: SlewingRun, ref: SlewingRun) -> float:
    return math.degrees(float(np.max(np.abs(run.azimuth_rad - ref.azimuth_rad))))


def test_reference_run_has_the_scheduler_layout(physical_params: SlewingParams) -> None:
    s = step_scenario(30.0, True, duration_s=0.5)
    ref = simulate_reference(physical_params, s)
    rk4 = simulate_step(physical_params, s)
    for f in dataclasses.fields(SlewingRun):
        a, b = getattr(ref, f.name), getattr(rk4, f.name)
        assert a.shape == b.shape == (51,), f.name
        assert a[0] == b[0], f.name  # same initial row: same recording code
    np.testing.assert_array_equal(ref.time_s, rk4.time_s)
    np.testing.assert_array_equal(ref.setpoint_rad, rk4.setpoint_rad)
    np.testing.assert_array_equal(ref.steering_target_rad, rk4.steering_target_rad)


def test_rk4_path_matches_dop853_reference_180deg(reference_params: SlewingParams) -> None:
    """Acceptance: the 180 deg manoeuvre (async, 60 s) with the configured substeps."""
    p = reference_params
    s = step_scenario(180.0, True)
    stats = ReferenceStats()
    ref = simulate_reference_with(p, s, lambda _t: s.target_rad, stats)
    rk4 = simulate_step(p, s)

    assert _max_azimuth_error_deg(rk4, ref) < AZIMUTH_TOLERANCE_DEG
    for q in PEAKS:
        peak_ref = signed_peak(getattr(ref, q))
        assert signed_peak(getattr(rk4, q)) == pytest.approx(peak_ref, rel=PEAK_TOLERANCE), q
    # The manoeuvre reaches the limiter, and the reference holds p on it exactly (events).
    p_max = p.circuit.pressure_limit_Pa
    assert stats.limit_entries >= 1
    assert stats.limit_exits >= 1
    assert stats.max_projection_Pa <= 1e-9 * p_max
    assert np.max(np.abs(ref.pressure_Pa)) == p_max
    assert math.degrees(abs(ref.azimuth_rad[-1] - s.target_rad)) < 0.5


def test_explicit_euler_is_unstable_for_reflected_inertia(physical_params: SlewingParams) -> None:
    p = physical_params
    report = numerics.rk4_stability_report(p, INNER_PERIOD_S)
    assert report.euler_amplification > 1.0
    lam = numerics.eigenvalues(p)
    # The lightly damped pressure mode alone already makes Euler grow at 0.01 s: it sits near
    # the imaginary axis, where |1 + z| > 1 for any step.
    pressure_mode = lam[np.argmax(lam.imag)]
    w_h = numerics.hydraulic_natural_frequency_rad_per_s(p)
    assert abs(pressure_mode) == pytest.approx(w_h, rel=0.05)
    assert -pressure_mode.real < 0.05 * abs(pressure_mode)  # damping ratio below 5 %
    assert numerics.euler_amplification(pressure_mode * INNER_PERIOD_S) > 1.0
    # ... and so does the friction-smoothing pole at the pressure limit (real, |lambda| h > 2).
    fastest = lam[np.argmax(abs(lam))]
    assert abs(fastest.imag) < 1e-9 * abs(fastest)
    assert numerics.euler_amplification(fastest * INNER_PERIOD_S) > 1.0
    # One RK4 step per tick is not enough either: hence the substeps.
    assert max(numerics.rk4_amplification(z * INNER_PERIOD_S) for z in lam) > 1.0


def test_explicit_euler_would_be_stable_for_the_paper_inertia(paper_params: SlewingParams) -> None:
    """Contrast: with J/k the modes are slow and |1 + lambda h| <= 1 at 0.01 s (= 1 only for
    the neutral eigenvalue 0 of the pressure held by the limiter)."""
    report = numerics.rk4_stability_report(paper_params, INNER_PERIOD_S)
    assert report.euler_amplification <= 1.0 + 1e-12
    moving = numerics.jacobian(paper_params, 0.0)
    assert max(abs(1.0 + z * INNER_PERIOD_S) for z in np.linalg.eigvals(moving)) < 1.0


def test_recommended_substeps_not_above_configured(reference_params: SlewingParams) -> None:
    p = reference_params
    report = numerics.rk4_stability_report(p, INNER_PERIOD_S)
    assert report.recommended_substeps <= p.numerics.substeps
    assert report.rk4_amplification <= 1.0
    h = INNER_PERIOD_S / p.numerics.substeps
    assert float(np.max(np.abs(report.eigenvalues))) * h <= numerics.ACCURACY_Z


def test_reference_is_converged(physical_params: SlewingParams) -> None:
    """The yardstick itself: rtol 1e-10 against 1e-12 differs by far less than any tolerance."""
    s = step_scenario(180.0, True, duration_s=2.0)
    ref = simulate_reference(physical_params, s)
    tight = simulate_reference_with(physical_params, s, lambda _t: s.target_rad, rtol=1e-12)
    assert _max_azimuth_error_deg(ref, tight) < 1e-6
    speed_scale = physical_params.max_motor_speed_rad_per_s()
    assert np.max(np.abs(ref.motor_speed_rad_per_s - tight.motor_speed_rad_per_s)) < (
        1e-6 * speed_scale
    )
    assert np.max(np.abs(ref.pressure_Pa - tight.pressure_Pa)) < (
        1e-6 * physical_params.circuit.pressure_limit_Pa
    )


def test_rk4_path_converges_toward_reference(physical_params: SlewingParams) -> None:
    """Doubling the substeps shrinks the error (fs3510-physical, first 2 s of the 180 deg turn).

    The right-hand side has kinks and one jump (|p| in the Coulomb term of eq. 6, the flow
    limiter, the pressure limiter's arrival), so the RK4 path converges at second order with a
    constant that depends on where inside a substep each kink falls: the error at one substep
    count n is not monotone in n (docs/numerics.md). The test therefore compares the worst error
    over an octave of substep counts, [n, 2n), with that over [2n, 4n).
    """
    p = physical_params
    s = step_scenario(180.0, True, duration_s=2.0)
    ref = simulate_reference(p, s)

    def error(n: int) -> float:
        return _max_azimuth_error_deg(simulate_step(_with_substeps(p, n), s), ref)

    def octave(n: int) -> float:
        return max(error(n + j * n // 8) for j in range(8))

    base = p.numerics.substeps
    envelopes = [octave(base), octave(2 * base), octave(4 * base)]
    for coarse, fine in itertools.pairwise(envelopes):
        assert fine < coarse / 1.5, envelopes
    assert error(32 * base) < 1e-5  # a tick-order mismatch would show as ~0.1 deg
