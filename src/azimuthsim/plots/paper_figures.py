"""The paper's Fig. 5a-j and Fig. 6 drawn from model runs, and a four-panel overview of one run.

Rendering is headless and leaves no global state behind: every figure is a
:class:`matplotlib.figure.Figure` with its own Agg canvas (no pyplot, no figure manager, no
backend switch, so importing this module never changes the backend of a notebook or GUI
session that also uses matplotlib). Each figure (PNG, SVG or PDF: ``fmt``) is written
atomically: it is saved to a hidden temporary file in the target directory and moved over the
target with :func:`os.replace`, so a reader never sees a half-written file and a failure
leaves no stray temporary files. Lines are drawn from thinned copies of the series
(plots.common.thin); peaks and limits are read from every sample.

:func:`write_paper_figures` checks that every run it needs is present, then renders all eleven
figures in memory, and only then writes them: a missing run or a failing plot writes nothing.

All data arrive in SI (see :class:`azimuthsim.cosim.scheduler.SlewingRun`); the conversions to
the paper's units (deg, rpm, L/s, MPa) go through :mod:`azimuthsim.units`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from azimuthsim import units
from azimuthsim.analysis.metrics import settling_time_s, signed_peak
from azimuthsim.cosim.scheduler import SlewingRun
from azimuthsim.errors import InputError
from azimuthsim.io import check_figure_format, write_bytes
from azimuthsim.plots.common import (
    DEFAULT_FORMAT,
    figure_bytes,
    figure_name,
    new_figure,
    plot_thinned,
)
from azimuthsim.scenarios import paper
from azimuthsim.slewing.azimuth_optimizer import shortest_rotation

FIGSIZE_IN = (7.0, 4.0)
OVERVIEW_FIGSIZE_IN = (11.0, 7.0)
DPI = 120
SETTLING_BAND_FRACTION = 0.02  # the 2 % criterion of analysis.metrics.settling_time_s

# Targets the paper plots in each kind of panel (Section 5.2).
AZIMUTH_TARGETS_DEG = (90.0, 175.0, 185.0, 270.0)  # Fig. 5a, 5b
RESPONSE_TARGETS_DEG = (90.0, 180.0, 270.0)  # Fig. 5c-j
FIG6_TARGET_DEG = 180.0

# Paper reference levels (Fig. 5i, 5j).
PAPER_PRESSURE_LIMIT_MPA = 21.0
PAPER_TORQUE_LIMIT_NM = 250.0

FIGURE_STEMS = (*(f"fig5{c}" for c in "abcdefghij"), "fig6")


def figure_names(fmt: str = DEFAULT_FORMAT) -> tuple[str, ...]:
    """The file names of the eleven figures in format ``fmt`` (fig5a.png ... fig6.png)."""
    return tuple(figure_name(stem, fmt) for stem in FIGURE_STEMS)


FIGURE_NAMES = figure_names()

# One colour per target, the same in every figure.
_TARGET_COLOURS = {90.0: "tab:blue", 175.0: "tab:orange", 180.0: "tab:green",
                   185.0: "tab:red", 270.0: "tab:purple"}
_MODE_STYLE = {"sync": ("tab:blue", "-"), "async": ("tab:red", "--")}

Series = Callable[[SlewingRun], np.ndarray]


def _deg(x: np.ndarray) -> np.ndarray:
    return units.rad_to_deg(x)


def _rpm(x: np.ndarray) -> np.ndarray:
    return units.rad_per_s_to_rpm(x)


def _colour(target_deg: float) -> str:
    return _TARGET_COLOURS.get(target_deg, "black")


def _fmt_deg(value: float) -> str:
    return f"{value:g}\N{DEGREE SIGN}".replace("-", "\N{MINUS SIGN}")


def _fmt_num(value: float, digits: int) -> str:
    return f"{value:.{digits}f}".replace("-", "\N{MINUS SIGN}")


# --------------------------------------------------------------------------------------------
# Which runs are needed


def required_run_keys() -> list[str]:
    """The keys of ``runs`` that :func:`write_paper_figures` reads (see ``paper.scenario_key``)."""
    keys: list[str] = []
    for optimize in (False, True):
        for target in sorted({*AZIMUTH_TARGETS_DEG, *RESPONSE_TARGETS_DEG}):
            keys.append(paper.scenario_key(target, optimize, "async"))
    keys.append(paper.scenario_key(FIG6_TARGET_DEG, True, "sync"))
    return keys


def _check_runs(runs: Mapping[str, SlewingRun]) -> None:
    missing = [k for k in required_run_keys() if k not in runs]
    if missing:
        raise InputError(
            f"cannot draw the paper's figures: missing run(s) {', '.join(missing)} "
            f"(write_paper_figures needs {', '.join(required_run_keys())}; "
            "analysis.comparison.run_paper_scenarios builds them); nothing was written"
        )
    for key in required_run_keys():
        _check_run(runs[key], key)


def _check_run(run: SlewingRun, name: str) -> None:
    n = len(run.time_s)
    if n < 2:
        raise InputError(f"run {name} has {n} samples; a figure needs at least 2")
    for field in ("setpoint_rad", "azimuth_rad", "motor_speed_rad_per_s", "slew_rate_rad_per_s",
                  "pump_flow_m3_per_s", "pressure_Pa", "motor_torque_Nm", "swash_fraction",
                  "steering_target_rad"):
        m = len(getattr(run, field))
        if m != n:
            raise InputError(f"run {name}: {field} has {m} samples but time_s has {n}")


# --------------------------------------------------------------------------------------------
# Rendering and atomic writing


def _new_figure(figsize: tuple[float, float] = FIGSIZE_IN) -> Figure:
    return new_figure(figsize, DPI)


def _bytes(fig: Figure, fmt: str) -> bytes:
    return figure_bytes(fig, fmt, DPI)


def _style_axes(ax: Any, ylabel: str, *, xmax: float) -> None:
    ax.set_xlabel("Time (s)")
    ax.set_ylabel(ylabel)
    ax.set_xlim(0.0, xmax)
    ax.grid(True, alpha=0.3)
    ax.axhline(0.0, color="0.6", linewidth=0.6, zorder=0)


def _title(fig_id: str, text: str) -> str:
    """Panel titles as the paper numbers them: Fig. 5(c) ..., Fig. 6 ..."""
    if fig_id[-1].isalpha():
        return f"Fig. {fig_id[:-1]}({fig_id[-1]}) {text}"
    return f"Fig. {fig_id} {text}"


# --------------------------------------------------------------------------------------------
# Fig. 5a, 5b: azimuth response


def _expected_final_deg(run: SlewingRun, target_deg: float, optimize: bool) -> float:
    """Where the paper says the thruster ends: the target, or its shortest-rotation twin."""
    start = float(run.azimuth_rad[0])
    target = units.deg(target_deg)
    final = start + (shortest_rotation(target - start) if optimize else target - start)
    return float(_deg(np.asarray(final)))


def _azimuth_figure(runs: Mapping[str, SlewingRun], optimize: bool) -> Figure:
    fig = _new_figure()
    ax = fig.add_subplot()
    xmax = 0.0
    for target in AZIMUTH_TARGETS_DEG:
        run = runs[paper.scenario_key(target, optimize, "async")]
        colour = _colour(target)
        final_model = float(_deg(run.azimuth_rad[-1:])[0])
        expected = _expected_final_deg(run, target, optimize)
        plot_thinned(ax, run.time_s, _deg(run.azimuth_rad), color=colour, linewidth=1.6,
                label=f"target {_fmt_deg(target)}: final {_fmt_num(final_model, 1)}\N{DEGREE SIGN}")
        ax.axhline(expected, color=colour, linestyle="--", linewidth=0.9, alpha=0.8)
        xmax = max(xmax, float(run.time_s[-1]))
        ax.annotate(_fmt_deg(expected), xy=(1.0, expected), xycoords=("axes fraction", "data"),
                    xytext=(3, 0), textcoords="offset points", va="center", fontsize=8,
                    color=colour)
    _style_axes(ax, "Azimuth (\N{DEGREE SIGN})", xmax=xmax)
    lo, hi = ax.get_ylim()
    step = 90.0
    ax.set_yticks(np.arange(math.floor(lo / step) * step, hi + 1e-9, step))
    which = "with" if optimize else "without"
    ax.set_title(_title("5" + ("b" if optimize else "a"),
                        f"Azimuth response {which} rotary direction optimization"))
    ax.plot([], [], color="0.3", linestyle="--", linewidth=0.9, label="final target (dashed)")
    ax.legend(loc="lower right" if not optimize else "center right", fontsize=8, framealpha=0.9)
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 5c-5j: responses for 90, 180, 270 deg


@dataclass(frozen=True, slots=True)
class _Panel:
    fig_id: str
    title: str
    optimize: bool
    series: Series
    ylabel: str
    unit: str
    digits: int
    limit: float | None = None  # dashed reference at +-limit
    limit_label: str = ""


_PANELS = (
    _Panel("5c", "Rotary (slew) rate without rotary direction optimization", False,
           lambda r: _rpm(r.slew_rate_rad_per_s), "Slew rate (rpm)", "rpm", 2),
    _Panel("5d", "Rotary (slew) rate with rotary direction optimization", True,
           lambda r: _rpm(r.slew_rate_rad_per_s), "Slew rate (rpm)", "rpm", 2),
    _Panel("5e", "Hydraulic motor speed without rotary direction optimization", False,
           lambda r: _rpm(r.motor_speed_rad_per_s), "Motor speed (rpm)", "rpm", 0),
    _Panel("5f", "Hydraulic motor speed with rotary direction optimization", True,
           lambda r: _rpm(r.motor_speed_rad_per_s), "Motor speed (rpm)", "rpm", 0),
    _Panel("5g", "Hydraulic flow without rotary direction optimization", False,
           lambda r: units.m3_per_s_to_l_per_s(r.pump_flow_m3_per_s), "Pump flow (L/s)", "L/s",
           2),
    _Panel("5h", "Hydraulic flow with rotary direction optimization", True,
           lambda r: units.m3_per_s_to_l_per_s(r.pump_flow_m3_per_s), "Pump flow (L/s)", "L/s",
           2),
    _Panel("5i", "Hydraulic pressure without rotary direction optimization", False,
           lambda r: units.pa_to_mpa(r.pressure_Pa), "Pressure (MPa)", "MPa", 1,
           PAPER_PRESSURE_LIMIT_MPA, f"paper: \N{PLUS-MINUS SIGN}{PAPER_PRESSURE_LIMIT_MPA:g} MPa"),
    _Panel("5j", "Output torque of the motors with rotary direction optimization", True,
           lambda r: np.asarray(r.motor_torque_Nm, dtype=float), "Motor torque (N\N{MIDDLE DOT}m)",
           "N\N{MIDDLE DOT}m", 0, PAPER_TORQUE_LIMIT_NM,
           f"paper: \N{PLUS-MINUS SIGN}{PAPER_TORQUE_LIMIT_NM:g} N\N{MIDDLE DOT}m"),
)


def _response_figure(runs: Mapping[str, SlewingRun], panel: _Panel) -> Figure:
    fig = _new_figure()
    ax = fig.add_subplot()
    xmax = 0.0
    show_peak = panel.limit is None  # the limited quantities are read against the limit lines
    for target in RESPONSE_TARGETS_DEG:
        run = runs[paper.scenario_key(target, panel.optimize, "async")]
        y = panel.series(run)
        colour = _colour(target)
        label = f"target {_fmt_deg(target)}"
        if show_peak:
            peak = signed_peak(y)
            i = int(np.argmax(np.abs(y)))
            label += f" (peak {_fmt_num(peak, panel.digits)} {panel.unit})"
            ax.plot([run.time_s[i]], [peak], marker="o", markersize=4, color=colour, zorder=3)
        else:
            hi, lo = float(np.max(y)), float(np.min(y))
            label += (f" (max {_fmt_num(hi, panel.digits)}, min {_fmt_num(lo, panel.digits)} "
                      f"{panel.unit})")
        plot_thinned(ax, run.time_s, y, color=colour, linewidth=1.4, label=label, zorder=2)
        xmax = max(xmax, float(run.time_s[-1]))
    if panel.limit is not None:
        for sign in (1.0, -1.0):
            ax.axhline(sign * panel.limit, color="0.25", linestyle="--", linewidth=0.9,
                       zorder=1, label=panel.limit_label if sign > 0 else None)
        ax.set_ylim(-1.25 * panel.limit, 1.25 * panel.limit)
    _style_axes(ax, panel.ylabel, xmax=xmax)
    ax.set_title(_title(panel.fig_id, panel.title))
    ax.legend(loc="best", fontsize=8, framealpha=0.9)
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 6: synchronous vs asynchronous, 180 deg


def _fig6(runs: Mapping[str, SlewingRun]) -> Figure:
    fig = _new_figure()
    ax = fig.add_subplot()
    target = FIG6_TARGET_DEG
    ref = runs[paper.scenario_key(target, True, "async")]
    final = float(ref.steering_target_rad[-1])
    half_band = SETTLING_BAND_FRACTION * abs(final - float(ref.azimuth_rad[0]))
    final_deg = float(_deg(np.asarray(final)))
    band_deg = float(_deg(np.asarray(half_band)))
    # A zoom on the approach to the target, where the two schemes differ.
    inset = ax.inset_axes((0.52, 0.1, 0.45, 0.45))
    for a in (ax, inset):
        a.axhspan(final_deg - band_deg, final_deg + band_deg, color="0.85", zorder=0,
                  label=f"settling band \N{PLUS-MINUS SIGN}{SETTLING_BAND_FRACTION:.0%} "
                        f"(\N{PLUS-MINUS SIGN}{band_deg:.1f}\N{DEGREE SIGN})")
        a.axhline(final_deg, color="black", linestyle=":", linewidth=0.9,
                  label=f"target {_fmt_deg(target)}")
    settle_times: list[float] = []
    xmax = 0.0
    for mode, name, outer in (("sync", "synchronous", paper.SYNC_PERIOD_S),
                              ("async", "asynchronous", paper.ASYNC_PERIOD_S)):
        run = runs[paper.scenario_key(target, True, mode)]
        colour, style = _MODE_STYLE[mode]
        ts = settling_time_s(run, band_fraction=SETTLING_BAND_FRACTION)
        settle = f"settles at {ts:.1f} s" if math.isfinite(ts) else "does not settle"
        az = _deg(run.azimuth_rad)
        plot_thinned(ax, run.time_s, az, color=colour, linestyle=style, linewidth=1.5,
                     label=f"{name} (outer {outer:g} s, inner {paper.SYNC_PERIOD_S:g} s): "
                           f"{settle}")
        inset.plot(run.time_s, az, color=colour, linestyle=style, linewidth=1.2)  # the zoom:
        # every sample
        if math.isfinite(ts):
            settle_times.append(ts)
            for a in (ax, inset):
                a.axvline(ts, color=colour, linestyle=style, linewidth=0.8, alpha=0.7)
        xmax = max(xmax, float(run.time_s[-1]))
    _style_axes(ax, "Azimuth (\N{DEGREE SIGN})", xmax=xmax)
    centre = max(settle_times) if settle_times else 0.5 * xmax
    inset.set_xlim(max(0.0, centre - 12.0), min(xmax, centre + 8.0))
    inset.set_ylim(final_deg - 4.0 * band_deg, final_deg + 1.5 * band_deg)
    inset.tick_params(labelsize=7)
    inset.grid(True, alpha=0.3)
    inset.set_title("zoom on the settling band", fontsize=7)
    ax.set_title(_title("6", f"Azimuth response to {_fmt_deg(target)}: "
                             "synchronous vs asynchronous"))
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    return fig


# --------------------------------------------------------------------------------------------
# Public API


def paper_figures(runs: Mapping[str, SlewingRun]) -> dict[str, Callable[[], Figure]]:
    """The builders of the eleven figures, keyed by stem (fig5a ... fig6)."""
    _check_runs(runs)
    makers: list[Callable[[], Figure]] = [
        lambda: _azimuth_figure(runs, optimize=False),
        lambda: _azimuth_figure(runs, optimize=True),
        *[(lambda panel=panel: _response_figure(runs, panel)) for panel in _PANELS],
        lambda: _fig6(runs),
    ]
    return dict(zip(FIGURE_STEMS, makers, strict=True))


def render_paper_figures(runs: Mapping[str, SlewingRun],
                         fmt: str = DEFAULT_FORMAT) -> dict[str, bytes]:
    """The eleven figures as ``fmt`` bytes, keyed by file name (fig5a.png ... fig6.png)."""
    check_figure_format(fmt)
    return {figure_name(stem, fmt): _bytes(make(), fmt)
            for stem, make in paper_figures(runs).items()}


def write_paper_figures(runs: Mapping[str, SlewingRun], out_dir: Path,
                        fmt: str = DEFAULT_FORMAT) -> list[Path]:
    """Write fig5a ... fig5j and fig6 (suffix: ``fmt``) into ``out_dir``; return their paths.

    ``runs`` is what :func:`azimuthsim.analysis.comparison.run_paper_scenarios` returns
    (extra keys are ignored). Raises :class:`~azimuthsim.errors.InputError` (a ``ValueError``)
    naming the missing runs before anything is written.
    """
    pngs = render_paper_figures(runs, fmt)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for name, data in pngs.items():
        path = out_dir / name
        write_bytes(path, data)
        paths.append(path)
    return paths


def _ratio(num: np.ndarray, den: np.ndarray) -> float | None:
    """num / den of two proportional series (read where |den| is largest); None if den is 0."""
    i = int(np.argmax(np.abs(den)))
    return float(num[i] / den[i]) if den[i] != 0.0 else None


def _overview_panel(ax: Any, t: np.ndarray, curves: Sequence[tuple[np.ndarray, str, str, str]],
                    ylabel: str, title: str,
                    secondary: tuple[float | None, str] | None = None) -> None:
    """One quantity per axis; ``secondary`` = (factor, label): a right-hand scale for a
    quantity proportional to this one (the same curve read in other units, not drawn again)."""
    for y, label, colour, style in curves:
        plot_thinned(ax, t, y, color=colour, linestyle=style, linewidth=1.3, label=label)
    _style_axes(ax, ylabel, xmax=float(t[-1]))
    ax.set_title(title, fontsize=10)
    if len(curves) > 1:
        ax.legend(loc="best", fontsize=8, framealpha=0.9)
    if secondary is not None and secondary[0] is not None:
        k = secondary[0]
        sec = ax.secondary_yaxis("right", functions=(lambda y: y * k, lambda y: y / k))
        sec.set_ylabel(secondary[1])


def run_figure(run: SlewingRun, title: str) -> Figure:
    """A four-panel overview of one run, one quantity per axis: azimuth with setpoint and
    steering target; slew rate; pressure; pump flow. The motor speed (gear ratio times the
    slew rate), the motor torque (p D_M, eq. 6's drive term) and the swash fraction (flow over
    the full-stroke flow) are proportional to these and are read on the right-hand scales."""
    _check_run(run, "to plot")
    fig = _new_figure(OVERVIEW_FIGSIZE_IN)
    axes = fig.subplots(2, 2, sharex=True)
    t = np.asarray(run.time_s, dtype=float)
    slew, speed = _rpm(run.slew_rate_rad_per_s), _rpm(run.motor_speed_rad_per_s)
    p_mpa = units.pa_to_mpa(run.pressure_Pa)
    torque = np.asarray(run.motor_torque_Nm, dtype=float)
    flow = units.m3_per_s_to_l_per_s(run.pump_flow_m3_per_s)
    swash = 100.0 * np.asarray(run.swash_fraction, dtype=float)
    _overview_panel(axes[0, 0], t, [
        (_deg(run.azimuth_rad), "azimuth", "tab:blue", "-"),
        (_deg(run.setpoint_rad), "setpoint", "black", "--"),
        (_deg(run.steering_target_rad), "steering target", "tab:orange", ":"),
    ], "Azimuth (\N{DEGREE SIGN})", "Azimuth")
    _overview_panel(axes[0, 1], t, [(slew, "slew rate", "tab:blue", "-")], "Slew rate (rpm)",
                    "Slew rate (right: motor speed)",
                    (_ratio(speed, slew), "Motor speed (rpm)"))
    _overview_panel(axes[1, 0], t, [(p_mpa, "pressure", "tab:blue", "-")], "Pressure (MPa)",
                    "Pressure (right: motor torque)",
                    (_ratio(torque, p_mpa), "Motor torque (N\N{MIDDLE DOT}m)"))
    _overview_panel(axes[1, 1], t, [(flow, "pump flow", "tab:blue", "-")], "Pump flow (L/s)",
                    "Pump flow (right: swash)",
                    (_ratio(swash, flow), "Swash (% of full stroke)"))
    for ax in axes[0, :]:
        ax.set_xlabel("")
    fig.suptitle(title)
    return fig


def write_run_figure(run: SlewingRun, path: Path, title: str, fmt: str | None = None) -> Path:
    """The overview of one run (:func:`run_figure`) written atomically to ``path`` as ``fmt``
    (png, svg or pdf; default: the one ``path``'s suffix names); returns the path."""
    path = Path(path)
    fmt = check_figure_format(path.suffix[1:].lower() if fmt is None else fmt)
    fig = run_figure(run, title)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(path, _bytes(fig, fmt))
    return path
