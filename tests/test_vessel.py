"""3-DOF DP vessel model: parameters, kinematics, free decay, energy, current and RK4 order."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from azimuthsim.dp.vessel import (
    VesselParams,
    current_b,
    kinetic_energy_J,
    linear_damping,
    load_vessel,
    mass_matrix,
    rk4_vessel,
    rotation,
    vessel_derivatives,
    vessel_from_dict,
    vessel_to_dict,
)
from azimuthsim.errors import ParameterError
from vessel_oracle import coriolis_matrix, nonlinear_damping

ZERO3 = np.zeros(3)
NO_CURRENT = np.zeros(2)


@pytest.fixture(scope="module")
def ship() -> VesselParams:
    return load_vessel("hysy286")


@pytest.fixture(scope="module")
def linear_ship(ship: VesselParams) -> VesselParams:
    """The same vessel with the quadratic current load switched off (only D_L remains)."""
    return dataclasses.replace(ship, damping=dataclasses.replace(
        ship.damping, current_surge_coefficient=0.0, cross_flow_drag_coefficient=0.0))


def _simulate(eta: Any, nu: Any, p: VesselParams, h: float, steps: int,
              tau: Any = ZERO3, current: Any = NO_CURRENT) -> tuple[np.ndarray, np.ndarray]:
    etas, nus = [np.array(eta, dtype=float)], [np.array(nu, dtype=float)]
    for _ in range(steps):
        e, n = rk4_vessel(etas[-1], nus[-1], tau, current, p, h)
        etas.append(e)
        nus.append(n)
    return np.array(etas), np.array(nus)


# --------------------------------------------------------------------------- parameters


def test_hysy286_loads_with_its_published_particulars(ship: VesselParams) -> None:
    assert ship.name == "hysy286"
    assert ship.length_m == 141.0 and ship.beam_m == 29.0  # Xinhua 2014
    assert ship.hull.length_pp_m <= ship.hull.length_overall_m


def test_matrices_are_the_bis_scaled_supply_vessel(ship: VesselParams) -> None:
    """The TOML holds M and D_L of Fossen, Sagatun & Sorensen (1996) scaled by the Bis system
    (M = m T M'' T, D = m sqrt(g/L) T D'' T, T = diag(1, 1, L)). The TOML gives D to full
    precision and M_A to the exact products, so 1e-9 relative is only float rounding."""
    m, length, g = ship.inertia.mass_kg, ship.hull.length_pp_m, ship.hull.gravity_m_per_s2
    t = np.diag([1.0, 1.0, length])
    m_bis = np.array([[1.1274, 0, 0], [0, 1.8902, -0.0744], [0, -0.0744, 0.1278]])
    d_bis = np.array([[0.0358, 0, 0], [0, 0.1183, -0.0124], [0, -0.0041, 0.0308]])
    np.testing.assert_allclose(mass_matrix(ship), m * t @ m_bis @ t, rtol=1e-9, atol=1e-3)
    np.testing.assert_allclose(linear_damping(ship), m * math.sqrt(g / length) * t @ d_bis @ t,
                               rtol=1e-9, atol=1e-6)


def test_mass_matrix_is_symmetric_positive_definite(ship: VesselParams) -> None:
    m = mass_matrix(ship)
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)
    d = linear_damping(ship)
    assert np.all(np.linalg.eigvalsh(d + d.T) > 0)


def test_toml_round_trip(ship: VesselParams) -> None:
    assert vessel_from_dict(vessel_to_dict(ship), source="x.toml") == ship


@pytest.mark.parametrize(("section", "key", "value", "needle"), [
    ("damping", "d11_N_s_per_m", -1.0, "damping.d11_N_s_per_m"),
    ("inertia", "mass_kg", float("nan"), "inertia.mass_kg must be finite"),
    ("hull", "beam_m", "29", "hull.beam_m must be a number"),
    ("inertia", "ma23_kg_m", -1e12, "not positive definite"),
    ("damping", "d23_N_s", 1e11, "not dissipative"),
])
def test_bad_values_are_rejected(ship: VesselParams, section: str, key: str, value: Any,
                                 needle: str) -> None:
    d = vessel_to_dict(ship)
    d[section][key] = value
    with pytest.raises(ParameterError, match=needle):
        vessel_from_dict(d)


def test_unknown_and_missing_keys_are_rejected(ship: VesselParams, tmp_path: Path) -> None:
    d = vessel_to_dict(ship)
    d["wind"]["colour"] = 1.0
    with pytest.raises(ParameterError, match=r"unknown key wind\.colour"):
        vessel_from_dict(d)
    d = vessel_to_dict(ship)
    del d["hull"]["draught_m"]
    with pytest.raises(ParameterError, match=r"missing key hull\.draught_m"):
        vessel_from_dict(d)
    d = vessel_to_dict(ship)
    d["extras"] = {}
    with pytest.raises(ParameterError, match="unknown section"):
        vessel_from_dict(d)
    with pytest.raises(ParameterError, match="unknown vessel"):
        load_vessel("queen-mary")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n", encoding="utf-8")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_vessel(str(bad))


def test_load_by_path(ship: VesselParams, tmp_path: Path) -> None:
    import azimuthsim.dp

    src = Path(azimuthsim.dp.__file__).parent / "data" / "hysy286.toml"
    copy = tmp_path / "copy.toml"
    copy.write_text(src.read_text("utf-8"), encoding="utf-8")
    assert load_vessel(str(copy)) == ship


# --------------------------------------------------------------------------- kinematics


@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0))
def test_rotation_is_orthonormal_and_composes(a: float, b: float) -> None:
    r = rotation(a)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(rotation(a) @ rotation(b), rotation(a + b), atol=1e-13)


def test_rotation_maps_surge_to_the_heading() -> None:
    # heading east (pi/2): forward motion is eastward, starboard is south
    np.testing.assert_allclose(rotation(math.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                               atol=1e-15)
    np.testing.assert_allclose(rotation(math.pi / 2) @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0],
                               atol=1e-15)


def test_current_in_body_frame() -> None:
    # 1 m/s to the east, ship heading east: all surge; heading north: all sway to starboard
    np.testing.assert_allclose(current_b(math.pi / 2, [0.0, 1.0]), [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(current_b(0.0, [0.0, 1.0]), [0.0, 1.0, 0.0], atol=1e-15)


@given(st.tuples(*[st.floats(-3.0, 3.0)] * 2, st.floats(-0.05, 0.05)))
def test_coriolis_is_skew_symmetric(ship: VesselParams, nu: tuple[float, float, float]) -> None:
    c = coriolis_matrix(nu, ship)
    np.testing.assert_allclose(c, -c.T, rtol=0, atol=1e-6)


def test_inputs_are_not_mutated(ship: VesselParams) -> None:
    eta, nu, tau, cur = (np.array([1.0, 2.0, 0.3]), np.array([0.5, -0.2, 0.01]),
                         np.array([1e5, 2e5, 1e6]), np.array([0.3, -0.1]))
    copies = [x.copy() for x in (eta, nu, tau, cur)]
    vessel_derivatives(eta, nu, tau, cur, ship)
    rk4_vessel(eta, nu, tau, cur, ship, 0.5)
    for x, c in zip((eta, nu, tau, cur), copies, strict=True):
        np.testing.assert_array_equal(x, c)


# --------------------------------------------------------------------------- free decay


def test_surge_free_decay_matches_the_linear_solution(linear_ship: VesselParams) -> None:
    """Pure surge excites nothing else (C(nu) nu = 0 for v = r = 0), so with the quadratic
    damping off u(t) = u0 exp(-d11 t / m11) and north(t) = u0 T (1 - exp(-t/T)) exactly. RK4 at
    h = 1 s on T = m11/d11 = 115 s has a global relative error ~ (h/T)^4 / 120 ~ 5e-11, so
    1e-8 leaves margin while a 0.1 % error in d11 or m11 (1e-3 t/T) fails."""
    m11 = mass_matrix(linear_ship)[0, 0]
    d11 = linear_damping(linear_ship)[0, 0]
    tc = m11 / d11
    etas, nus = _simulate(ZERO3, [1.0, 0.0, 0.0], linear_ship, 1.0, 300)
    t = np.arange(301.0)
    np.testing.assert_allclose(nus[:, 0], np.exp(-t / tc), rtol=1e-8)
    np.testing.assert_allclose(etas[:, 0], tc * (1 - np.exp(-t / tc)), rtol=1e-8, atol=1e-12)
    assert np.all(nus[:, 1:] == 0.0) and np.all(etas[:, 1:] == 0.0)


def test_sway_yaw_free_decay_matches_the_linear_solution(linear_ship: VesselParams) -> None:
    """Sway-yaw decay against expm(-M22^-1 D22 t) of the coupled 2x2 linear part.

    The model's only nonlinearity left is C(nu) nu, quadratic in the velocities; from v0 = 1 mm/s
    and r0 = 1e-5 rad/s it induces a surge of ~1e-6 m/s whose coupling back into sway/yaw is
    ~1e-7 of the damping force. RK4 adds ~1e-9 (h = 0.5 s on T6 = 15 s). Tolerance 1e-5 of the
    initial value; a wrong sign of d23 or d32 changes the solution by > 1e-2."""
    m = mass_matrix(linear_ship)[1:, 1:]
    d = linear_damping(linear_ship)[1:, 1:]
    x0 = np.array([1e-3, 1e-5])
    h, steps = 0.5, 400
    _, nus = _simulate(ZERO3, [0.0, *x0], linear_ship, h, steps)
    a = -np.linalg.solve(m, d)
    for k in range(0, steps + 1, 20):
        expected = expm(a * k * h) @ x0
        assert abs(nus[k, 1] - expected[0]) < 1e-5 * x0[0]
        assert abs(nus[k, 2] - expected[1]) < 1e-5 * x0[1]
    assert np.max(np.abs(nus[:, 0])) < 1e-5  # the induced surge stays second-order small


# --------------------------------------------------------------------------- energy


velocities = st.tuples(st.floats(-3.0, 3.0), st.floats(-2.0, 2.0), st.floats(-0.03, 0.03))


@settings(max_examples=60)
@given(nu=velocities)
def test_power_of_the_unforced_vessel_is_never_positive(ship: VesselParams,
                                                        nu: tuple[float, float, float]) -> None:
    """With no current nu_r = nu and dE/dt = nu^T M nu_dot = -nu^T (D_L nu + d_c(nu)) <= 0
    (C skew-symmetric). The bound
    allows float rounding of the products: 1e-9 of the dissipated power."""
    _, nu_dot = vessel_derivatives(ZERO3, nu, ZERO3, NO_CURRENT, ship)
    power = float(np.asarray(nu) @ mass_matrix(ship) @ nu_dot)
    dissipated = float(np.asarray(nu) @ (linear_damping(ship) @ nu + nonlinear_damping(nu, ship)))
    assert dissipated >= 0.0
    assert power == pytest.approx(-dissipated, rel=1e-9, abs=1e-9)


@settings(max_examples=15, deadline=None)
@given(nu=velocities, psi=st.floats(-math.pi, math.pi))
def test_kinetic_energy_never_increases(ship: VesselParams, nu: tuple[float, float, float],
                                        psi: float) -> None:
    """Along RK4 steps (h = 1 s) of the free nonlinear vessel. RK4's energy error per step is
    O(h^5) while the dissipation per step is O(h); 1e-12 relative only absorbs rounding."""
    _, nus = _simulate([0.0, 0.0, psi], nu, ship, 1.0, 120)
    e = np.array([kinetic_energy_J(n, ship) for n in nus])
    assert np.all(np.diff(e) <= 1e-12 * e[:-1] + 1e-9)


def test_quadratic_load_terms_only_dissipate_relative_flow(ship: VesselParams) -> None:
    """nu_r . d_c(nu_r) >= 0 for any relative velocity (the OCIMF surge term is
    k |u_r| u_r^2 >= 0 and the strip integral int (v_r + x r)^2 |v_r + x r| dx >= 0)."""
    rng = np.random.default_rng(3)
    for nu_r in rng.uniform([-3.0, -3.0, -0.05], [3.0, 3.0, 0.05], (500, 3)):
        assert float(nu_r @ nonlinear_damping(nu_r, ship)) >= 0.0


def test_free_vessel_in_a_head_current_drifts_to_the_load_balance(ship: VesselParams) -> None:
    """D_L acts on nu and the current load on nu_r, so the unforced vessel no longer drifts
    with the water: in a current along its heading it stays in pure surge (v = r = 0 by
    symmetry) and settles where d11 u = k (u_c - u)^2, k = 1/2 rho L_pp T C_Xc, i.e.
    u = ((2 k u_c + d11) - sqrt((2 k u_c + d11)^2 - 4 k^2 u_c^2)) / (2 k) = 0.024 m/s in a
    0.5 m/s current (the former D_L nu_r gave u -> u_c). The time constant
    m11 / (d11 + 2 k |u_r|) is ~100 s, so after 1500 s the gap is e^-15 of the start."""
    uc = 0.5
    etas, nus = _simulate(ZERO3, ZERO3, ship, 1.0, 1500, current=np.array([uc, 0.0]))
    k = ship.constants.current_surge_factor_kg_per_m
    d11 = linear_damping(ship)[0, 0]
    b = 2.0 * k * uc + d11
    u_ss = (b - math.sqrt(b * b - 4.0 * k * k * uc * uc)) / (2.0 * k)
    assert 0.0 < u_ss < 0.1 * uc
    assert nus[-1, 0] == pytest.approx(u_ss, rel=1e-6)
    assert np.all(np.diff(nus[:, 0]) >= 0.0)  # monotone approach from rest
    assert np.all(nus[:, 1:] == 0.0) and np.all(etas[:, 1:] == 0.0)


# --------------------------------------------------------------------------- RK4 order


def test_rk4_converges_with_order_four(ship: VesselParams) -> None:
    """Global error at t = 40 s for h = 4, 2, 1 s against h = 1/16 s: halving h divides it by
    2^4 = 16 for a fourth-order method. Forced, with a current and all nonlinear terms on; the
    state stays where |v_r| > |r| L/2, so the right-hand side is smooth. log2 ratios in
    [3.6, 4.4] accept the pre-asymptotic spread and reject order 3 or 5."""
    eta0, nu0 = [10.0, -5.0, 0.4], [0.8, 0.6, 0.002]
    tau, cur = np.array([2e5, 3e5, 5e6]), np.array([0.4, 0.2])

    def final(h: float) -> np.ndarray:
        etas, nus = _simulate(eta0, nu0, ship, h, round(40.0 / h), tau=tau, current=cur)
        return np.concatenate((etas[-1], nus[-1]))

    ref = final(1.0 / 16.0)
    errors = [np.max(np.abs(final(h) - ref) / (np.abs(ref) + 1.0)) for h in (4.0, 2.0, 1.0)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.6) & (orders < 4.4)), orders


def test_rk4_rejects_bad_arguments(ship: VesselParams) -> None:
    with pytest.raises(ParameterError, match="h_s"):
        rk4_vessel(ZERO3, ZERO3, ZERO3, NO_CURRENT, ship, 0.0)
    with pytest.raises(ParameterError, match=r"current_n_m_per_s \(2,\)"):
        rk4_vessel(ZERO3, ZERO3, ZERO3, ZERO3, ship, 1.0)
