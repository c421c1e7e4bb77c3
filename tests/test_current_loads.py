"""Current loads on the DP vessel: quadratic (OCIMF-type) on the relative velocity, not linear.

Numbers (docs/dp-model.md, "Current loads"): HYSY 286, L_pp = 130 m, T = 7 m, rho = 1025 kg/m^3,
1/2 rho L_pp T = 466,375 kg/m. In a 0.5 m/s current (q-factor V^2 = 0.25 m^2/s^2):
beam  Y = 466,375 x 0.645 (C_D, Hoerner at B/2T) x 0.25 = 75.2 kN,
head  X = 466,375 x 0.04 (C_Xc, OCIMF 1994 order)  x 0.25 = 4.66 kN.
The former model (D_L on nu_r) gave 382 kN and 94 kN; the bands below (50-200 kN, < 30 kN) are
the review's OCIMF-type plausibility bounds and reject it.
"""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from azimuthsim.dp.scenario import SCENARIO_NAMES, DPScenario, load_scenario
from azimuthsim.dp.simulator import simulate_dp
from azimuthsim.dp.vessel import (
    VesselParams,
    current_b,
    linear_damping,
    load_vessel,
    mass_matrix,
    vessel_derivatives,
)
from vessel_oracle import coriolis_matrix, nonlinear_damping

ZERO3 = np.zeros(3)
V_C = 0.5  # m/s, the review's reference current


@pytest.fixture(scope="module")
def ship() -> VesselParams:
    return load_vessel("hysy286")


def hull_load(p: VesselParams, heading_rad: float, current_n: tuple[float, float],
              nu: np.ndarray = ZERO3) -> np.ndarray:
    """The current's load on the hull (X, Y, N) in b: minus the tau that keeps nu_dot = 0.

    vessel_rhs is affine in tau with slope M^-1 (nu_dot = M^-1 (tau - f) + nu_c_dot, and
    nu_c_dot = 0 at r = 0), so the holding force is tau_hold = -M nu_dot(tau = 0)."""
    _, nu_dot = vessel_derivatives([0.0, 0.0, heading_rad], nu, ZERO3, current_n, p)
    tau_hold = -mass_matrix(p) @ nu_dot
    return -tau_hold


def test_beam_current_load_is_quadratic_and_of_ocimf_size(ship: VesselParams) -> None:
    # heading north, current flowing to the east: on the beam from port, pushes to starboard
    load = hull_load(ship, 0.0, (0.0, V_C))
    assert 50e3 <= load[1] <= 200e3, load
    # the strip integral at r = 0: 1/2 rho L_pp T C_D V^2 (rounding only)
    h, d = ship.hull, ship.damping
    expected = 0.5 * h.water_density_kg_per_m3 * h.length_pp_m * h.draught_m \
        * d.cross_flow_drag_coefficient * V_C**2
    assert load[1] == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(75.2e3, rel=1e-3)
    # no surge force and no yaw moment from a pure beam flow on a fore-aft symmetric strip model
    assert abs(load[0]) < 1e-9 * load[1] and abs(load[2]) < 1e-6 * load[1] * h.length_pp_m


def test_head_current_load_is_small(ship: VesselParams) -> None:
    # heading north, current flowing to the south: head-on, pushes the ship aft
    load = hull_load(ship, 0.0, (-V_C, 0.0))
    assert -30e3 < load[0] < 0.0, load
    h, d = ship.hull, ship.damping
    expected = 0.5 * h.water_density_kg_per_m3 * h.length_pp_m * h.draught_m \
        * d.current_surge_coefficient * V_C**2
    assert -load[0] == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(4.66e3, rel=1e-3)
    assert abs(load[1]) < 1e-9 * abs(load[0]) and abs(load[2]) < 1e-9 * abs(load[0])


def test_linear_damping_makes_no_steady_current_load(ship: VesselParams) -> None:
    """D_L acts on nu only: scaling it changes nothing at nu = 0 (the old model's load was
    D_L nu_c + ..., which would double here)."""
    d = ship.damping
    stiff = dataclasses.replace(ship, damping=dataclasses.replace(
        d, d11_N_s_per_m=2.0 * d.d11_N_s_per_m, d22_N_s_per_m=2.0 * d.d22_N_s_per_m,
        d23_N_s=2.0 * d.d23_N_s, d32_N_s=2.0 * d.d32_N_s, d33_N_m_s=2.0 * d.d33_N_m_s))
    for cur in ((0.0, V_C), (-V_C, 0.0), (0.3, -0.4)):
        np.testing.assert_allclose(hull_load(stiff, 0.7, cur), hull_load(ship, 0.7, cur),
                                   rtol=1e-12, atol=1e-6)


