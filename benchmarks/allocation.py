#!/usr/bin/env python3
"""The QP allocators' two solvers in one process: the dual active-set method (the default,
dp/allocation/active_set.py) against OSQP with its refinement (``solver="osqp"``), on the demand
sequences of docs/allocation.md ("Measured solve times"): A station keeping, C heavy weather
(to 1.3 x the capacity), B an independent random demand every tick.

    python benchmarks/allocation.py            # 5000 calls per sequence, method and solver
    python benchmarks/allocation.py --calls 500 --out /tmp/allocation.json

Per sequence, method and solver: the median and p99 wall time of one ``allocate`` call (after 200
warm-up calls, angles fed back from the previous answer, slew limit 9 deg per tick), the
statuses, and the ratio of the OSQP median to the active set's. The answers are compared tick by
tick by the QP's own cost (``QpAllocator._cost``), both fed the same angles: the script fails if
the active set's answer is worse than OSQP's by more than 1e-6 relative on any tick where OSQP's
refinement certified an answer of the same kind (demand-exact or penalized; an uncertified
iterate may sit outside a polygon row, docs/allocation.md). Writes benchmarks/allocation.json.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from azimuthsim import __version__
from azimuthsim.dp.allocation import make_allocator

# the layout of the table in docs/allocation.md: tests/test_allocation.py's reference layout
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_allocation import reference_layout

SPECS = reference_layout()
WARM_UP = 200
SOLVERS = ("active-set", "osqp")


def sequences(calls: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    cap = np.array([2.1e6, 1.6e6, 8.0e7])
    walk = np.cumsum(rng.normal(0, 1, (calls + WARM_UP, 3)) * cap * 0.01, axis=0)
    return {"A": 0.6 * cap * np.tanh(walk / (0.6 * cap)),
            "B": rng.uniform(-1.2, 1.2, (calls + WARM_UP, 3)) * cap,
            "C": 1.3 * cap * np.tanh(walk / (0.6 * cap))}


def run(method: str, taus: np.ndarray) -> dict[str, dict[str, Any]]:
    """Both solvers (the bare allocators: no stiff second solve, so both answer the same QP)
    over the sequence, fed the same angles (the active set's answers, so that qp-slew's wedges
    agree tick by tick): times, statuses, costs and the refinement mode of each answer."""
    n = len(SPECS)
    als: dict[str, Any] = {s: make_allocator(method, SPECS, slack_weight=1e6, solver=s)
                           for s in SOLVERS}
    avail, slew = np.ones(n, bool), np.full(n, math.radians(9.0))
    az = np.zeros(n)
    out: dict[str, dict[str, Any]] = {s: {"times": [], "costs": [], "modes": [], "statuses": []}
                                      for s in SOLVERS}
    for k, tau in enumerate(taus):
        results = {}
        for s, al in als.items():
            t0 = time.perf_counter()
            results[s] = al.allocate(tau, az, avail, slew)
            dt = time.perf_counter() - t0
            if k >= WARM_UP:
                rec = out[s]
                rec["times"].append(dt)
                rec["costs"].append(al._cost(results[s]))
                rec["modes"].append(al.last_refined)
                rec["statuses"].append(results[s].status)
        az = results["active-set"].azimuth_rad.copy()
    for rec in out.values():
        rec["times"] = np.array(rec["times"])
        rec["costs"] = np.array(rec["costs"])
        rec["modes"] = np.array(rec["modes"])
        rec["statuses"] = {v: rec["statuses"].count(v) for v in sorted(set(rec["statuses"]))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=5000, help="timed calls per run [5000]")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("allocation.json"),
                    help="where the JSON goes [benchmarks/allocation.json]")
    args = ap.parse_args()
    if args.calls < 10:
        print("allocation.py: --calls must be at least 10", file=sys.stderr)
        return 2
    rows: list[dict[str, Any]] = []
    worst = 0.0
    for name, taus in sequences(args.calls).items():
        for method in ("qp", "qp-slew"):
            got = run(method, taus)
            ours, ref = got["active-set"], got["osqp"]
            # where OSQP's refinement certified an answer of the same kind (demand-exact or
            # penalized): both are that problem's exact optimum
            same = (ref["modes"] != "no") & (ref["modes"] == ours["modes"])
            excess = (ours["costs"][same] - ref["costs"][same]) / np.maximum(ref["costs"][same],
                                                                              1e-12)
            worst = max(worst, float(np.max(excess, initial=0.0)))
            row = {"sequence": name, "method": method,
                   "ratio_median_osqp_over_active_set": float(
                       np.median(ref["times"]) / np.median(ours["times"])),
                   "osqp_uncertified_ticks": int((ref["modes"] == "no").sum()),
                   "ticks_compared": int(same.sum()),
                   "worst_cost_excess_where_certified": float(np.max(excess, initial=0.0))}
            for solver, r in got.items():
                row[solver] = {"median_us": float(np.median(r["times"]) * 1e6),
                               "p99_us": float(np.percentile(r["times"], 99) * 1e6),
                               "statuses": r["statuses"]}
            rows.append(row)
            print(f"{name} {method:8s} active-set {row['active-set']['median_us']:7.1f} us "
                  f"(p99 {row['active-set']['p99_us']:7.1f})  osqp "
                  f"{row['osqp']['median_us']:7.1f} us (p99 {row['osqp']['p99_us']:7.1f})  "
                  f"ratio {row['ratio_median_osqp_over_active_set']:.2f}  "
                  f"osqp uncertified {row['osqp_uncertified_ticks']}  compared "
                  f"{row['ticks_compared']}  worst excess "
                  f"{row['worst_cost_excess_where_certified']:.1e}", flush=True)
    out = {"version": __version__, "python": platform.python_version(),
           "machine": platform.machine(), "calls": args.calls, "rows": rows,
           "worst_cost_excess_where_certified": worst}
    args.out.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    if worst > 1e-6:
        print(f"allocation.py: the active set's answer costs {worst:.2e} more than a certified "
              "OSQP answer", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
