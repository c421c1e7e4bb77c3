"""The dual active-set QP solver (dp/allocation/active_set.py) and the allocators built on it.

Optimality is checked by the KKT conditions themselves (stationarity with sign-correct
multipliers, primal feasibility, complementarity), which prove the optimum of a convex QP, and
against independent solvers: scipy's SLSQP on random QPs, OSQP with its refinement (the
allocators' ``solver="osqp"``) on allocation problems.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from azimuthsim.dp.allocation import STATUS_OK, STATUS_SATURATED, make_allocator
from azimuthsim.dp.allocation.active_set import FAILED, INFEASIBLE, OPTIMAL, solve_qp
from azimuthsim.dp.allocation.qp import DEFAULT_SLACK_WEIGHT
from azimuthsim.errors import InputError
from test_allocation import reference_layout  # the 140 m vessel of docs/allocation.md

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def random_qp(draw: Any, feasible: bool = True) -> tuple[np.ndarray, ...]:
    """A strictly convex QP with m unknowns, k equalities and r inequalities; when ``feasible``
    the rows are built around a point x_f that meets them all (some of them exactly)."""
    m = draw(st.integers(1, 8))
    k = draw(st.integers(0, max(0, min(3, m - 1))))
    r = draw(st.integers(0, 30))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(m, m))
    H = M @ M.T + draw(st.sampled_from([1e-3, 0.1, 1.0])) * np.eye(m)
    g = rng.normal(size=m) * draw(st.sampled_from([0.1, 1.0, 10.0]))
    E = rng.normal(size=(k, m))
    C = rng.normal(size=(r, m))
    x_f = rng.normal(size=m)
    e = E @ x_f
    slack = np.where(rng.random(r) < 0.3, 0.0, rng.exponential(1.0, r))  # some rows tight
    c = C @ x_f - slack
    return H, g, E, e, C, c


def kkt_residuals(H: np.ndarray, g: np.ndarray, E: np.ndarray, e: np.ndarray, C: np.ndarray,
                  c: np.ndarray, x: np.ndarray, active: tuple[int, ...]) -> tuple[float, ...]:
    """(stationarity, most negative multiplier, equality error, worst row violation,
    complementarity) at x with the given active rows."""
    act = list(active)
    N = np.vstack([E, C[act]])
    grad = H @ x + g
    mu, *_ = np.linalg.lstsq(N.T, grad, rcond=None)  # grad = N^T mu
    stat = float(np.max(np.abs(N.T @ mu - grad), initial=0.0))
    lam = mu[E.shape[0]:]
    return (stat, float(np.min(lam, initial=0.0)),
            float(np.max(np.abs(E @ x - e), initial=0.0)),
            float(np.max(c - C @ x, initial=0.0)),
            float(np.max(np.abs(lam * (C[act] @ x - c[act])), initial=0.0)))


@FAST
@given(random_qp())
def test_the_answer_satisfies_the_kkt_conditions(qp: tuple[np.ndarray, ...]) -> None:
    H, g, E, e, C, c = qp
    sol = solve_qp(H, g, E, e, C, c)
    assume(sol.status != FAILED)  # numerical trouble is allowed (OSQP answers then), not
    assert sol.status == OPTIMAL and sol.x is not None  # ... a wrong verdict on a feasible QP
    scale = 1.0 + float(np.abs(g).max()) + float(np.abs(H).max()) * float(np.abs(sol.x).max())
    stat, lam_min, eq, viol, comp = kkt_residuals(H, g, E, e, C, c, sol.x, sol.active)
    # tolerances: the KKT solves are backward stable to ~1e-11 relative (active_set.py), the
    # conditioning of these random QPs (H's smallest eigenvalue down to 1e-3) costs ~1e3 more
    assert stat <= 1e-7 * scale
    assert lam_min >= -1e-7 * scale
    assert eq <= 1e-7 * (1.0 + float(np.abs(e).max(initial=0.0)))
    assert viol <= 1e-9
    assert comp <= 1e-6 * scale


@FAST
@given(random_qp())
def test_the_cost_matches_slsqp(qp: tuple[np.ndarray, ...]) -> None:
    H, g, E, e, C, c = qp
    sol = solve_qp(H, g, E, e, C, c)
    assume(sol.status == OPTIMAL and sol.x is not None)

    def f(x: np.ndarray) -> float:
        return float(0.5 * x @ H @ x + g @ x)

    cons = []
    if E.shape[0]:
        cons.append({"type": "eq", "fun": lambda x: E @ x - e, "jac": lambda x: E})
    if C.shape[0]:
        cons.append({"type": "ineq", "fun": lambda x: C @ x - c, "jac": lambda x: C})
    ref = minimize(f, np.zeros(H.shape[0]), jac=lambda x: H @ x + g, method="SLSQP",
                   constraints=cons, options={"ftol": 1e-12, "maxiter": 1000})
    assume(ref.success and np.all(C @ ref.x - c >= -1e-8)
           and np.all(np.abs(E @ ref.x - e) <= 1e-8))
    # ours is the exact optimum: never above SLSQP's feasible answer, and SLSQP is within its
    # own tolerance of it
    assert f(sol.x) <= f(ref.x) + 1e-8 * (1.0 + abs(f(ref.x)))
    assert f(ref.x) - f(sol.x) <= 1e-5 * (1.0 + abs(f(ref.x)))


@FAST
@given(random_qp(), st.data())
def test_a_warm_start_changes_the_work_not_the_answer(qp: tuple[np.ndarray, ...],
                                                      data: Any) -> None:
    H, g, E, e, C, c = qp
    cold = solve_qp(H, g, E, e, C, c)
    assume(cold.status == OPTIMAL and cold.x is not None)
    # any start: the right active set, part of it, or rows that are not active at all
    rows = data.draw(st.lists(st.integers(0, max(0, C.shape[0] - 1)), max_size=6)
                     if C.shape[0] else st.just([]))
    for start in (list(cold.active), rows, list(cold.active)[::2] + rows):
        warm = solve_qp(H, g, E, e, C, c, start_active=start)
        if warm.status == FAILED:
            continue
        assert warm.status == OPTIMAL and warm.x is not None
        np.testing.assert_allclose(warm.x, cold.x, rtol=1e-7, atol=1e-7)
    exact = solve_qp(H, g, E, e, C, c, start_active=list(cold.active))
    assert exact.steps == 1  # the right active set: one KKT solve, no step


def test_contradicting_rows_are_infeasible() -> None:
    H, g = np.eye(2), np.zeros(2)
    C = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])  # x0 >= 1, x0 <= 0, x1 >= -5
    c = np.array([1.0, 0.0, -5.0])
    sol = solve_qp(H, g, np.zeros((0, 2)), np.zeros(0), C, c)
    assert sol.status == INFEASIBLE and sol.x is None
    # an equality the rows exclude: x0 + x1 = 3 with x0 <= 0 and x1 <= 1
    sol = solve_qp(H, g, np.array([[1.0, 1.0]]), np.array([3.0]),
                   np.array([[-1.0, 0.0], [0.0, -1.0]]), np.array([0.0, -1.0]))
    assert sol.status == INFEASIBLE


def test_a_small_problem_by_hand() -> None:
    # minimize (x0 - 2)^2 + (x1 - 2)^2 subject to x0 + x1 <= 2, x0 >= 0.5: the projection of
    # (2, 2) onto the half-plane is (1, 1); x0 >= 0.5 is inactive; the multiplier of the first
    # row is 2 (gradient 2 (x - 2) = (-2, -2) = -2 (1, 1))
    H, g = 2.0 * np.eye(2), np.array([-4.0, -4.0])
    C, c = np.array([[-1.0, -1.0], [1.0, 0.0]]), np.array([-2.0, 0.5])
    sol = solve_qp(H, g, np.zeros((0, 2)), np.zeros(0), C, c)
    assert sol.status == OPTIMAL and sol.x is not None
    np.testing.assert_allclose(sol.x, [1.0, 1.0], atol=1e-12)
    assert sol.active == (0,)
    # with x0 >= 1.5 instead, both rows active: the vertex (1.5, 0.5)
    sol = solve_qp(H, g, np.zeros((0, 2)), np.zeros(0), C, np.array([-2.0, 1.5]))
    assert sol.x is not None
    np.testing.assert_allclose(sol.x, [1.5, 0.5], atol=1e-12)
    assert sorted(sol.active) == [0, 1]


# --- the allocators: the active-set solver against OSQP + refinement ------------------------

def qp_cost(al: Any, res: Any) -> float:
    return float(al._cost(res))  # the QP's own objective of a final answer


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["qp", "qp-slew"]),
       st.tuples(*(st.floats(-1.6, 1.6) for _ in range(3))),
       st.tuples(*(st.floats(-math.pi, math.pi) for _ in range(3))),
       st.lists(st.booleans(), min_size=5, max_size=5),
       st.floats(0.0, 0.6))
def test_the_allocation_is_never_worse_than_osqps(method: str, frac: tuple[float, ...],
                                                  az: tuple[float, ...], avail_l: list[bool],
                                                  slew: float) -> None:
    """Demands from idle to 1.6 x the capacity: where OSQP's refinement certified its answer
    (then it is the exact optimum) the two agree to round-off, and the active set's QP cost is
    never above it. (An uncertified OSQP iterate can sit outside a polygon row; after the
    clipping to the thrust circle its cost may then be a little lower than the optimum's.)"""
    specs = reference_layout()
    tau = np.array(frac) * np.array([2.1e6, 1.6e6, 8.0e7])
    a0 = np.array([*az, 0.0, 0.0])
    avail = np.array(avail_l)
    lim = np.full(5, slew)
    ours_al = make_allocator(method, specs, slack_weight=DEFAULT_SLACK_WEIGHT)
    osqp_al = make_allocator(method, specs, slack_weight=DEFAULT_SLACK_WEIGHT, solver="osqp")
    ours, ref = ours_al.allocate(tau, a0, avail, lim), osqp_al.allocate(tau, a0, avail, lim)
    assert ours_al.last_solver_status in ("active-set", "skipped")  # type: ignore[attr-defined]
    certified = osqp_al.last_refined  # type: ignore[attr-defined]
    assume(certified != "no")
    assert qp_cost(ours_al, ours) <= qp_cost(osqp_al, ref) * (1 + 1e-7) + 1e-9
    if certified == ours_al.last_refined:  # type: ignore[attr-defined]
        np.testing.assert_allclose(ours.thrust_N, ref.thrust_N, rtol=0, atol=1e-6 * 8e5)
        assert ours.status == ref.status


def test_a_saturated_demand_skips_the_demand_exact_solve() -> None:
    """Far beyond the capacity J(u_p) > U_max proves the demand unreachable: one solve, the
    penalized one, and the answer is OSQP's penalized optimum."""
    specs = reference_layout()
    tau = np.array([5e6, 4e6, 3e8])
    args = (tau, np.zeros(5), np.ones(5, bool), np.full(5, 0.3))
    for method in ("qp", "qp-slew"):
        ours_al = make_allocator(method, specs, slack_weight=DEFAULT_SLACK_WEIGHT)
        res = ours_al.allocate(*args)
        assert res.status == STATUS_SATURATED
        assert ours_al.last_refined == "penalized"  # type: ignore[attr-defined]
        one = ours_al.last_iterations  # type: ignore[attr-defined]
        osqp_al = make_allocator(method, specs, slack_weight=DEFAULT_SLACK_WEIGHT,
                                 solver="osqp")
        ref = osqp_al.allocate(*args)
        np.testing.assert_allclose(qp_cost(ours_al, res), qp_cost(osqp_al, ref), rtol=1e-6)
        # the same call again starts from its last active set: one KKT solve
        ours_al.allocate(*args)
        assert ours_al.last_iterations == 1 < one  # type: ignore[attr-defined]


def test_a_just_reachable_demand_is_met_exactly() -> None:
    """Just inside the capacity the penalized optimum misses by the 1/Q bias; the demand-exact
    solve that follows meets it to round-off (status ok, no stiff second solve needed)."""
    specs = reference_layout()
    al = make_allocator("qp", specs, slack_weight=DEFAULT_SLACK_WEIGHT)
    # the two stern azimuths and the bow one all astern at full thrust, less a hair
    tau = np.array([-(800e3 + 800e3 + 500e3) * math.cos(math.pi / 16) * 0.999, 0.0, 0.0])
    res = al.allocate(tau, np.full(5, math.pi), np.ones(5, bool), np.zeros(5))
    assert res.status == STATUS_OK
    assert al.last_refined == "demand-exact"  # type: ignore[attr-defined]
    assert float(np.max(np.abs(res.shortfall_b[:2]))) <= 1e-6


def test_the_solver_option_is_checked() -> None:
    with pytest.raises(InputError, match="solver must be one of active-set, osqp"):
        make_allocator("qp", reference_layout(), solver="cvxopt")


def test_dependent_equalities_are_reduced_and_contradicting_ones_infeasible() -> None:
    H, g = np.eye(3), np.array([-1.0, -1.0, -1.0])
    C, c = np.array([[0.0, 0.0, -1.0]]), np.array([-0.25])  # x2 <= 0.25
    # x0 + x1 = 1 twice (and a multiple): consistent, dependent -> solved on one copy
    E = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 2.0, 0.0]])
    sol = solve_qp(H, g, E, np.array([1.0, 1.0, 2.0]), C, c)
    assert sol.status == OPTIMAL and sol.x is not None
    np.testing.assert_allclose(sol.x, [0.5, 0.5, 0.25], atol=1e-12)
    # x0 + x1 = 1 and = 2: no point meets both
    sol = solve_qp(H, g, E[:2], np.array([1.0, 2.0]), C, c)
    assert sol.status == INFEASIBLE