@pytest.mark.parametrize("to_deg", [0.0, 90.0, 135.0, 200.0])
def test_current_load_scales_with_speed_squared_and_reverses(ship: VesselParams,
                                                             to_deg: float) -> None:
    a = math.radians(to_deg)
    one = hull_load(ship, 0.0, (math.cos(a), math.sin(a)))
    half = hull_load(ship, 0.0, (V_C * math.cos(a), V_C * math.sin(a)))
    back = hull_load(ship, 0.0, (-math.cos(a), -math.sin(a)))
    np.testing.assert_allclose(one, 4.0 * half, rtol=1e-12, atol=1e-6)
    # X and Y odd in the flow; N = Munk moment (a22 - a11) u_r v_r, even
    np.testing.assert_allclose(back[:2], -one[:2], rtol=1e-12, atol=1e-6)
    assert back[2] == pytest.approx(one[2], rel=1e-12, abs=1e-3)


@settings(max_examples=40)
@given(nu=st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-0.05, 0.05)),
       cur=st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)), psi=st.floats(-4.0, 4.0))
def test_load_terms_are_the_helpers_and_dissipate(ship: VesselParams, nu: tuple[float, ...],
                                                  cur: tuple[float, float], psi: float) -> None:
    """vessel_rhs = M^-1 (tau - C(nu_r) nu_r - D_L nu - d_c(nu_r)) + nu_c_dot with the matrix
    helpers, and the quadratic part only dissipates: nu_r . d_c(nu_r) >= 0."""
    nu_a = np.asarray(nu)
    nu_c = current_b(psi, cur)
    nu_r = nu_a - nu_c
    _, nu_dot = vessel_derivatives([0.0, 0.0, psi], nu_a, ZERO3, cur, ship)
    r = nu_a[2]
    nu_c_dot = np.array([r * nu_c[1], -r * nu_c[0], 0.0])
    rhs = -(coriolis_matrix(nu_r, ship) @ nu_r + linear_damping(ship) @ nu_a
            + nonlinear_damping(nu_r, ship))
    scale = np.abs(mass_matrix(ship) @ (nu_dot - nu_c_dot)).max() + 1.0
    np.testing.assert_allclose(mass_matrix(ship) @ (nu_dot - nu_c_dot), rhs, rtol=0,
                               atol=1e-9 * scale)
    assert float(nu_r @ nonlinear_damping(nu_r, ship)) >= 0.0


# --------------------------------------------------------------------------- DP end to end


def _shipped(name: str) -> DPScenario:
    """A shipped scenario by name once scenario.SCENARIO_NAMES lists it, else by its path."""
    if name in SCENARIO_NAMES:
        return load_scenario(name)
    return load_scenario(str(resources.files("azimuthsim.dp") / "scenarios" / f"{name}.toml"))


def _mean_thrust(name: str) -> tuple[np.ndarray, DPScenario]:
    """Mean thruster force over 200-400 s. The PID's integral action has settled to < 1 % of
    the load after ~200 s (the 100 s block means from t = 100 s on are within 2 % of the final
    value; the position error is below 0.25 m at 200 s)."""
    sc = _shipped(name)
    run = simulate_dp(sc, thrusters="ideal", allocator="pinv", duration_s=400.0)
    c = run.columns
    last = c["time_s"] >= 200.0
    return np.array([np.mean(c["tau_thr_x_N"][last]), np.mean(c["tau_thr_y_N"][last]),
                     np.mean(c["tau_thr_n_Nm"][last])]), sc


def test_dp_holds_a_beam_current_with_an_ocimf_sized_thrust() -> None:
    mean, sc = _mean_thrust("current-only")
    env = sc.environment
    assert env.current_speed_m_per_s == V_C and env.wind_speed_m_per_s == 0.0
    assert env.significant_wave_height_m == 0.0
    # the current pushes to starboard: the thrusters push to port, 75 kN
    assert 50e3 <= -mean[1] <= 200e3, mean
    assert abs(mean[0]) < 5e3


def test_dp_holds_a_head_current_with_a_small_thrust() -> None:
    mean, sc = _mean_thrust("current-head")
    assert sc.environment.current_speed_m_per_s == V_C
    assert abs(mean[0]) < 30e3, mean
    assert mean[0] > 0.0  # the thrusters push forward against the head current
    assert abs(mean[1]) < 1e3
