"""The Python API (docs/api.md): DataFrames of runs, the turn-times helper against physics,
every CSV readable by ``pandas.read_csv`` with no options and its provenance beside it, and
docs/api.md's code blocks run as written."""

from __future__ import annotations

import io as stdio
import itertools
import json
import math
import os
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from azimuthsim import __version__, io
from azimuthsim.analysis import constraints as constraints_module
from azimuthsim.analysis.constraints import slew_constraints
from azimuthsim.analysis.turn_times import turn_times
from azimuthsim.cli import app
from azimuthsim.cosim.recorder import STEP_COLUMNS, run_table
from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.dp.scenario import load_scenario
from azimuthsim.dp.simulator import DPRun, simulate_dp
from azimuthsim.errors import OutputError
from azimuthsim.params import load_params
from azimuthsim.reports.dp import edge_columns, parquet_bytes

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def invoke(*args: str) -> None:
    res = runner.invoke(app, list(args))
    assert res.exit_code == 0, res.stdout + res.stderr


# --------------------------------------------------------------------------------------------
# DataFrames
# --------------------------------------------------------------------------------------------


def test_step_dataframe_is_the_step_csv(tmp_path: Path) -> None:
    """SlewingRun.to_dataframe() has the CLI CSV's columns and numbers: the CSV holds them
    exactly (floats as repr: a round-trip parse gives every bit back); pandas' default parser,
    with no options, is its fast xstrtod, measured up to ~600 units in the last place off
    (1.3e-13 relative): 1e-12."""
    out = tmp_path / "run.csv"
    invoke("step", "--target-deg", "120", "--duration-s", "5", "--healthy-motors", "4",
           "--out", str(out))
    run = simulate_step(load_params("fs3510-paper"), StepScenario(
        target_rad=math.radians(120.0), duration_s=5.0, healthy_motors=4))
    df = run.to_dataframe()
    assert tuple(df.columns) == STEP_COLUMNS
    assert len(df) == 501  # one row per 10 ms tick, t = 0 included
    pd.testing.assert_frame_equal(pd.read_csv(out, float_precision="round_trip"), df,
                                  check_exact=True)
    pd.testing.assert_frame_equal(pd.read_csv(out), df, check_exact=False, rtol=1e-12,
                                  atol=1e-300)
    for name, values in run_table(run).items():
        np.testing.assert_array_equal(df[name].to_numpy(), values)
    # the edge units: deg and MPa from the SI series
    np.testing.assert_allclose(df["azimuth_deg"], np.degrees(run.azimuth_rad), rtol=1e-15)
    np.testing.assert_allclose(df["pressure_MPa"], run.pressure_Pa / 1e6, rtol=1e-15)


@pytest.fixture(scope="module")
def dp_run() -> DPRun:
    return simulate_dp(load_scenario("station-keeping"), duration_s=5.0, seed=3,
                       engine="python")


def test_dp_dataframe_is_the_parquet_table(dp_run: DPRun) -> None:
    """DPRun.to_dataframe() has the columns, units and values of the dp command's
    timeseries.parquet (the one naming rule, dp.edge_units.edge_block)."""
    df = dp_run.to_dataframe()
    assert len(df) == 51  # 10 Hz for 5 s, t = 0 included
    table = pq.read_table(stdio.BytesIO(parquet_bytes(dp_run))).to_pandas()
    assert list(df.columns) == list(table.columns) == list(edge_columns(dp_run))
    pd.testing.assert_frame_equal(df, table, check_exact=True)
    si = dp_run.columns
    np.testing.assert_allclose(df["heading_deg"], np.degrees(si["heading_rad"]), rtol=1e-15)
    name = dp_run.thruster_names[0]
    np.testing.assert_allclose(df[f"{name}_thrust_kN"], si[f"{name}_thrust_N"] / 1e3,
                               rtol=1e-15)
    assert f"{name}_azimuth_deg" in df.columns and f"{name}_azimuth_rad" not in df.columns