def test_one_azimuth_frozen_on_a_ray_with_a_yaw_demand_is_answered_by_the_active_set() -> None:
    """Found by hypothesis: the bow azimuth alone, a zero slew limit (its wedge a ray, one
    equality row) and a small yaw demand. The demand-exact rows B u = tau and the boxed and ray
    rows are 10 equalities on 8 unknowns, dependent: reduced, they are contradicting (the ray
    gives no yaw), so the demand is unreachable and the penalized answer stands."""
    al = make_allocator("qp-slew", reference_layout(), slack_weight=DEFAULT_SLACK_WEIGHT)
    # hypothesis's 4.8 N m (within the "ok" tolerance) and a yaw demand far beyond it
    for yaw_Nm, status in ((-4.768, STATUS_OK), (-5e6, STATUS_SATURATED)):
        res = al.allocate(np.array([0.0, 0.0, yaw_Nm]), np.zeros(5),
                          np.array([False, False, True, False, False]), np.zeros(5))
        assert al.last_solver_status == "active-set"  # type: ignore[attr-defined]
        assert al.last_refined == "penalized"  # type: ignore[attr-defined]
        assert res.status == status
        assert res.thrust_N[2] <= 1e-6 * 5e5  # along x at the bow: of no use for yaw


@pytest.mark.parametrize("method", ["qp", "qp-slew"])
@pytest.mark.parametrize("walk", ["weather", "failures"])
def test_the_history_of_calls_changes_the_work_not_the_answers(method: str, walk: str) -> None:
    """One allocator fed a sequence of demands (warm starts, and the demand-exact problem solved
    first after a demand-exact answer) gives each tick the answer of a fresh allocator (cold,
    penalized first), to round-off. "weather": a walk from idle to 1.3 x the capacity;
    "failures" (found by review): independent demands to 1.2 x, thrusters lost and back at
    random, slew limits from 0 to 0.6 rad - a thruster lost since the last tick left rows of
    its polygon in the warm start, dependent on its new box equalities, and the singular start
    gave "infeasible" for demands that can be met."""
    specs = reference_layout()
    rng = np.random.default_rng(11)
    cap = np.array([2.1e6, 1.6e6, 8.0e7])
    ticks = 150 if walk == "weather" else 300
    taus = 1.3 * cap * np.tanh(np.cumsum(rng.normal(0, 0.08, (ticks, 3)), axis=0))
    avail, slew = np.ones(5, bool), np.full(5, math.radians(9.0))
    warm = make_allocator(method, specs, slack_weight=DEFAULT_SLACK_WEIGHT)
    az = np.zeros(5)
    modes = set()
    for tau in taus:
        if walk == "failures":
            if rng.random() < 0.15:
                avail = rng.random(5) < 0.75
            tau = cap * rng.uniform(-1.2, 1.2, 3) * (rng.random() < 0.8)
            slew = np.full(5, rng.choice([0.0, 0.01, 0.2, 0.6]))
        a = warm.allocate(tau, az, avail, slew)
        fresh = make_allocator(method, specs, slack_weight=DEFAULT_SLACK_WEIGHT)
        b = fresh.allocate(tau, az, avail, slew)
        assert warm.last_refined == fresh.last_refined  # type: ignore[attr-defined]
        assert warm.last_solver_status == fresh.last_solver_status  # type: ignore[attr-defined]
        modes.add(warm.last_refined)  # type: ignore[attr-defined]
        np.testing.assert_allclose(a.thrust_N, b.thrust_N, rtol=0, atol=1e-7 * 8e5)
        np.testing.assert_allclose(a.azimuth_rad, b.azimuth_rad, rtol=0, atol=1e-7)
        az = a.azimuth_rad.copy()
    assert {"demand-exact", "penalized"} <= modes  # both orders were exercised


