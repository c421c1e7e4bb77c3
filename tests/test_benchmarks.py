"""Smoke test: the benchmark script runs at tiny sizes (no timing is asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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
        assert r["python_ticks_per_s"] > 0 and r["solve_ivp_ticks_per_s"] > 0
        assert r["compiled_ticks_per_s"] > 0 and r["compiled_over_solve_ivp"] > 0
    assert [b["n"] for b in data["batch"]] == [1, 10]
    assert all(b["thruster_substeps_per_s"] > 0 for b in data["batch"])
    assert data["dp"]["duration_s"] == 30.0 and data["dp"]["wall_s"] > 0
    assert [a["method"] for a in data["allocation"]] == ["pinv", "qp", "qp-slew"]
    assert all(a["median_us"] <= a["p99_us"] for a in data["allocation"])
    assert data["cli"]["help_s"] > 0 and data["cli"]["step_s"] > 0
