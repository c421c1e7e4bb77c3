"""Calibration to a measured log (``azimuthsim calibrate --data``, issue 13 item 2): the fit gives
back a known set from a noisy log the model made, flags a log of another model structure as a
poor fit, and refuses logs it cannot use with one line and exit 2.

The logs are 30 s at 100 Hz (3000 rows) and the model runs as Python (~0.1-0.3 s a run), so
that no test waits for numba's compiler; the two fits are made once for the module."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from azimuthsim import io
from azimuthsim.analysis.calibration import (
    DEFAULT_UNKNOWNS,
    default_unknowns,
    flow_limit_can_act,
    unknown_name,
    unknowns_named,
    with_values,
)
from azimuthsim.analysis.log_fit import (
    POOR_FIT_NRMS,
    HeldSetpoint,
    LogFitResult,
    bound_hit,
    fit_log,
    log_from_columns,
    log_scenario,
    read_log,
    synthetic_log,
)
from azimuthsim.cli import app
from azimuthsim.cosim.scheduler import StepScenario
from azimuthsim.params import SlewingParams, load_params
from azimuthsim.reports.calibration import (
    log_fit_files,
    summary_text,
    verdict_line,
    write_log_fit,
)

UNKNOWNS = unknowns_named(["pump.swash_limit_rad", "pump.swash_time_constant_s",
                           "motor.coulomb_friction_coefficient"])
FACTORS = (1.15, 1.3, 1.2)  # the truth against the start (fs3510-realistic)
NOISE = {"azimuth_deg": 0.05, "pressure_MPa": 0.2, "flow_L_per_s": 0.02,
         "motor_speed_rpm": 10.0}
DURATION_S = 30.0
SETPOINT = HeldSetpoint(np.array([0.0, 1.0, 15.0]), np.radians([0.0, 120.0, 40.0]))


def _truth(p: SlewingParams) -> tuple[SlewingParams, list[float]]:
    values = [float(getattr(getattr(p, u.section), u.field)) * f
              for u, f in zip(UNKNOWNS, FACTORS, strict=True)]
    return with_values(p, UNKNOWNS, values), values


def _model_log(seed: int = 1) -> dict[str, np.ndarray]:
    truth, _ = _truth(load_params("fs3510-realistic"))
    return synthetic_log(truth, StepScenario(target_rad=0.0, duration_s=DURATION_S), SETPOINT,
                         noise=NOISE, seed=seed)


def _lag_log(tau_s: float = 6.0) -> dict[str, np.ndarray]:
    """A first-order lag d(theta)/dt = (theta_d - theta) / tau (exact discretisation at 100 Hz)
    behind the same setpoint, with the same azimuth noise: no hydraulics, no rate limit."""
    t = np.arange(3001) * 0.01
    sp = np.array([SETPOINT(float(x)) for x in t])
    a = math.exp(-0.01 / tau_s)
    az = np.zeros_like(t)
    for k in range(1, t.size):
        az[k] = a * az[k - 1] + (1.0 - a) * sp[k - 1]
    noise = np.random.default_rng(7).normal(0.0, NOISE["azimuth_deg"], t.size)
    return {"time_s": t, "setpoint_deg": np.degrees(sp), "azimuth_deg": np.degrees(az) + noise}


def _fit(columns: dict[str, np.ndarray]) -> LogFitResult:
    log = log_from_columns(columns, "test log")
    return fit_log(load_params("fs3510-realistic"), log, log_scenario(log), UNKNOWNS,
                   engine="python", max_evaluations=60)


@pytest.fixture(scope="module")
def model_fit() -> LogFitResult:
    return _fit(_model_log())


@pytest.fixture(scope="module")
def lag_fit() -> LogFitResult:
    return _fit(_lag_log())


def test_a_noisy_log_of_the_model_gives_back_its_parameters(model_fit: LogFitResult) -> None:
    """Each unknown starts 15-30 % off and must come back within 4 of its reported 1-sigma
    (a Gaussian estimate strays that far with probability 6e-5), the 1-sigma itself below 5 %
    of the value so that the tolerance is tight; the channels' noise is found within 8 % (the
    MAD estimate of sigma from ~3000 second differences has a standard error of about 2 %) and
    the residuals are the noise: normalised RMS 1 within 15 % (that 8 % and the fit's own
    n/m = 3/12000 of the chi-square)."""
    _, true_values = _truth(load_params("fs3510-realistic"))
    for e, true in zip(model_fit.estimates, true_values, strict=True):
        assert abs(e.start - true) > 0.1 * true  # a real search, not a start at the answer
        assert not e.at_bound, e
        assert e.sigma < 0.05 * true, e
        assert abs(e.value - true) <= 4.0 * e.sigma, (e, true)
    for c in model_fit.channels:
        injected = NOISE[c.channel.column]
        assert abs(float(c.channel.to_log_unit(c.noise_si)) - injected) <= 0.08 * injected, c
        assert 0.85 <= c.nrms <= 1.15, (c.channel.column, c.nrms)
    assert not model_fit.poor
    assert 0.85 <= model_fit.reduced_chi2 <= 1.15


def test_a_log_of_another_structure_is_flagged_as_a_poor_fit(lag_fit: LogFitResult,
                                                             tmp_path: Path) -> None:
    """A 6 s first-order lag has no rate limit and no hydraulics: the best hydraulic model
    misses it by far more than the 0.05 deg noise, and the report says so."""
    [az] = lag_fit.channels
    assert az.nrms > 3.0 * POOR_FIT_NRMS
    assert lag_fit.poor
    files = log_fit_files(tmp_path / "fit.toml")
    md = write_log_fit(lag_fit, "lag.csv", files)
    assert "**Verdict: POOR FIT" in md
    assert all(f.is_file() for f in files.all())


def test_the_report_of_a_good_fit(model_fit: LogFitResult, tmp_path: Path) -> None:
    """The set written is loadable and holds the fitted values; the report's verdict and
    parameter table, the residual table's columns and the PNG are there."""
    files = log_fit_files(tmp_path / "fit.toml", tmp_path / "report")
    md = write_log_fit(model_fit, "model.csv", files)
    assert "**Verdict: good fit" in md and "POOR" not in md
    q = load_params(str(files.params_toml))
    assert q.name == "fs3510-realistic-fit-model"  # not the shipped set's name
    assert "from fs3510-realistic" in q.description
    for e in model_fit.estimates:
        section, field = e.name.split(".")
        assert getattr(getattr(q, section), field) == e.value
        assert f"| {e.name} |" in md
    # units as a reader writes them, not the column suffixes
    assert "| flow_L_per_s | L/s |" in md and "| motor_speed_rpm | rpm |" in md
    assert "`fs3510-realistic-fit-model`" not in md and "named fs3510-realistic-fit-model" in md
    assert md.endswith(".\n")
    header = files.residuals_csv.read_text().splitlines()[0].split(",")
    assert header[:4] == ["time_s", "azimuth_deg_measured", "azimuth_deg_model",
                          "azimuth_deg_residual"]
    assert files.residuals_figure.read_bytes()[:4] == b"\x89PNG"