def test_a_row_is_never_dropped_as_dependent_when_it_is_not() -> None:
    """Found by review: the consistency test (least squares) and the rank cutoff (pivoted QR)
    disagreed for a row 1e-11 from dependent, so a row that is not met was dropped and the
    answer called optimal. x0 = 0 and x0 + 1e-11 x1 = 1 and 2 x0 = 0: only x1 = 1e11 meets
    them; whatever the verdict, an "optimal" answer must meet every row."""
    E = np.array([[1.0, 0.0], [1.0, 1e-11], [2.0, 0.0]])
    e = np.array([0.0, 1.0, 0.0])
    sol = solve_qp(np.eye(2), np.zeros(2), E, e, np.zeros((0, 2)), np.zeros(0))
    if sol.status == OPTIMAL:
        assert sol.x is not None and np.abs(E @ sol.x - e).max() <= 1e-9
    else:
        assert sol.status in (INFEASIBLE, FAILED)


@FAST
@given(random_qp(), st.data())
def test_contradicting_rows_are_never_called_optimal(qp: tuple[np.ndarray, ...],
                                                     data: Any) -> None:
    """A random QP with a pair of rows no point meets (n x >= b and n x <= b - gap) added: the
    verdict is infeasible (or numerical trouble), never an optimum."""
    H, g, E, e, C, c = qp
    m = H.shape[0]
    n = np.array(data.draw(st.lists(st.floats(-2, 2), min_size=m, max_size=m)))
    assume(float(np.abs(n).max()) > 0.1)
    gap = data.draw(st.sampled_from([1e-6, 1e-3, 1.0]))
    b = data.draw(st.floats(-3, 3))
    C2 = np.vstack([C, n, -n])
    c2 = np.concatenate([c, [b, -(b - gap)]])
    sol = solve_qp(H, g, E, e, C2, c2)
    assert sol.status in (INFEASIBLE, FAILED)


