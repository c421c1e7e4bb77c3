"""The command-line contract: columns, units at the edge, bad input -> one line, exit 2, no file."""

from __future__ import annotations

import csv
import itertools
import math
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from azimuthsim.cli import app
from azimuthsim.cosim.recorder import STEP_COLUMNS

runner = CliRunner()


def invoke(*args: str) -> tuple[int, str, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.stdout, res.stderr


def read_csv(path: Path) -> tuple[list[str], list[list[float]]]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], [[float(v) for v in r] for r in rows[1:]]


def test_help_on_every_command() -> None:
    for cmd in ([], ["step"], ["paper"], ["constraints"], ["linear"], ["calibrate"]):
        code, out, _ = invoke(*cmd, "--help")
        assert code == 0
        assert "Usage" in out


def test_step_columns_rows_and_units(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    code, stdout, _ = invoke("step", "--target-deg", "185", "--duration-s", "30", "--out",
                             str(out))
    assert code == 0, stdout
    header, rows = read_csv(out)
    assert tuple(header) == STEP_COLUMNS
    assert len(rows) == 30 * 100 + 1  # one row per 10 ms inner tick, t = 0 included
    col = {name: [r[i] for r in rows] for i, name in enumerate(header)}
    assert col["time_s"][0] == 0.0
    assert col["time_s"][-1] == pytest.approx(30.0)
    assert col["setpoint_deg"][0] == 185.0
    # with the optimizer the thruster turns the short way: towards -175 deg, never past 0 upward
    assert max(col["azimuth_deg"]) <= 1e-9
    assert col["azimuth_deg"][-1] < -150.0
    # the units at the edge are consistent with each other: slew [rpm] = motor [rpm] / k
    for s, m in zip(col["slew_rate_rpm"], col["motor_speed_rpm"], strict=True):
        assert s == pytest.approx(m / 695.0, rel=1e-9, abs=1e-12)
    assert all(-1.0 <= f <= 1.0 for f in col["swash_fraction"])
    assert all(abs(p) <= 21.0 + 1e-9 for p in col["pressure_MPa"])


def test_step_without_optimization_turns_the_long_way(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    code, _, _ = invoke("step", "--target-deg", "270", "--no-optimize", "--duration-s", "60",
                        "--out", str(out))
    assert code == 0
    header, rows = read_csv(out)
    az = [r[header.index("azimuth_deg")] for r in rows]
    assert min(az) >= -1e-9
    assert az[-1] == pytest.approx(270.0, abs=1.0)


def test_step_sync_and_async_periods(tmp_path: Path) -> None:
    for period in ("0.01", "1.0", "0.5"):
        out = tmp_path / f"run_{period}.csv"
        code, _, _ = invoke("step", "--target-deg", "30", "--outer-period-s", period,
                            "--duration-s", "5", "--out", str(out))
        assert code == 0
        assert out.exists()


BAD_STEP_ARGS = [
    (["--target-deg", "nan"], "finite"),
    (["--target-deg", "inf"], "finite"),
    (["--target-deg", "10", "--initial-deg", "-inf"], "finite"),
    (["--target-deg", "10", "--duration-s", "0"], "duration"),
    (["--target-deg", "10", "--duration-s", "-5"], "duration"),
    (["--target-deg", "10", "--outer-period-s", "0"], "outer period"),
    (["--target-deg", "10", "--inner-period-s", "-0.01"], "inner period"),
    (["--target-deg", "10", "--outer-period-s", "0.015"], "integer multiple"),
    (["--target-deg", "10", "--outer-period-s", "1.005"], "integer multiple"),
    (["--target-deg", "10", "--params", "no-such-set"], "unknown parameter set"),
    (["--target-deg", "10", "--params", "missing.toml"], "not found"),
    (["--target-deg", "10", "--healthy-motors", "9"], "healthy motors"),
]


@pytest.mark.parametrize(("args", "needle"), BAD_STEP_ARGS)
def test_step_bad_input_exit_2_no_file(tmp_path: Path, args: list[str], needle: str) -> None:
    out = tmp_path / "bad.csv"
    code, _, err = invoke("step", *args, "--out", str(out))
    assert code == 2
    assert needle in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def _write(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "set.toml"
    f.write_text(text)
    return f


def _paper_toml() -> str:
    from importlib import resources

    return (resources.files("azimuthsim.params") / "data/fs3510-paper.toml").read_text()


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda t: t.replace("bulk_modulus_Pa = 7.0e8", "bulk_modulus_Pa = -7.0e8"),
         "circuit.bulk_modulus_Pa"),
        (lambda t: t.replace("displacement_per_motor_m3_per_rad = 2.0e-6",
                             "displacement_per_motor_m3_per_rad = 0.0"),
         "motor.displacement_per_motor_m3_per_rad"),
        (lambda t: t.replace("[numerics]", "[numerics]\nsubstep = 3"), "numerics.substep"),
        (lambda t: t + "\n[bogus]\nx = 1\n", "bogus"),
        (lambda t: t.replace("gear_ratio = 695.0", "gear_ratio = "), "not valid TOML"),
        (lambda t: t.replace("gear_ratio = 695.0", 'gear_ratio = "695"'), "motor.gear_ratio"),
        (lambda t: t.replace("gear_ratio = 695.0", "gear_ratio = nan"), "motor.gear_ratio"),
        (lambda t: t.replace("gear_ratio = 695.0", ""), "missing key motor.gear_ratio"),
    ],
)
def test_bad_parameter_files(tmp_path: Path, edit: object, needle: str) -> None:
    assert callable(edit)
    f = _write(tmp_path, edit(_paper_toml()))
    out = tmp_path / "bad.csv"
    code, _, err = invoke("step", "--target-deg", "10", "--params", str(f), "--out", str(out))
    assert code == 2, err
    assert needle in err
    assert not out.exists()


