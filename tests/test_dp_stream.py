"""Streaming DP outputs: the series written by row groups as the run goes, the metrics
accumulated on the fly, what made each output recorded in it, the output folder all or
nothing, and a metrics window beyond the run refused before anything runs."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from azimuthsim import __version__
from azimuthsim.cli import app
from azimuthsim.dp import metrics as dp_metrics_module
from azimuthsim.dp import simulator
from azimuthsim.dp.metrics import MetricsAccumulator, dp_metrics
from azimuthsim.dp.scenario import DPScenario, load_scenario
from azimuthsim.dp.simulator import DPRun, simulate_dp
from azimuthsim.errors import InputError, OutputError
from azimuthsim.reports import dp as reports_dp
from azimuthsim.reports.dp import ParquetSink, edge_columns, stream_run

runner = CliRunner()
SCENARIO_DIR = Path(__file__).resolve().parents[1] / "src/azimuthsim/dp/scenarios"
BLOCK = 97  # rows per block in these tests: many blocks, edges off the outer grid
DURATION_S = 250.0  # station-keeping: metrics from 200 s


def invoke(*args: str) -> tuple[int, str, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.stdout, res.stderr


@pytest.fixture
def small_blocks(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """Blocks of BLOCK rows for the simulator's sinks and for dp_metrics alike."""
    monkeypatch.setattr(simulator, "CHUNK_ROWS", BLOCK)
    monkeypatch.setattr(dp_metrics_module, "CHUNK_ROWS", BLOCK)
    yield BLOCK


def quick_scenario(tmp_path: Path, metrics_start_s: float = 0.0) -> Path:
    """station-keeping with another metrics start (the CLI runs here are 30 s long)."""
    text = (SCENARIO_DIR / "station-keeping.toml").read_text()
    assert "metrics_start_s = 200.0" in text
    f = tmp_path / "quick.toml"
    f.write_text(text.replace("metrics_start_s = 200.0", f"metrics_start_s = {metrics_start_s}"))
    return f


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".azs-"))


@pytest.fixture(scope="module")
def scenario() -> DPScenario:
    return load_scenario("station-keeping")


def test_streamed_parquet_equals_the_in_memory_columns(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, small_blocks: int,
        scenario: DPScenario) -> None:
    import pyarrow.parquet as pq

    files, _ = stream_run(scenario, tmp_path, duration_s=DURATION_S, seed=3)
    assert tmp_path / "timeseries.parquet" in files
    monkeypatch.setattr(simulator, "CHUNK_ROWS", 10**9)  # in memory in one block, as before
    memory = simulate_dp(scenario, duration_s=DURATION_S, seed=3)
    n_rows = memory.columns["time_s"].size
    f = pq.ParquetFile(tmp_path / "timeseries.parquet")
    assert f.metadata.num_rows == n_rows == 2501
    assert f.metadata.num_row_groups == math.ceil(n_rows / small_blocks)
    table = f.read()
    want = edge_columns(memory)
    assert table.column_names == list(want)
    for name, values in want.items():
        got = table.column(name).to_numpy()
        assert got.dtype == values.dtype, name
        assert got.tobytes() == np.ascontiguousarray(values).tobytes(), name


def test_blocks_do_not_change_the_recorded_rows(monkeypatch: pytest.MonkeyPatch,
                                                small_blocks: int, scenario: DPScenario) -> None:
    """The window of rows handed on block by block (and their memory given back) records what
    one block over the whole run records: the columns bit for bit."""
    blocks = simulate_dp(scenario, thrusters="ideal", allocator="pinv", duration_s=60.0)
    monkeypatch.setattr(simulator, "CHUNK_ROWS", 10**9)  # one block
    whole = simulate_dp(scenario, thrusters="ideal", allocator="pinv", duration_s=60.0)
    assert list(blocks.columns) == list(whole.columns)
    for name, values in whole.columns.items():
        assert blocks.columns[name].tobytes() == values.tobytes(), name


