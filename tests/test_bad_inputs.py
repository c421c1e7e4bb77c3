"""The audit of issue 12 as a test suite: every class of bad input ends as exactly one line on
stderr with exit code 2, no traceback, no usage box and no file left; killed runs leave no
mixed or partial run folder, and the next run clears their temporaries.

Each case runs the installed ``azimuthsim`` in a subprocess, in an empty working folder, so that
"no file left" is checked on the real file system.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from azimuthsim.params import load_params, params_to_toml

EXE = str(Path(sys.executable).with_name("azimuthsim"))
SCENARIOS = Path(__file__).resolve().parents[1] / "src/azimuthsim/dp/scenarios"
LONG = "x" * 300


def _said(stderr: str) -> list[str]:
    """The stderr lines of a run, the compile notice of a first compiled run aside (it comes
    before any work and says nothing about the input)."""
    return [ln for ln in stderr.splitlines()
            if ln.strip() and not ln.startswith("azimuthsim: compiling")]


def _run(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "COLUMNS": "100"})


def _scenario(tmp: Path, old: str, new: str) -> str:
    text = (SCENARIOS / "station-keeping.toml").read_text()
    assert old in text, old
    path = tmp / "in" / "sc.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text.replace(old, new))
    return str(path)


def _motors_fault(tmp: Path) -> str:
    text = (SCENARIOS / "motors-lost.toml").read_text().replace("motors = 4", "motors = 7")
    path = tmp / "in" / "ml.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)
    return str(path)


def _diverging_set(tmp: Path) -> str:
    """fs3510-paper with a chamber so stiff that RK4 at one substep diverges in every trial of
    the calibration (the hydraulic eigenvalue grows with beta_e / V_0)."""
    text = params_to_toml(load_params("fs3510-paper"))
    lines = [("chamber_volume_m3 = 1e-08  # m^3" if ln.startswith("chamber_volume_m3") else ln)
             for ln in text.splitlines()]
    path = tmp / "in" / "stiff.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return str(path)


CASES: list[tuple[str, list[str], str]] = [
    # click's own parse errors: one line, not the usage box
    ("bad integer", ["step", "--target-deg", "10", "--out", "a.csv", "--healthy-motors", "2.5"],
     "--healthy-motors"),
    ("bad seed", ["dp", "--scenario", "station-keeping", "--out", "d", "--seed", "abc"],
     "--seed"),
    ("unknown flag", ["step", "--target-deg", "10", "--out", "a.csv", "--bogus"], "--bogus"),
    ("unknown command", ["bogus"], "No such command"),
    ("missing option", ["step", "--out", "a.csv"], "--target-deg"),
    ("unknown fmu command", ["fmu", "nope"], "No such command"),
    ("workers below 1", ["sweep", "--spec", "monte-carlo", "--out", "s", "--workers", "0"],
     "--workers"),
    # resource limits: refused before allocating, the figure in the message
    ("duration 1e9", ["step", "--target-deg", "10", "--out", "a.csv", "--duration-s", "1e9"],
     "GB of memory"),
    ("duration 1e7", ["step", "--target-deg", "10", "--out", "a.csv", "--duration-s", "1e7"],
     "GB of memory"),
    ("format without a figure", ["step", "--target-deg", "10", "--out", "r.csv", "--format",
                                 "pdf"], "--plot"),
    ("dp-compare metrics start after the end", ["dp-compare", "--scenario", "station-keeping",
                                                "--out", "c", "--duration-s", "5"],
     "--metrics-start-s"),
    ("metrics start negative", ["dp", "--scenario", "station-keeping", "--out", "d",
                                "--metrics-start-s", "-1"], "--metrics-start-s"),
    ("metrics start after the end", ["dp", "--scenario", "station-keeping", "--out", "d",
                                     "--duration-s", "100", "--metrics-start-s", "150"],
     "metrics_start_s"),
    ("dp duration 1e9", ["dp", "--scenario", "station-keeping", "--out", "d", "--duration-s",
                          "1e9"], "GB of memory"),
    ("inner 1e-9", ["step", "--target-deg", "10", "--out", "a.csv", "--inner-period-s", "1e-9",
                    "--duration-s", "20"], "GB of memory"),
    # file-system errors on --out
    ("step under /proc", ["step", "--target-deg", "10", "--out", "/proc/a.csv"], "/proc"),
    ("step under a file", ["step", "--target-deg", "10", "--out", "/dev/null/a.csv"],
     "not a directory"),
    ("step name too long", ["step", "--target-deg", "10", "--out", f"{LONG}.csv"], "too long"),
    ("plot under /proc", ["step", "--target-deg", "10", "--out", "a.csv", "--plot",
                          "/proc/a.png"], "/proc"),
    ("constraints under /proc", ["constraints", "--out", "/proc/c.csv"], "/proc"),
    ("linear under /proc", ["linear", "--out", "/proc/l"], "/proc"),
    ("calibrate under /proc", ["calibrate", "--out", "/proc/c.toml"], "/proc"),
    ("paper under /proc", ["paper", "--out", "/proc/p"], "/proc"),
    ("paper name too long", ["paper", "--out", LONG], "too long"),
    ("dp under /proc", ["dp", "--scenario", "station-keeping", "--out", "/proc/d"], "/proc"),
    # Dask paths
    ("infinite timeout", ["sweep", "--spec", "monte-carlo", "--out", "s", "--scheduler",
                          "tcp://127.0.0.1:1", "--connect-timeout-s", "inf"], "connect-timeout"),
    ("udp scheduler", ["sweep", "--spec", "monte-carlo", "--out", "s", "--scheduler",
                       "udp://127.0.0.1:8786"], "not a scheduler address"),
    ("port-less scheduler", ["sweep", "--spec", "monte-carlo", "--out", "s", "--scheduler",
                             "tcp://127.0.0.1"], "not a scheduler address"),
    ("no scheduler there", ["sweep", "--spec", "monte-carlo", "--out", "s", "--scheduler",
                            "tcp://127.0.0.1:9", "--connect-timeout-s", "1"], "cannot connect"),
    # refuse, never clamp
    ("target 1e308 deg", ["step", "--target-deg", "1e308", "--out", "a.csv"], "--target-deg"),
    # the re-run of the audit (scripts/audit_bad_inputs.py, 2026-12-18) found these four
    ("duration beyond the tick counter", ["step", "--target-deg", "10", "--duration-s", "1e308",
                                          "--out", "a.csv"], "64-bit nanosecond"),
    ("period beyond the tick counter", ["step", "--target-deg", "10", "--inner-period-s",
                                        "1e308", "--out", "a.csv"], "64-bit nanosecond"),
    ("dp duration beyond the tick counter", ["dp", "--scenario", "station-keeping",
                                             "--duration-s", "1e308", "--out", "d"],
     "64-bit nanosecond"),
    ("absurd load torque", ["step", "--target-deg", "10", "--load-torque-Nm", "1e308",
                            "--out", "a.csv"], "load torque"),
    ("absurd worker count", ["sweep", "--spec", "monte-carlo", "--out", "s", "--workers",
                             "99999"], "--workers"),
    ("initial 1e300 deg", ["step", "--target-deg", "1", "--initial-deg", "1e300", "--out",
                           "a.csv"], "--initial-deg"),
    ("target nan", ["step", "--target-deg", "nan", "--out", "a.csv"], "--target-deg"),
    ("tolerance 1e300", ["constraints", "--tolerance-deg", "1e300", "--out", "c.csv"],
     "--tolerance-deg"),
    ("tolerance 0", ["constraints", "--tolerance-deg", "0", "--out", "c.csv"],
     "--tolerance-deg"),
    ("step 1e300 deg", ["linear", "--step-deg", "1e300", "--out", "l"], "--step-deg"),
]


@pytest.mark.parametrize(("args", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_input_gets_one_line_exit_2_and_leaves_nothing(tmp_path: Path, args: list[str],
                                                            needle: str) -> None:
    res = _run(args, tmp_path)
    lines = _said(res.stderr)
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("azimuthsim: error: ") and needle in lines[0], lines[0]
    assert "Traceback" not in res.stderr and "Usage:" not in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a file was left"


FILE_CASES = [
    ("heading 1e300 deg", lambda t: ["dp", "--scenario", _scenario(
        t, "heading_deg = 0.0\n\n[environment]", "heading_deg = 1e300\n\n[environment]"),
        "--out", "d"], "setpoint.heading_deg"),
    ("wind direction 1e300", lambda t: ["dp", "--scenario", _scenario(
        t, "wind_direction_deg = 30.0", "wind_direction_deg = 1e300"), "--out", "d"],
     "wind_direction_deg"),
    ("7 of 6 motors lost", lambda t: ["dp", "--scenario", _motors_fault(t), "--out", "d"],
     "lose 7 motors"),
    ("calibrate, every trial diverges", lambda t: [
        "calibrate", "--params", _diverging_set(t), "--max-evaluations", "4", "--out",
        "c.toml"], "no finite cost"),
]


@pytest.mark.parametrize(("make", "needle"), [c[1:] for c in FILE_CASES],
                         ids=[c[0] for c in FILE_CASES])
def test_a_bad_input_file_gets_one_line_exit_2_and_leaves_nothing(tmp_path: Path, make: object,
                                                                 needle: str) -> None:
    args = make(tmp_path)  # type: ignore[operator]
    res = _run(args, tmp_path)
    lines = _said(res.stderr)
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and needle in lines[0], res.stderr
    assert "Traceback" not in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"], "a file was left"


def test_a_load_above_the_holding_torque_is_reported(tmp_path: Path) -> None:
    """300 N m on the paper set's six motors (p_max D_M = 252 N m): the thruster is
    back-driven; the run says so on stderr and in its summary, and still writes its CSV."""
    res = _run(["step", "--target-deg", "30", "--load-torque-Nm", "300", "--duration-s", "10",
                "--out", "a.csv"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "warning" in res.stderr and "back-driven" in res.stderr and "252 N*m" in res.stderr
    assert "back-driven" in res.stdout
    quiet = _run(["step", "--target-deg", "30", "--load-torque-Nm", "200", "--duration-s", "10",
                  "--out", "b.csv"], tmp_path)
    assert quiet.returncode == 0 and quiet.stderr.strip() == ""


# --------------------------------------------------------------------------- killed runs


def _wait_for_stage(parent: Path, proc: subprocess.Popen[str], timeout_s: float = 120) -> None:
    """Until the run's staged folder exists (it is then simulating or writing)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if any(p.name.startswith(".azs-") and p.name.endswith(".partial")
               for p in parent.iterdir()):
            return
        assert proc.poll() is None, "the run ended before it could be interrupted"
        time.sleep(0.05)
    raise AssertionError("no staged folder appeared")