def test_dataframe_without_pandas_names_the_extra(monkeypatch: pytest.MonkeyPatch,
                                                  dp_run: DPRun) -> None:
    run = simulate_step(load_params("fs3510-paper"), StepScenario(target_rad=0.1,
                                                                  duration_s=0.1))
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` now fails
    for r in (run, dp_run):
        with pytest.raises(ImportError, match=re.escape("pip install 'azimuthsim[pandas]'")):
            r.to_dataframe()


# --------------------------------------------------------------------------------------------
# Turn times
# --------------------------------------------------------------------------------------------

TURNS_DEG = (30.0, 60.0, 120.0, 180.0)


@pytest.fixture(scope="module")
def realistic_times() -> dict[int, dict[float, float]]:
    """fs3510-realistic, from rest, unloaded: its slew rate is limited by the controller's
    motor-speed limit (1700 rpm), so large turns cruise at a known ceiling."""
    return {n: turn_times("fs3510-realistic", TURNS_DEG, healthy_motors=n, duration_s=20.0)
            for n in (6, 3)}


def test_turn_times_grow_with_the_angle(realistic_times: dict[int, dict[float, float]]) -> None:
    for times in realistic_times.values():
        assert list(times) == list(TURNS_DEG)
        t = [times[a] for a in TURNS_DEG]
        assert all(math.isfinite(x) and x > 0 for x in t)
        assert all(b > a for a, b in itertools.pairwise(t))


def test_large_turns_cruise_at_the_delivery_limited_rate(
        realistic_times: dict[int, dict[float, float]]) -> None:
    """A large turn = accelerate, cruise, brake, settle: the extra 60 deg from 120 to 180 deg
    is pure cruise, so it takes 60 deg / the cruise rate (the peak slew rate of the 180 deg
    turn) to within 1 % (the time grid is 0.01 s of ~4 s). The cruise rate is the ceiling
    w_max = Q_max / D_M / k (here the controller's speed limit) less the leakage: measured
    1.1 % (6 motors) and 4.4 % (3 motors) below it, 6 % allowed; no turn beats the ceiling,
    and acceleration, braking and the 1 deg settling add well under a second (0.3-0.7 s)."""
    p = load_params("fs3510-realistic")
    for n, times in realistic_times.items():
        c = slew_constraints(p, turns_deg=(180.0,), healthy_motors=n, duration_s=20.0)
        ceiling, cruise = c.flow_limited_slew_rate_rad_per_s, c.turns[0].peak_slew_rate_rad_per_s
        assert 0.94 * ceiling <= cruise <= ceiling
        assert times[180.0] - times[120.0] == pytest.approx(math.radians(60.0) / cruise,
                                                            rel=0.01)
        for turn, t in times.items():
            assert t >= math.radians(turn) / ceiling
        assert times[180.0] - math.pi / ceiling < 1.0


def test_fewer_motors_are_not_faster(realistic_times: dict[int, dict[float, float]]) -> None:
    for turn in TURNS_DEG:
        assert realistic_times[3][turn] >= realistic_times[6][turn]


def test_turn_times_are_the_constraints_table_and_inf_when_not_done() -> None:
    p = load_params("fs3510-paper")
    times = turn_times(p, [45.0], healthy_motors=3, duration_s=30.0)
    row = slew_constraints(p, turns_deg=[45.0], healthy_motors=3, duration_s=30.0).turns[0]
    assert times == {45.0: row.time_to_complete_s}
    # the paper set with 3 motors needs ~40 s for 120 deg: not within 10 s
    assert turn_times(p, [120.0], healthy_motors=3, duration_s=10.0) == {120.0: math.inf}


# --------------------------------------------------------------------------------------------
# CSV files: plain, with their provenance beside them
# --------------------------------------------------------------------------------------------


def provenance(csv_path: Path) -> dict[str, Any]:
    """What made a CSV: its sidecar <name>.csv.json, else the manifest of the run folder it
    lies in (the nearest azimuthsim-run.json above it)."""
    side = io.csv_sidecar(csv_path)
    if side.is_file():
        made: dict[str, Any] = json.loads(side.read_text())
        return made
    for folder in csv_path.parents:
        if (folder / io.MANIFEST).is_file():
            manifest: dict[str, Any] = json.loads((folder / io.MANIFEST).read_text())
            return manifest
    raise AssertionError(f"{csv_path}: no sidecar and no run manifest")


def check_plain_csvs(folder: Path, params: str | None) -> list[Path]:
    """Every CSV under ``folder`` reads with pandas.read_csv(path) and no options (a header of
    named columns, no comment line, at least one row) and says what made it: the version and
    the parameter set ``params`` (None: the caller checks the DP runs' own keys)."""
    paths = sorted(folder.rglob("*.csv"))
    assert paths
    for path in paths:
        text = path.read_text()
        assert not any(ln.startswith("#") for ln in text.splitlines()), path
        df = pd.read_csv(path)
        assert len(df) >= 1 and not any(str(c).startswith(("#", "Unnamed")) for c in df.columns)
        assert list(df.columns) == text.splitlines()[0].split(",")
        made = provenance(path)
        assert made.get("azimuthsim", made.get("version")) == __version__, path
        if params is not None:
            assert made["params"] == params, path
    return paths


def test_step_csv_and_its_sidecar(tmp_path: Path) -> None:
    out = tmp_path / "step" / "run.csv"
    invoke("step", "--target-deg", "30", "--duration-s", "3", "--params", "fs3510-realistic",
           "--load-torque-Nm", "5", "--out", str(out), "--plot", str(tmp_path / "run.png"))
    check_plain_csvs(tmp_path, "fs3510-realistic")
    made = json.loads((tmp_path / "step" / "run.csv.json").read_text())
    assert made["command"] == "step" and made["target_deg"] == 30.0
    assert made["load_torque_Nm"] == 5.0 and made["healthy_motors"] == 6
    assert sorted(p.name for p in (tmp_path / "step").iterdir()) == ["run.csv", "run.csv.json"]


def test_a_sidecar_that_cannot_be_written_is_refused_before_the_run(tmp_path: Path) -> None:
    (tmp_path / "run.csv.json").mkdir()
    res = runner.invoke(app, ["step", "--target-deg", "10", "--duration-s", "1", "--out",
                              str(tmp_path / "run.csv")])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "is a directory" in res.stderr and "wrote" not in res.stdout
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv.json"]


def test_constraints_csv_and_its_sidecar(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                         ) -> None:
    """The command as it is, on three turns of 20 s instead of its 18 of 120 s (fast)."""
    full = constraints_module.slew_constraints

    def three_turns(*args: Any, **kwargs: Any) -> Any:
        return full(*args, **{**kwargs, "turns_deg": (10.0, 90.0, 180.0), "duration_s": 20.0})

    monkeypatch.setattr(constraints_module, "slew_constraints", three_turns)
    invoke("constraints", "--healthy-motors", "5", "--tolerance-deg", "2", "--out",
           str(tmp_path))
    (path,) = check_plain_csvs(tmp_path, "fs3510-paper")
    assert path.name == "constraints.csv"
    made = provenance(path)
    assert made["command"] == "constraints" and made["params_source"] == "fs3510-paper"
    assert made["healthy_motors"] == 5 and made["tolerance_deg"] == pytest.approx(2.0)
    assert pd.read_csv(path)["turn_deg"].tolist() == [10.0, 90.0, 180.0]


def test_paper_csvs_read_plainly(tmp_path: Path) -> None:
    invoke("paper", "--out", str(tmp_path))
    names = {p.relative_to(tmp_path).as_posix()
             for p in check_plain_csvs(tmp_path, "fs3510-paper")}
    assert "paper_comparison.csv" in names
    assert len([n for n in names if n.startswith("timeseries/")]) == 11  # the paper's runs
    assert json.loads((tmp_path / io.MANIFEST).read_text())["command"] == "paper"


def test_linear_csv_reads_plainly(tmp_path: Path) -> None:
    invoke("linear", "--out", str(tmp_path))
    (path,) = check_plain_csvs(tmp_path, "fs3510-paper")
    assert path.name == "linear_vs_nonlinear.csv"


def test_dp_compare_csv_reads_plainly(tmp_path: Path) -> None:
    text = (ROOT / "src/azimuthsim/dp/scenarios/station-keeping.toml").read_text()
    assert "metrics_start_s = 200.0" in text
    sc = tmp_path / "short.toml"  # metrics from 5 s: a 10 s comparison
    sc.write_text(text.replace("metrics_start_s = 200.0", "metrics_start_s = 5.0"))
    invoke("dp-compare", "--scenario", str(sc), "--duration-s", "10", "--seed", "5",
           "--slewing-params", "fs3510-paper", "--out", str(tmp_path / "cmp"))
    (path,) = check_plain_csvs(tmp_path / "cmp", None)
    made = provenance(path)
    assert path.name == "comparison.csv" and made["seed"] == 5
    assert set(made["slewing_params"].values()) == {"fs3510-paper"}
    assert pd.read_csv(path)["configuration"].tolist() == [
        "ideal/pinv", "hydraulic/pinv", "hydraulic/qp", "hydraulic/qp-slew"]


def test_a_csv_and_its_sidecar_are_written_together(tmp_path: Path) -> None:
    cols = {"a_s": [1.0, 2.5], "b": ["x", "y"]}
    path = tmp_path / "t.csv"
    with pytest.raises(ValueError):  # NaN is not JSON: refused before anything is written
        io.write_csv(path, cols, meta={"bad": math.nan})
    io.csv_sidecar(path).mkdir()  # the sidecar cannot be written: neither is the CSV
    with pytest.raises(OutputError):
        io.write_csv(path, cols, meta={"azimuthsim": __version__})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv.json"]
    io.csv_sidecar(path).rmdir()
    io.write_csv(path, cols, meta={"azimuthsim": __version__})
    pd.testing.assert_frame_equal(pd.read_csv(path), pd.DataFrame(cols))
    assert json.loads(io.csv_sidecar(path).read_text()) == {"azimuthsim": __version__}
    io.write_csv(tmp_path / "plain.csv", cols)  # no metadata: no sidecar
    assert not io.csv_sidecar(tmp_path / "plain.csv").exists()


# --------------------------------------------------------------------------------------------
# docs/api.md runs as written
# --------------------------------------------------------------------------------------------

API_DOC = ROOT / "docs" / "api.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", API_DOC.read_text(), re.S | re.M)


class _DocSession:
    """docs/api.md's blocks share one namespace, in order: block i runs after 0 .. i-1."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.ns: dict[str, Any] = {"__name__": "__main__"}
        self.done = 0

    def run_through(self, i: int) -> None:
        cwd = os.getcwd()
        os.chdir(self.folder)
        try:
            while self.done <= i:
                exec(compile(BLOCKS[self.done], f"docs/api.md block {self.done}", "exec"),
                     self.ns)
                self.done += 1
        finally:
            os.chdir(cwd)


@pytest.fixture(scope="module")
def doc_session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[_DocSession]:
    yield _DocSession(tmp_path_factory.mktemp("api-doc"))


def test_api_doc_has_blocks() -> None:
    assert len(BLOCKS) >= 9


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_api_doc_block_runs(i: int, doc_session: _DocSession) -> None:
    doc_session.run_through(i)
    folder, ns = doc_session.folder, doc_session.ns
    if "turn_times(" in BLOCKS[i]:
        assert list(ns["times"]) == [30.0, 60.0, 120.0]
    if "run_study(" in BLOCKS[i]:
        assert ns["result"].stats.failed == 0
        (envelope,) = check_plain_csvs(folder / "out/my-turns", None)
        assert envelope.name == "envelope.csv" and provenance(envelope)["study"] == "my-turns"
    if "build_thruster_fmu(" in BLOCKS[i]:
        assert (folder / ns["fmu"]).is_file()
    if "to_dataframe()" in BLOCKS[i] and "dp_df" in ns:
        assert len(ns["dp_df"]) == 201


@pytest.mark.parametrize("turn_deg", [0.0, -30.0, 200.0, 360.0, float("nan")])
def test_turns_outside_0_180_are_refused(turn_deg: float) -> None:
    """The optimizer (eq. 10) turns the shorter way: a 200 deg request would be timed as a
    160 deg turn under the key 200, so it is refused."""
    from azimuthsim.errors import InputError

    with pytest.raises(InputError, match="0 < turn <= 180"):
        turn_times("fs3510-paper", [90.0, turn_deg], duration_s=1.0)