def test_the_reader_skips_comments_ignores_other_columns_and_unwraps_the_azimuth(
        tmp_path: Path) -> None:
    t = np.arange(40) * 0.1
    az = (350.0 + 2.0 * t) % 360.0  # a wrapped reading crossing 360 -> 0
    path = tmp_path / "log.csv"
    rows = "".join(f"{x + 100.0:.17g},10.0,{a:.17g},x,\n" for x, a in zip(t, az, strict=True))
    path.write_text("# a trial\n\ntime_s,setpoint_deg,azimuth_deg,note,\n" + rows)
    log = read_log(path)
    assert log.ignored == ("note",)  # the unnamed column of the trailing comma: not listed
    np.testing.assert_allclose(np.degrees(log.channels[0].values), 350.0 + 2.0 * t, atol=1e-9)
    s = log_scenario(log)
    assert s.duration_s == pytest.approx(3.9) and s.initial_azimuth_rad == pytest.approx(
        math.radians(350.0))


# --------------------------------------------------------------------------- the command


def _write(path: Path, columns: dict[str, object]) -> Path:
    io.write_csv(path, columns)  # type: ignore[arg-type]
    return path


def _good(n: int = 300, dt: float = 0.1) -> dict[str, object]:
    t = np.arange(n) * dt
    return {"time_s": t, "setpoint_deg": np.where(t < 1.0, 0.0, 30.0),
            "azimuth_deg": np.minimum(t, 30.0)}


def _with(**changes: object) -> dict[str, object]:
    cols = _good()
    for k, v in changes.items():
        if v is None:
            del cols[k]
        else:
            cols[k] = v
    return cols


def _nan_row() -> dict[str, object]:
    az = np.array(_good()["azimuth_deg"], dtype=float)
    az[17] = np.nan
    return _with(azimuth_deg=az)