def test_dp_probes_give_osqps_verdicts(monkeypatch: pytest.MonkeyPatch) -> None:
    """A subset of dp-capability's probes (HYSY 286, hydraulic, qp-slew, 90 deg, Beaufort 6.5
    held and 9 not held, 240 s from rest): the exact allocation gives the OSQP runs' maximum
    position error to 1 mm (measured: 1e-10 m to 1.2e-4 m, the larger where OSQP's answers were
    uncertified), so the same verdict against the 5 m footprint."""
    from dataclasses import replace

    from azimuthsim.dp.allocation import qp as qp_module
    from azimuthsim.dp.metrics import dp_metrics
    from azimuthsim.dp.scenario import load_scenario
    from azimuthsim.dp.simulator import simulate_dp
    from azimuthsim.studies.beaufort import beaufort_environment

    sc = load_scenario("station-keeping")

    def probe(beaufort: float) -> float:
        b = beaufort_environment(beaufort)
        came_from = sc.setpoints[0].heading_rad + math.pi / 2
        env = replace(sc.environment, wind_speed_m_per_s=b.wind_speed_m_per_s,
                      significant_wave_height_m=b.significant_wave_height_m,
                      peak_period_s=b.peak_period_s, current_speed_m_per_s=b.current_speed_m_per_s,
                      wind_from_n_rad=came_from, wave_from_n_rad=came_from,
                      current_to_n_rad=came_from + math.pi)
        run = simulate_dp(replace(sc, environment=env, duration_s=240.0, metrics_start_s=100.0,
                                  seed=1), thrusters="hydraulic", allocator="qp-slew")
        return float(dp_metrics(run)["max_position_error_m"])

    ours = {b: probe(b) for b in (6.5, 9.0)}
    original = qp_module.QpAllocator.__init__

    def with_osqp(self: Any, specs: Any, **options: Any) -> None:
        original(self, specs, **{"solver": "osqp", **options})

    monkeypatch.setattr(qp_module.QpAllocator, "__init__", with_osqp)
    ref = {b: probe(b) for b in (6.5, 9.0)}
    for b in ours:
        assert abs(ours[b] - ref[b]) <= 1e-3, (b, ours[b], ref[b])
        assert (ours[b] <= 5.0) == (ref[b] <= 5.0)
    assert ours[6.5] <= 5.0 < ours[9.0]  # one held, one not: the verdicts are tested both ways
