"""The one linearisation (slewing.linearization, the Jacobian of plant.derivatives) against the
closed forms written in the docstrings of slewing.stability and analysis.linear: those are
documentation of it, and must say the same."""

from __future__ import annotations

import numpy as np
import pytest

from azimuthsim.analysis import linear
from azimuthsim.params import SlewingParams, load_params
from azimuthsim.slewing import stability

SETS = ("fs3510-paper", "fs3510-physical", "fs3510-realistic")


def closed_form(p: SlewingParams, p0: float, n: int, friction: bool) -> np.ndarray:
    """The 4 x 4 Jacobian at rest, at pressure p0, written out (stability's docstring)."""
    m, cc = p.motor, p.circuit
    d = p.total_displacement_m3_per_rad(n)
    stiff = cc.bulk_modulus_Pa / cc.chamber_volume_m3
    slope = m.viscous_damping_Nm_s_per_rad
    if friction:
        slope += (m.coulomb_friction_coefficient * abs(p0) * d + m.constant_friction_Nm) / (
            m.friction_smoothing_speed_rad_per_s)
    t1 = p.pump.swash_time_constant_s
    return np.array([
        [-1.0 / t1, 0.0, 0.0, 0.0],
        [stiff * p.pump_gain_m3_per_s_per_rad, -stiff * cc.leakage_coefficient_m3_per_s_per_Pa,
         -stiff * d, 0.0],
        [0.0, d / m.shaft_inertia_kg_m2, -slope / m.shaft_inertia_kg_m2, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ])


def assert_entries_close(a: np.ndarray, b: np.ndarray) -> None:
    # each entry to 1e-7 of its own size (central differences of a function linear in alpha
    # and p, smooth in omega: measured ~1e-10)
    np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-300)


@pytest.mark.parametrize("name", SETS)
@pytest.mark.parametrize("motors", [6, 2])
def test_stability_jacobian_is_the_closed_form(name: str, motors: int) -> None:
    p = load_params(name)
    limit = p.circuit.pressure_limit_Pa
    for p0 in (0.0, 0.5 * limit, limit):
        assert_entries_close(stability.jacobian(p, p0, motors),
                             closed_form(p, p0, motors, friction=True)[:3, :3])
    held = stability.jacobian(p, limit, motors, limiter_active=True)
    assert np.all(held[1] == 0.0)
    assert_entries_close(held[2], closed_form(p, limit, motors, friction=True)[2, :3])


def test_the_constant_friction_enters_the_realistic_sets_slope() -> None:
    """The realistic set's bearing torque T_c = 10 N m adds T_c / w_s = 2 N m s/rad to the
    friction slope at rest: the hand-typed Jacobian of earlier versions left it out."""
    p = load_params("fs3510-realistic")
    j = stability.jacobian(p, 0.0)
    m = p.motor
    assert -j[2, 2] * m.shaft_inertia_kg_m2 == pytest.approx(
        m.viscous_damping_Nm_s_per_rad + m.constant_friction_Nm
        / m.friction_smoothing_speed_rad_per_s, rel=1e-7)


@pytest.mark.parametrize("name", SETS)
def test_linear_model_state_space_is_the_closed_form(name: str) -> None:
    p = load_params(name)
    ss = linear.plant_state_space(p)
    assert_entries_close(np.asarray(ss.A), closed_form(p, 0.0, 6, friction=False))
    np.testing.assert_allclose(np.asarray(ss.B).ravel(),
                               [1.0 / p.pump.swash_time_constant_s, 0.0, 0.0, 0.0], rtol=1e-7)
    # and its (p, omega) block has the poles of eq. (8)'s denominator
    lam = np.sort_complex(np.linalg.eigvals(np.asarray(ss.A)[1:3, 1:3]))
    np.testing.assert_allclose(lam, np.sort_complex(linear.poles(p, leakage=True)), rtol=1e-7)