def _backwards() -> dict[str, object]:
    t = np.arange(300) * 0.1
    t[50] = t[49]
    return _with(time_s=t)


BAD_LOGS = [
    ("missing azimuth", lambda: _with(azimuth_deg=None), "missing column azimuth_deg"),
    ("unknown unit", lambda: {**_good(), "pressure_psi": np.ones(300)}, "unknown unit 'psi'"),
    ("no unit", lambda: {**_with(azimuth_deg=None), "azimuth": np.zeros(300)}, "no unit"),
    ("two azimuths", lambda: {**_good(), "azimuth_rad": np.zeros(300)}, "both give"),
    ("a NaN", _nan_row, "data row 18: azimuth_deg = nan"),
    ("too short", lambda: {k: np.asarray(v)[:10] for k, v in _good().items()}, "too short"),
    ("shorter than two outer periods", lambda: _good(n=30, dt=0.05), "too short"),
    ("time not increasing", _backwards, "not increasing at data row 51 ("),
    ("1 kHz log", lambda: _good(n=3000, dt=0.001), "cannot resolve"),
    ("a load column", lambda: {**_good(), "load_torque_Nm": np.zeros(300)},
     "--load-torque-Nm"),
    ("a constant pressure", lambda: {**_good(), "pressure_MPa": np.zeros(300)}, "constant"),
    ("azimuth never moves", lambda: _with(azimuth_deg=np.zeros(300)), "never moves"),
    ("angle beyond 1e6 deg", lambda: _with(setpoint_deg=np.full(300, 2e6)), "1e+06"),
]


def _cli(args: list[str]) -> tuple[int, list[str]]:
    res = CliRunner().invoke(app, args)
    return res.exit_code, [ln for ln in res.stderr.splitlines() if ln.strip()]


@pytest.mark.parametrize(("make", "needle"), [c[1:] for c in BAD_LOGS],
                         ids=[c[0] for c in BAD_LOGS])
def test_a_log_it_cannot_use_is_refused_in_one_line(tmp_path: Path, make: object,
                                                    needle: str) -> None:
    log = _write(tmp_path / "log.csv", make())  # type: ignore[operator]
    code, lines = _cli(["calibrate", "--data", str(log), "--out", str(tmp_path / "o/fit.toml"),
                        "--engine", "python"])
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("azimuthsim: error: ") and needle in lines[0], lines[0]
    assert "np." not in lines[0], lines[0]  # plain numbers, not numpy reprs
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"], "a file was written"


FILE_CASES = [
    ("no such file", None, "log file not found"),
    ("empty", "# only a comment\n\n", "empty"),
    ("semicolons", "time_s;setpoint_deg;azimuth_deg\n0;0;0\n", "separated by commas"),
    ("ragged row", "time_s,setpoint_deg,azimuth_deg\n0,0,0\n0.1,0\n", "line 3: 2 fields"),
    ("not a number", "time_s,setpoint_deg,azimuth_deg\n0,0,0\n0.1,zero,0\n",
     "setpoint_deg = 'zero' is not a number"),
]


@pytest.mark.parametrize(("text", "needle"), [c[1:] for c in FILE_CASES],
                         ids=[c[0] for c in FILE_CASES])
def test_a_log_file_it_cannot_read_is_refused_in_one_line(tmp_path: Path, text: str | None,
                                                          needle: str) -> None:
    log = tmp_path / "log.csv"
    if text is not None:
        log.write_text(text)
    code, lines = _cli(["calibrate", "--data", str(log), "--out", str(tmp_path / "fit.toml")])
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert not (tmp_path / "fit.toml").exists()


def test_options_of_the_log_fit_need_data_and_the_log_is_never_an_output(
        tmp_path: Path) -> None:
    code, lines = _cli(["calibrate", "--report", str(tmp_path), "--out",
                        str(tmp_path / "fit.toml")])
    assert code == 2 and len(lines) == 1 and "--report needs --data" in lines[0]
    log = _write(tmp_path / "fit_report.md", _good())
    code, lines = _cli(["calibrate", "--data", str(log), "--out", str(tmp_path / "fit.toml")])
    assert code == 2 and len(lines) == 1 and "would be overwritten" in lines[0], lines
    other = _write(tmp_path / "log.csv", _good())
    code, lines = _cli(["calibrate", "--data", str(other), "--unknowns", "pump.nope", "--out",
                        str(tmp_path / "fit.toml")])
    assert code == 2 and len(lines) == 1 and "pump.swash_limit_rad" in lines[0], lines
    for extra, needle in ((["--healthy-motors", "9"], "healthy motors must be an integer"),
                          (["--noise", "azimuth_deg=-1"], "noise of azimuth_deg = -1.0 deg is "
                                                          "out of range"),
                          (["--noise", "azimuth_deg"], "give COLUMN=SIGMA"),
                          (["--noise", "pressure_MPa=0.2"], "not a fitted column")):
        code, lines = _cli(["calibrate", "--data", str(other), *extra, "--engine", "python",
                            "--out", str(tmp_path / "fit.toml")])
        assert code == 2 and len(lines) == 1 and needle in lines[0], (extra, lines)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit_report.md", "log.csv"]


