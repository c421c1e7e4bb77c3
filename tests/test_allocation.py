"""Thrust allocation: pinv, qp and qp-slew on random layouts, feasible and infeasible demands.

Tolerances. The QPs run in scaled units (forces over F0 = the largest rated thrust, the moment
over F0 L0, L0 = the largest lever arm). For a feasible demand the answer that the refinement
certifies (a KKT point with B u = tau) is exact to round-off. One it cannot certify carries the
slack penalty's bias |s| ~ |tau_s| / (Q lambda) with Q = 1e6, plus ADMM's own error, ~eps |tau_s| /
lambda with eps = 1e-6 (OSQP solves for the shift from the least-norm answer, so its relative
termination is on O(|u|) quantities); lambda is the smallest nonzero eigenvalue of B_s B_s^T.
With |tau_s| <= 6 (six thrusters) and the layouts drawn with lambda >= 0.05 (``_conditioned``:
thrusters not piled onto one point) both stay below ~1.2e-4, so the checks use 5e-4 of F0 (and of
F0 L0) - about 400 N on an 800 kN thruster. A solver that ignores a thruster, a row or a sign
misses by O(1) (docs/allocation.md lists the mutations these tests catch).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from azimuthsim.dp.allocation import (
    METHODS,
    STATUS_FALLBACK,
    STATUS_OK,
    STATUS_SATURATED,
    AllocationResult,
    make_allocator,
)
from azimuthsim.dp.allocation.base import TINY_THRUST_FRACTION, make_geometry
from azimuthsim.dp.allocation.osqp_adapter import Solution
from azimuthsim.dp.allocation.qp import DEFAULT_SLACK_WEIGHT
from azimuthsim.dp.allocation.qp_slew import wedge_for
from azimuthsim.dp.layout import ThrusterSpec, allowed, generalized_force, in_sector
from azimuthsim.errors import InputError
from azimuthsim.slewing.azimuth_optimizer import shortest_rotation

PI = math.pi
POLY_R = math.cos(PI / 16)  # the 16-gon's inscribed circle, relative to T_max
TOL = 5e-4  # scaled shortfall tolerance for feasible demands (module docstring)
# AZIMUTHSIM_ALLOC_EXAMPLES=3000 for a soak (~2 min); the default keeps the file well under 30 s
EXAMPLES = int(os.environ.get("AZIMUTHSIM_ALLOC_EXAMPLES", "150"))
FAST = settings(deadline=None, max_examples=EXAMPLES,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# --- strategies -------------------------------------------------------------------------------

@st.composite
def thruster(draw: st.DrawFn, i: int) -> ThrusterSpec:
    kind = draw(st.sampled_from(["azimuth", "tunnel"]))
    x = draw(st.floats(-75.0, 75.0))
    y = draw(st.floats(-15.0, 15.0))
    t_max = draw(st.floats(50e3, 1e6))
    if kind == "azimuth":
        sectors: list[tuple[float, float]] = []
        lo = draw(st.floats(-PI, PI))
        for _ in range(draw(st.integers(0, 2))):
            width = draw(st.floats(math.radians(10), math.radians(90)))
            sectors.append((lo, lo + width))
            # the next one at least 5 deg on (the layout refuses gaps under 4 deg): two
            # sectors of <= 90 deg and a gap of <= 170 deg leave >= 10 deg round to the first
            lo += width + draw(st.floats(math.radians(5), math.radians(170)))
        return ThrusterSpec(name=f"az{i}", kind="azimuth", x_m=x, y_m=y, max_thrust_N=t_max,
                            forbidden_sectors_rad=tuple(sectors))
    return ThrusterSpec(name=f"tun{i}", kind="tunnel", x_m=x, y_m=y, max_thrust_N=t_max,
                        reverse_thrust_fraction=draw(st.floats(0.0, 1.0)),
                        angle_rad=draw(st.sampled_from([PI / 2, -PI / 2, 0.0, PI / 3])))


def _conditioned(specs: tuple[ThrusterSpec, ...]) -> bool:
    """Smallest nonzero eigenvalue of B_s B_s^T (scaled) >= 0.05, or exactly rank deficient."""
    g = make_geometry(specs, None)
    ev = np.linalg.eigvalsh(g.B_s @ g.B_s.T)
    return bool(np.all((ev > 0.05) | (ev < 1e-9)))


@st.composite
def layout(draw: st.DrawFn, conditioned: bool = True) -> tuple[ThrusterSpec, ...]:
    n = draw(st.integers(2, 6))
    specs = tuple(draw(thruster(i)) for i in range(n))
    if conditioned:
        assume(_conditioned(specs))
    return specs


@st.composite
def feasible_case(draw: st.DrawFn, slew: bool
                  ) -> tuple[tuple[ThrusterSpec, ...], Any, Any, Any, Any]:
    """(specs, tau, a0, available, slew_limit) with tau = generalized_force of admissible thrust.

    Azimuth thrust inside the 16-gon's inscribed circle, directions outside the sectors; for
    qp-slew the current angle a0 is within the slew limit of the drawn direction, with no sector
    on the arc between them.
    """
    specs = draw(layout())
    n = len(specs)
    avail = np.array([draw(st.booleans()) or i == 0 for i in range(n)])
    thrust = np.zeros(n)
    angle = np.zeros(n)
    a0 = np.zeros(n)
    limit = np.zeros(n)
    for i, s in enumerate(specs):
        if s.kind == "tunnel":
            angle[i] = s.angle_rad
            if avail[i]:
                thrust[i] = draw(st.floats(s.min_thrust_N, s.max_thrust_N))
            continue
        a = draw(st.floats(-PI, PI))
        assume(all(not in_sector(a + d, sec) for sec in s.forbidden_sectors_rad
                   for d in (-1e-3, 0.0, 1e-3)))
        angle[i] = a
        turns = draw(st.integers(-3, 3)) * 2 * PI
        delta = draw(st.floats(-1.2, 1.2)) if slew else draw(st.floats(-PI, PI))
        arc = np.linspace(a, a + delta, 400)
        if any(in_sector(float(p), sec) for p in arc for sec in s.forbidden_sectors_rad):
            delta = 0.0
        a0[i] = a + delta + turns
        limit[i] = abs(delta) + draw(st.floats(0.02, 0.3))  # "wide enough": not at the edge
        if avail[i]:
            thrust[i] = draw(st.floats(0.0, 0.999 * POLY_R * s.max_thrust_N))
    return specs, generalized_force(specs, thrust, angle), a0, avail, limit


@st.composite
def any_case(draw: st.DrawFn) -> tuple[tuple[ThrusterSpec, ...], Any, Any, Any, Any]:
    """Any demand (up to 1e12 N, N m), any current angle, availability and slew limit."""
    specs = draw(layout(conditioned=False))
    n = len(specs)
    mag = draw(st.sampled_from([0.0, 1e3, 1e5, 1e6, 1e7, 1e9, 1e12]))
    tau = np.array([draw(st.floats(-1.0, 1.0)) * mag for _ in range(3)])
    a0 = np.array([draw(st.floats(-60.0, 60.0)) for _ in range(n)])
    avail = np.array([draw(st.booleans()) for _ in range(n)])
    limit = np.array([draw(st.floats(0.0, 2 * PI)) for _ in range(n)])
    return specs, tau, a0, avail, limit


def scaled_shortfall(specs: tuple[ThrusterSpec, ...], res: AllocationResult) -> float:
    g = make_geometry(specs, None)
    return float(np.max(np.abs(res.shortfall_b / g.tau_scale)))


def check_admissible(specs: tuple[ThrusterSpec, ...], res: AllocationResult, tau: Any, a0: Any,
                     avail: Any) -> None:
    """What every method guarantees for every input."""
    n = len(specs)
    for arr, shape in ((res.thrust_N, (n,)), (res.azimuth_rad, (n,)),
                       (res.achieved_tau_b, (3,)), (res.shortfall_b, (3,))):
        assert arr.shape == shape
        assert np.all(np.isfinite(arr))
    assert res.status in (STATUS_OK, STATUS_SATURATED, STATUS_FALLBACK)
    for i, s in enumerate(specs):
        t = res.thrust_N[i]
        if s.kind == "azimuth":
            assert 0.0 <= t <= s.max_thrust_N
            assert abs(res.azimuth_rad[i] - a0[i]) <= PI + 1e-9  # stays near the current angle
        else:
            assert s.min_thrust_N <= t <= s.max_thrust_N
            assert res.azimuth_rad[i] == s.angle_rad
        if not avail[i]:
            assert t == 0.0
            if s.kind == "azimuth":
                assert res.azimuth_rad[i] == a0[i]
    achieved = generalized_force(specs, res.thrust_N, res.azimuth_rad)
    np.testing.assert_allclose(res.achieved_tau_b, achieved, rtol=0, atol=1e-9 * (
        1.0 + float(np.max(np.abs(achieved)))))
    np.testing.assert_allclose(res.shortfall_b, np.asarray(tau) - res.achieved_tau_b, rtol=0,
                               atol=1e-9 * (1.0 + float(np.max(np.abs(tau)))))


def check_slew_and_sectors(specs: tuple[ThrusterSpec, ...], res: AllocationResult, a0: Any,
                           limit: Any) -> None:
    for i, s in enumerate(specs):
        if s.kind != "azimuth":
            continue
        a = float(res.azimuth_rad[i])
        if res.thrust_N[i] > 0.0:
            assert abs(shortest_rotation(a - a0[i])) <= limit[i] + 1e-9
            assert allowed(s, a), (a, s.forbidden_sectors_rad)
        if allowed(s, float(a0[i])):  # from an allowed angle, even an idle one stays allowed
            assert allowed(s, a)


# --- feasible demands are met ----------------------------------------------------------------

@FAST
@given(feasible_case(slew=False))
def test_qp_meets_feasible_demand(case: tuple[Any, ...]) -> None:
    specs, tau, a0, avail, limit = case
    res = make_allocator("qp", specs).allocate(tau, a0, avail, limit)
    check_admissible(specs, res, tau, a0, avail)
    assert scaled_shortfall(specs, res) <= TOL, res
    assert res.status == STATUS_OK


@FAST
@given(feasible_case(slew=True))
def test_qp_slew_meets_feasible_demand_within_slew_and_sectors(case: tuple[Any, ...]) -> None:
    specs, tau, a0, avail, limit = case
    res = make_allocator("qp-slew", specs).allocate(tau, a0, avail, limit)
    check_admissible(specs, res, tau, a0, avail)
    check_slew_and_sectors(specs, res, a0, limit)
    assert scaled_shortfall(specs, res) <= TOL, res
    assert res.status == STATUS_OK


@FAST
@given(layout(), st.data())
def test_pinv_reproduces_demand_when_nothing_saturates(specs: tuple[ThrusterSpec, ...],
                                                       data: st.DataObject) -> None:
    # tau from extended forces u with ||u||_2 <= min capacity: the least-norm u* has
    # ||u*||_2 <= ||u||_2, so no column of u* exceeds any thruster's forward or reverse limit
    # (tunnels drawn here all reverse at full capacity).
    specs = tuple(ThrusterSpec(name=s.name, kind=s.kind, x_m=s.x_m, y_m=s.y_m,
                               max_thrust_N=s.max_thrust_N, angle_rad=s.angle_rad,
                               reverse_thrust_fraction=1.0 if s.kind == "tunnel" else 0.0)
                  for s in specs)
    g = make_geometry(specs, None)
    cap = min(s.max_thrust_N for s in specs)
    u = np.array(data.draw(st.lists(st.floats(-1.0, 1.0), min_size=g.m, max_size=g.m)))
    norm = float(np.linalg.norm(u))
    assume(norm > 1e-6)
    u = u / norm * cap * data.draw(st.floats(0.0, 0.99))
    tau = g.B @ u
    n = len(specs)
    a0 = np.zeros(n)
    res = make_allocator("pinv", specs).allocate(tau, a0, np.ones(n, bool), np.zeros(n))
    check_admissible(specs, res, tau, a0, np.ones(n, bool))
    # exact but for azimuths below the idle threshold, which are dropped
    atol = (n * TINY_THRUST_FRACTION + 1e-9) * g.tau_scale
    assert np.all(np.abs(res.achieved_tau_b - tau) <= atol), (res, tau)
    assert res.status == STATUS_OK


@FAST
@given(any_case())
def test_pinv_exact_whenever_no_thruster_is_at_a_limit(case: tuple[Any, ...]) -> None:
    specs, tau, a0, avail, limit = case
    res = make_allocator("pinv", specs).allocate(tau, a0, avail, limit)
    check_admissible(specs, res, tau, a0, avail)
    at_limit = any(
        res.thrust_N[i] >= s.max_thrust_N * (1 - 1e-12)
        or (s.kind == "tunnel" and res.thrust_N[i] <= s.min_thrust_N + 1e-12 * s.max_thrust_N)
        for i, s in enumerate(specs) if avail[i])
    g = make_geometry(specs, None)
    # the available columns must span tau for the least-norm answer to be exact
    cols = np.concatenate([[avail[i]] * (2 if s.kind == "azimuth" else 1)
                           for i, s in enumerate(specs)]).astype(bool)
    Bs = g.B_s[:, cols]
    tau_s = tau / g.tau_scale
    in_range = Bs.size > 0 and np.allclose(Bs @ np.linalg.lstsq(Bs, tau_s, rcond=None)[0],
                                           tau_s, atol=1e-9 * (1 + np.max(np.abs(tau_s))))
    if not at_limit and in_range:  # exact, but for idle azimuths (below TINY_THRUST_FRACTION)
        tol = len(specs) * TINY_THRUST_FRACTION + 1e-8 * (1 + float(np.max(np.abs(tau_s))))
        assert scaled_shortfall(specs, res) <= tol


# --- any demand: bounds, no NaN, status ------------------------------------------------------

@settings(deadline=None, max_examples=2 * EXAMPLES)
@given(any_case(), st.sampled_from(METHODS))
def test_every_method_respects_bounds_for_any_demand(case: tuple[Any, ...], method: str) -> None:
    specs, tau, a0, avail, limit = case
    args = [np.array(x) for x in (tau, a0, avail, limit)]
    res = make_allocator(method, specs).allocate(*args)
    for before, after in zip((tau, a0, avail, limit), args, strict=True):
        np.testing.assert_array_equal(before, after)  # inputs untouched
    check_admissible(specs, res, tau, a0, avail)
    if method == "qp-slew":
        check_slew_and_sectors(specs, res, a0, limit)
    capacity = sum(s.max_thrust_N for i, s in enumerate(specs) if avail[i])
    f0 = max(s.max_thrust_N for s in specs)  # "ok" allows a shortfall of 1e-4 F0
    if max(abs(tau[0]), abs(tau[1])) > 1.01 * capacity + 1e-4 * f0:
        assert res.status != STATUS_OK
        assert np.max(np.abs(res.shortfall_b[:2])) > 0.0
    if res.status == STATUS_OK:
        assert scaled_shortfall(specs, res) <= 1e-4


@pytest.mark.parametrize("method", METHODS)
def test_huge_infeasible_demand_saturates_at_the_limits(method: str) -> None:
    specs = reference_layout()
    n = len(specs)
    tau = np.array([1e12, -1e12, 1e15])
    a0 = np.zeros(n)
    res = make_allocator(method, specs).allocate(tau, a0, np.ones(n, bool), np.full(n, 0.2))
    check_admissible(specs, res, tau, a0, np.ones(n, bool))
    assert res.status == STATUS_SATURATED
    assert np.all(np.abs(res.shortfall_b) > 0.5 * np.abs(tau))


@pytest.mark.parametrize("method", METHODS)
def test_zero_demand_and_no_thrusters(method: str) -> None:
    specs = reference_layout()
    n = len(specs)
    a0 = np.array([0.3, -20.0, 7.0, 0.0, 0.0])
    al = make_allocator(method, specs)
    res = al.allocate(np.zeros(3), a0, np.ones(n, bool), np.full(n, 0.2))
    check_admissible(specs, res, np.zeros(3), a0, np.ones(n, bool))
    assert res.status == STATUS_OK
    assert np.all(np.abs(res.thrust_N) <= 1e-3 * np.array([s.max_thrust_N for s in specs]))
    none = np.zeros(n, bool)
    for tau, status in ((np.zeros(3), STATUS_OK), (np.array([1e5, -2e5, 3e6]), STATUS_SATURATED)):
        res = al.allocate(tau, a0, none, np.full(n, 0.2))
        check_admissible(specs, res, tau, a0, none)
        assert np.all(res.thrust_N == 0.0)
        assert res.status == status
        np.testing.assert_array_equal(res.shortfall_b, tau)


# --- geometry of the constraints -------------------------------------------------------------

def test_polygon_is_conservative_by_cos_pi_over_n_between_vertices() -> None:
    specs = (ThrusterSpec(name="a", kind="azimuth", x_m=0.0, y_m=0.0, max_thrust_N=1e5),)
    a0, avail, lim = np.zeros(1), np.ones(1, bool), np.full(1, 1.0)
    for theta, reach in ((0.0, 1.0), (PI / 2, 1.0), (PI / 16, POLY_R)):  # vertex, vertex, facet
        tau = 1e5 * np.array([math.cos(theta), math.sin(theta), 0.0])
        qp = make_allocator("qp", specs).allocate(tau, a0, avail, lim)
        assert qp.thrust_N[0] == pytest.approx(1e5 * reach, rel=1e-4)
        assert shortest_rotation(qp.azimuth_rad[0] - theta) == pytest.approx(0.0, abs=1e-4)
        pinv = make_allocator("pinv", specs).allocate(tau, a0, avail, lim)
        assert pinv.thrust_N[0] == pytest.approx(1e5)  # the exact circle
    many = make_allocator("qp", specs, polygon_sides=64).allocate(
        1e5 * np.array([math.cos(PI / 64), math.sin(PI / 64), 0.0]), a0, avail, lim)
    assert many.thrust_N[0] == pytest.approx(1e5 * math.cos(PI / 64), rel=1e-4)


def test_wedge_construction() -> None:
    d = math.radians
    L_max = PI / 2 - 0.01
    # free: +-L, L capped below pi/2
    w = wedge_for(0.0, 3.0, (), 0.01, 1e-6)
    assert (w.lo_off_rad, w.hi_off_rad, w.blocked) == (-L_max, L_max, False)
    w = wedge_for(5.0, 0.0, (), 0.01, 1e-6)
    assert (w.lo_off_rad, w.hi_off_rad) == (0.0, 0.0)
    # a sector 10 deg counter-clockwise cuts the upper side only (a0 many turns around)
    w = wedge_for(d(0) + 6 * PI, d(30), ((d(10), d(50)),), 0.01, 1e-6)
    assert w.hi_off_rad == pytest.approx(d(10) - 1e-6)
    assert w.lo_off_rad == pytest.approx(-d(30))
    # a0 inside (20..50 deg), nearer exit at 20 deg (clockwise), within reach
    w = wedge_for(d(25), d(30), ((d(20), d(50)),), 0.01, 1e-6)
    assert not w.blocked
    assert w.hi_off_rad == pytest.approx(-d(5) - 1e-6)
    assert w.lo_off_rad == pytest.approx(-d(30))
    assert w.rest_off_rad == w.hi_off_rad
    # a0 deep inside a wide sector: blocked, the idle angle moves towards the nearer exit
    w = wedge_for(d(60), d(10), ((d(0), d(100)),), 0.01, 1e-6)
    assert w.blocked and w.rest_off_rad == pytest.approx(d(10))
    # overlapping sectors are crossed as one: from 35 deg, out at 10 (25 deg) not at 70 (35 deg)
    w = wedge_for(d(35), d(80), ((d(10), d(40)), (d(30), d(70))), 0.01, 1e-6)
    assert w.hi_off_rad == pytest.approx(-d(25) - 1e-6)
    assert w.lo_off_rad == pytest.approx(-d(80))
    w = wedge_for(d(45), d(80), ((d(10), d(40)), (d(30), d(70))), 0.01, 1e-6)
    assert w.lo_off_rad == pytest.approx(d(25) + 1e-6)
    # sectors covering every direction block the thruster
    w = wedge_for(0.0, 1.0, ((0.0, 4.0), (3.5, 3.5 + 2.9)), 0.01, 1e-6)
    assert w.blocked


@pytest.mark.parametrize("a0_deg", [25.0, 60.0])
def test_qp_slew_from_inside_a_sector_only_moves_out(a0_deg: float) -> None:
    specs = (ThrusterSpec(name="a", kind="azimuth", x_m=-60.0, y_m=0.0, max_thrust_N=5e5,
                          forbidden_sectors_rad=((math.radians(20), math.radians(100)),)),
             ThrusterSpec(name="b", kind="azimuth", x_m=60.0, y_m=0.0, max_thrust_N=5e5))
    a0 = np.array([math.radians(a0_deg), 0.0])
    limit = np.full(2, math.radians(10))
    tau = np.array([1e5, 2e5, 0.0])
    res = make_allocator("qp-slew", specs).allocate(tau, a0, np.ones(2, bool), limit)
    check_admissible(specs, res, tau, a0, np.ones(2, bool))
    check_slew_and_sectors(specs, res, a0, limit)
    assert res.azimuth_rad[0] < a0[0]  # towards the exit at 20 deg
    if a0_deg == 60.0:
        assert res.thrust_N[0] == 0.0
        assert res.azimuth_rad[0] == pytest.approx(a0[0] - limit[0])


def test_qp_slew_turns_no_further_than_the_limit_and_gets_there_over_ticks() -> None:
    specs = (ThrusterSpec(name="a", kind="azimuth", x_m=0.0, y_m=0.0, max_thrust_N=1e5),)
    tau = np.array([0.0, 5e4, 0.0])  # to starboard; the thruster points forward
    al = make_allocator("qp-slew", specs)
    a = np.zeros(1)
    lim = np.full(1, math.radians(9))
    first = al.allocate(tau, a, np.ones(1, bool), lim)
    assert first.status == STATUS_SATURATED
    assert first.azimuth_rad[0] == pytest.approx(lim[0])
    for _ in range(12):
        res = al.allocate(tau, a, np.ones(1, bool), lim)
        assert abs(res.azimuth_rad[0] - a[0]) <= lim[0] + 1e-12
        a = res.azimuth_rad.copy()
    assert a[0] == pytest.approx(PI / 2, abs=1e-4)
    assert res.status == STATUS_OK


def test_qp_slew_turns_idle_thrusters_round_to_a_demand_astern() -> None:
    # pointing ahead, a demand astern is out of every wedge: the thrusters are idle at first and
    # must still turn (towards the least-norm direction), the short way and past no sector
    specs = reference_layout()
    n = len(specs)
    al = make_allocator("qp-slew", specs)
    a = np.zeros(n)
    lim = np.full(n, math.radians(9))
    tau = np.array([-6e5, 0.0, 0.0])
    first = al.allocate(tau, a, np.ones(n, bool), lim)
    assert first.status == STATUS_SATURATED
    assert np.all(np.abs(first.azimuth_rad[:3]) == pytest.approx(lim[0]))  # all on their way
    for _ in range(40):
        res = al.allocate(tau, a, np.ones(n, bool), lim)
        check_slew_and_sectors(specs, res, a, lim)
        a = res.azimuth_rad.copy()
    assert res.status == STATUS_OK
    assert np.all(np.cos(a[:2]) < -0.99)  # the stern azimuths point astern
    assert allowed(specs[2], float(a[2]))  # the bow one went round its 160-200 deg sector


@settings(deadline=None, max_examples=max(10, EXAMPLES // 4))
@given(feasible_case(slew=False))
def test_qp_power_is_optimal_against_slsqp(case: tuple[Any, ...]) -> None:
    # the same convex problem (sum u^2, B u = tau, tunnel bounds, 16-gons) handed to scipy's
    # SLSQP: the qp answer must not cost more (relative 1e-4) than SLSQP's
    from scipy.optimize import minimize
    specs, tau, a0, avail, limit = case
    res = make_allocator("qp", specs).allocate(tau, a0, avail, limit)
    assume(res.status == STATUS_OK)
    g = make_geometry(specs, None)
    k = np.arange(16)
    normals = np.stack([np.cos(2 * PI * (k + 0.5) / 16), np.sin(2 * PI * (k + 0.5) / 16)], 1)
    bounds, ineq = [], []
    for i, s in enumerate(specs):
        c = g.first_col[i]
        if s.kind == "tunnel":
            bounds.append((g.col_lo_s[c], g.col_hi_s[c]) if avail[i] else (0.0, 0.0))
            continue
        bounds += [(-1.0, 1.0) if avail[i] else (0.0, 0.0)] * 2
        r = POLY_R * g.col_hi_s[c]
        ineq.append({"type": "ineq", "fun": lambda u, c=c, r=r: r - normals @ u[c:c + 2]})
    tau_s = tau / g.tau_scale
    ref = minimize(lambda u: float(u @ u), np.zeros(g.m), jac=lambda u: 2 * u, method="SLSQP",
                   bounds=bounds, options={"ftol": 1e-12, "maxiter": 500},
                   constraints=[{"type": "eq", "fun": lambda u: g.B_s @ u - tau_s}, *ineq])
    assume(ref.success and np.max(np.abs(g.B_s @ ref.x - tau_s)) < 1e-8)
    ours = float(np.sum((res.thrust_N / g.force_scale_N) ** 2))
    # relative 1e-4, plus an absolute 1e-8 (forces of ~1e-4 of the rating): for demands near
    # zero OSQP's absolute stopping tolerance (eps_abs = 1e-6 on the scaled problem) is no
    # longer small against the solution itself (hypothesis found a 1.7 % excess at a cost of
    # 4.5e-7, i.e. forces of 0.07 % of the rating)
    assert ours <= float(ref.x @ ref.x) * (1 + 1e-4) + 1e-8


def test_unconstrained_qp_takes_the_short_way_round() -> None:
    specs = (ThrusterSpec(name="a", kind="azimuth", x_m=0.0, y_m=0.0, max_thrust_N=1e5),)
    a0 = np.array([10 * 2 * PI + 3.0])  # ten turns, then 172 deg
    res = make_allocator("qp", specs).allocate(np.array([-5e4, -1e3, 0.0]), a0, np.ones(1, bool),
                                               np.zeros(1))
    assert abs(res.azimuth_rad[0] - a0[0]) < 0.2  # -180-ish deg is 8 deg away, not 352
    assert math.cos(res.azimuth_rad[0]) < -0.99


# --- fallback and inputs ---------------------------------------------------------------------

class _BrokenSolver:
    """Stands in for the OSQP adapter: raises, returns NaN, or stops at the iteration limit with
    junk."""

    def __init__(self, mode: str, m: int = 8, rows: int = 100) -> None:
        self.mode, self.m, self.rows = mode, m, rows

    def update(self, *_: Any) -> None:
        if self.mode == "raise":
            raise ValueError("boom")

    def set_max_iter(self, _: int) -> None:
        pass

    def solve(self) -> Solution:
        rng = np.random.default_rng(0)
        if self.mode == "nan":
            x, y, status_val = np.full(self.m, np.nan), np.full(self.rows, np.nan), 1
        else:  # an unconverged iterate, far off
            x, y, status_val = rng.normal(0.0, 3.0, self.m), np.zeros(self.rows), 7
        return Solution(x, y, status_val, "broken", 4000)

    def warm_start(self, **_: Any) -> None:
        pass


@pytest.mark.parametrize("mode", ["raise", "nan", "max-iter"])
@pytest.mark.parametrize("method", ["qp", "qp-slew"])
def test_solver_failure_falls_back_to_pinv(method: str, mode: str) -> None:
    specs = reference_layout()
    n = len(specs)
    # no refinement (the raw solver answer); an explicit slack weight gives the bare solver
    # without the stiff second solve of allocation/retry.py, whose internals are patched here
    al = make_allocator(method, specs, polish=False, slack_weight=DEFAULT_SLACK_WEIGHT,
                        solver="osqp")
    al._prob = _BrokenSolver(mode, 8, al._l.size)  # type: ignore[attr-defined]
    a0 = np.array([0.2, -0.1, 3.0, 0.0, 0.0])
    lim = np.full(n, math.radians(9))
    avail = np.array([True, False, True, True, True])
    pinv = make_allocator("pinv", specs)
    # feasible, but not for the least-norm split (so OSQP is asked), and far beyond capacity
    for tau in (np.array([1.2e6, 1e5, 1e7]), np.array([5e6, 5e6, 5e8])):
        res = al.allocate(tau, a0, avail, lim)
        check_admissible(specs, res, tau, a0, avail)
        if method == "qp-slew":
            check_slew_and_sectors(specs, res, a0, lim)
        if mode == "max-iter":  # the junk iterate is kept only if it beats the fallback
            assert res.status in (STATUS_FALLBACK, STATUS_SATURATED)
        else:
            assert res.status == STATUS_FALLBACK
        if method == "qp" and res.status == STATUS_FALLBACK:  # no wedges: exactly pinv
            np.testing.assert_allclose(res.thrust_N, pinv.allocate(tau, a0, avail, lim).thrust_N)


def test_warm_started_solver_recovers_after_a_failure() -> None:
    specs = reference_layout()
    n = len(specs)
    # the bare OSQP path (the active-set solver would answer without it)
    al = make_allocator("qp", specs, slack_weight=DEFAULT_SLACK_WEIGHT, solver="osqp")
    real = al._prob  # type: ignore[attr-defined]
    al._prob = _BrokenSolver("nan", 8, al._l.size)  # type: ignore[attr-defined]
    tau = np.array([1.8e6, 5e4, 1e7])  # the bow azimuth would exceed 500 kN in the pinv split
    args = (np.zeros(n), np.ones(n, bool), np.full(n, 0.2))
    assert al.allocate(tau, *args).status == STATUS_FALLBACK
    al._prob = real  # type: ignore[attr-defined]
    res = al.allocate(tau, *args)
    assert res.status == STATUS_OK and scaled_shortfall(specs, res) <= 1e-5


def test_unknown_method_and_option_and_bad_inputs() -> None:
    specs = reference_layout()
    with pytest.raises(InputError, match="pinv, qp, qp-slew"):
        make_allocator("lp", specs)
    with pytest.raises(InputError, match="slack_weight"):
        make_allocator("pinv", specs, slack_weight=1.0)
    with pytest.raises(InputError, match="polygon_sides"):
        make_allocator("qp", specs, polygon_sides=3)
    with pytest.raises(InputError, match="weights"):
        make_allocator("qp", specs, weights=(1.0, 1.0))
    al = make_allocator("qp-slew", specs)
    n = len(specs)
    ok = (np.zeros(3), np.zeros(n), np.ones(n, bool), np.zeros(n))
    for i, bad in ((0, np.array([np.nan, 0, 0])), (0, np.zeros(2)), (1, np.full(n, np.inf)),
                   (2, np.ones(n)), (3, np.full(n, -1.0)), (3, np.full(n, np.nan))):
        args = list(ok)
        args[i] = bad
        with pytest.raises(InputError):
            al.allocate(*args)
    # an ideal azimuth may pass an infinite slew limit
    res = al.allocate(np.array([1e5, 0, 0]), np.zeros(n), np.ones(n, bool), np.full(n, np.inf))
    assert res.status == STATUS_OK


def test_weights_move_thrust_to_the_cheaper_thruster() -> None:
    # side by side at one point: any split of the surge demand gives the same tau
    specs = (ThrusterSpec(name="a", kind="azimuth", x_m=-50.0, y_m=0.0, max_thrust_N=1e6),
             ThrusterSpec(name="b", kind="azimuth", x_m=-50.0, y_m=0.0, max_thrust_N=1e6))
    args = (np.array([2e5, 0.0, 0.0]), np.zeros(2), np.ones(2, bool), np.zeros(2))
    for method in ("pinv", "qp"):
        even = make_allocator(method, specs).allocate(*args)
        np.testing.assert_allclose(even.thrust_N, [1e5, 1e5], rtol=1e-4)
        skew = make_allocator(method, specs, weights=(1.0, 4.0)).allocate(*args)
        np.testing.assert_allclose(skew.thrust_N, [1.6e5, 0.4e5], rtol=1e-4)  # w_a F_a = w_b F_b
        assert skew.status == STATUS_OK


def reference_layout() -> tuple[ThrusterSpec, ...]:
    """140 m vessel: two azimuths at the stern, one azimuth and two tunnels at the bow."""
    return (
        ThrusterSpec(name="az-ps", kind="azimuth", x_m=-64.0, y_m=-7.0, max_thrust_N=800e3),
        ThrusterSpec(name="az-sb", kind="azimuth", x_m=-64.0, y_m=7.0, max_thrust_N=800e3),
        ThrusterSpec(name="az-bow", kind="azimuth", x_m=50.0, y_m=0.0, max_thrust_N=500e3,
                     forbidden_sectors_rad=((math.radians(160), math.radians(200)),)),
        ThrusterSpec(name="tun-1", kind="tunnel", x_m=62.0, y_m=0.0, max_thrust_N=250e3,
                     reverse_thrust_fraction=1.0),
        ThrusterSpec(name="tun-2", kind="tunnel", x_m=58.0, y_m=0.0, max_thrust_N=250e3,
                     reverse_thrust_fraction=1.0),
    )


def test_qp_slew_meets_a_feasible_demand_the_penalised_qp_misses() -> None:
    """Found by hypothesis: with slack weight 1e6 alone qp-slew settled on the wedge edge with a
    1.9 % shortfall for this feasible demand; the stiff second solve (allocation/retry.py) meets
    it. The solution is unique up to power: tun1 must push ~9.8 kN."""
    specs = (
        ThrusterSpec(name="tun0", kind="tunnel", x_m=-26.0, y_m=0.0, max_thrust_N=222044.0,
                     reverse_thrust_fraction=1.0, angle_rad=-PI / 2),
        ThrusterSpec(name="tun1", kind="tunnel", x_m=-22.0, y_m=0.0, max_thrust_N=79332.0,
                     angle_rad=-PI / 2),
        ThrusterSpec(name="az2", kind="azimuth", x_m=0.0, y_m=0.0, max_thrust_N=144339.0),
        ThrusterSpec(name="tun3", kind="tunnel", x_m=0.0, y_m=0.0, max_thrust_N=50000.0,
                     angle_rad=PI / 2),
    )
    tau = np.array([-113300.93468511, 228289.32450776, -4048494.0])
    # feasible inside the wedge: tun0 = -163996 N, tun1 = 9791 N, az2 135372 N at 146.82 deg
    res = make_allocator("qp-slew", specs).allocate(
        tau, np.array([0.0, 0.0, 2.5, 0.0]), np.array([True, True, True, False]),
        np.array([0.0, 0.0, 0.0625, 0.0]))
    assert res.status == STATUS_OK


def test_osqp_settings_are_checked_and_a_time_limit_is_refused() -> None:
    specs = reference_layout()
    with pytest.raises(InputError, match=r"unknown OSQP setting.*'no_such_setting'"):
        make_allocator("qp", specs, osqp_settings={"no_such_setting": 1})
    with pytest.raises(InputError, match="time_limit is not allowed"):
        make_allocator("qp-slew", specs, osqp_settings={"time_limit": 0.05})


@pytest.mark.parametrize("method", ["qp", "qp-slew"])
def test_the_public_osqp_interface_gives_the_same_allocations(
        method: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The adapter calls OSQP's compiled solver object directly only for the osqp versions it
    was measured with; any other version goes through the public interface. Both paths give the
    same allocation (to OSQP's own tolerance and the refinement after it)."""
    from azimuthsim.dp.allocation import osqp_adapter

    specs = reference_layout()
    n = len(specs)
    rng = np.random.default_rng(3)
    demands = [np.array([1.8e6, 5e4, 1e7]), np.array([1.2e6, 1e5, 1e7]),
               *(rng.uniform(-1.0, 1.0, 3) * np.array([2e6, 2e6, 6e7]) for _ in range(20))]
    args = (np.zeros(n), np.ones(n, bool), np.full(n, 0.2))

    def run() -> tuple[bool, list[np.ndarray]]:
        al = make_allocator(method, specs, slack_weight=DEFAULT_SLACK_WEIGHT)  # the bare solver
        return al._prob.direct, [al.allocate(t, *args).thrust_N for t in demands]  # type: ignore[attr-defined]

    direct, fast = run()
    monkeypatch.setattr(osqp_adapter, "PRIVATE_API_VERSIONS", ())
    public, slow = run()
    assert direct and not public
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6 * float(np.max(np.abs(a))) + 1.0)
