"""The linear-model report (`azimuthsim linear`): transfer functions, poles, a Bode plot and a
small step of the linear loop against the nonlinear ``simulate_step``, written to a folder.

The model is :mod:`azimuthsim.analysis.linear`; this module only runs it beside the nonlinear
plant and writes the figures and the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from azimuthsim.analysis.linear import (
    DEFAULT_DURATION_S,
    INNER_PERIOD_S,
    OUTER_PERIOD_S,
    Floats,
    closed_loop_poles,
    complex_text,
    hydraulic_mode,
    linear_step_response,
    motor_angle_per_swash,
    poles,
    pressure_per_swash,
    speed_per_swash,
    tf_text,
    without_coulomb_friction,
)
from azimuthsim.cosim.scheduler import SlewingRun, StepScenario, simulate_step
from azimuthsim.errors import InputError
from azimuthsim.io import check_figure_format, write_bytes, write_csv
from azimuthsim.params.schema import SlewingParams
from azimuthsim.plots.common import DEFAULT_FORMAT, figure_bytes, new_figure
from azimuthsim.slewing.azimuth_optimizer import shortest_rotation
from azimuthsim.slewing.stability import hydraulic_natural_frequency_rad_per_s


@dataclass(frozen=True, slots=True)
class LimitCheck:
    """Peaks of the nonlinear runs against the plant's limits (fractions of each limit)."""

    peak_pressure_Pa: float
    pressure_limit_Pa: float
    peak_pump_flow_m3_per_s: float
    flow_limit_m3_per_s: float
    peak_swash_command_rad: float
    swash_limit_rad: float

    @property
    def reached(self) -> bool:
        margin = 1.0 - 1e-9
        return (self.peak_pressure_Pa >= margin * self.pressure_limit_Pa
                or self.peak_pump_flow_m3_per_s >= margin * self.flow_limit_m3_per_s
                or self.peak_swash_command_rad >= margin * self.swash_limit_rad)


@dataclass(frozen=True, slots=True)
class LinearReport:
    """Linear model of one parameter set and its small-step check against the nonlinear plant."""

    params_name: str
    step_deg: float
    duration_s: float
    pressure_tf_eq9: str  # p/alpha, Pa/rad, C_t dropped (eq. 9)
    motor_angle_tf_eq8: str  # theta_M/alpha, rad/rad, C_t kept (eq. 8)
    poles_eq9_per_s: tuple[complex, ...]
    poles_eq8_per_s: tuple[complex, ...]
    natural_frequency_rad_per_s: float  # w_h of eq. (9)
    numerics_natural_frequency_rad_per_s: float  # analysis.numerics, for comparison
    damping_ratio: float  # zeta of eq. (9)
    natural_frequency_eq8_rad_per_s: float
    damping_ratio_eq8: float
    closed_loop_poles_per_s: tuple[complex, ...]  # s-equivalents of the 100 Hz ZOH loop
    coulomb_friction_coefficient: float
    max_difference_deg: float  # |nonlinear - linear|, nonlinear with the set's C_f
    max_difference_no_coulomb_deg: float  # |nonlinear - linear|, nonlinear with C_f = 0
    final_linear_azimuth_deg: float
    limits: LimitCheck
    bode_png: Path  # the Bode figure (its suffix: the format, .png by default)
    comparison_png: Path  # linear vs nonlinear figure (suffix: the format)
    comparison_csv: Path

    @property
    def limits_reached(self) -> bool:
        return self.limits.reached

    def to_text(self) -> str:
        lim = self.limits
        poles9 = ", ".join(complex_text(z) for z in self.poles_eq9_per_s)
        poles8 = ", ".join(complex_text(z) for z in self.poles_eq8_per_s)
        cl = ", ".join(complex_text(z) for z in self.closed_loop_poles_per_s)
        state = "REACHED: the linear check is not valid" if lim.reached else "not reached"
        return "\n".join([
            f"Linear model of {self.params_name}",
            f"  eq. (9)  p/alpha       = {self.pressure_tf_eq9}  [Pa/rad]",
            f"  eq. (8)  theta_M/alpha = {self.motor_angle_tf_eq8}  [rad/rad] (leakage C_t kept)",
            f"  eq. (9) hydraulic poles: {poles9} 1/s; w_h = {self.natural_frequency_rad_per_s:.6g}"
            f" rad/s (numerics: {self.numerics_natural_frequency_rad_per_s:.6g}),"
            f" zeta = {self.damping_ratio:.4g}",
            f"  eq. (8) hydraulic poles: {poles8} 1/s; w_n = "
            f"{self.natural_frequency_eq8_rad_per_s:.6g} rad/s,"
            f" zeta = {self.damping_ratio_eq8:.4g}",
            f"  closed loop (PD near gains, 100 Hz ZOH, swash lag), s = ln z / T: {cl} 1/s",
            f"  {self.step_deg:g} deg step over {self.duration_s:g} s (linear final "
            f"{self.final_linear_azimuth_deg:.6g} deg): max |nonlinear - linear| = "
            f"{self.max_difference_deg:.3g} deg with C_f = {self.coulomb_friction_coefficient:g},"
            f" {self.max_difference_no_coulomb_deg:.3g} deg with C_f = 0",
            f"  limits {state}: peak |p| {lim.peak_pressure_Pa / 1e6:.4g} of "
            f"{lim.pressure_limit_Pa / 1e6:.4g} MPa, peak |Q_p| "
            f"{lim.peak_pump_flow_m3_per_s * 1e3:.4g} of {lim.flow_limit_m3_per_s * 1e3:.4g} L/s,"
            f" peak |alpha_d| {math.degrees(lim.peak_swash_command_rad):.4g} of "
            f"{math.degrees(lim.swash_limit_rad):.4g} deg",
            f"  wrote {self.bode_png}, {self.comparison_png}, {self.comparison_csv}",
        ])


