#!/usr/bin/env python3
"""Throughput benchmarks, measured as ratios against baselines run in the same process.

    python benchmarks/run.py            # full sizes, prints a table, writes benchmarks/results.json
    python benchmarks/run.py --quick    # tiny sizes (the smoke test in tests/ uses this)

Slewing, one thruster, the 180 deg manoeuvre of the paper (default substeps): control ticks per
second of the readable pure-Python path, against scipy solve_ivp DOP853 at rtol 1e-10 of the same
equations (the numerics check's reference), and of the compiled path (``engine="compiled"``,
the numba kernel slewing.kernels.step_loop_compiled, timed after a warm-up call so that compilation
is not counted).

Batch: N independent thrusters advanced by one inner period (RK4, default substeps of the
physical set) by slewing.kernels.advance_batch in one call; thruster-substeps per second.

DP: the weather-reversal scenario (five thrusters, hydraulic, qp-slew) over 1 h (quick: 30 s):
wall time and real-time factor (compiled engine, the default), and the ratio of the compiled
engine to the readable one (dp.kernels.dp_segment run as Python) over 120 s. Allocation:
median and p99 of the solve time per outer tick, replaying the generalized-force demands and
actual azimuths of a recorded DP run through pinv, qp and qp-slew. CLI start-up:
``azimuthsim --help``, a short ``azimuthsim step`` and a 60 s ``azimuthsim dp`` (with and
without ``--no-plots``) as subprocesses (warm numba cache), best of 3, the dp run also as a
ratio to ``--help`` (issue 13: a warm 60 s dp run within 1.5 s).

Timing is wall-clock (time.perf_counter), best of ``repeats`` runs, all in this one process.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from azimuthsim import __version__, io
from azimuthsim.analysis.reference import simulate_reference
from azimuthsim.cosim.scheduler import simulate_step
from azimuthsim.params import load_params
from azimuthsim.scenarios import paper
from azimuthsim.slewing.plant import plant_constants

sys.path.insert(0, str(Path(__file__).resolve().parent))
from batch_kernel import advance_batch, packed_simd_lines


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def slewing_benchmark(params: str, duration_s: float, repeats: int) -> dict[str, Any]:
    p = load_params(params)
    s = paper.step_scenario(180.0, True, duration_s=duration_s)
    ticks = round(duration_s / s.inner_period_s)
    simulate_step(p, s, engine="compiled")  # warm-up: compile (or load the cache)
    t_jit = best_time(lambda: simulate_step(p, s, engine="compiled"), 10 * repeats)
    t_py = best_time(lambda: simulate_step(p, s), repeats)
    t_ref = best_time(lambda: simulate_reference(p, s), 1)
    return {
        "params": params,
        "substeps": p.numerics.substeps,
        "ticks": ticks,
        "python_ticks_per_s": ticks / t_py,
        "solve_ivp_ticks_per_s": ticks / t_ref,
        "python_over_solve_ivp": t_ref / t_py,
        "compiled_ticks_per_s": ticks / t_jit,
        "compiled_over_python": t_py / t_jit,
        "compiled_over_solve_ivp": t_ref / t_jit,
    }


def batch_benchmark(params: str, n: int, min_substeps: int, repeats: int) -> dict[str, Any]:
    """advance_batch of ``n`` thrusters mid-manoeuvre, called until ~``min_substeps`` done."""
    p = load_params(params)
    c = plant_constants(p)
    substeps = p.numerics.substeps
    rng = np.random.default_rng(0)
    states = np.column_stack([
        rng.uniform(-0.5, 0.5, n) * p.pump.swash_limit_rad,
        rng.uniform(-0.5, 0.5, n) * p.circuit.pressure_limit_Pa,
        rng.uniform(-50.0, 50.0, n), rng.uniform(-1e3, 1e3, n),
    ])
    u = rng.uniform(-1.0, 1.0, n) * p.pump.swash_limit_rad
    tl = np.zeros(n)
    disp = np.full(n, p.total_displacement_m3_per_rad(p.motor.motors_installed))
    out = np.empty_like(states)
    calls = max(1, min_substeps // (n * substeps))

    def run() -> None:
        for _ in range(calls):
            advance_batch(states, u, tl, disp, c, 0.01, substeps, out)

    advance_batch(states, u, tl, disp, c, 0.01, substeps, out)  # warm-up
    t = best_time(run, repeats)
    return {"params": params, "n": n, "substeps": substeps, "calls": calls,
            "thruster_substeps_per_s": n * substeps * calls / t}


def dp_benchmark(duration_s: float, baseline_s: float) -> dict[str, Any]:
    """The compiled DP run over ``duration_s``, and both engines over ``baseline_s`` (the
    readable path, dp.kernels.dp_segment run as Python, is the baseline of the ratio)."""
    from azimuthsim.dp.scenario import load_scenario
    from azimuthsim.dp.simulator import simulate_dp

    sc = load_scenario("weather-reversal")
    simulate_dp(sc, duration_s=2.0)  # warm-up: compile (or load the cache), fill lru caches
    t = best_time(lambda: simulate_dp(sc, thrusters="hydraulic", allocator="qp-slew",
                                      duration_s=duration_s), 1)
    t_py = best_time(lambda: simulate_dp(sc, duration_s=baseline_s, engine="python"), 1)
    t_jit = best_time(lambda: simulate_dp(sc, duration_s=baseline_s), 3)
    return {"scenario": sc.name, "duration_s": duration_s, "wall_s": t,
            "real_time_factor": duration_s / t, "baseline_s": baseline_s,
            "compiled_over_python": t_py / t_jit}


def allocation_benchmark(duration_s: float) -> list[dict[str, Any]]:
    from azimuthsim.dp.allocation import make_allocator
    from azimuthsim.dp.scenario import load_scenario
    from azimuthsim.dp.simulator import simulate_dp

    sc = load_scenario("weather-reversal")
    run = simulate_dp(sc, thrusters="hydraulic", allocator="qp-slew", duration_s=duration_s)
    c = run.columns
    every = round(sc.outer_period_s / sc.vessel_period_s)
    taus = np.stack([c["tau_cmd_x_N"], c["tau_cmd_y_N"], c["tau_cmd_n_Nm"]], 1)[1::every]
    azs = np.stack([c[f"{n}_azimuth_rad"] for n in run.thruster_names], 1)[1::every]
    avail = np.ones(len(run.thruster_names), dtype=bool)
    limit = np.full(len(run.thruster_names), np.radians(4.5))
    out = []
    for method in ("pinv", "qp", "qp-slew"):
        alloc = make_allocator(method, sc.thrusters)
        times = []
        for tau, az in zip(taus, azs, strict=True):
            t0 = time.perf_counter()
            alloc.allocate(tau, az, avail, limit)
            times.append(time.perf_counter() - t0)
        us = np.asarray(times) * 1e6
        out.append({"method": method, "ticks": int(us.size),
                    "median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99))})
    return out


def cli_benchmark(tmp: Path) -> dict[str, float]:
    import subprocess

    exe = str(Path(sys.executable).with_name("azimuthsim"))
    step = [exe, "step", "--target-deg", "90", "--duration-s", "10", "--out",
            str(tmp / "bench_step.csv")]
    # issue 13, item 7: a 60 s DP run, without and with its four figures
    dp = [exe, "dp", "--scenario", "station-keeping", "--duration-s", "60", "--metrics-start-s",
          "10", "--out", str(tmp / "bench_dp")]
    for cmd in (step, dp):
        subprocess.run(cmd, check=True, capture_output=True)  # warm caches
    out = {
        "help_s": best_time(lambda: subprocess.run([exe, "--help"], check=True,
                                                   capture_output=True), 3),
        "step_s": best_time(lambda: subprocess.run(step, check=True, capture_output=True), 3),
        "dp_60s_no_plots_s": best_time(lambda: subprocess.run(
            [*dp, "--no-plots"], check=True, capture_output=True), 3),
        "dp_60s_s": best_time(lambda: subprocess.run(dp, check=True, capture_output=True), 3),
    }
    out["dp_60s_no_plots_over_help"] = out["dp_60s_no_plots_s"] / out["help_s"]
    out["dp_60s_over_help"] = out["dp_60s_s"] / out["help_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("results.json"))
    args = ap.parse_args(argv)
    duration, repeats = (2.0, 1) if args.quick else (60.0, 3)
    sizes, min_substeps = ((1, 10), 10_000) if args.quick else ((1, 100, 10_000), 20_000_000)
    rows = [slewing_benchmark(name, duration, repeats)
            for name in ("fs3510-paper", "fs3510-physical", "fs3510-realistic")]
    batch = [batch_benchmark("fs3510-physical", n, min_substeps, repeats) for n in sizes]
    print(f"{'set':16s} {'substeps':>8s} {'python ticks/s':>15s} {'solve_ivp ticks/s':>18s} "
          f"{'py/ivp':>7s} {'compiled ticks/s':>17s} {'jit/py':>7s} {'jit/ivp':>8s}")
    for r in rows:
        print(f"{r['params']:16s} {r['substeps']:8d} {r['python_ticks_per_s']:15.0f} "
              f"{r['solve_ivp_ticks_per_s']:18.0f} {r['python_over_solve_ivp']:7.1f} "
              f"{r['compiled_ticks_per_s']:17.0f} {r['compiled_over_python']:7.1f} "
              f"{r['compiled_over_solve_ivp']:8.1f}")
    simd = packed_simd_lines(load_params("fs3510-physical"))
    print(f"\n{'batch (advance_batch)':24s} {'N':>6s} {'substeps':>8s} "
          f"{'thruster-substeps/s':>20s}   (packed SIMD lines in its assembly: {simd}"
          f"{'' if simd else ', not vectorized on this CPU'})")
    for b in batch:
        print(f"{b['params']:24s} {b['n']:6d} {b['substeps']:8d} "
              f"{b['thruster_substeps_per_s']:20.3e}")
    dp = dp_benchmark(*((30.0, 5.0) if args.quick else (3600.0, 120.0)))
    print(f"\nDP {dp['scenario']} (hydraulic, qp-slew), {dp['duration_s']:g} s simulated: "
          f"{dp['wall_s']:.2f} s wall, {dp['real_time_factor']:.0f}x real time; compiled "
          f"{dp['compiled_over_python']:.1f}x the readable path over {dp['baseline_s']:g} s")
    alloc = allocation_benchmark(30.0 if args.quick else 600.0)
    for a in alloc:
        print(f"allocation {a['method']:8s} over {a['ticks']:4d} ticks: median "
              f"{a['median_us']:7.1f} us, p99 {a['p99_us']:7.1f} us")
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        cli = cli_benchmark(Path(tmp))
    print(f"CLI: azimuthsim --help {cli['help_s']:.3f} s, a 10 s step {cli['step_s']:.3f} s; "
          f"a 60 s dp --no-plots {cli['dp_60s_no_plots_s']:.3f} s "
          f"({cli['dp_60s_no_plots_over_help']:.1f}x --help), with its figures "
          f"{cli['dp_60s_s']:.3f} s ({cli['dp_60s_over_help']:.1f}x)")
    io.write_json(args.out, {
        "azimuthsim": __version__, "python": sys.version.split()[0],
        "machine": platform.machine(), "quick": args.quick, "slewing": rows, "batch": batch,
        "batch_packed_simd_lines": simd,
        "dp": dp, "allocation": alloc, "cli": cli,
    })
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
