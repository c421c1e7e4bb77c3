"""An exact solver for the allocation's small dense QPs: the dual active-set method.

    minimize    1/2 x^T H x + g^T x
    subject to  E x = e                (equalities: the demand in the demand-exact mode, and
                                        thrusters boxed to zero, narrow wedges)
                C x >= c               (one-sided inequalities: thrust bounds, polygons, wedges)

with H symmetric positive definite. Goldfarb & Idnani (1983), "A numerically stable dual method
for solving strictly convex quadratic programs", Math. Programming 27, 1-33: start from the
minimum under the equalities alone, which is dual feasible; add the most violated inequality,
moving the primal point and the multipliers along the step that keeps the active rows active;
a multiplier that would turn negative first (a partial step) drops its row; when the new row is
met it joins the active set. Each step's direction comes from the KKT system of the current
active set, solved afresh (LAPACK dgesv; at most ~20 unknowns here, so no factor updating is
needed). The cost rises at every full step, so no active set repeats and the method ends in
finitely many steps, at the unique optimum (H > 0), or with the proof that the rows cannot all
be met (a violated row that depends on the active ones with no multiplier to give way).

This is what the allocator's QPs are: 8 unknowns and ~65 rows for HYSY 286 (qp.py), where
OSQP's ADMM took 25-4000 iterations per solve and often stopped at its cap when the thrusters
saturate (docs/performance.md, "Capability studies at scale"); the active set takes about as
many steps as rows end up active.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import qr as _qr
from scipy.linalg.lapack import dgesv as _dgesv

Floats = NDArray[np.float64]

OPTIMAL = "optimal"
INFEASIBLE = "infeasible"  # the rows cannot all be met
FAILED = "failed"  # numerical trouble (singular KKT system, step cap): ask another solver

DEFAULT_MAX_STEPS = 200
_DEPENDENT_RTOL = 1e-10  # n_p^T z below this (relative to n_p^T H^-1 n_p): n_p depends on N
_RANK_RTOL = 1e-10  # pivoted QR: a diagonal below this (relative) is a dependent row
_START_LIMIT = 1e8  # a warm start's point or multipliers beyond this: singular, start cold
_RESIDUAL_RTOL = 1e-11  # a KKT solve whose backward error exceeds this is not trusted


@dataclass(frozen=True, slots=True)
class QpSolution:
    """``status``: OPTIMAL (``x`` the optimum), INFEASIBLE or FAILED (``x`` None);
    ``steps``: how many directions were computed; ``active``: the active inequality rows."""

    status: str
    x: Floats | None
    steps: int
    active: tuple[int, ...] = ()


def kkt_matrix(H: Floats, N: Floats) -> Floats:
    """The KKT matrix [[H, N^T], [N, 0]] of min 1/2 x^T H x + g^T x subject to N x = b (also
    qp.py's refinement)."""
    m, k = H.shape[0], N.shape[0]
    K = np.zeros((m + k, m + k))
    K[:m, :m] = H
    K[:m, m:] = N.T
    K[m:, :m] = N
    return K


def _kkt_solve(H: Floats, N: Floats, rhs_top: Floats, rhs_bottom: Floats
               ) -> tuple[Floats, Floats] | None:
    """(z, r) with H z + N^T r = rhs_top, N z = rhs_bottom; None if singular (dependent rows)."""
    m = H.shape[0]
    K = kkt_matrix(H, N)
    rhs = np.concatenate([rhs_top, rhs_bottom])
    _lu, _piv, sol, info = _dgesv(K, rhs)
    if info != 0 or not np.all(np.isfinite(sol)):
        return None
    # a backward-error test (LU with partial pivoting: ~ n eps |K| |sol| in practice)
    size = float(np.abs(K).sum(axis=1).max()) * float(np.abs(sol).max()) \
        + float(np.abs(rhs).max())
    if np.abs(K @ sol - rhs).max() > _RESIDUAL_RTOL * size:
        return None
    return sol[:m], sol[m:]


def _minimum_on(H: Floats, g: Floats, E: Floats, e: Floats, C: Floats, c: Floats,
                active: list[int]) -> tuple[Floats, Floats] | None:
    """(x, lambda): the minimum with the equalities and the ``active`` rows met as equalities,
    and the active rows' multipliers (H x + g = E^T mu + C_act^T lambda); None if singular."""
    sol = _kkt_solve(H, np.vstack([E, C[active]]), -g, np.concatenate([e, c[active]]))
    if sol is None:
        return None
    return sol[0], -sol[1][E.shape[0]:]


def _dual_feasible_start(H: Floats, g: Floats, E: Floats, e: Floats, C: Floats, c: Floats,
                         start: list[int]) -> tuple[Floats, Floats, list[int], int] | None:
    """(x, lambda, active, KKT solves): from the rows ``start``, the ones with a negative
    multiplier dropped (most negative first) until every multiplier is >= 0, the point where the
    method may start (a cold start: no rows); None if even the cold start is singular."""
    active, solves = start, 0
    while True:
        solves += 1
        got = _minimum_on(H, g, E, e, C, c, active)
        if got is None:
            if not active:
                return None
            active = []  # a dependent warm start: start cold
            continue
        x, lam = got
        if active and max(float(np.abs(x).max()), float(np.abs(lam).max())) > _START_LIMIT:
            # a start whose rows depend on the equalities (e.g. two polygon rows of an azimuth
            # now on a ray): its KKT system is singular but for round-off, which LU's
            # backward-error test lets through with a point and multipliers of ~1e16
            active = []
            continue
        if lam.size == 0 or float(lam.min()) >= -1e-9 * (1.0 + float(np.abs(lam).max())):
            return x, np.maximum(lam, 0.0), active, solves
        del active[int(np.argmin(lam))]


def _independent_equalities(E: Floats, e: Floats, tol: float) -> tuple[Floats, Floats] | None:
    """The rows of E x = e that are independent (QR with column pivoting of E^T), or None if the
    equalities contradict each other (their least-squares residual exceeds ``tol``).

    Dependent equalities make every KKT system singular: e.g. demand-exact rows B u = tau with
    all but one azimuth lost (two of B's rows then depend on the remaining columns' few
    directions), or a layout whose levers vanish."""
    if E.shape[0] == 0:
        return E, e
    _q, r, piv = _qr(E.T, mode="economic", pivoting=True)
    d = np.abs(np.diag(r))
    rank = int(np.sum(d > _RANK_RTOL * max(float(d[0]) if d.size else 0.0, 1.0)))
    keep = np.sort(piv[:rank])
    # consistent if the kept rows' least-norm solution meets every row (the same rank cutoff
    # decides both, so a row is never dropped as dependent when it is not)
    x = np.linalg.lstsq(E[keep], e[keep], rcond=None)[0] if rank else np.zeros(E.shape[1])
    if float(np.max(np.abs(E @ x - e))) > tol * (1.0 + float(np.max(np.abs(e)))):
        return None
    return E[keep], e[keep]


def _blocking(lam: Floats, r_in: Floats) -> tuple[float, int]:
    """(t2, k): the step at which the first active multiplier reaches zero, lambda_k - t2 r_k
    = 0 (inf, -1 if none decreases)."""
    r_tol = 1e-12 * (1.0 + float(np.max(np.abs(r_in), initial=0.0)))
    decreasing = r_in > r_tol
    if not decreasing.any():
        return np.inf, -1
    ratios = np.where(decreasing, lam / np.where(decreasing, r_in, 1.0), np.inf)
    k = int(np.argmin(ratios))
    return float(ratios[k]), k


def _meets_rows(E: Floats, e: Floats, C: Floats, c: Floats, x: Floats, feas_tol: float) -> bool:
    """The answer checked against every row: a nearly singular KKT system (dependent rows, e.g.
    a layout whose levers vanish) can pass the backward-error test with huge multipliers and a
    point off its equalities."""
    off_eq = float(np.max(np.abs(E @ x - e), initial=0.0))
    if off_eq > feas_tol * (1.0 + float(np.max(np.abs(e), initial=0.0))):
        return False
    return not (C.shape[0] and float(np.min(C @ x - c)) < -feas_tol)


def solve_qp(H: Floats, g: Floats, E: Floats, e: Floats, C: Floats, c: Floats, *,
             start_active: Sequence[int] = (), feas_tol: float = 1e-9,
             max_steps: int = DEFAULT_MAX_STEPS) -> QpSolution:
    """The QP of the module docstring by the dual active-set method.

    ``start_active``: inequality rows to start from (a warm start: the last tick's active set);
    rows whose multipliers come out negative are dropped, most negative first, until the start
    is dual feasible, as the method needs, and then the method goes on as from a cold start. The
    optimum is unique, so the start changes the work, not the answer (beyond round-off). A start
    whose point or multipliers exceed _START_LIMIT (its rows depend on the equalities) is not
    used, and a warm start's verdict other than OPTIMAL is checked from a cold start: a nearly
    singular start passes LU's backward-error test with huge multipliers, and ended "infeasible"
    for problems that are not (review).
    ``feas_tol``: how far C x may fall below c at the answer (the scaled units of qp.py);
    ``max_steps``: a cap on the directions computed (FAILED beyond it; never reached in the
    allocator's problems, where a solve takes 1 to ~25). ``steps`` counts KKT solves.

    Dependent equalities (more than the unknowns, or a solve that fails with them) are reduced
    to independent ones first; contradicting ones are INFEASIBLE.
    """
    first = list(dict.fromkeys(int(i) for i in start_active))
    sol = _solve_equalities(H, g, E, e, C, c, first, feas_tol, max_steps)
    if first and sol.status != OPTIMAL:
        # a warm start's verdict of "infeasible" or trouble is not trusted: from a cold start
        again = _solve_equalities(H, g, E, e, C, c, [], feas_tol, max_steps)
        sol = QpSolution(again.status, again.x, sol.steps + again.steps, again.active)
    if sol.status == OPTIMAL and sol.x is not None and not _meets_rows(E, e, C, c, sol.x,
                                                                       feas_tol):
        return QpSolution(FAILED, None, sol.steps)  # (a dropped equality not met after all)
    return sol


def _solve_equalities(H: Floats, g: Floats, E: Floats, e: Floats, C: Floats, c: Floats,
                      first: list[int], feas_tol: float, max_steps: int) -> QpSolution:
    """solve_qp from the start ``first``, the equalities reduced where they are dependent."""
    if E.shape[0] > H.shape[0]:  # more equalities than unknowns: dependent for sure
        reduced = _independent_equalities(E, e, feas_tol)
        if reduced is None:
            return QpSolution(INFEASIBLE, None, 0)
        E, e = reduced
    sol = _solve(H, g, E, e, C, c, first, feas_tol, max_steps)
    if sol.status != FAILED or not E.shape[0]:
        return sol
    reduced = _independent_equalities(E, e, feas_tol)
    if reduced is None:
        return QpSolution(INFEASIBLE, None, sol.steps)
    if reduced[0].shape[0] == E.shape[0]:
        return sol  # independent: the trouble is elsewhere
    again = _solve(H, g, *reduced, C, c, first, feas_tol, max_steps)
    return QpSolution(again.status, again.x, sol.steps + again.steps, again.active)


def _solve(H: Floats, g: Floats, E: Floats, e: Floats, C: Floats, c: Floats, first: list[int],
           feas_tol: float, max_steps: int) -> QpSolution:
    """solve_qp with the equalities as given."""
    m = H.shape[0]
    Hinv: Floats | None = None  # for the dependence test, computed when first needed
    start = _dual_feasible_start(H, g, E, e, C, c, first[:max(0, H.shape[0] - E.shape[0])])
    if start is None:
        return QpSolution(FAILED, None, 1)
    x, lam, active, steps = start
    n_eq = E.shape[0]
    seen: set[frozenset[int]] = set()  # active sets after full steps: a repeat is a cycle
    while True:
        s = C @ x - c
        s[active] = np.inf  # active rows hold (as equalities of the last KKT solve)
        p = int(np.argmin(s)) if s.size else -1
        if p < 0 or s[p] >= -feas_tol:
            if not _meets_rows(E, e, C, c, x, feas_tol):
                return QpSolution(FAILED, None, steps)
            return QpSolution(OPTIMAL, x, steps, tuple(active))
        n_p = C[p]
        while True:  # until row p is met (then it joins the active set)
            steps += 1
            if steps > max_steps:
                return QpSolution(FAILED, None, steps)
            N = np.vstack([E, C[active]]) if active else E
            sol = _kkt_solve(H, N, n_p, np.zeros(N.shape[0]))
            if sol is None:
                return QpSolution(FAILED, None, steps)
            z, r = sol
            r_in = r[n_eq:]  # the inequalities' multipliers change by -t r_in
            curvature = float(n_p @ z)  # = z^T H z >= 0 since N z = 0
            # n_p depends on the active rows when its part outside their span, in H's metric,
            # is round-off: relative to the unprojected n_p^T H^-1 n_p; with as many rows as
            # unknowns it depends on them for sure (whatever round-off leaves in z)
            if Hinv is None:
                Hinv = np.asarray(np.linalg.inv(H), dtype=np.float64)
            full = N.shape[0] < m and curvature > _DEPENDENT_RTOL * float(n_p @ Hinv @ n_p)
            t1 = float(c[p] - n_p @ x) / curvature if full else np.inf
            t2, k = _blocking(lam, r_in)
            t = min(t1, t2)
            if not np.isfinite(t):  # n_p depends on the active rows, none can give way
                return QpSolution(INFEASIBLE, None, steps, tuple(active))
            if full:
                x = x + t * z
            lam = np.maximum(lam - t * r_in, 0.0)
            if t2 < t1:  # partial step: row k's multiplier reached zero, it leaves
                del active[k]
                lam = np.delete(lam, k)
                continue
            active.append(p)
            key = frozenset(active)
            if key in seen:  # round-off cycling at a degenerate vertex (rows within ~1e-9)
                return QpSolution(FAILED, None, steps)
            seen.add(key)
            # x is now the minimum with the active rows as equalities (the method's invariant):
            # solved afresh from them, so that round-off does not build up over the steps
            steps += 1
            fresh = _minimum_on(H, g, E, e, C, c, active)
            if fresh is None:
                return QpSolution(FAILED, None, steps)
            x, lam = fresh
            if lam.size and float(lam.min()) < -1e-7 * (1.0 + float(np.abs(lam).max())):
                return QpSolution(FAILED, None, steps)  # not the method's invariant: trouble
            lam = np.maximum(lam, 0.0)
            break