def _start_paper(cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([EXE, "paper", "--out", "p"], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _folder(p: Path) -> dict[str, bytes]:
    return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_a_killed_paper_run_leaves_the_previous_folder_whole(tmp_path: Path, sig: int) -> None:
    first = _run(["paper", "--out", "p"], tmp_path)
    assert first.returncode == 0, first.stderr
    before = _folder(tmp_path / "p")
    assert "azimuthsim-run.json" in before and "fig5a.png" in before
    proc = _start_paper(tmp_path)
    _wait_for_stage(tmp_path, proc)
    time.sleep(0.5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and err.strip().splitlines()[-1] == "azimuthsim: interrupted"
        assert "Traceback" not in err
        assert [p.name for p in tmp_path.iterdir()] == ["p"]  # its temporaries removed
    else:
        assert proc.returncode == -signal.SIGKILL
    assert _folder(tmp_path / "p") == before  # nothing of the killed run mixed in
    # the next run into the same place completes and clears what the killed one left
    again = _run(["paper", "--out", "p"], tmp_path)
    assert again.returncode == 0, again.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["p"]
    assert set(_folder(tmp_path / "p")) == set(before)


def test_a_killed_first_run_leaves_no_folder(tmp_path: Path) -> None:
    proc = _start_paper(tmp_path)
    _wait_for_stage(tmp_path, proc)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert not (tmp_path / "p").exists()


def test_step_writes_its_csv_and_png_together(tmp_path: Path) -> None:
    """A --plot that cannot be written (a folder of that name) leaves no CSV either."""
    (tmp_path / "run.png").mkdir()
    res = _run(["step", "--target-deg", "10", "--duration-s", "5", "--out", "run.csv",
                "--plot", "run.png"], tmp_path)
    assert res.returncode == 2 and len(_said(res.stderr)) == 1, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.png"]
    ok = _run(["step", "--target-deg", "10", "--duration-s", "5", "--out", "run.csv",
               "--plot", "ok.png"], tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.png", "run.csv", "run.csv.json",
                                                          "run.png"]
    assert math.isfinite(len((tmp_path / "run.csv").read_text()))


def test_a_killed_dp_run_leaves_the_previous_folder_whole(tmp_path: Path) -> None:
    """SIGKILL of a long `dp` into a folder holding an earlier run, while it streams its
    series: the earlier run's files are untouched, and the next run clears the temporaries."""
    first = _run(["dp", "--scenario", "station-keeping", "--duration-s", "300", "--out", "d"],
                 tmp_path)
    assert first.returncode == 0, first.stderr
    before = _folder(tmp_path / "d")
    assert "timeseries.parquet" in before and "azimuthsim-run.json" in before
    proc = subprocess.Popen([EXE, "dp", "--scenario", "station-keeping", "--duration-s", "36000",
                             "--seed", "2", "--out", "d"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _wait_for_stage(tmp_path, proc)
    time.sleep(1.0)
    proc.kill()
    proc.communicate(timeout=60)
    assert _folder(tmp_path / "d") == before
    assert any(p.name.startswith(".azs-") for p in tmp_path.iterdir())  # what SIGKILL left
    again = _run(["dp", "--scenario", "station-keeping", "--duration-s", "300", "--out", "d"],
                 tmp_path)
    assert again.returncode == 0, again.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["d"]
    assert _folder(tmp_path / "d") == before  # same seed, same bytes
