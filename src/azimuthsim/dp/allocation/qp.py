"""Constrained allocation as one convex QP, solved exactly by an active-set method (or OSQP).

Problem (extended thrust formulation, Fossen 2021, Handbook of Marine Craft Hydrodynamics and
Motion Control, 2nd ed., ch. 11; the slack formulation of Johansen & Fossen 2013, "Control
allocation - a survey", Automatica 49(5)):

    minimize    sum_j w_j u_j^2  +  s^T Q s
    subject to  B u + s = tau_cmd                        (s: the part of tau that cannot be met)
                min_j <= u_j <= max_j                    (tunnels)
                n_k . (F_x, F_y)_i <= T_max,i cos(pi/N)  (each azimuth inside an inscribed N-gon)
                u_j = 0                                  (thrusters that are not available)

The quadratic cost is the usual convex proxy for power (power grows like T^(3/2); Fossen 2021
ch. 11; Johansen & Fossen 2013): it spreads thrust over the thrusters. With Q >> W
the slack is zero whenever the demand is feasible, and otherwise it carries the shortfall of the
best feasible answer.

The circle |F_i| <= T_max,i is replaced by the regular N-gon inscribed in it (vertices on the
circle at angles 2 pi k / N, so +-x and +-y keep full thrust): a polyhedral, hence QP-friendly,
inner approximation. It is conservative by at most 1 - cos(pi/N) of T_max in the worst direction
(1.9 % for N = 16) and 1 - N sin(2 pi/N) / (2 pi) of the area (2.6 % for N = 16).

How it is solved (docs/allocation.md has the measurements behind each step):

1. Everything is scaled to O(1) (base.make_geometry). The slack is eliminated, s = tau - B u:
   minimize u^T (W + Q B^T B) u - 2 tau^T Q B u subject to the inequalities. (As an OSQP variable
   with the equality B u + s = tau, ADMM crawled whenever s != 0 at the optimum.)
2. u0 = the weighted least-norm answer (pinv.py). If it breaks no inequality it *is* the
   demand-exact optimum and OSQP is not called (most DP ticks).
3. Otherwise (``solver="active-set"``, the default) the dual active-set method of Goldfarb &
   Idnani (1983; active_set.py) finds the exact optimum: the penalized problem (in slack form,
   its cost divided by Q, for conditioning), then the demand-exact one unless the first proves
   the demand unreachable; each warm-started from its last active set (``_active_set``). On
   numerical trouble it hands over to OSQP, steps 4-6.
4. With ``solver="osqp"`` (or after that trouble) OSQP (Stellato et al. 2020, "OSQP: an
   operator splitting solver for quadratic programs", Math. Prog. Comp. 12, 637-672) solves
   for v = u - u0, set up once and updated per call (q, bounds, and for qp-slew the wedge rows
   of A), warm-started, without its own Ruiz scaling.
   The shift makes OSQP's relative termination see |W u| instead of Q |tau|.
5. The active set of the ADMM iterate is refined to the exact KKT point (``_refine``: the
   polishing idea of OSQP in numpy, checked for feasibility and multiplier signs), first with
   B u = tau as an equality (demand met exactly, no 1/Q bias), else for the penalized cost.
6. If OSQP raises or returns non-finite values, pinv + saturation (+ wedge projection for
   qp-slew) answers with status "solver-fallback"; if it stops at its iteration cap,
   the better (by the QP's cost) of its admissible iterate and that fallback is returned.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesv as _dgesv

from azimuthsim.dp.allocation.active_set import (
    FAILED,
    OPTIMAL,
    QpSolution,
    kkt_matrix,
    solve_qp,
)
from azimuthsim.dp.allocation.base import (
    DEFAULT_SHORTFALL_TOL,
    AllocationResult,
    Bools,
    Floats,
    Wedge,
    check_inputs,
    check_tolerance,
    commands_from_forces,
    inscribed_polygon,
    make_geometry,
    make_result,
    pinv_forces,
)
from azimuthsim.dp.allocation.osqp_adapter import (
    MAX_ITER_REACHED,
    SOLVED,
    OsqpSolver,
    SolverError,
)
from azimuthsim.dp.allocation.pinv import pinv_saturated_forces
from azimuthsim.dp.layout import ThrusterSpec
from azimuthsim.errors import InputError

DEFAULT_SLACK_WEIGHT = 1e6  # Q, scaled units (see retry.py for the second, stiffer solve)
QP_OPTIONS = ("weights", "shortfall_tol", "slack_weight", "polygon_sides", "solver", "eps_abs",
              "eps_rel", "max_iter", "polish", "osqp_settings")
SOLVERS = ("active-set", "osqp")

FIRST_CHUNK_ITER = 25  # OSQP runs in chunks of 25, 50, 100, ... iterations (see _solve); the
# refinement after each chunk usually certifies the active set after the first (median qp-slew
# solve 226 -> 165 us with 100 -> 25, docs/performance.md)
_OSQP_INF = 1e30
_ZERO3 = np.zeros(3)
NARROW_WEDGE_RAD = 1e-3  # qp-slew: a narrower wedge is solved as its middle ray
_FEAS_TOL = 1e-9  # scaled: how far a refined answer may sit outside a row's bounds
INFEASIBLE_GAP = 1e-3  # scaled shortfall of an ADMM iterate beyond which no exact candidate
REFINE_COST_RTOL = 1e-3  # refinement with non-unique multipliers: cost within this of ADMM's


def _positive(name: str, value: object, integer: bool = False, minimum: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or (integer and not isinstance(value, int)) or not math.isfinite(value) \
            or not value > minimum:
        kind = "whole" if integer else "finite"
        raise InputError(f"{name} must be a {kind} number > {minimum:g}, got {value!r}")
    return float(value)


def nnls_residual(A: Floats, b: Floats) -> float:
    """min ||A x - b||_2 over x >= 0: the residual of the non-negative least-squares problem.

    Lawson & Hanson's active-set algorithm (Solving Least Squares Problems, 1974, ch. 23,
    algorithm NNLS), the one scipy.optimize.nnls implements; written out here because the
    problems are tiny (a few multipliers) and importing scipy.optimize would add about 0.2 s
    to every DP run. At most 3 n outer iterations, as scipy's default."""
    m, n = A.shape
    x = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    tol = 10.0 * np.finfo(float).eps * max(m, n) * max(float(np.abs(A).sum(axis=0).max()), 1.0)
    w = A.T @ (b - A @ x)
    for _ in range(3 * n):
        if passive.all() or not (w[~passive] > tol).any():
            break
        passive[int(np.argmax(np.where(passive, -np.inf, w)))] = True
        for _inner in range(n + 1):  # step back until the passive solution is positive;
            z = np.zeros(n)  # each pass drops one variable at least, so n + 1 passes suffice
            z[passive] = np.linalg.lstsq(A[:, passive], b, rcond=None)[0]
            neg = passive & (z <= tol)
            if not neg.any():
                break
            step = x[neg] - z[neg]  # > 0 where x > 0 >= z; 0 for a variable entering at 0
            alpha = float(np.min(np.where(step > 0, x[neg] / np.where(step > 0, step, 1.0),
                                          0.0)))
            x = x + alpha * (z - x)
            passive &= x > tol
            passive[neg & (x <= tol)] = False
            x[~passive] = 0.0
            z[~passive] = 0.0
        x = z
        w = A.T @ (b - A @ x)
    return float(np.linalg.norm(A @ x - b))