def test_stream_metrics_equal_dp_metrics_of_the_in_memory_run(
        tmp_path: Path, small_blocks: int, scenario: DPScenario) -> None:
    _, streamed = stream_run(scenario, tmp_path, duration_s=DURATION_S, seed=3)
    memory = simulate_dp(scenario, duration_s=DURATION_S, seed=3)
    assert streamed == dp_metrics(memory)  # the same bits
    assert streamed["metrics_from_s"] == 200.0 and streamed["duration_s"] == DURATION_S
    on_disk = json.loads((tmp_path / "metrics.json").read_text())["metrics"]
    assert on_disk == streamed


def test_metrics_in_blocks_equal_metrics_in_one_block(monkeypatch: pytest.MonkeyPatch,
                                                      small_blocks: int,
                                                      scenario: DPScenario) -> None:
    """What crosses a block's edge (the azimuth travel from one block's last row to the next
    block's first, the sums, the maxima) adds up as over the whole run at once."""
    run = simulate_dp(scenario, duration_s=DURATION_S, seed=3)
    blocks = dp_metrics(run)
    monkeypatch.setattr(dp_metrics_module, "CHUNK_ROWS", 10**9)  # one block
    whole = dp_metrics(run)
    assert set(blocks) == set(whole)
    for key, value in whole.items():
        assert blocks[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    assert blocks["total_azimuth_travel_deg"] > 1.0
    for key in ("max_position_error_m", "max_heading_error_deg", "time_outside_footprint_s",
                "max_allocation_shortfall_force_kN", "duration_s", "metrics_from_s"):
        assert blocks[key] == whole[key], key


def test_every_output_records_seed_parameter_sets_and_version(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    sc = quick_scenario(tmp_path)
    out = tmp_path / "dp"
    code, _, err = invoke("dp", "--scenario", str(sc), "--duration-s", "30", "--seed", "7",
                          "--thrusters", "hydraulic", "--allocator", "qp",
                          "--slewing-params", "fs3510-paper", "--out", str(out))
    assert code == 0, err
    want = {"azimuthsim": __version__, "seed": 7, "thrusters": "hydraulic", "allocator": "qp"}
    sets = {"AZ1-port": "fs3510-paper", "AZ2-stbd": "fs3510-paper", "AZ3-bow": "fs3510-paper"}
    meta = {k.decode(): v.decode()
            for k, v in pq.ParquetFile(out / "timeseries.parquet").schema_arrow.metadata.items()}
    for key, value in want.items():
        assert meta[key] == str(value), key
    assert json.loads(meta["slewing_params"]) == sets
    doc = json.loads((out / "metrics.json").read_text())
    for key, value in want.items():
        assert doc[key] == value, key
    assert doc["slewing_params"] == sets

    cmp_out = tmp_path / "cmp"
    code, _, err = invoke("dp-compare", "--scenario", str(sc), "--duration-s", "30", "--seed",
                          "7", "--out", str(cmp_out))
    assert code == 0, err
    lines = (cmp_out / "comparison.csv").read_text().splitlines()
    assert lines[0].startswith("configuration,")  # a plain CSV: the header line first
    made = json.loads((cmp_out / "comparison.csv.json").read_text())  # its sidecar
    assert made["azimuthsim"] == __version__ and made["seed"] == 7
    assert set(made["slewing_params"].values()) == {"fs3510-realistic"}
    assert "hydraulic/qp-slew" in made["configurations"]
    assert "seed: 7" in (cmp_out / "comparison.md").read_text()


def _previous_run(tmp_path: Path) -> tuple[Path, Path, dict[str, bytes]]:
    sc = quick_scenario(tmp_path)
    out = tmp_path / "dp"
    code, _, err = invoke("dp", "--scenario", str(sc), "--duration-s", "30", "--out", str(out))
    assert code == 0, err
    return sc, out, {p.name: p.read_bytes() for p in out.iterdir()}


@pytest.mark.parametrize(("error", "exit_code"), [
    (OutputError("cannot write timeseries.parquet: No space left on device"), 2),
    (KeyboardInterrupt(), 130),
])
def test_a_failed_or_interrupted_run_leaves_the_previous_folder_and_no_temporaries(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, small_blocks: int,
        error: BaseException, exit_code: int) -> None:
    sc, out, before = _previous_run(tmp_path)
    assert "timeseries.parquet" in before
    calls = []
    real = ParquetSink.write_rows

    def failing(self: ParquetSink, rows: np.ndarray) -> None:
        calls.append(rows.shape[0])
        if len(calls) == 2:  # the first row group is on disk
            raise error
        real(self, rows)

    monkeypatch.setattr(ParquetSink, "write_rows", failing)
    code, _, err = invoke("dp", "--scenario", str(sc), "--duration-s", "30", "--seed", "9",
                          "--out", str(out))
    assert code == exit_code, err
    assert len(err.strip().splitlines()) == 1
    assert len(calls) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert temporaries(tmp_path) == [] and temporaries(out) == []


def test_an_unwritable_out_is_refused_before_the_simulation(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sc = quick_scenario(tmp_path)

    def no_run(*args: Any, **kwargs: Any) -> DPRun:
        raise AssertionError("the simulation started")

    monkeypatch.setattr(reports_dp, "simulate_dp", no_run)
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for command in ("dp", "dp-compare"):
        code, _, err = invoke(command, "--scenario", str(sc), "--duration-s", "30", "--out",
                              str(blocker / "out"))
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1 and "a-file" in err, err
    assert blocker.read_text() == "x" and temporaries(tmp_path) == []


@pytest.mark.parametrize("command", ["dp", "dp-compare"])
@pytest.mark.parametrize("duration", ["150", "200"])  # beyond and at the metrics start
def test_metrics_start_at_or_beyond_the_end_is_refused_before_the_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str, duration: str) -> None:
    def no_run(*args: Any, **kwargs: Any) -> DPRun:
        raise AssertionError("the simulation started")

    monkeypatch.setattr(reports_dp, "simulate_dp", no_run)
    out = tmp_path / "out"
    code, _, err = invoke(command, "--scenario", "station-keeping", "--duration-s", duration,
                          "--out", str(out))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "metrics_start_s = 200 s" in lines[0] and f"duration {duration} s" in lines[0]
    assert not out.exists() and temporaries(tmp_path) == []


def test_dp_metrics_refuses_a_start_beyond_the_end_never_moves_it(
        scenario: DPScenario) -> None:
    run = simulate_dp(scenario, thrusters="ideal", allocator="pinv", duration_s=5.0)
    with pytest.raises(InputError, match=r"metrics_start_s = 200 s .* \(duration 5 s\)"):
        dp_metrics(run)
    with pytest.raises(InputError, match=r"metrics_start_s = 5 s"):
        dp_metrics(run, settle_s=5.0)
    assert dp_metrics(run, settle_s=4.0)["metrics_from_s"] == 4.0
    with pytest.raises(InputError, match="metrics_start_s = 200 s"):
        MetricsAccumulator(scenario, end_s=150.0)


def test_a_sweep_case_with_the_metrics_start_beyond_its_end_fails() -> None:
    import textwrap
    import tomllib

    from azimuthsim.studies.cases import Resolver, parameter_points, run_case
    from azimuthsim.studies.spec import spec_from_dict

    s = spec_from_dict(tomllib.loads(textwrap.dedent("""
        [base]
        model = "dp"
        duration_s = 20.0
        metrics_start_s = 50.0
    """)), "t.toml")
    res = run_case(Resolver(s).case(parameter_points(s)[0]).task)
    assert res["status"] == "failed", res
    assert res["error"].startswith("InputError: metrics_start_s = 50 s")
    assert "duration 20 s" in res["error"] and "\n" not in res["error"]
    assert res["metrics"] == {}
