"""The examples of ``examples/osp/``: build the FMUs, run them in the hosts, compare, plot.

Each FMU run is compared with azimuthsim's native run of the same case
(``cosim.scheduler.simulate_step``). "The same case" includes the engine's hold semantics: the
OSP two-FMU run is compared like-for-like with the native run with the outer command delayed one
outer period (``StepScenario.command_delay_periods = 1``, what libcosim's fixed-step exchange
does), and also, as a measured fact, with the paper's scheme (no delay). The issue's 0.1 deg is
checked on the like-for-like comparisons (:attr:`ExampleResult.ok`).

Degrees appear only here, at the edge (CSV columns, the text and the figure).
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from azimuthsim import __version__, io, units
from azimuthsim.cosim.scheduler import SlewingRun, StepScenario, simulate_step
from azimuthsim.fmu.hosts import (
    LIBCOSIM_COMMAND_DELAY_PERIODS,
    FmuRun,
    azimuth_difference_rad,
    native_scenario,
    read_osp_structure,
    run_osp,
    run_pair_fmpy,
    run_thruster_fmpy,
)
from azimuthsim.fmu.native_build import Runtime, build_fmu_with
from azimuthsim.params import SlewingParams, load_params

if TYPE_CHECKING:
    from matplotlib.axes import Axes

ISSUE_BOUND_DEG = 0.1
"""The bound on |FMU run - native run of the same case| (issue #5), degrees."""


@dataclass(frozen=True, slots=True)
class NativeCase:
    """One native run an FMU run is compared with."""

    label: str
    scenario: StepScenario
    run: SlewingRun

    @property
    def slug(self) -> str:
        return f"native_delay_{self.scenario.command_delay_periods}"


def native_case(p: SlewingParams, scenario: StepScenario) -> NativeCase:
    d = scenario.command_delay_periods
    label = ("native, no command delay (the paper's scheme)" if d == 0 else
             f"native, command delay {d} period{'s' if d > 1 else ''}"
             + (" (libcosim's exchange)" if d == LIBCOSIM_COMMAND_DELAY_PERIODS else ""))
    return NativeCase(label, scenario, simulate_step(p, scenario))


@dataclass(frozen=True, slots=True)
class Comparison:
    """How far one FMU run's azimuth is from one native run's (degrees, at the edge).

    ``like_for_like``: the native run has the hold semantics of the host that ran the FMUs, so
    the issue's bound applies; otherwise the difference is the engine's semantics, reported as
    a measured fact.
    """

    host: str
    native: str
    like_for_like: bool
    max_difference_deg: float
    time_of_max_s: float
    final_difference_deg: float

    @property
    def within_bound(self) -> bool:
        return self.max_difference_deg <= ISSUE_BOUND_DEG


def compare(run: FmuRun, native: NativeCase, *, like_for_like: bool) -> Comparison:
    d = azimuth_difference_rad(run, native.run)
    i = int(np.argmax(np.abs(d)))
    return Comparison(run.host, native.label, like_for_like, math.degrees(abs(float(d[i]))),
                      float(run.time_s[i]), math.degrees(float(d[-1])))


def comparison_text(comparisons: list[Comparison]) -> str:
    lines = ["max |azimuth difference| FMU run - azimuthsim native run "
             "(cosim.scheduler.simulate_step):"]
    host_w = max((len(c.host) for c in comparisons), default=0)
    native_w = max((len(c.native) for c in comparisons), default=0)
    for c in comparisons:
        verdict = (f"like-for-like, <= {ISSUE_BOUND_DEG:g} deg: "
                   f"{'yes' if c.within_bound else 'NO'}" if c.like_for_like
                   else "the engine's hold semantics")
        lines.append(f"  {c.host:<{host_w}s} vs {c.native:<{native_w}s} "
                     f"max {c.max_difference_deg:.6g} deg (t = {c.time_of_max_s:g} s), "
                     f"at the end {c.final_difference_deg:+.6g} deg  [{verdict}]")
    return "\n".join(lines)


@dataclass(frozen=True, slots=True)
class ExampleResult:
    natives: tuple[NativeCase, ...]
    runs: tuple[FmuRun, ...]
    comparisons: tuple[Comparison, ...]
    files: tuple[Path, ...]
    text: str

    @property
    def ok(self) -> bool:
        """Every like-for-like comparison is within the issue's 0.1 deg."""
        return all(c.within_bound for c in self.comparisons if c.like_for_like)


def _params(params: SlewingParams | str | Path) -> SlewingParams:
    return params if isinstance(params, SlewingParams) else load_params(params)


def gain_switch_times_s(run: SlewingRun, p: SlewingParams) -> np.ndarray:
    """Times at which the gain set in use changes (eq. 12: |delta_beta| against the threshold)."""
    far = np.abs(run.delta_beta_rad) > p.controller.schedule_threshold_rad
    return np.asarray(run.time_s[1:][far[1:] != far[:-1]])


def osp_example(structure: Path, out_dir: Path, *, params: SlewingParams | str | Path =
                "fs3510-paper", duration_s: float = 40.0, fmt: str = "png",
                runtime: Runtime = "native") -> ExampleResult:
    """Build both FMUs (``runtime``: native binaries or pythonfmu) into ``out_dir``, run
    ``structure`` there in libcosim, compare.

    The libcosim run is compared with the native run with a one-period command delay (its
    like-for-like case) and with the paper's scheme. The same two FMUs also run in the fmpy
    master (hosts.run_pair_fmpy) in libcosim's order (Jacobi, against the delay-1 run) and in the
    native order (Gauss-Seidel, against the delay-0 run), so what the FMUs compute and what the
    engine's ordering does are told apart. The figure is written as ``fmt`` (png, svg, pdf).
    """
    from azimuthsim.io import check_figure_format

    check_figure_format(fmt)
    p = _params(params)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    thruster = build_fmu_with(runtime, "thruster", p, out_dir, win64=False)
    controller = build_fmu_with(runtime, "controller", p, out_dir, win64=False)
    staged = out_dir / Path(structure).name
    if Path(structure).resolve() != staged.resolve():
        shutil.copyfile(structure, staged)
    paper = native_scenario(staged, duration_s)
    engine = native_case(p, replace(paper, command_delay_periods=LIBCOSIM_COMMAND_DELAY_PERIODS))
    scheme = native_case(p, paper)
    sims = {Path(s.source).stem: s for s in read_osp_structure(staged).values()}
    jacobi, gauss_seidel = (
        run_pair_fmpy(thruster, controller, duration_s=duration_s, ordering=ordering,
                      thruster_values=sims["AzimuthThruster"].initial_values,
                      controller_values=sims["AzimuthController"].initial_values,
                      inner_period_s=paper.inner_period_s, outer_period_s=paper.outer_period_s)
        for ordering in ("jacobi", "gauss-seidel"))
    osp = run_osp(staged, duration_s=duration_s)
    comparisons = (compare(osp, engine, like_for_like=True),
                   compare(osp, scheme, like_for_like=False),
                   compare(jacobi, engine, like_for_like=True),
                   compare(gauss_seidel, scheme, like_for_like=True))
    title = "OSP (libcosim): thruster FMU every 0.01 s + controller FMU every 1 s"
    figure = _osp_figure(osp, engine, scheme, p, title, fmt)
    return _finish(out_dir, "osp", (engine, scheme), (osp, jacobi, gauss_seidel), comparisons,
                   title, figure, fmt, params_name=p.name)


def fmpy_example(out_dir: Path, *, params: SlewingParams | str | Path = "fs3510-paper",
                 target_rad: float = math.pi, duration_s: float = 40.0,
                 fmt: str = "png", runtime: Runtime = "native") -> ExampleResult:
    """Build the thruster FMU (``runtime``: native or pythonfmu) into ``out_dir`` and run it
    alone in fmpy (outer loop inside),
    with communication steps of the inner period and of the outer period; compare with the
    native run of the paper's scheme (the outer loop inside the FMU has its order). The figure
    is written as ``fmt`` (png, svg, pdf)."""
    from azimuthsim.io import check_figure_format

    check_figure_format(fmt)
    p = _params(params)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    thruster = build_fmu_with(runtime, "thruster", p, out_dir, win64=False)
    native = native_case(p, StepScenario(target_rad=target_rad, duration_s=duration_s))
    start = {"azimuth_setpoint_rad": target_rad}
    runs = tuple(
        FmuRun(f"fmpy, steps of {step:g} s", r.time_s, r.outputs)
        for step in (native.scenario.inner_period_s, native.scenario.outer_period_s)
        for r in [run_thruster_fmpy(thruster, duration_s=duration_s, step_s=step,
                                    start_values=start)])
    comparisons = tuple(compare(r, native, like_for_like=True) for r in runs)
    title = "fmpy: thruster FMU alone, outer loop inside"
    return _finish(out_dir, "fmpy", (native,), runs, comparisons, title,
                   _fmpy_figure(native, runs, title, fmt), fmt, params_name=p.name)


def _finish(out_dir: Path, stem: str, natives: tuple[NativeCase, ...], runs: tuple[FmuRun, ...],
            comparisons: tuple[Comparison, ...], title: str, figure: bytes,
            fmt: str = "png", *, params_name: str) -> ExampleResult:
    s = natives[0].scenario
    csv_path = out_dir / f"{stem}_azimuth.csv"
    columns: dict[str, np.ndarray] = {"time_s": natives[0].run.time_s}
    for n in natives:
        columns[f"{n.slug}_azimuth_deg"] = units.rad_to_deg(n.run.azimuth_rad)
    for r in runs:
        if r.time_s.size == natives[0].run.time_s.size:
            columns[f"{_slug(r.host)}_azimuth_deg"] = units.rad_to_deg(r.azimuth_rad)
    io.write_csv(csv_path, columns, meta={
        "azimuthsim": __version__, "params": params_name, "description": title,
        "scenario": f"{math.degrees(s.target_rad):g} deg step from "
        f"{math.degrees(s.initial_azimuth_rad):g} deg, T_in = {s.inner_period_s:g} s, "
        f"T_out = {s.outer_period_s:g} s", "columns": "native_delay_N: the native run with the "
        "outer command delayed N outer periods (StepScenario.command_delay_periods)"})
    fig_path = out_dir / f"{stem}_vs_native.{fmt}"
    io.write_bytes(fig_path, figure)
    return ExampleResult(natives, runs, comparisons,
                         (csv_path, io.csv_sidecar(csv_path), fig_path),
                         comparison_text(list(comparisons)))


def _slug(host: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in host).strip("_").lower()


def _bound_lines(ax: Axes) -> None:
    ax.axhline(ISSUE_BOUND_DEG, color="red", lw=0.6, ls=":")
    ax.axhline(-ISSUE_BOUND_DEG, color="red", lw=0.6, ls=":",
               label=f"\N{PLUS-MINUS SIGN}{ISSUE_BOUND_DEG:g}\N{DEGREE SIGN}: the bound on "
                     "|FMU azimuth - native azimuth| (like-for-like runs)")


def _max_abs_deg(d_rad: np.ndarray) -> float:
    return math.degrees(float(np.max(np.abs(d_rad))))


def _osp_figure(osp: FmuRun, engine: NativeCase, scheme: NativeCase, p: SlewingParams,
                title: str, fmt: str = "png") -> bytes:
    """Azimuth of the OSP run beside the native delay-1 run (and the delay-0 run dashed); the
    difference to each below, each on its own scale."""
    from azimuthsim.plots.common import figure_bytes, new_figure

    fig = new_figure((9.0, 8.0))
    top, mid, bottom = fig.subplots(3, 1, sharex=True, height_ratios=(2.2, 1, 1))
    d_engine = azimuth_difference_rad(osp, engine.run)
    d_scheme = azimuth_difference_rad(osp, scheme.run)
    # the OSP run wide and pale, the native delay-1 run drawn over it
    top.plot(osp.time_s, units.rad_to_deg(osp.azimuth_rad), color="C0", lw=6.0, alpha=0.4,
             label="OSP two-rate run (libcosim, OspSystemStructure.xml)")
    top.plot(engine.run.time_s, units.rad_to_deg(engine.run.azimuth_rad), color="black",
             lw=1.4, label=engine.label)
    top.plot(scheme.run.time_s, units.rad_to_deg(scheme.run.azimuth_rad), color="C3",
             lw=1.4, ls="--", label=scheme.label)
    top.plot(engine.run.time_s, units.rad_to_deg(engine.run.setpoint_rad), color="grey",
             lw=0.8, label="setpoint")
    top.set_ylabel("azimuth [deg]")
    top.set_title(title)
    top.legend(fontsize=8, loc="lower right")
    top.grid(alpha=0.3)

    mid.plot(osp.time_s, units.rad_to_deg(d_engine), color="black", lw=1.2,
             label=f"OSP - {engine.label}: max {_max_abs_deg(d_engine):.3g} deg")
    _bound_lines(mid)
    mid.set_ylim(-2.0 * ISSUE_BOUND_DEG, 2.0 * ISSUE_BOUND_DEG)
    mid.set_ylabel("OSP - native\ndelay 1 [deg]")
    mid.legend(fontsize=8, loc="upper right")
    mid.grid(alpha=0.3)

    i = int(np.argmax(np.abs(d_scheme)))
    bottom.plot(osp.time_s, units.rad_to_deg(d_scheme), color="C3", lw=1.2, ls="--",
                label=f"OSP - {scheme.label}: max {_max_abs_deg(d_scheme):.4g} deg "
                      f"at {osp.time_s[i]:g} s")
    for times, who, ls in ((gain_switch_times_s(scheme.run, p), "native delay 0", ":"),
                           (gain_switch_times_s(engine.run, p), "OSP = native delay 1", "-.")):
        for j, t in enumerate(times):
            bottom.axvline(t, color="grey", lw=0.8, ls=ls,
                           label=f"gain set changes (eq. 12), {who}" if j == 0 else None)
    _bound_lines(bottom)
    lo = min(float(np.min(units.rad_to_deg(d_scheme))), -ISSUE_BOUND_DEG)
    hi = max(float(np.max(units.rad_to_deg(d_scheme))), ISSUE_BOUND_DEG)
    bottom.set_ylim(lo - 0.1 * (hi - lo), hi + 0.9 * (hi - lo))  # headroom for the legend
    bottom.set_ylabel("OSP - native\ndelay 0 [deg]")
    bottom.set_xlabel("time [s]")
    bottom.legend(fontsize=8, loc="upper left")
    bottom.grid(alpha=0.3)
    return figure_bytes(fig, fmt)


def _fmpy_figure(native: NativeCase, runs: tuple[FmuRun, ...], title: str,
                 fmt: str = "png") -> bytes:
    from azimuthsim.plots.common import figure_bytes, new_figure

    fig = new_figure((9.0, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    for r, (ls, lw, alpha) in zip(runs, (("-", 5.0, 0.4), ("none", 0.0, 1.0)), strict=False):
        marker = "o" if ls == "none" else None
        top.plot(r.time_s, units.rad_to_deg(r.azimuth_rad), ls=ls, lw=lw, alpha=alpha,
                 marker=marker, ms=3, label=r.host)
        d = azimuth_difference_rad(r, native.run)
        bottom.plot(r.time_s, units.rad_to_deg(d), ls=ls if ls != "none" else ":",
                    lw=max(lw / 3, 1.0), marker=marker, ms=3,
                    label=f"{r.host}: max {_max_abs_deg(d):.3g} deg")
    top.plot(native.run.time_s, units.rad_to_deg(native.run.azimuth_rad), color="black",
             lw=1.4, label=native.label)  # over the 0.01 s run, drawn wide and pale
    top.plot(native.run.time_s, units.rad_to_deg(native.run.setpoint_rad), color="grey",
             lw=0.8, label="setpoint")
    top.set_ylabel("azimuth [deg]")
    top.set_title(title)
    top.legend(fontsize=8, loc="lower right")
    top.grid(alpha=0.3)
    _bound_lines(bottom)
    bottom.set_ylim(-2.0 * ISSUE_BOUND_DEG, 2.0 * ISSUE_BOUND_DEG)
    bottom.set_ylabel("FMU - native [deg]")
    bottom.set_xlabel("time [s]")
    bottom.legend(fontsize=8, loc="upper right")
    bottom.grid(alpha=0.3)
    return figure_bytes(fig, fmt)