def _signed_multipliers_exist(grad: Floats, E: Floats, sign: Floats) -> bool:
    """Whether grad + E^T nu = 0 has a solution with nu_j * sign_j >= 0 (sign 0: free).

    The KKT stationarity with the multiplier signs of an active set; needed where dependent rows
    make nu non-unique, so the least-squares nu may show wrong signs although good ones exist.
    """
    free = sign == 0.0
    M = np.hstack([(E[~free] * sign[~free, None]).T, E[free].T, -E[free].T])
    if M.shape[1] == 0:
        return bool(np.max(np.abs(grad), initial=0.0) <= 1e-9)
    resid = nnls_residual(M, -grad)
    return bool(resid <= 1e-7 * (1.0 + float(np.max(np.abs(grad)))))


class QpAllocator:
    """``make_allocator("qp", specs, ...)``; see the module docstring for the problem.

    Options: ``weights`` (per thruster, default 1), ``slack_weight`` Q (default 1e6, in scaled
    units where the weights are O(1)), ``polygon_sides`` N (default 16, >= 4), ``solver``
    ("active-set", the default, or "osqp": steps 3 and 4), OSQP ``eps_abs`` /
    ``eps_rel`` (default 1e-6), ``max_iter`` (4000 ADMM iterations per call, over all chunks:
    an iteration cap, never a wall-clock limit, so that an allocation does not depend on the
    machine's load), ``polish`` (True: the shortcut of step 2, the active set of step 3 and the
    refinement of step 5; False: OSQP's raw iterate), ``osqp_settings`` (passed on to OSQP),
    ``shortfall_tol`` (1e-4, scaled, for status "ok").

    Diagnostics of the latest call: ``last_solver_status``, ``last_iterations``,
    ``last_refined`` ("pinv-feasible", "demand-exact", "penalized" or "no"); over all calls:
    ``active_set_handovers`` (calls the active set handed to OSQP).
    """

    method = "qp"
    _with_wedges = False

    def __init__(self, specs: tuple[ThrusterSpec, ...], *, weights: Sequence[float] | None = None,
                 shortfall_tol: float = DEFAULT_SHORTFALL_TOL,
                 slack_weight: float = DEFAULT_SLACK_WEIGHT,
                 polygon_sides: int = 16, solver: str = "active-set", eps_abs: float = 1e-6,
                 eps_rel: float = 1e-6, max_iter: int = 4000, polish: bool = True,
                 osqp_settings: Mapping[str, Any] | None = None) -> None:
        self.specs = specs
        g = self._geom = make_geometry(specs, weights)
        self._tol = check_tolerance(shortfall_tol)
        Q = _positive("slack_weight", slack_weight)
        N = int(_positive("polygon_sides", polygon_sides, integer=True, minimum=3.5))
        self._max_iter = int(_positive("max_iter", max_iter, integer=True))
        if solver not in SOLVERS:
            raise InputError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.solver = solver
        self._first_chunk = min(FIRST_CHUNK_ITER, self._max_iter)
        settings: dict[str, Any] = {
            "eps_abs": _positive("eps_abs", eps_abs), "eps_rel": _positive("eps_rel", eps_rel),
            # no wall-clock limit (OSQP's default 1e10 s stands): iteration caps only
            "max_iter": self._first_chunk,
            # OSQP's own polishing prints to stdout from C; ``polish`` runs _refine instead
            "polishing": False, "warm_starting": True, "verbose": False,
            # the problem is already in O(1) units; OSQP's Ruiz equilibration of the Q-dominated
            # P made ADMM slower (measured: iterations p99 4000 -> ~1300 without it)
            "scaling": 0,
        }
        self._prob: OsqpSolver | None = OsqpSolver()
        self._prob.check_settings(dict(osqp_settings or {}))
        settings.update(osqp_settings or {})
        self.polygon_sides = N
        self._polish = bool(polish)
        self._pinv_cache: dict[bytes, Floats] = {}
        m = g.m
        az_cols = [g.first_col[i] for i in range(g.n) if g.is_azimuth[i]]
        self._az_index = [i for i in range(g.n) if g.is_azimuth[i]]
        self._az_cols = az_cols

        # --- constraint rows l <= A u <= h as (row, col, value) entries -------------------------
        entries: list[tuple[int, int, float]] = [(j, j, 1.0) for j in range(m)]  # box rows
        row = m
        self._poly_row0 = row  # N rows per azimuth: the inscribed polygon
        poly_hi: list[float] = []
        normals, bound = inscribed_polygon(N)
        for c in az_cols:
            for nx_k, ny_k in normals:
                entries += [(row, c, nx_k), (row, c + 1, ny_k)]
                poly_hi.append(g.col_hi_s[c] * bound)
                row += 1
        self._wedge_row0 = row  # 3 rows per azimuth (qp-slew): lower edge, upper edge, middle
        wedge_keys: list[tuple[int, int]] = []
        if self._with_wedges:
            for c in az_cols:
                for _ in range(3):
                    for cc in (c, c + 1):  # kept as explicit zeros: the pattern never changes
                        entries.append((row, cc, 0.0))
                        wedge_keys.append((row, cc))
                    row += 1
        n_rows = row
        entries.sort(key=lambda e: (e[1], e[0]))  # CSC order
        rows = np.array([e[0] for e in entries], dtype=np.int64)
        cols = np.array([e[1] for e in entries], dtype=np.int64)
        self._A_data = np.array([e[2] for e in entries], dtype=np.float64)
        indptr = np.searchsorted(cols, np.arange(m + 1)).astype(np.int64)
        pos = {(int(r), int(c)): k for k, (r, c) in enumerate(zip(rows, cols, strict=True))}
        # wedge_pos[a, k, 0/1]: where row k's F_x / F_y coefficient of azimuth a sits in A.data
        self._wedge_pos = (np.array([pos[key] for key in wedge_keys], dtype=np.int64)
                           .reshape(len(az_cols) if wedge_keys else 0, 3, 2))
        A = sp.csc_matrix((self._A_data.copy(), rows, indptr), shape=(n_rows, m))
        self._A_dense = A.toarray()

        self._l = np.full(n_rows, -_OSQP_INF)
        self._h = np.full(n_rows, _OSQP_INF)
        # box rows: tunnels their range; azimuths unbounded (the polygon bounds them), boxed to
        # zero only when unavailable - an active box row at a polygon vertex would be redundant
        for i, c in enumerate(g.first_col):
            if not g.is_azimuth[i]:
                self._l[c], self._h[c] = g.col_lo_s[c], g.col_hi_s[c]
        self._h[self._poly_row0:self._wedge_row0] = poly_hi
        self._l[self._wedge_row0:] = 0.0

        # --- cost: sum w u^2 + (B u - tau)^T Q (B u - tau), the slack eliminated ------------------
        self._q_of_tau = -2.0 * Q * g.B_s.T  # q = -2 Q B^T tau_s
        self._Q = Q
        self._W2 = 2.0 * np.diag(g.col_weight)
        self._zero_m = np.zeros(m)
        self._P_dense = 2.0 * (np.diag(g.col_weight) + Q * g.B_s.T @ g.B_s)
        P = sp.csc_matrix(np.triu(self._P_dense))
        try:
            self._prob.setup(P, np.zeros(m), A, self._l.copy(), self._h.copy(), settings)
        except SolverError:  # pragma: no cover - defensive
            self._prob = None
        # the largest u^T W u within the thrust bounds (active-set solver: _active_set)
        self._u_max = float(np.sum(g.col_weight * np.maximum(g.col_lo_s ** 2, g.col_hi_s ** 2)))
        # active-set solver: the last active sets, as row keys (row, or n_rows + row if upper)
        self._warm: dict[str, NDArray[np.int64]] = {}
        self._last_mode = "no"  # the kind of the last active-set answer (which to solve first)
        self.active_set_handovers = 0  # calls the active set handed to OSQP (diagnostics)
        self._H_slack = 2.0 * np.diag(np.concatenate([g.col_weight / Q, np.ones(3)]))
        self.last_solver_status = "not-run"  # diagnostics of the latest call
        self.last_iterations = 0
        self.last_refined = "no"

    def _wedges(self, a0: Floats, avail: Bools, slew: Floats, u0: Floats
                ) -> list[Wedge | None] | None:
        """Per thruster, the wedge of allowed directions (qp-slew); plain qp has none."""
        del a0, avail, slew, u0
        return None

    def _bounds(self, avail: Bools, wedges: Sequence[Wedge | None] | None
                ) -> tuple[Floats, Floats]:
        """Row bounds for this tick.

        Unavailable or blocked thrusters are boxed to zero. Wedge rows (qp-slew): both edges and
        the middle >= 0; a wedge narrower than NARROW_WEDGE_RAD becomes the ray d(mid): the lower
        edge row (then d(mid) x F) turns into an equality and the upper edge row (its negative)
        is dropped, so OSQP sees an equality instead of two opposed inequalities (which made it
        crawl: 4000 iterations for a zero slew limit).
        """
        g = self._geom
        lo, hi = self._l.copy(), self._h.copy()
        for i, c in enumerate(g.first_col):
            width = 2 if g.is_azimuth[i] else 1
            w = wedges[i] if wedges is not None else None
            if not avail[i] or (w is not None and w.blocked):
                lo[c:c + width] = 0.0
                hi[c:c + width] = 0.0
        if wedges is not None and self._with_wedges:
            for a, i in enumerate(self._az_index):
                r = self._wedge_row0 + 3 * a
                w = wedges[i]
                if w is None or w.blocked:
                    lo[r:r + 3] = -_OSQP_INF
                elif w.hi_off_rad - w.lo_off_rad < NARROW_WEDGE_RAD:
                    hi[r] = 0.0
                    lo[r + 1] = -_OSQP_INF
        return lo, hi

    def _wedge_rows(self, a0: Floats, wedges: Sequence[Wedge | None]) -> Floats:
        """Each azimuth's three wedge rows (F_x, F_y coefficients) for this tick's wedge.

        Lower edge d_lo: d_lo x F >= 0; upper edge d_hi: F x d_hi >= 0; middle: d_mid . F >= 0
        (the last one only matters for a (nearly) zero-width wedge, where the edges leave a line).
        A wedge narrower than NARROW_WEDGE_RAD is replaced by its middle ray. Blocked or absent
        wedges: zero rows (their bounds are dropped in _bounds).
        """
        coef = np.zeros((len(self._az_index), 3, 2))
        for a, i in enumerate(self._az_index):
            w = wedges[i]
            if w is None or w.blocked:
                continue
            lo = a0[i] + w.lo_off_rad
            hi = a0[i] + w.hi_off_rad
            mid = 0.5 * (lo + hi)
            if hi - lo < NARROW_WEDGE_RAD:
                lo = hi = mid
            coef[a] = ((-math.sin(lo), math.cos(lo)), (math.sin(hi), -math.cos(hi)),
                       (math.cos(mid), math.sin(mid)))
        return coef

    def _refine(self, x: Floats, y: Floats, A: Floats, q: Floats, tau_s: Floats, lo: Floats,
                hi: Floats, near_optimal: bool) -> tuple[Floats, bool] | None:
        """Exact optimum on the active set that ADMM found: (u, demand_exact), or None.

        The solution polishing of OSQP (Stellato et al. 2020), done here in numpy: rows with
        z - l < -y (at the lower bound), h - z < y (upper) or l = h are guessed active, taken as
        equalities, and the KKT system is solved. Two cost/equality modes: with B u = tau as an
        extra equality and the cost u^T W u (the limit Q -> infinity: the demand met exactly, no
        1/Q bias), and, if no exact candidate checks out (the demand is not feasible), the
        condensed cost itself. Three active sets, since an unconverged iterate can misjudge
        rows: the guess, the guess without its weak rows (|y| < 1 % of the largest), and the
        l = h rows alone. A candidate is kept only if it is feasible for every row and optimal:
        its multipliers have the right signs, or - where they are not unique (dependent rows) -
        some multipliers with the right signs exist (a small NNLS), or else its cost is within
        REFINE_COST_RTOL of the ADMM answer's.

        It matters because the condensed cost's gradient is dominated by its Q part, so ADMM's
        termination resolves the power-optimal split over the thrusters only roughly.
        """
        z = A @ x
        eq = lo == hi
        lower = eq | (z - lo < -y)
        upper = ~lower & (hi - z < y)
        guess = lower | upper
        sign_all = np.where(eq, 0.0, np.where(lower, -1.0, 1.0))  # expected sign of nu
        b_all = np.where(lower, lo, hi)
        B = self._geom.B_s
        w = self._geom.col_weight
        budget = -1.0  # the ADMM answer's cost, computed when first needed

        def cost(u: Floats) -> float:  # the condensed objective, constant included
            r = B @ u - tau_s
            return float(u @ (w * u) + self._Q * (r @ r))

        def active_sets() -> Iterator[Bools]:
            yield guess
            seen = [guess]
            ymax = float(np.max(np.abs(y), initial=0.0))
            for extra in (eq | (guess & (np.abs(y) >= 1e-2 * ymax)), eq):
                if not any(np.array_equal(extra, s) for s in seen):
                    seen.append(extra)
                    yield extra

        # an iterate that misses the demand by far more than the 1/Q bias: not feasible, so the
        # demand-exact candidates would only fail (each a singular KKT system and a lstsq)
        modes = (True, False) if np.abs(B @ x - tau_s).max() < INFEASIBLE_GAP else (False,)
        for exact in modes:
            for k, act in enumerate(active_sets()):
                if not exact and k == 2:
                    break  # penalized: the guess and its strong part only
                Aa, b, sign = A[act], b_all[act], sign_all[act]
                if exact:
                    H, g_, E = self._W2, self._zero_m, np.vstack([B, Aa])
                    e, sg = np.concatenate([tau_s, b]), np.concatenate([_ZERO3, sign])
                else:
                    H, g_, E, e, sg = self._P_dense, q, Aa, b, sign
                sol = self._kkt(H, g_, E, e)
                if sol is None:
                    continue
                xr, nu = sol
                zr = A @ xr
                if (zr < lo - _FEAS_TOL).any() or (zr > hi + _FEAS_TOL).any():
                    continue
                nu_tol = 1e-7 * (1.0 + float(np.max(np.abs(nu), initial=0.0)))
                if (nu * sg >= -nu_tol).all() or _signed_multipliers_exist(H @ xr + g_, E, sg):
                    return xr, exact
                if not near_optimal:
                    continue  # the cost test below needs a converged iterate to compare with
                if budget < 0.0:
                    budget = cost(x)
                if cost(xr) <= budget * (1.0 + REFINE_COST_RTOL):
                    return xr, exact
        return None

    @staticmethod
    def _kkt(H: Floats, g: Floats, E: Floats, e: Floats) -> tuple[Floats, Floats] | None:
        """(x, nu) of min 1/2 x^T H x + g^T x s.t. E x = e; None if the equalities conflict."""
        m, k = H.shape[0], E.shape[0]
        K = kkt_matrix(H, E)
        rhs = np.concatenate([-g, e])
        scale = 1.0 + float(np.abs(rhs).max())

        def solved(sol: Floats) -> bool:  # a singular solve gives NaN/inf: not solved
            if not np.all(np.isfinite(sol)):
                return False
            return bool(np.abs(K @ sol - rhs).max() <= 1e-9 * scale)

        # LAPACK's dgesv directly: np.linalg.solve's checks cost three times the solve at this
        # size (~10 x 10), and this runs a few times per qp-slew tick (docs/performance.md)
        _lu, _piv, sol, info = _dgesv(K, rhs)
        if info != 0:
            sol = np.full(m + k, np.nan)  # exactly singular
        if not solved(sol):  # dependent rows (a lost thruster, a degenerate layout): least squares
            sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
            if not solved(sol):
                return None  # inconsistent equalities (demand not reachable on this active set)
        return sol[:m], sol[m:]

    def _solve(self, tau_s: Floats, u0: Floats, a0: Floats, avail: Bools,
               wedges: Sequence[Wedge | None] | None) -> tuple[Floats, bool] | None:
        """Scaled extended forces from OSQP (+ refinement) and whether OSQP called them solved
        (or the refinement certified them), or None when it failed outright.

        OSQP solves for the correction v = u - u0 to the weighted least-norm answer u0 (pinv,
        ignoring the inequalities): since W u0 lies in the range of B^T and B u0 = tau (or the
        rest is orthogonal to the range of B), the linear term becomes q_v = 2 W u0 instead of
        -2 Q B^T tau. OSQP's termination is relative to |q| and |P x|, which are now O(|u|) when
        the demand is feasible, instead of O(Q |tau|) - so the power-optimal split is resolved
        and the active set it finds is the right one to refine.
        """
        g = self._geom
        lo, hi = self._bounds(avail, wedges)
        q = self._q_of_tau @ tau_s  # in u
        q_v = 2.0 * g.col_weight * u0 + 2.0 * self._Q * (g.B_s.T @ (g.B_s @ u0 - tau_s))
        A = self._A_dense
        data: Floats | None = None
        if wedges is not None and self._with_wedges:
            coef = self._wedge_rows(a0, wedges)
            data = self._A_data.copy()
            data[self._wedge_pos.ravel()] = coef.ravel()
            A = A.copy()
            A[self._wedge_row0:] = 0.0
            for a, c in enumerate(self._az_cols):
                r = self._wedge_row0 + 3 * a
                A[r:r + 3, c:c + 2] = coef[a]
        z0 = A @ u0
        if self._polish and np.all(z0 >= lo - _FEAS_TOL) and np.all(z0 <= hi + _FEAS_TOL):
            # the least-norm answer breaks no inequality: it is the demand-exact optimum
            self.last_solver_status = "skipped"
            self.last_iterations = 0
            self.last_refined = "pinv-feasible"
            return u0, True
        if self.solver == "active-set" and self._polish:
            exact = self._active_set(q, tau_s, A, lo, hi)
            if exact is not None:
                return exact
        prob = self._prob  # OSQP: chosen, or the active set ran into numerical trouble
        if prob is None:
            self.last_solver_status = "no-solver"
            return None
        lo_v, hi_v = np.maximum(lo - z0, -_OSQP_INF), np.minimum(hi - z0, _OSQP_INF)
        self.last_refined = "no"
        self.last_iterations = 0
        chunk, done, first = self._first_chunk, 0, True
        while True:
            chunk = min(chunk, self._max_iter - done)
            try:
                v, y, status_val = self._osqp_run(prob, q_v, lo_v, hi_v, data, chunk, first)
            except SolverError as exc:
                self.last_solver_status = f"error: {exc!r}"
                self._reset_warm_start()
                return None
            first = False
            done += self.last_iterations
            if v.shape != (g.m,) or y.shape != lo.shape or not np.all(np.isfinite(v)) \
                    or not np.all(np.isfinite(y)):
                self._reset_warm_start()
                return None
            x = u0 + v
            solved = status_val in SOLVED
            if self._polish:
                # also for an iterate OSQP does not call solved yet: the refinement checks itself
                refined = self._refine(x, y, A, q, tau_s, lo, hi, near_optimal=solved)
                if refined is not None:
                    self.last_refined = "demand-exact" if refined[1] else "penalized"
                    self.last_iterations = done
                    return refined[0], True
            if solved or status_val != MAX_ITER_REACHED or done >= self._max_iter:
                self.last_iterations = done
                return x, solved
            chunk *= 2  # not certified yet: continue ADMM from where it stopped

    def _active_set(self, q: Floats, tau_s: Floats, A: Floats, lo: Floats, hi: Floats
                    ) -> tuple[Floats, bool] | None:
        """The exact optimum by the dual active-set method (active_set.py): (u, True), or None
        when it ran into numerical trouble (then OSQP answers, as with ``solver="osqp"``).

        The same answer as the refinement after OSQP aims at (_refine): with B u = tau as an
        equality and the cost u^T W u (the demand met exactly, the limit Q -> infinity) if some
        u meets the demand within the rows, else the optimum of the condensed cost with the
        slack weight Q. Which problem is solved first follows the last call: after a
        demand-exact answer the demand-exact problem (if it is feasible, it is the answer; if
        not, the penalized one is); otherwise the penalized problem, whose optimum u_p bounds
        the demand-exact one, J(u_p) <= J(u*) = u*^T W u* <= U_max (the largest u^T W u the
        thrust bounds allow), so J(u_p) > U_max proves that no u meets the demand and the
        second solve is skipped - on a saturated tick, the costly one (the method has to add
        rows until the demand is shown unreachable). The order changes the work, never the
        answer. Rows with l = h are equalities; every finite bound of the others is one
        one-sided inequality. Each problem starts from its active set of the last call (stable
        row keys: row, or n_rows + row for an upper bound).
        """
        eq = lo == hi
        # rows on thrusters boxed to zero only (a lost or blocked thruster's polygon) are met
        # by u = 0 and left out: kept, they depend on the box equalities, and a warm start that
        # held one of them (the thruster available last tick) made a singular KKT system
        m = self._geom.m
        fixed = eq[:m] & (lo[:m] == 0.0)  # rows 0..m-1 are the box rows, one per column
        idle = ~np.any(A[:, ~fixed] != 0.0, axis=1) & (lo <= 0.0) & (hi >= 0.0)
        idle[:m] = False
        ids = np.concatenate([np.flatnonzero(~eq & ~idle & (lo > -0.5 * _OSQP_INF)),
                              lo.size + np.flatnonzero(~eq & ~idle & (hi < 0.5 * _OSQP_INF))])
        C = np.vstack([A, -A])[ids]  # key r: row r as A_r u >= l_r; n_rows + r: -A_r u >= -h_r
        c = np.concatenate([lo, -hi])[ids]
        rows = (ids, C, c, A[eq], lo[eq])
        self.last_solver_status = "active-set"
        self.last_iterations = 0
        if self._last_mode == "demand-exact":
            ex = self._demand_exact(tau_s, rows, [])
            if ex is not None and ex.status == OPTIMAL and ex.x is not None:
                return self._answer("demand-exact", ex.x)
            pen = self._penalized(tau_s, rows) if ex is not None else None
            if pen is None:  # (an exact problem that is not infeasible: trouble too)
                self._trouble()
                return None
            return self._answer("penalized", pen[0])
        got = self._penalized(tau_s, rows)
        if got is None:
            self._trouble()
            return None
        u_pen, j_pen, active = got
        if j_pen <= self._u_max * (1.0 + 1e-9):  # the demand may be reachable: B u = tau
            ex = self._demand_exact(tau_s, rows, active)
            if ex is None:
                self._trouble()
                return None
            if ex.status == OPTIMAL and ex.x is not None:
                return self._answer("demand-exact", ex.x)
        return self._answer("penalized", u_pen)

    def _answer(self, mode: str, u: Floats) -> tuple[Floats, bool]:
        self.last_refined = self._last_mode = mode
        return u, True

    def _trouble(self) -> None:
        self.last_solver_status = "active-set: numerical trouble, OSQP asked"
        self.active_set_handovers += 1  # (OSQP's status replaces the line above)
        self._last_mode = "no"

    def _start(self, key: str, ids: NDArray[np.int64]) -> list[int]:
        """The last active set of problem ``key``, as positions in this call's rows."""
        last = self._warm.get(key)
        if last is None or not ids.size:
            return []
        pos = np.searchsorted(ids, last)
        ok = (pos < ids.size) & (ids[np.minimum(pos, ids.size - 1)] == last)
        return [int(k) for k in pos[ok]]

    def _demand_exact(self, tau_s: Floats, rows: tuple[Any, ...], fallback_start: list[int]
                      ) -> QpSolution | None:
        """min u^T W u subject to B u = tau and the rows; None on numerical trouble."""
        ids, C, c, E_rows, e_rows = rows
        first = self._start("demand-exact", ids) or fallback_start
        ex = solve_qp(self._W2, self._zero_m, np.vstack([self._geom.B_s, E_rows]),
                      np.concatenate([tau_s, e_rows]), C, c, start_active=first,
                      feas_tol=_FEAS_TOL)
        self.last_iterations += ex.steps
        if ex.status == OPTIMAL:
            self._warm["demand-exact"] = ids[list(ex.active)]
        return None if ex.status == FAILED else ex

    def _penalized(self, tau_s: Floats, rows: tuple[Any, ...]
                   ) -> tuple[Floats, float, list[int]] | None:
        """(u_p, J(u_p), its active rows) of the penalized problem; None on numerical trouble.

        In slack form with the cost divided by Q: with v = (u, s), minimize u^T W u / Q + s^T s
        subject to B u + s = tau and the rows - the condensed cost's optimum (s = tau - B u),
        but multipliers of the size of the shortfall instead of Q times it (the condensed P's
        condition number of ~1e8 left rows 1e-7 off after round-off)."""
        ids, C, c, E_rows, e_rows = rows
        m = self._geom.m
        pen = solve_qp(self._H_slack, np.zeros(m + 3),
                       np.vstack([np.hstack([self._geom.B_s, np.eye(3)]),
                                  np.hstack([E_rows, np.zeros((E_rows.shape[0], 3))])]),
                       np.concatenate([tau_s, e_rows]), np.hstack([C, np.zeros((C.shape[0], 3))]),
                       c, start_active=self._start("penalized", ids), feas_tol=_FEAS_TOL)
        self.last_iterations += pen.steps
        if pen.status != OPTIMAL or pen.x is None:
            return None
        self._warm["penalized"] = ids[list(pen.active)]
        u_pen, s_pen = pen.x[:m], pen.x[m:]
        j_pen = float(u_pen @ (self._geom.col_weight * u_pen) + self._Q * (s_pen @ s_pen))
        return u_pen, j_pen, list(pen.active)

    def _osqp_run(self, prob: OsqpSolver, q: Floats, lo: Floats, hi: Floats,
                  Ax: Floats | None, max_iter: int, update: bool) -> tuple[Floats, Floats, int]:
        """(Update and) solve with at most ``max_iter`` iterations, continuing from the last
        iterate (warm start); (x, y, status value). Records status and iterations."""
        prob.set_max_iter(max_iter)
        if update:
            prob.update(q, lo, hi, Ax)
        sol = prob.solve()
        self.last_solver_status = sol.status
        self.last_iterations = sol.iterations
        return sol.x, sol.y, sol.status_val

    def _reset_warm_start(self) -> None:
        if self._prob is None:  # pragma: no cover - defensive
            return
        try:
            self._prob.warm_start(x=np.zeros(self._geom.m), y=np.zeros(self._l.size))
        except SolverError:  # pragma: no cover - defensive
            self._prob = None

    def allocate(self, tau_cmd_b: Floats, azimuth_now_rad: Floats, available: Bools,
                 slew_limit_rad: Floats) -> AllocationResult:
        g = self._geom
        tau, a0, avail, slew = check_inputs(g, tau_cmd_b, azimuth_now_rad, available,
                                            slew_limit_rad)
        tau_s = tau / g.tau_scale
        u0 = pinv_forces(g, tau_s, avail, self._pinv_cache)
        wedges = self._wedges(a0, avail, slew, u0)
        sol = self._solve(tau_s, u0, a0, avail, wedges)
        if sol is not None and sol[1]:
            thrust, angle = commands_from_forces(g, sol[0], a0, avail, wedges)
            return make_result(g, tau, thrust, angle, self._tol, fallback=False)
        u_fb = pinv_saturated_forces(g, tau_s, a0, avail, self._pinv_cache, wedges)
        fallback = make_result(g, tau, *commands_from_forces(g, u_fb, a0, avail, wedges),
                               self._tol, fallback=True)
        if sol is None:
            return fallback
        # OSQP stopped early (iteration or time limit): keep its iterate if it beats the fallback
        iterate = make_result(g, tau, *commands_from_forces(g, sol[0], a0, avail, wedges),
                              self._tol, fallback=False)
        return iterate if self._cost(iterate) <= self._cost(fallback) else fallback

    def _cost(self, res: AllocationResult) -> float:
        """The QP's objective for a final answer: sum w (T / F0)^2 + Q |shortfall_s|^2."""
        g = self._geom
        t = res.thrust_N / g.force_scale_N
        s = res.shortfall_b / g.tau_scale
        return float(np.dot(g.weights, t * t) + self._Q * np.dot(s, s))
