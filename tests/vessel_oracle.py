"""The vessel's equations of motion in Fossen's matrix form: the tests' oracle for
``dp.vessel.vessel_rhs`` (which writes them out on flat values).

Written from the book, not from the package: C(nu_r) = C_RB(nu_r) + C_A(nu_r) (Fossen 2021,
Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., ch. 6, 3-DOF maneuvering
model; ch. 10, Property 10.1) and the cross-flow drag integrals (ch. 6) by Gauss-Legendre quadrature
instead of the package's closed form.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike

from azimuthsim.dp.vessel import VesselParams


def coriolis_matrix(nu_r_b: ArrayLike, p: VesselParams) -> np.ndarray:
    """C(nu_r) (3x3, skew-symmetric): C_RB independent of the linear velocities, C_A of the
    symmetric added mass."""
    u, v, r = (float(x) for x in np.asarray(nu_r_b, dtype=float))
    i = p.inertia
    m, xg = i.mass_kg, i.cg_x_m
    c_rb = np.array([[0.0, -m * r, -m * xg * r], [m * r, 0.0, 0.0], [m * xg * r, 0.0, 0.0]])
    a = i.ma22_kg * v + i.ma23_kg_m * r
    b = i.ma11_kg * u
    c_a = np.array([[0.0, 0.0, -a], [0.0, 0.0, b], [a, -b, 0.0]])
    return np.asarray(c_rb + c_a)


def _strip(v: float, r: float, length_m: float, moment: bool) -> float:
    """The strip integral over [-L/2, L/2], split where the cross-flow v + x r changes sign:
    on each piece the integrand is +-(v + x r)^2 (times x), a polynomial of degree <= 3, which
    3-point Gauss-Legendre integrates exactly."""
    half = 0.5 * length_m
    cuts = [-half, half]
    if r != 0.0 and abs(v / r) < half:
        cuts.insert(1, -v / r)
    nodes, weights = np.polynomial.legendre.leggauss(3)
    total = 0.0
    for lo, hi in itertools.pairwise(cuts):
        x = 0.5 * (hi - lo) * nodes + 0.5 * (hi + lo)
        w = v + x * r
        f = (x if moment else 1.0) * np.abs(w) * w
        total += 0.5 * (hi - lo) * float(np.dot(weights, f))
    return total


def nonlinear_damping(nu_r_b: ArrayLike, p: VesselParams) -> np.ndarray:
    """d_c(nu_r): surge 1/2 rho L T C_Xc |u_r| u_r; sway and yaw 1/2 rho T C_D times the
    cross-flow integrals of |v + x r|(v + x r) and x |v + x r|(v + x r) over the hull."""
    u, v, r = (float(x) for x in np.asarray(nu_r_b, dtype=float))
    k = p.constants
    return np.array([k.current_surge_factor_kg_per_m * abs(u) * u,
                     k.cross_flow_factor_kg_per_m2 * _strip(v, r, k.length_pp_m, False),
                     k.cross_flow_factor_kg_per_m2 * _strip(v, r, k.length_pp_m, True)])