def test_out_of_range_message_names_unit_and_range(tmp_path: Path) -> None:
    f = _write(tmp_path, _paper_toml().replace("bulk_modulus_Pa = 7.0e8",
                                               "bulk_modulus_Pa = -1.0"))
    code, _, err = invoke("step", "--target-deg", "10", "--params", str(f), "--out",
                          str(tmp_path / "x.csv"))
    assert code == 2
    assert "Pa" in err and "allowed 0 < x" in err


def test_user_file_equal_to_reference_set_gives_same_result(tmp_path: Path) -> None:
    f = _write(tmp_path, _paper_toml())
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert invoke("step", "--target-deg", "45", "--duration-s", "5", "--out", str(a))[0] == 0
    assert invoke("step", "--target-deg", "45", "--duration-s", "5", "--params", str(f),
                  "--out", str(b))[0] == 0
    assert a.read_text() == b.read_text()


def test_constraints_table(tmp_path: Path) -> None:
    out = tmp_path / "c.csv"
    code, stdout, err = invoke("constraints", "--out", str(out))
    assert code == 0, err
    header, rows = read_csv(out)
    assert header[0] == "turn_deg"
    turns = [r[0] for r in rows]
    assert turns == [float(a) for a in range(10, 181, 10)]
    t_complete = [r[header.index("time_to_complete_s")] for r in rows]
    peak = [r[header.index("peak_slew_rate_deg_per_s")] for r in rows]
    rpm = [r[header.index("peak_slew_rate_rpm")] for r in rows]
    # a longer turn never finishes sooner, and never peaks slower
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(t_complete))
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(peak))
    for d, r in zip(peak, rpm, strict=True):
        assert r == pytest.approx(d / 6.0, rel=1e-9)  # 1 rpm = 6 deg/s
    assert "max slew rate" in stdout