def _scenario(step_rad: float, duration_s: float) -> StepScenario:
    return StepScenario(
        target_rad=step_rad, duration_s=duration_s, initial_azimuth_rad=0.0, optimize=True,
        outer_period_s=OUTER_PERIOD_S, inner_period_s=INNER_PERIOD_S,
    )


def _limit_check(p: SlewingParams, runs: tuple[SlewingRun, ...]) -> LimitCheck:
    return LimitCheck(
        peak_pressure_Pa=max(float(np.max(np.abs(r.pressure_Pa))) for r in runs),
        pressure_limit_Pa=p.circuit.pressure_limit_Pa,
        peak_pump_flow_m3_per_s=max(float(np.max(np.abs(r.pump_flow_m3_per_s))) for r in runs),
        flow_limit_m3_per_s=p.pump.flow_limit_m3_per_s,
        peak_swash_command_rad=max(float(np.max(np.abs(r.swash_command_rad))) for r in runs),
        swash_limit_rad=p.pump.swash_limit_rad,
    )


def _write_bode(p: SlewingParams, path: Path, w_h: float, fmt: str) -> None:
    omega = np.logspace(math.log10(w_h) - 3.0, math.log10(w_h) + 2.0, 800)
    nyquist = math.pi / INNER_PERIOD_S
    fig = new_figure((7.5, 6.5))
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for leak, style in ((True, "-"), (False, "--")):
        tf = speed_per_swash(p, leakage=leak)
        h = np.asarray(tf(1j * omega), dtype=np.complex128)
        label = "eq. (8), with leakage C_t" if leak else "eq. (9), C_t = 0"
        ax_m.semilogx(omega, 20.0 * np.log10(np.abs(h)), style, label=label)
        ax_p.semilogx(omega, np.degrees(np.unwrap(np.angle(h))), style, label=label)
    for ax in (ax_m, ax_p):
        ax.axvline(w_h, color="grey", lw=0.8, ls=":")
        if omega[0] < nyquist < omega[-1]:
            ax.axvline(nyquist, color="red", lw=0.8, ls=":")
        ax.grid(True, which="both", alpha=0.3)
    ax_m.set_ylabel("|omega_M / alpha| [dB re 1 (rad/s)/rad]")
    ax_p.set_ylabel("phase of omega_M / alpha [deg]")
    ax_p.set_xlabel("angular frequency omega [rad/s]")
    ax_m.set_title(f"{p.name}: motor speed per swash angle; w_h = {w_h:.4g} rad/s (grey),"
                   f" Nyquist of the 100 Hz loop (red)", fontsize=9)
    ax_m.legend(fontsize=8)
    write_bytes(path, figure_bytes(fig, fmt))