def test_calibrate_data_writes_a_loadable_set_and_its_report(tmp_path: Path) -> None:
    """End to end through the command, on a 10 Hz log of the model (one unknown, a small
    budget): the four files appear and the set loads."""
    cols = {k: v[::10] for k, v in _model_log(seed=5).items()}
    log = _write(tmp_path / "trial.csv", cols)  # type: ignore[arg-type]
    res = CliRunner().invoke(app, ["calibrate", "--data", str(log), "--params",
                                   "fs3510-realistic", "--unknowns", "pump.swash_limit_rad",
                                   "--engine", "python", "--max-evaluations", "12",
                                   "--noise", "azimuth_deg=0.05",
                                   "--report", str(tmp_path / "rep"), "--out",
                                   str(tmp_path / "fit.toml")])
    assert res.exit_code == 0, res.stderr
    assert "pump.swash_limit_rad = " in res.stdout
    for name in ("rep/fit_report.md", "rep/fit_residuals.png", "rep/fit_residuals.csv"):
        assert (tmp_path / name).is_file(), name
    q = load_params(str(tmp_path / "fit.toml"))
    assert "fitted to the log" in q.description
    md = (tmp_path / "rep/fit_report.md").read_text()
    assert "| azimuth_deg | deg | 0.05 (given) |" in md


# ------------------------------------------------- identification, alignment, the budget

SHORT_SETPOINT = HeldSetpoint(np.array([0.0, 1.0]), np.radians([0.0, 60.0]))


@pytest.fixture(scope="module")
def cut_log() -> dict[str, np.ndarray]:
    """An 8 s, 10 Hz log of fs3510-realistic itself (0 -> 60 deg at 1 s) with the sensor
    noise, its first 0.5 s cut: its first row is half an outer period after a tick."""
    cols = synthetic_log(load_params("fs3510-realistic"),
                         StepScenario(target_rad=0.0, duration_s=8.5), SHORT_SETPOINT,
                         sample_every=10, noise=NOISE, seed=3)
    return {k: v[5:] for k, v in cols.items()}


def _fit_cut(cols: dict[str, np.ndarray], phase_s: float) -> LogFitResult:
    log = log_from_columns(cols, "cut")
    return fit_log(load_params("fs3510-realistic"), log,
                   log_scenario(log, outer_phase_s=phase_s),
                   unknowns_named(["pump.swash_limit_rad", "pump.flow_limit_m3_per_s"]),
                   engine="python", max_evaluations=6, outer_phase_s=phase_s)


@pytest.fixture(scope="module")
def cut_fits(cut_log: dict[str, np.ndarray]) -> tuple[LogFitResult, LogFitResult]:
    return _fit_cut(cut_log, 0.0), _fit_cut(cut_log, 0.5)


def test_a_log_that_starts_between_outer_ticks_fits_with_its_phase(
        cut_fits: tuple[LogFitResult, LogFitResult]) -> None:
    """Taken as starting on a tick, the cut log's setpoint acts half a second late: every
    channel misses by far more than its noise, and the verdict names the alignment. With
    --outer-phase-s 0.5 the model is the log's own: normalised RMS about 1 (within 0.5..1.5:
    80 samples a channel, and the swash range fitted to them)."""
    aligned_wrong, aligned = cut_fits
    assert aligned_wrong.poor
    assert max(c.nrms for c in aligned_wrong.channels) > 10.0 * POOR_FIT_NRMS
    assert "first row is an outer-loop tick" in verdict_line(aligned_wrong)
    assert not aligned.poor
    for c in aligned.channels:
        assert 0.5 <= c.nrms <= 1.5, (c.channel.column, c.nrms)
    [swash, _flow] = aligned.estimates
    true = load_params("fs3510-realistic").pump.swash_limit_rad
    assert abs(swash.value - true) <= 4.0 * swash.sigma and swash.sigma < 0.05 * true


