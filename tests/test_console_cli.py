"""``azimuthsim serve`` and ``azimuthsim dp --replay`` refuse bad input with one line on stderr
and exit 2 (before anything is served or written), and the live session's memory stays flat
however long it runs."""

from __future__ import annotations

import socket
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from azimuthsim.console.live import LiveSession
from azimuthsim.dp.scenario import load_scenario

EXE = str(Path(sys.executable).with_name("azimuthsim"))


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], cwd=cwd, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def taken_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    yield s.getsockname()[1]
    s.close()


BAD = [
    (["serve", "--speed", "0"], "--speed"),
    (["serve", "--speed", "nan"], "--speed"),
    (["serve", "--speed", "51"], "--speed"),
    (["serve", "--port", "70000"], "--port"),
    (["serve", "--port", "-1"], "--port"),
    (["serve", "--host", "example.com"], "--host"),
    (["serve", "--host", "10.255.255.1"], "cannot listen"),
    (["serve", "--scenario", "nowhere"], "scenario"),
    (["serve", "--scenario", "missing.toml"], "missing.toml"),
    (["serve", "--allocator", "lp", "--port", "0"], "--allocator"),
    (["serve", "--thrusters", "magic", "--port", "0"], "--thrusters"),
    (["serve", "--slewing-params", "fs3510-imaginary"], "fs3510-imaginary"),
    (["serve", "--seed", "-3", "--port", "0"], "seed"),
    (["serve", "--record", "afile", "--port", "0"], "--record"),
    (["serve", "--record", "/proc/azs/rec", "--port", "0"], "/proc"),
    (["serve", "--speed", "abc"], "--speed"),
    (["serve", "--speed", "-1e308"], "--speed"),
    (["serve", "--speed", "inf"], "--speed"),
    (["serve", "--port", "abc"], "--port"),
    (["serve", "--port", "2.5"], "--port"),
    (["serve", "--port", "99999999999999999999"], "--port"),
    (["serve", "--seed", "abc"], "--seed"),
    (["serve", "--scenario", "empty.toml"], "empty.toml"),
    (["dp", "--replay", "empty", "--out", "o", "--format", "bogus"], "--format"),
    (["dp", "--replay", "empty", "--out", "o", "--metrics-start-s", "nan"], "--metrics-start-s"),
    (["dp", "--out", "o"], "--scenario"),
    (["dp", "--replay", "nowhere", "--out", "o"], "not a folder"),
    (["dp", "--replay", "empty", "--out", "o"], "missing"),
    (["dp", "--replay", "empty", "--scenario", "station-keeping", "--out", "o"], "--scenario"),
    (["dp", "--replay", "empty", "--allocator", "pinv", "--out", "o"], "--allocator"),
]


@pytest.mark.parametrize(("args", "says"), BAD)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: list[str], says: str) -> None:
    (tmp_path / "afile").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty.toml").write_text("")
    before = sorted(p.name for p in tmp_path.iterdir())
    r = run(args, tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_a_port_in_use_is_one_line(tmp_path: Path, taken_port: int) -> None:
    r = run(["serve", "--port", str(taken_port)], tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot listen on 127.0.0.1:{taken_port}" in lines[0]


def test_a_long_live_run_keeps_its_memory_flat() -> None:
    """Two and a quarter hours at x50 under a fake clock (an environment block of an hour
    rebuilt on the hour): the Python and numpy memory at 2.25 h is that at 1.25 h (each holds
    one block and one row buffer)."""
    s = LiveSession(load_scenario("station-keeping"), speed=50.0)
    wall = 0.0
    s.tick(wall)
    tracemalloc.start()
    try:
        marks = []
        for hour in (1.25, 2.25):
            while s.time_s < 3600.0 * hour:
                wall += 0.1
                s.tick(wall)
                s.state()
            marks.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    assert marks[1] - marks[0] < 1_000_000, marks  # < 1 MB over an hour (3.6e4 rows)


def test_replay_refuses_its_own_folder_and_a_damaged_recording(tmp_path: Path) -> None:
    import json

    from azimuthsim import io
    from azimuthsim.console.recording import RECORDING, Recorder
    from azimuthsim.dp.scenario import load_scenario_text

    sc, text = load_scenario_text("station-keeping")
    folder = tmp_path / "rec"
    with io.staged_folder(folder, {"command": "test"}) as stage:
        r = Recorder(stage, text)
        s = LiveSession(sc, recorder=r)
        s.close()
        r.close(s.engine.k, s.time_s)
    for out in ("rec", "rec/inner", "."):
        res = run(["dp", "--replay", "rec", "--out", out, "--no-plots"], tmp_path)
        assert res.returncode == 2 and "overwrite the recording" in res.stderr, res.stderr
    assert (folder / RECORDING).is_file()
    meta = json.loads((folder / RECORDING).read_text())
    del meta["thrusters"]
    (folder / RECORDING).write_text(json.dumps(meta))
    res = run(["dp", "--replay", "rec", "--out", "o"], tmp_path)
    assert res.returncode == 2 and "'thrusters'" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    (folder / "timeseries.parquet").write_bytes(b"PAR1 broken")
    meta["thrusters"] = "hydraulic"
    (folder / RECORDING).write_text(json.dumps(meta))
    res = run(["dp", "--replay", "rec", "--out", "o"], tmp_path)
    assert res.returncode == 2 and "timeseries.parquet" in res.stderr, res.stderr
    assert not (tmp_path / "o").exists()
