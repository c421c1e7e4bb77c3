"""The one place that talks to OSQP (Stellato et al. 2020): set-up, updates, solve, warm start.

Why an adapter:

* **Speed through a private API, checked.** With osqp 1.0-1.1 the compiled solver object
  (``OSQP._solver``, pybind11) is called directly: the public ``update`` / ``solve`` wrappers
  add ~30 us per call (constant look-ups, a results namespace), a fifth of a qp-slew
  allocation. That object is not part of osqp's public interface, so it is used only for the
  versions it was measured with (:data:`PRIVATE_API_VERSIONS`) and only when it has every
  method used; any other version goes through the public interface (same answers, slower).
* **Ctrl-C.** OSQP's C code catches SIGINT while it iterates and returns with the status
  ``OSQP_SIGINT`` ("interrupted"): Python's own handler never sees the signal, and a run used to
  go on and exit 0 (5 of 25 Ctrl-Cs during a qp run). :meth:`OsqpSolver.solve` turns that status
  into ``KeyboardInterrupt``, so Ctrl-C stops a run wherever it lands.
* **Determinism.** No wall-clock limit is passed (OSQP's default ``time_limit`` of 1e10 s stands);
  the iteration caps are the only stopping rule besides convergence, so an allocation does not
  depend on the machine's load.
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import numpy as np
import osqp  # type: ignore[import-untyped, unused-ignore]

from azimuthsim.errors import InputError

Floats = np.ndarray

PRIVATE_API_VERSIONS = ((1, 0), (1, 1))
"""osqp (major, minor) versions whose compiled solver object is called directly."""

SOLVED = (int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE))
MAX_ITER_REACHED = int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED)
INTERRUPTED = int(osqp.SolverStatus.OSQP_SIGINT)

SolverError = (ValueError, RuntimeError, TypeError, AttributeError, osqp.OSQPException)
"""What a failed OSQP call raises (the allocators fall back to pinv on these)."""

_DIRECT_METHODS = ("update_data_vec", "update_data_mat", "update_settings", "solve", "solution",
                   "info")


def osqp_version() -> tuple[int, int]:
    parts = str(osqp.__version__).split(".")
    try:
        return int(parts[0]), int(parts[1])
    except (IndexError, ValueError):  # pragma: no cover - a malformed version string
        return (0, 0)


class Solution(NamedTuple):
    x: Floats
    y: Floats
    status_val: int
    status: str
    iterations: int


class OsqpSolver:
    """One OSQP problem, set up once and updated per call (warm-started)."""

    def __init__(self) -> None:
        self._prob: Any = osqp.OSQP()
        self._solver: Any = None
        self._max_iter: int | None = None

    def known_settings(self) -> set[str]:
        return {k for k in dir(self._prob.ext.OSQPSettings) if not k.startswith("_")}

    def check_settings(self, settings: dict[str, Any]) -> None:
        known = self.known_settings()
        unknown = sorted(set(settings) - known)
        if unknown:
            raise InputError(f"osqp_settings: unknown OSQP setting(s) {unknown}; "
                             f"allowed: {sorted(known)}")
        if "time_limit" in settings:
            raise InputError("osqp_settings: time_limit is not allowed (a wall-clock limit "
                             "would make the allocation depend on the machine's load); use "
                             "max_iter")

    def setup(self, P: Any, q: Floats, A: Any, lo: Floats, hi: Floats,
              settings: dict[str, Any]) -> None:
        """Set the problem up once. ``settings`` are the caller's, checked by it with
        :meth:`check_settings` beforehand (an InputError here would be a ValueError, which the
        allocators treat as a failed solver)."""
        self._prob.setup(P, q, A, lo, hi, **settings)
        self._max_iter = int(settings.get("max_iter", 4000))
        solver = getattr(self._prob, "_solver", None)
        if osqp_version() in PRIVATE_API_VERSIONS and all(
                hasattr(solver, a) for a in _DIRECT_METHODS):
            self._solver = solver

    @property
    def direct(self) -> bool:
        """True when the compiled solver object is called directly (a checked osqp version)."""
        return self._solver is not None

    def set_max_iter(self, max_iter: int) -> None:
        if max_iter == self._max_iter:
            return
        if self._solver is not None:
            self._prob.settings.max_iter = max_iter
            self._solver.update_settings(self._prob.settings)
        else:
            self._prob.update_settings(max_iter=max_iter)
        self._max_iter = max_iter

    def update(self, q: Floats, lo: Floats, hi: Floats, A_data: Floats | None = None) -> None:
        """New linear cost and bounds, and (when given) new values of A's stored entries."""
        if self._solver is not None:
            self._solver.update_data_vec(q=q, l=lo, u=hi)
            if A_data is not None:
                self._solver.update_data_mat(P_x=None, P_i=None, A_x=A_data, A_i=None)
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if A_data is not None:
                self._prob.update(q=q, l=lo, u=hi, Ax=A_data)
            else:
                self._prob.update(q=q, l=lo, u=hi)

    def solve(self) -> Solution:
        """Run ADMM from the last iterate; ``KeyboardInterrupt`` if Ctrl-C arrived meanwhile."""
        if self._solver is not None:
            self._solver.solve()
            info, sol = self._solver.info, self._solver.solution
            x, y = sol.x, sol.y
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = self._prob.solve(raise_error=False)
            info, x, y = res.info, res.x, res.y
        status_val = int(info.status_val)
        if status_val == INTERRUPTED:
            raise KeyboardInterrupt
        return Solution(np.array(x, dtype=np.float64), np.array(y, dtype=np.float64),
                        status_val, str(info.status), int(info.iter))

    def warm_start(self, x: Floats, y: Floats) -> None:
        self._prob.warm_start(x=x, y=y)
