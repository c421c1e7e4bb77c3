"""DP environment: tables and conventions, seeded series, statistics, changes and forces."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from scipy.integrate import quad

from azimuthsim.dp.environment import (
    ALLOWED_KEYS,
    EnvironmentParams,
    build_environment,
    current_n,
    environment_forces_b,
    environment_from_table,
    froya_spectrum,
    jonswap_spectrum,
    wave_drift_forces_b,
    wind_forces_b,
)
from azimuthsim.dp.vessel import VesselParams, load_vessel
from azimuthsim.errors import ParameterError, TimingError

ZERO3 = np.zeros(3)
ROUGH = {
    "current_speed_m_per_s": 0.6, "current_direction_deg": 90.0,
    "current_variation_m_per_s": 0.1, "current_time_constant_s": 100.0,
    "wind_speed_m_per_s": 15.0, "wind_direction_deg": 45.0,
    "significant_wave_height_m": 3.0, "peak_period_s": 9.0, "wave_direction_deg": 30.0,
}


@pytest.fixture(scope="module")
def ship() -> VesselParams:
    return load_vessel("hysy286")


def _at(heading_deg: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.radians(heading_deg)])


# --------------------------------------------------------------------------- tables


def test_table_is_converted_to_si_with_its_conventions() -> None:
    p = environment_from_table({**ROUGH, "change": [
        {"time_s": 600.0, "rotate_deg": 180.0, "ramp_s": 120.0, "scale": 0.5}]})
    assert p.current_to_n_rad == pytest.approx(math.pi / 2)
    assert p.wind_from_n_rad == pytest.approx(math.pi / 4)
    assert p.wave_from_n_rad == pytest.approx(math.pi / 6)
    (c,) = p.changes
    assert (c.time_s, c.ramp_s, c.scale) == (600.0, 120.0, 0.5)
    assert c.rotate_rad == pytest.approx(math.pi)
    assert environment_from_table({}) == EnvironmentParams()


@pytest.mark.parametrize(("table", "needle"), [
    ({"current_speed_knots": 1.0}, r"unknown key environment\.current_speed_knots \(allowed "
                                   r"in \[environment\]: .*current_speed_m_per_s, "),
    ({"significant_wave_height_m": -1.0, "peak_period_s": 8.0},
     r"environment\.significant_wave_height_m = -1\.0 m is out of range"),
    ({"wind_speed_m_per_s": float("nan")}, r"environment\.wind_speed_m_per_s must be finite"),
    ({"wind_direction_deg": float("inf")}, r"environment\.wind_direction_deg must be finite"),
    ({"current_speed_m_per_s": "fast"}, r"current_speed_m_per_s must be a number"),
    ({"current_speed_m_per_s": True}, r"current_speed_m_per_s must be a number"),
    ({"significant_wave_height_m": 2.0}, r"peak_period_s \(s\) is required"),
    ({"current_variation_m_per_s": 0.1}, r"current_time_constant_s \(s\) is required"),
    ({"wind_gust_spectrum": "harris"}, r"wind_gust_spectrum = 'harris' is not allowed"),
    ({"change": {"time_s": 1.0}}, r"must be a list of tables"),
    ({"change": [{"time_s": 1.0, "rotate_deg": 90.0}]}, r"missing key environment\.change\[0\]"
                                                        r"\.ramp_s"),
    ({"change": [{"time_s": 1.0, "rotate_deg": 9.0, "ramp_s": 1.0, "spin": 1}]},
     r"unknown key environment\.change\[0\]\.spin"),
    ({"change": [{"time_s": 1.0, "rotate_deg": 9.0, "ramp_s": -1.0}]},
     r"environment\.change\[0\]\.ramp_s = -1\.0 s is out of range"),
    ({"change": [{"time_s": float("nan"), "rotate_deg": 9.0, "ramp_s": 1.0}]},
     r"change\[0\]\.time_s must be finite"),
])
def test_bad_tables_are_rejected(table: dict[str, Any], needle: str) -> None:
    with pytest.raises(ParameterError, match=needle):
        environment_from_table(table)


def test_every_allowed_key_is_accepted() -> None:
    table: dict[str, Any] = {k: 1.0 for k in ALLOWED_KEYS}
    table["wind_gust_spectrum"] = "none"
    table["change"] = []
    p = environment_from_table(table)
    assert p.significant_wave_height_m == 1.0 and p.wind_gust_spectrum == "none"


# --------------------------------------------------------------------------- series


def test_zero_environment_gives_zero_force(ship: VesselParams) -> None:
    s = build_environment(EnvironmentParams(), ship, 100.0, 0.5, seed=3)
    assert s.n_samples == 201 and s.time_s[-1] == 100.0
    for arr in (s.current_n_m_per_s, s.wind_speed_m_per_s, s.wave_drift_m2):
        assert np.all(arr == 0.0)
    for k in (0, 57, 200):
        for heading in (0.0, 77.0, -150.0):
            np.testing.assert_array_equal(environment_forces_b(s, k, _at(heading), ZERO3, ship),
                                          ZERO3)
        np.testing.assert_array_equal(current_n(s, k), [0.0, 0.0])


def test_same_seed_reproduces_and_another_seed_differs(ship: VesselParams) -> None:
    p = environment_from_table(ROUGH)
    a = build_environment(p, ship, 600.0, 1.0, seed=11)
    b = build_environment(p, ship, 600.0, 1.0, seed=11)
    c = build_environment(p, ship, 600.0, 1.0, seed=12)
    longer = build_environment(p, ship, 900.0, 1.0, seed=11)
    for name in ("current_n_m_per_s", "wind_speed_m_per_s", "wave_drift_m2"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(getattr(longer, name)[:601], getattr(a, name))
        assert np.max(np.abs(getattr(a, name) - getattr(c, name))) > 1e-3
    # switching the wind off leaves the current and the waves unchanged (separate streams)
    calm_air = build_environment(dataclasses.replace(p, wind_speed_m_per_s=0.0), ship, 600.0,
                                 1.0, seed=11)
    np.testing.assert_array_equal(calm_air.current_n_m_per_s, a.current_n_m_per_s)
    np.testing.assert_array_equal(calm_air.wave_drift_m2, a.wave_drift_m2)


def test_series_are_read_only(ship: VesselParams) -> None:
    s = build_environment(environment_from_table(ROUGH), ship, 10.0, 1.0, seed=0)
    with pytest.raises(ValueError, match="read-only"):
        s.wind_speed_m_per_s[0] = 0.0
    got = current_n(s, 3)
    got[0] = 99.0  # a copy: the series is unchanged
    assert s.current_n_m_per_s[3, 0] != 99.0


def test_mean_current_matches_the_configured_mean(ship: VesselParams) -> None:
    """Gauss-Markov speed with sigma = 0.1 m/s, T = 100 s over D = 1e5 s: the sample mean has a
    standard deviation sigma sqrt(2T/D) = 4.5e-3 m/s, so 4 of those (0.018 m/s) fails by chance
    with probability 6e-5; the sample std must be within 10 % of sigma (its own relative
    standard deviation is sqrt(T/D) = 3 %)."""
    p = environment_from_table({k: v for k, v in ROUGH.items() if k.startswith("current")})
    s = build_environment(p, ship, 1e5, 1.0, seed=5)
    north, east = s.current_n_m_per_s.T
    assert np.max(np.abs(north)) < 1e-12  # flows exactly to the east (90 deg, "to")
    assert east.mean() == pytest.approx(0.6, abs=4 * 0.1 * math.sqrt(2 * 100 / 1e5))
    assert east.std() == pytest.approx(0.1, rel=0.10)
    lag = round(100.0 / 1.0)  # correlation at one time constant: exp(-1)
    x = east - east.mean()
    assert float(x[:-lag] @ x[lag:] / (x @ x)) == pytest.approx(math.exp(-1.0), abs=0.1)


def test_current_variation_starts_stationary(ship: VesselParams) -> None:
    """x_0 ~ N(0, sigma^2), not 0: over 300 seeds the first sample's std is sigma within 15 %
    (the std estimate's relative standard deviation is 1/sqrt(600) = 4 %)."""
    p = EnvironmentParams(current_speed_m_per_s=1.0, current_variation_m_per_s=0.2,
                          current_time_constant_s=300.0)
    first = [build_environment(p, ship, 0.0, 1.0, seed).current_n_m_per_s[0, 0]
             for seed in range(300)]
    assert float(np.std(first)) == pytest.approx(0.2, rel=0.15)


def test_gusts_follow_the_froya_spectrum(ship: VesselParams) -> None:
    """The discrete harmonics carry the spectrum's variance (int S df over 1/3600 .. 0.5 Hz,
    within 3 %: 200 log bins); a 20000 s record's std is within 6 % of it (the slowest
    harmonics, ~1 h, make the sample variance converge slowly); the mean is the 1-h mean."""
    s = build_environment(EnvironmentParams(wind_speed_m_per_s=15.0), ship, 20000.0, 1.0, 2)
    expected = math.sqrt(quad(lambda f: float(froya_spectrum(np.array(f), 15.0)),
                              1.0 / 3600.0, 0.5, limit=400)[0])
    assert s.gust_std_m_per_s == pytest.approx(expected, rel=0.03)
    assert s.wind_speed_m_per_s.std() == pytest.approx(s.gust_std_m_per_s, rel=0.06)
    assert s.wind_speed_m_per_s.mean() == pytest.approx(15.0, abs=3 * s.gust_std_m_per_s
                                                        * math.sqrt(3600.0 / 20000.0))
    assert 0.08 < expected / 15.0 < 0.13  # turbulence intensity of the Froya model at 15 m/s


def test_jonswap_spectrum_has_its_height_and_peak() -> None:
    """4 sqrt(m0) = H_s within 2 % (the A_gamma normalisation of DNV-RP-C205 is approximate;
    the series normalise on their grid) and the peak at omega_p = 2 pi / T_p."""
    w = np.linspace(0.05, 8.0, 80001)
    for tp, gamma in ((9.0, 3.3), (12.0, 1.0), (7.0, 5.0)):
        s = jonswap_spectrum(w, 3.0, tp, gamma)
        assert 4.0 * math.sqrt(np.trapezoid(s, w)) == pytest.approx(3.0, rel=0.02)
        assert w[np.argmax(s)] == pytest.approx(2 * math.pi / tp, abs=2e-4)


def test_jonswap_point_values() -> None:
    """DNV-RP-C205 (sec. 3.5.5) transcribed at omega / omega_p = 0.9 and 1.1 (sigma = 0.07 below
    the peak, 0.09 above), H_s = 1 m, omega_p = 1 rad/s, gamma = 3.3."""
    a_gamma = 1.0 - 0.287 * math.log(3.3)
    for w, sigma in ((0.9, 0.07), (1.1, 0.09)):
        s_pm = 5.0 / 16.0 * w**-5 * math.exp(-1.25 * w**-4)
        expected = a_gamma * s_pm * 3.3 ** math.exp(-0.5 * ((w - 1.0) / sigma) ** 2)
        got = float(jonswap_spectrum(np.array([w]), 1.0, 2.0 * math.pi, 3.3)[0])
        assert got == pytest.approx(expected, rel=1e-12)


def test_mean_drift_amplitude_is_twice_the_weighted_spectrum(ship: VesselParams) -> None:
    """The series' stationary mean 2 int S(omega) R(omega) d omega against quadrature of the
    continuous spectrum: within 3 % (random frequencies inside 256 bins, and the grid
    normalisation to H_s that the continuous A_gamma misses by ~0.3 %)."""
    hs, tp = 3.0, 9.0
    p = EnvironmentParams(significant_wave_height_m=hs, peak_period_s=tp)
    s = build_environment(p, ship, 0.0, 1.0, seed=2)
    wc = ship.wave_drift.cutoff_frequency_rad_per_s
    wp = 2 * math.pi / tp

    def integrand(w: float) -> float:
        return float(jonswap_spectrum(np.array([w]), hs, tp)[0]) * (w / wc) ** 4 / (
            1 + (w / wc) ** 4)

    expected = 2.0 * quad(integrand, 0.5 * wp, 4.0 * wp, limit=200)[0]
    assert s.wave_drift_mean_m2 == pytest.approx(expected, rel=0.03)


def test_wave_drift_series_has_its_mean(ship: VesselParams) -> None:
    """|z|^2 is exponentially distributed (std = mean) with a correlation time of a few wave
    group periods (<= 60 s); over 20000 s the sample mean is within 10 % (>= 2.5 sigma). The
    mean is below the short-wave bound H_s^2 / 8."""
    p = EnvironmentParams(significant_wave_height_m=3.0, peak_period_s=9.0)
    s = build_environment(p, ship, 20000.0, 1.0, seed=8)
    assert s.wave_drift_m2.mean() == pytest.approx(s.wave_drift_mean_m2, rel=0.10)
    assert 0.0 < s.wave_drift_mean_m2 < 3.0**2 / 8.0
    assert np.all(s.wave_drift_m2 >= 0.0)


def test_change_list_rotates_and_scales_after_the_ramp(ship: VesselParams) -> None:
    p = environment_from_table({**ROUGH, "wind_gust_spectrum": "none", "change": [
        {"time_s": 100.0, "rotate_deg": 180.0, "ramp_s": 50.0, "scale": 0.5}]})
    s = build_environment(p, ship, 300.0, 1.0, seed=1)
    before, mid, after = slice(0, 101), 125, slice(150, 301)

    def delta(a: np.ndarray, b: float) -> np.ndarray:
        return np.abs(np.mod(a - b + math.pi, 2 * math.pi) - math.pi)

    cur_dir = np.arctan2(s.current_n_m_per_s[:, 1], s.current_n_m_per_s[:, 0])
    for angle, start in ((cur_dir, p.current_to_n_rad), (s.wind_from_n_rad, p.wind_from_n_rad),
                         (s.wave_from_n_rad, p.wave_from_n_rad)):
        assert np.all(delta(angle[before], start) < 1e-12)
        assert delta(angle[mid:mid + 1], start + math.pi / 2)[0] < 1e-12  # linear ramp
        assert np.all(delta(angle[after], start + math.pi) < 1e-12)
    np.testing.assert_allclose(s.wind_speed_m_per_s[after], 7.5)
    np.testing.assert_allclose(s.wind_speed_m_per_s[before], 15.0)
    np.testing.assert_allclose(s.scale[mid], 0.75)
    # the weather reversal turns the wind force on a fixed ship around (Y and N change sign)
    f0 = wind_forces_b(float(s.wind_speed_m_per_s[0]), float(s.wind_from_n_rad[0]), _at(0.0),
                       ZERO3, ship)
    f1 = wind_forces_b(float(s.wind_speed_m_per_s[-1]), float(s.wind_from_n_rad[-1]),
                       _at(0.0), ZERO3, ship)
    assert np.sign(f1[1]) == -np.sign(f0[1]) and np.sign(f1[0]) == -np.sign(f0[0])


def test_bad_grid_arguments(ship: VesselParams) -> None:
    with pytest.raises(TimingError):
        build_environment(EnvironmentParams(), ship, 10.0, 0.0, 1)
    with pytest.raises(TimingError):
        build_environment(EnvironmentParams(), ship, float("nan"), 1.0, 1)
    with pytest.raises(ParameterError, match="seed"):
        build_environment(EnvironmentParams(), ship, 10.0, 1.0, -1)
    s = build_environment(EnvironmentParams(), ship, 10.0, 1.0, 1)
    with pytest.raises(IndexError):
        current_n(s, 11)


# --------------------------------------------------------------------------- forces


@pytest.mark.parametrize("wind_from_deg", [0.0, 30.0, 90.0, 135.0, 180.0, 250.0])
def test_wind_force_scales_with_speed_squared(ship: VesselParams, wind_from_deg: float) -> None:
    """At rest the relative wind is the wind: tau = q C(gamma) A, q ~ V^2 exactly."""
    beta = math.radians(wind_from_deg)
    f10 = wind_forces_b(10.0, beta, _at(20.0), ZERO3, ship)
    for v in (5.0, 20.0, 35.0):
        np.testing.assert_allclose(wind_forces_b(v, beta, _at(20.0), ZERO3, ship),
                                   f10 * (v / 10.0) ** 2, rtol=1e-12, atol=1e-9)


def test_wind_force_directions_and_sign_reversal(ship: VesselParams) -> None:
    head = wind_forces_b(20.0, 0.0, _at(0.0), ZERO3, ship)
    stern = wind_forces_b(20.0, math.pi, _at(0.0), ZERO3, ship)
    assert head[0] < 0.0 < stern[0]  # pushed aft by a head wind, forward by a stern wind
    assert abs(head[1]) < 1e-9 * abs(head[0]) and abs(stern[1]) < 1e-9 * abs(stern[0])
    # Blendermann's head and stern coefficients of the file: |X| ratio 0.60 / 0.80
    assert head[0] / stern[0] == pytest.approx(-0.60 / 0.80, rel=1e-12)
    stbd = wind_forces_b(20.0, math.pi / 2, _at(0.0), ZERO3, ship)  # from the east
    port = wind_forces_b(20.0, -math.pi / 2, _at(0.0), ZERO3, ship)
    assert stbd[1] < 0.0 < port[1]  # pushed to port by a wind from starboard
    np.testing.assert_allclose(port[1:], -stbd[1:], rtol=1e-12)
    # beam-wind magnitude: q CD_t A_L
    q = 0.5 * ship.wind.air_density_kg_per_m3 * 20.0**2
    assert port[1] == pytest.approx(q * ship.wind.transverse_drag_coefficient
                                    * ship.wind.lateral_area_m2, rel=1e-12)
    # wind on the starboard bow turns the bow to port (negative yaw moment), weathervaning
    assert wind_forces_b(20.0, math.radians(30.0), _at(0.0), ZERO3, ship)[2] < 0.0
    # moving ahead at 5 m/s in still air is a 5 m/s head wind
    np.testing.assert_allclose(wind_forces_b(0.0, 1.0, _at(0.0), [5.0, 0.0, 0.0], ship),
                               wind_forces_b(5.0, 0.0, _at(0.0), ZERO3, ship), rtol=1e-12)


def test_wind_force_is_heading_relative(ship: VesselParams) -> None:
    # the same wind relative to the bow gives the same body force at any heading
    a = wind_forces_b(12.0, math.radians(60.0), _at(20.0), ZERO3, ship)
    b = wind_forces_b(12.0, math.radians(-100.0), _at(-140.0), ZERO3, ship)
    np.testing.assert_allclose(a, b, rtol=1e-12)


def test_wave_drift_force_directions(ship: VesselParams) -> None:
    head = wave_drift_forces_b(1.0, 0.0, 0.0, ship)
    assert head[0] < 0.0 and abs(head[1]) < 1e-9 * abs(head[0])
    beam = wave_drift_forces_b(1.0, math.pi / 2, 0.0, ship)  # waves from starboard
    rho_g = ship.hull.water_density_kg_per_m3 * ship.hull.gravity_m_per_s2
    assert beam[1] == pytest.approx(-0.5 * rho_g * ship.wave_drift.sway_coefficient
                                    * ship.hull.length_pp_m, rel=1e-12)
    # waves on the starboard bow turn the ship towards beam seas (bow to port: N < 0)
    assert wave_drift_forces_b(1.0, math.radians(30.0), 0.0, ship)[2] < 0.0
    np.testing.assert_allclose(wave_drift_forces_b(2.0, 0.4, 0.1, ship),
                               2.0 * wave_drift_forces_b(1.0, 0.4, 0.1, ship), rtol=1e-12)


def test_wave_drift_follows_the_sin_squared_of_the_incidence(ship: VesselParams) -> None:
    """Faltinsen (1990), ch. 5: the short-wave drift on a wall goes with sin^2 of the angle
    between the waves and the wall, so Y(alpha) = Y(90 deg) sin(alpha)|sin(alpha)| and
    X(alpha) = X(0) cos(alpha)|cos(alpha)|. At 30 deg: 0.25 of the beam sway drift (the former
    sin alpha gave 0.5) and 0.75 of the head surge drift. Rounding only: rel 1e-12."""
    beam = wave_drift_forces_b(1.0, math.pi / 2, 0.0, ship)
    head = wave_drift_forces_b(1.0, 0.0, 0.0, ship)
    at30 = wave_drift_forces_b(1.0, math.radians(30.0), 0.0, ship)
    assert at30[1] == pytest.approx(0.25 * beam[1], rel=1e-12)
    assert at30[0] == pytest.approx(0.75 * head[0], rel=1e-12)
    at60 = wave_drift_forces_b(1.0, math.radians(60.0), 0.0, ship)
    assert at60[0] == pytest.approx(0.25 * head[0], rel=1e-12)
    assert at60[1] == pytest.approx(0.75 * beam[1], rel=1e-12)


@pytest.mark.parametrize("alpha_deg", [10.0, 30.0, 45.0, 75.0, 120.0, 160.0])
def test_wave_drift_symmetries(ship: VesselParams, alpha_deg: float) -> None:
    """Port-starboard: X even, Y and N odd in alpha. Bow-stern (alpha -> pi - alpha): X odd,
    Y even, N odd (sin 2alpha). The force always points down-wave: X cos(alpha) <= 0 and
    Y sin(alpha) <= 0. Only the heading relative to the waves counts."""
    a = math.radians(alpha_deg)
    f = wave_drift_forces_b(1.0, a, 0.0, ship)
    mirror = wave_drift_forces_b(1.0, -a, 0.0, ship)
    np.testing.assert_allclose(mirror, f * np.array([1.0, -1.0, -1.0]), rtol=1e-12, atol=1e-9)
    flip = wave_drift_forces_b(1.0, math.pi - a, 0.0, ship)
    np.testing.assert_allclose(flip, f * np.array([-1.0, 1.0, -1.0]), rtol=1e-12, atol=1e-6)
    assert f[0] * math.cos(a) <= 0.0 and f[1] * math.sin(a) <= 0.0
    np.testing.assert_allclose(wave_drift_forces_b(1.0, a + 0.3, 0.3, ship), f, rtol=1e-12,
                               atol=1e-6)


def test_environment_force_is_wind_plus_drift(ship: VesselParams) -> None:
    s = build_environment(environment_from_table(ROUGH), ship, 50.0, 1.0, seed=4)
    eta, nu = np.array([3.0, -2.0, 0.5]), np.array([0.3, -0.1, 0.004])
    for k in (0, 25, 50):
        expected = (wind_forces_b(float(s.wind_speed_m_per_s[k]), float(s.wind_from_n_rad[k]),
                                  eta, nu, ship)
                    + wave_drift_forces_b(float(s.wave_drift_m2[k]), float(s.wave_from_n_rad[k]),
                                          float(eta[2]), ship))
        np.testing.assert_allclose(environment_forces_b(s, k, eta, nu, ship), expected,
                                   rtol=1e-12)
