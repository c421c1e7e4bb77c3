"""Every script of examples/ runs as a user runs it (a fresh interpreter, its own folder, short
durations) and writes what it says, with physically sensible numbers."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from azimuthsim import __version__, io
from azimuthsim.cosim.recorder import STEP_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def check_turn_times(out: Path, stdout: str) -> None:
    df = pd.read_csv(out / "turn-times.csv")
    assert df["turn_deg"].tolist() == [30.0, 60.0, 120.0]
    six, three = df["time_to_complete_6_motors_s"], df["time_to_complete_3_motors_s"]
    assert six.is_monotonic_increasing and three.is_monotonic_increasing
    assert (three >= six).all()  # fewer motors: not faster
    assert 0 < six.iloc[0] < 10 and math.isfinite(three.iloc[-1])
    made = json.loads(io.csv_sidecar(out / "turn-times.csv").read_text())
    assert made["azimuthsim"] == __version__ and made["params"] == "fs3510-realistic"
    assert "120 deg" in stdout


def check_dp_metrics(out: Path, stdout: str) -> None:
    doc = json.loads((out / "dp-metrics.json").read_text())
    assert doc["azimuthsim"] == __version__ and doc["seed"] == 1
    for thrusters in ("ideal", "hydraulic"):
        m = doc["metrics"][thrusters]
        assert m["duration_s"] == pytest.approx(20.0) and m["metrics_from_s"] == 10.0
        # station keeping in the scenario's weather: within metres and degrees of the setpoint
        assert 0 <= m["rms_position_error_m"] <= m["max_position_error_m"] < 5.0
        assert 0 <= m["max_heading_error_deg"] < 5.0 and m["shaft_energy_MJ"] > 0
    assert "rms_position_error_m" in stdout


def check_dataframe_export(out: Path, stdout: str) -> None:
    step = pd.read_csv(out / "step.csv")
    assert tuple(step.columns) == STEP_COLUMNS and len(step) == 1501
    assert step["azimuth_deg"].iloc[-1] == pytest.approx(120.0, abs=1.0)  # the turn is done
    dp = pd.read_csv(out / "dp.csv")
    assert len(dp) == 101 and dp["time_s"].iloc[-1] == pytest.approx(10.0)
    assert {"north_m", "east_m", "heading_deg", "AZ1-port_azimuth_deg"} <= set(dp.columns)
    assert "final azimuth" in stdout


CHECKS: dict[str, Callable[[Path, str], None]] = {
    "turn_times_study.py": check_turn_times,
    "dp_metrics.py": check_dp_metrics,
    "dataframe_export.py": check_dataframe_export,
}


def test_every_example_has_a_check() -> None:
    assert sorted(p.name for p in EXAMPLES) == sorted(CHECKS)


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script: Path, tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, str(script), "--out", "out"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stderr == ""
    CHECKS[script.name](tmp_path / "out", res.stdout)
