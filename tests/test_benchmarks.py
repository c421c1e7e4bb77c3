"""The benchmark script runs at tiny sizes (no timing is asserted), and the batch kernel it
measures (benchmarks/batch_kernel.py) computes what the plant computes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from azimuthsim.params import SlewingParams
from azimuthsim.slewing.plant import PlantState, plant_constants, rk4_advance

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from batch_kernel import advance_batch  # noqa: E402

RTOL = 1e-9
"""Fused multiply-adds and the polynomial tanh: the compiled batch differs in the last bits."""


def test_benchmark_script_runs_quick(tmp_path: Path) -> None:
    out = tmp_path / "results.json"
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick",
                          "--out", str(out)], capture_output=True, text=True, check=False,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert {r["params"] for r in data["slewing"]} == {"fs3510-paper", "fs3510-physical",
                                                      "fs3510-realistic"}
    for r in data["slewing"]:
        # the ratios are those of the rates measured in the same run (not swapped, not stale)
        assert r["compiled_over_python"] == pytest.approx(
            r["compiled_ticks_per_s"] / r["python_ticks_per_s"], rel=1e-9)
        assert r["compiled_over_solve_ivp"] == pytest.approx(
            r["compiled_ticks_per_s"] / r["solve_ivp_ticks_per_s"], rel=1e-9)
        # the compiled engine ran (a silent fall-back to Python would be ~1x): measured 60-130x
        # at full size, > 10x even at the quick size
        assert r["compiled_over_python"] > 5.0
    assert [b["n"] for b in data["batch"]] == [1, 10]
    assert data["dp"]["duration_s"] == 30.0
    assert data["dp"]["real_time_factor"] == pytest.approx(30.0 / data["dp"]["wall_s"], rel=1e-9)
    assert [a["method"] for a in data["allocation"]] == ["pinv", "qp", "qp-slew"]
    assert all(a["median_us"] <= a["p99_us"] for a in data["allocation"])
    assert data["cli"]["help_s"] > 0 and data["cli"]["step_s"] > 0


def test_allocation_benchmark_runs_quick(tmp_path: Path) -> None:
    """benchmarks/allocation.py at 20 calls: both solvers on every sequence, the ratio that of
    the medians it reports, and its own check (no certified OSQP answer beaten) passed."""
    out = tmp_path / "allocation.json"
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "allocation.py"),
                          "--calls", "20", "--out", str(out)], capture_output=True, text=True,
                         check=False, timeout=600)
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert [(r["sequence"], r["method"]) for r in data["rows"]] == [
        (s, m) for s in ("A", "B", "C") for m in ("qp", "qp-slew")]
    for r in data["rows"]:
        assert r["ratio_median_osqp_over_active_set"] == pytest.approx(
            r["osqp"]["median_us"] / r["active-set"]["median_us"], rel=1e-9)
        assert sum(r["active-set"]["statuses"].values()) == 20
        assert r["worst_cost_excess_where_certified"] <= 1e-6


@pytest.mark.parametrize("n", [1, 7])
def test_advance_batch_equals_single_advances(reference_params: SlewingParams, n: int) -> None:
    c = plant_constants(reference_params)
    rng = np.random.default_rng(n)
    p_max = reference_params.circuit.pressure_limit_Pa
    alpha_max = reference_params.pump.swash_limit_rad
    states = np.column_stack([
        rng.uniform(-alpha_max, alpha_max, n), rng.uniform(-1.2 * p_max, 1.2 * p_max, n),
        rng.uniform(-300.0, 300.0, n), rng.uniform(-1e3, 1e3, n),
    ])
    states[0] = 0.0  # one thruster at rest
    u = rng.uniform(-alpha_max, alpha_max, n)
    tl = rng.uniform(-100.0, 100.0, n)
    disp = np.array([reference_params.total_displacement_m3_per_rad(int(m))
                     for m in rng.integers(0, reference_params.motor.motors_installed + 1, n)])
    h, substeps = 0.01, reference_params.numerics.substeps
    expected = np.array([rk4_advance(PlantState(*map(float, states[i])), float(u[i]),
                                     float(tl[i]), float(disp[i]), c, h, substeps)
                         for i in range(n)])
    out = np.empty_like(states)
    advance_batch(states, u, tl, disp, c, h, substeps, out)
    scale = np.max(np.abs(expected), axis=0)
    np.testing.assert_allclose(out, expected, rtol=RTOL, atol=0.0)
    # N copies of one thruster give N equal rows, equal to the single advance; in place works
    copies = np.tile(states[-1], (n, 1))
    advance_batch(copies, np.full(n, u[-1]), np.full(n, tl[-1]), np.full(n, disp[-1]), c, h,
                  substeps, copies)
    assert np.all(copies == copies[0])
    np.testing.assert_allclose(copies[0], expected[-1], rtol=RTOL, atol=RTOL * scale.max())


def test_fmu_benchmark_runs_quick(tmp_path: Path) -> None:
    """benchmarks/fmu.py at its quick size: both runtimes run in libcosim and in the C host, the
    same final azimuth, and the ratios are those of the figures measured in the same run."""
    out = tmp_path / "fmu.json"
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "fmu.py"), "--quick",
                          "--out", str(out)], capture_output=True, text=True, check=False,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    rows = json.loads(out.read_text())["rows"]
    assert [r["step_s"] for r in rows] == [0.01, 0.04]
    for r in rows:
        assert r["same_final_azimuth"]
        assert r["ratio_c_host"] == pytest.approx(
            r["python_c_host_us_per_step"] / r["native_c_host_us_per_step"], rel=1e-12)
        assert r["native_c_host_us_per_step"] > 0.0 and r["python_c_host_us_per_step"] > 0.0