def test_a_parameter_the_log_does_not_identify_is_kept_and_named(
        cut_fits: tuple[LogFitResult, LogFitResult], tmp_path: Path) -> None:
    """fs3510-realistic's 1700 rpm limit caps the delivery at 2.14e-3 m^3/s, below its flow
    limit 2.709e-3: the flow limit never acts, its 1-sigma is infinite, and the set written
    keeps its start value; the summary, the report, the verdict and the description say so."""
    _, fit = cut_fits
    [_swash, flow] = fit.estimates
    assert not flow.identified and flow.value == flow.start == 2.709e-3
    files = log_fit_files(tmp_path / "fit.toml")
    md = write_log_fit(fit, "cut.csv", files)
    q = load_params(str(files.params_toml))
    assert q.pump.flow_limit_m3_per_s == flow.start
    assert q.name == "fs3510-realistic-fit-cut"
    assert "pump.flow_limit_m3_per_s not identified by this log: kept at start value" in (
        q.description)
    assert "pump.swash_limit_rad fitted" in q.description
    assert "pump.flow_limit_m3_per_s fitted" not in q.description
    verdict = verdict_line(fit)
    assert verdict.startswith("good fit") and "pump.flow_limit_m3_per_s not identified" in verdict
    assert "not identified by this log: kept at start value" in md.split("## Parameters")[1]
    assert "pump.flow_limit_m3_per_s = 0.002709 m^3/s: not identified" in summary_text(fit, files)


def test_default_unknowns_leave_out_a_flow_limit_that_cannot_act() -> None:
    realistic, paper = load_params("fs3510-realistic"), load_params("fs3510-paper")
    assert not flow_limit_can_act(realistic) and flow_limit_can_act(paper)
    names = [unknown_name(u) for u in default_unknowns(realistic)]
    assert "pump.flow_limit_m3_per_s" not in names and len(names) == 3
    assert default_unknowns(paper) == DEFAULT_UNKNOWNS
    # a speed limit high enough that the delivery reaches the flow limit: it acts again
    fast = dataclasses.replace(realistic, controller=dataclasses.replace(
        realistic.controller, motor_speed_limit_rad_per_s=300.0))
    assert flow_limit_can_act(fast)


def test_an_estimate_near_a_bound_is_at_the_bound() -> None:
    """Within 1 % of the box's log-width of a bound counts, as scipy's active mask does; the
    flow limit at 99 % of its upper bound 4.5e-3 is at it."""
    low, high = math.log(1e-3), math.log(4.5e-3)
    assert bound_hit(math.log(0.99 * 4.5e-3), low, high) == "upper"
    assert bound_hit(math.log(1.005e-3), low, high) == "lower"
    assert bound_hit(math.log(2.7e-3), low, high) == ""
    assert bound_hit(math.log(2.7e-3), low, high, active=1) == "upper"
    assert bound_hit(math.log(0.97 * 4.5e-3), low, high) == ""


def test_the_budget_covers_one_jacobian_and_the_phase_an_outer_period(tmp_path: Path) -> None:
    log = _write(tmp_path / "log.csv", _good())
    for extra, needle in ((["--max-evaluations", "3"], "max evaluations 3 is below the 5 "
                                                       "model runs"),
                          (["--outer-phase-s", "1"], "outer phase = 1.0 s is out of range: "
                                                     "allowed 0 <= x < 1"),
                          (["--outer-phase-s", "-0.1"], "out of range")):
        code, lines = _cli(["calibrate", "--data", str(log), "--unknowns",
                            "pump.swash_limit_rad,pump.swash_time_constant_s,"
                            "pump.flow_limit_m3_per_s,motor.coulomb_friction_coefficient",
                            *extra, "--engine", "python", "--out", str(tmp_path / "fit.toml")])
        assert code == 2 and len(lines) == 1 and needle in lines[0], (extra, lines)
    code, lines = _cli(["calibrate", "--outer-phase-s", "0.5", "--out",
                        str(tmp_path / "fit.toml")])
    assert code == 2 and "--outer-phase-s needs --data" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"]


def test_calibrate_help_is_one_line_and_names_the_data_options() -> None:
    command = typer.main.get_command(app).commands["calibrate"]  # type: ignore[attr-defined]
    assert command.help.splitlines()[0] == ("Fit a parameter set to the paper's peaks, or to "
                                            "a measured log.")
    helps = {p.name: p.help for p in command.params}
    assert helps["healthy_motors"].startswith("With --data")
    assert helps["outer_phase_s"].startswith("With --data")