def test_constraints_fewer_motors_are_slower(tmp_path: Path) -> None:
    full, lost = tmp_path / "full.csv", tmp_path / "lost.csv"
    assert invoke("constraints", "--out", str(full))[0] == 0
    assert invoke("constraints", "--healthy-motors", "3", "--out", str(lost))[0] == 0
    h, a = read_csv(full)
    _, b = read_csv(lost)
    i = h.index("time_to_complete_s")
    assert b[-1][i] > a[-1][i]


def test_console_script_exit_code_and_no_traceback(tmp_path: Path) -> None:
    exe = Path(sys.executable).parent / "azimuthsim"
    res = subprocess.run([str(exe), "step", "--target-deg", "nan", "--out",
                          str(tmp_path / "x.csv")], capture_output=True, text=True, check=False)
    assert res.returncode == 2
    assert res.stderr.startswith("azimuthsim: error:")
    assert "Traceback" not in res.stderr


def test_version() -> None:
    code, out, _ = invoke("--version")
    assert code == 0 and out.startswith("azimuthsim ")


def test_paper_writes_everything(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code, stdout, err = invoke("paper", "--out", str(out))
    assert code == 0, err
    for name in [f"fig5{c}.png" for c in "abcdefghij"] + ["fig6.png", "paper_comparison.csv",
                                                          "paper_comparison.md"]:
        assert (out / name).is_file(), name
    header, _ = (lambda p: (p.open().readline().strip().split(","), None))(
        out / "paper_comparison.csv")
    assert header == ["metric", "paper", "model", "rel_error", "source", "target",
                      "target_applies_to", "pass"]  # issue 13: the markdown's columns too
    with (out / "paper_comparison.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        paper, model, rel = float(r["paper"]), float(r["model"]), float(r["rel_error"])
        if math.isfinite(rel) and paper != 0:
            assert rel == pytest.approx((model - paper) / abs(paper), rel=1e-9, abs=1e-12)
    assert len(list((out / "timeseries").glob("*.csv"))) == 11
    assert not list(out.rglob("*.tmp"))
    assert "fidelity targets met" in stdout


def test_paper_out_is_a_file(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    code, _, err = invoke("paper", "--out", str(f))
    assert code == 2
    assert "not a directory" in err


def test_step_command_delay_and_engine(tmp_path: Path) -> None:
    """--command-delay-periods 1 reproduces the co-simulation hold (docs/fmu.md) and changes a
    180 deg run (its gain switch comes one period late); --engine compiled gives the same CSV
    to rounding; bad values exit 2 without a file."""
    base = ["--target-deg", "180", "--duration-s", "30"]
    rows = {}
    for name, extra in (("d0", []), ("d1", ["--command-delay-periods", "1"]),
                        ("d1c", ["--command-delay-periods", "1", "--engine", "compiled"])):
        out = tmp_path / f"{name}.csv"
        code, _, err = invoke("step", *base, *extra, "--out", str(out))
        assert code == 0, err
        rows[name] = read_csv(out)[1]
    col = STEP_COLUMNS.index("azimuth_deg")
    a0 = [r[col] for r in rows["d0"]]
    a1 = [r[col] for r in rows["d1"]]
    a1c = [r[col] for r in rows["d1c"]]
    assert max(abs(x - y) for x, y in zip(a0, a1, strict=True)) > 1.0
    assert max(abs(x - y) for x, y in zip(a1, a1c, strict=True)) < 1e-6
    for bad in (["--command-delay-periods", "-1"], ["--engine", "fortran"]):
        out = tmp_path / "bad.csv"
        code, _, err = invoke("step", *base, *bad, "--out", str(out))
        assert code == 2 and "error" in err and not out.exists()


def test_the_scenario_option_names_every_shipped_scenario() -> None:
    from typing import get_args

    from azimuthsim import cli

    help_text = get_args(cli.ScenarioOpt)[1].help
    shipped = Path(cli.__file__).parent / "dp" / "scenarios"
    for toml in sorted(shipped.glob("*.toml")):
        assert toml.stem in help_text, toml.stem