def _write_comparison_png(
    p: SlewingParams, path: Path, t: Floats, lin_deg: Floats, nl_deg: Floats, nl0_deg: Floats,
    fmt: str,
) -> None:
    fig = new_figure((7.5, 6.5))
    ax, ax_d = fig.subplots(2, 1, sharex=True)
    cf = p.motor.coulomb_friction_coefficient
    ax.plot(t, lin_deg, label="linear (eqs. 8, 16, 11; 100 Hz ZOH)")
    ax.plot(t, nl_deg, "--", label=f"nonlinear, C_f = {cf:g}")
    ax.plot(t, nl0_deg, ":", label="nonlinear, C_f = 0")
    ax.set_ylabel("azimuth [deg]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax_d.plot(t, nl_deg - lin_deg, label=f"C_f = {cf:g}")
    ax_d.plot(t, nl0_deg - lin_deg, label="C_f = 0")
    ax_d.set_ylabel("nonlinear - linear [deg]")
    ax_d.set_xlabel("time [s]")
    ax_d.legend(fontsize=8)
    ax_d.grid(True, alpha=0.3)
    ax.set_title(f"{p.name}: azimuth step, linear vs nonlinear", fontsize=9)
    write_bytes(path, figure_bytes(fig, fmt))


def _write_comparison_csv(
    path: Path, t: Floats, lin_deg: Floats, nl_deg: Floats, nl0_deg: Floats
) -> None:
    write_csv(path, {"time_s": t, "linear_azimuth_deg": lin_deg,
                     "nonlinear_azimuth_deg": nl_deg, "nonlinear_no_coulomb_azimuth_deg": nl0_deg})


def linear_report(
    p: SlewingParams, out_dir: Path, *, step_deg: float = 1.0,
    duration_s: float = DEFAULT_DURATION_S, fmt: str = DEFAULT_FORMAT,
) -> LinearReport:
    """Transfer functions, poles, Bode plot, and a small step: linear loop vs ``simulate_step``.

    Writes ``bode.png``, ``linear_vs_nonlinear.png`` and ``linear_vs_nonlinear.csv`` (columns
    time_s, linear_azimuth_deg, nonlinear_azimuth_deg, nonlinear_no_coulomb_azimuth_deg) into
    ``out_dir`` (created if missing), each atomically; the figures as ``fmt`` (png, svg or
    pdf: bode.svg, ...). The nonlinear runs use the scheduler's
    asynchronous rates (outer 1 s, inner 0.01 s, optimize on), with the set's C_f and with C_f = 0.
    The report says whether any pressure, flow or swash limit was reached (then the linear model
    does not apply: choose a smaller step).
    """
    if isinstance(step_deg, bool) or not isinstance(step_deg, int | float) or not math.isfinite(
            step_deg) or step_deg == 0.0:
        raise InputError(f"step must be a finite, non-zero number of degrees, got {step_deg!r}")
    step_rad = math.radians(step_deg)
    if abs(shortest_rotation(step_rad)) > p.controller.schedule_threshold_rad:
        raise InputError(
            f"a {step_deg:g} deg step uses the far gains of eq. (12); the linear check is for "
            f"small steps (|step| <= {math.degrees(p.controller.schedule_threshold_rad):g} deg)"
        )
    scenario = _scenario(step_rad, duration_s)  # validates the duration
    check_figure_format(fmt)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    w_h_numerics = hydraulic_natural_frequency_rad_per_s(p)
    mode9 = hydraulic_mode(p, leakage=False)
    mode8 = hydraulic_mode(p, leakage=True)

    t, lin = linear_step_response(p, step_rad, duration_s)
    run = simulate_step(p, scenario)
    run0 = simulate_step(without_coulomb_friction(p), scenario)
    if run.time_s.shape != t.shape or not np.allclose(run.time_s, t, rtol=0.0, atol=1e-9):
        raise RuntimeError("linear and nonlinear time bases differ")  # pragma: no cover
    lin_deg = np.degrees(lin)
    nl_deg = np.degrees(run.azimuth_rad)
    nl0_deg = np.degrees(run0.azimuth_rad)

    bode_png = out_dir / f"bode.{fmt}"
    comparison_png = out_dir / f"linear_vs_nonlinear.{fmt}"
    comparison_csv = out_dir / "linear_vs_nonlinear.csv"
    _write_bode(p, bode_png, mode9.natural_frequency_rad_per_s, fmt)
    _write_comparison_png(p, comparison_png, t, lin_deg, nl_deg, nl0_deg, fmt)
    _write_comparison_csv(comparison_csv, t, lin_deg, nl_deg, nl0_deg)

    return LinearReport(
        params_name=p.name,
        step_deg=float(step_deg),
        duration_s=float(duration_s),
        pressure_tf_eq9=tf_text(pressure_per_swash(p, leakage=False)),
        motor_angle_tf_eq8=tf_text(motor_angle_per_swash(p, leakage=True)),
        poles_eq9_per_s=tuple(complex(z) for z in poles(p, leakage=False)),
        poles_eq8_per_s=tuple(complex(z) for z in poles(p, leakage=True)),
        natural_frequency_rad_per_s=mode9.natural_frequency_rad_per_s,
        numerics_natural_frequency_rad_per_s=w_h_numerics,
        damping_ratio=mode9.damping_ratio,
        natural_frequency_eq8_rad_per_s=mode8.natural_frequency_rad_per_s,
        damping_ratio_eq8=mode8.damping_ratio,
        closed_loop_poles_per_s=tuple(complex(z) for z in closed_loop_poles(p)),
        coulomb_friction_coefficient=p.motor.coulomb_friction_coefficient,
        max_difference_deg=float(np.max(np.abs(nl_deg - lin_deg))),
        max_difference_no_coulomb_deg=float(np.max(np.abs(nl0_deg - lin_deg))),
        final_linear_azimuth_deg=float(lin_deg[-1]),
        limits=_limit_check(p, (run, run0)),
        bode_png=bode_png,
        comparison_png=comparison_png,
        comparison_csv=comparison_csv,
    )
