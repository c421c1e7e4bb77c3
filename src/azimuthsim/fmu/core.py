"""What the two FMUs compute, free of any FMI library (``slaves.py`` wraps it for pythonfmu).

Nothing here is new physics, a new controller or a new loop: a communication step of the
thruster is one call of ``slewing.kernels.step_loop`` (the schedule of ``simulate_step``: eqs.
10-14, 11, 12, then the set's integrator over eqs. 2, 3, 6, 16, 17), and the controller calls
``outer_update``. Only the bookkeeping of an FMU lives here: integer ticks, checking what a host
hands in, and the outputs.

Thruster, one communication step ``[t, t + n T_in)``: ``n`` inner ticks k, each in the order of
the native scheduler (docs/architecture.md, "Tick-by-tick order"):

1. sample the plant, theta_M(t_k), omega_M(t_k);
2. outer loop, only when it runs inside (``external_outer_loop`` false) and k mod N = 0
   (N = T_out / T_in; k counts from the start time, so it runs at the start): eqs. (13), (10),
   (14), (12) on the setpoint input; held;
3. inner loop, every tick: alpha_d from the PD of eq. (11); held;
4. plant from t_k to t_{k+1} with alpha_d, T_L and the healthy-motor count held.

The inputs are those set before the step and are held over it (zero-order hold). With the outer
loop outside, its command (phi*, K_P, K_D) is an input, held the same way. A step that is not a
whole multiple of T_in, that spans more than ``MAX_PERIODS_PER_STEP`` ticks, that would take the
integer-nanosecond clock beyond int64, or that does not start at the FMU's own time, is refused
before anything changes, as is a non-finite or out-of-range input (every input is checked at
every step, whether the mode uses it or not).

Controller: a sampled map. At each communication point its outputs are the outer command for
the inputs set there (``outer_update``), so it "runs" at whatever rate the host samples it;
every communication step must be a whole multiple of ``outer_period_s`` (at most
``MAX_PERIODS_PER_STEP`` of them) and its inputs must be finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from azimuthsim.cosim.scheduler import diagnose, step_loop_config
from azimuthsim.errors import DivergenceError, InputError, TimingError
from azimuthsim.params.schema import SlewingParams
from azimuthsim.slewing.gear import motor_angle_from_azimuth
from azimuthsim.slewing.kernels import step_loop
from azimuthsim.slewing.plant import PlantState, flows, plant_constants
from azimuthsim.slewing.slewing_system import (
    OuterCommand,
    outer_update,
    slewing_outputs,
)
from azimuthsim.timing import NS_PER_S, Clock, seconds_to_ns

_NO_ROWS = np.empty((8, 0))
"""The step loop's record, unused by the FMU (it reports the state at communication points)."""

# A host's communication point may differ from k * T by float rounding (t is a double); 1 us is
# 1e-4 of the 10 ms inner period and 1e7 times the rounding of t = 1e4 s.
TIME_TOLERANCE_NS = 1_000

MAX_PERIODS_PER_STEP = 1_000_000
"""The most periods one communication step may span: inner ticks of the thruster (10 000 s at
T_in = 0.01 s; about half a minute of computing at one RK4 substep per tick), outer periods of the
controller. A longer step is refused (fmi2Discard) instead of blocking the host for minutes."""

INT64_MAX_NS = 2**63 - 1
"""The FMU's time is an integer number of nanoseconds; like libcosim's, it must fit an int64
(|t| <= 9223372036.854775807 s, about 292 years)."""
_INT64_MAX_S = INT64_MAX_NS / NS_PER_S


def time_to_ns(time_s: float, *, name: str) -> int:
    """A communication point in integer nanoseconds (0 and negative start times allowed)."""
    if isinstance(time_s, bool) or not isinstance(time_s, int | float) or not (
            math.isfinite(time_s) and abs(time_s) <= _INT64_MAX_S):
        raise TimingError(f"{name} = {time_s!r} s is out of range: allowed "
                          f"-{_INT64_MAX_S!r} <= t <= {_INT64_MAX_S!r} s (int64 nanoseconds)")
    return round(time_s * NS_PER_S)


def whole_steps(step_s: float, period_ns: int, *, period_name: str,
                max_periods: int | None = None) -> int:
    """How many periods a communication step is; refuses a step that is not a whole multiple.

    The step is compared in integer nanoseconds (timing.seconds_to_ns), never rounded to the
    nearest multiple: 0.015 s with a 0.01 s period is an error, not one or two ticks. With
    ``max_periods``, a step of more periods than that is refused too (before it is converted to
    nanoseconds, so no step size overflows the conversion).
    """
    if max_periods is not None and isinstance(step_s, int | float) and not isinstance(
            step_s, bool) and step_s * NS_PER_S > max_periods * period_ns + 0.5:
        max_s = max_periods * period_ns / NS_PER_S
        raise TimingError(
            f"communication step {step_s!r} s is out of range: allowed 0 < h <= {max_s!r} s "
            f"({max_periods} times the {period_name} {period_ns / NS_PER_S!r} s)"
        )
    if isinstance(step_s, int | float) and not isinstance(step_s, bool) and math.isfinite(
            step_s) and step_s > _INT64_MAX_S:
        raise TimingError(f"communication step {step_s!r} s is out of range: allowed "
                          f"0 < h <= {_INT64_MAX_S!r} s (int64 nanoseconds)")
    step_ns = seconds_to_ns(step_s, name="communication step")
    if step_ns % period_ns != 0:
        raise TimingError(
            f"communication step {step_s!r} s is not a whole multiple of the {period_name} "
            f"{period_ns / NS_PER_S!r} s; the FMU does not round steps"
        )
    return step_ns // period_ns


def check_period(period_s: float, name: str) -> float:
    """A period the integer-nanosecond clock can hold (Clock checks the rest: > 0, whole ns)."""
    if isinstance(period_s, int | float) and not isinstance(period_s, bool) and math.isfinite(
            period_s) and period_s > _INT64_MAX_S:
        raise TimingError(f"{name} = {period_s!r} s is out of range: allowed "
                          f"0 < x <= {_INT64_MAX_S!r} s (int64 nanoseconds)")
    return period_s


def check_end_time(time_ns: int, step_s: float, end_ns: int) -> None:
    """Refuses a step whose end the FMU's int64-nanosecond clock cannot hold."""
    if not -INT64_MAX_NS - 1 <= end_ns <= INT64_MAX_NS:
        raise TimingError(
            f"communication step {step_s!r} s is out of range: it would take the FMU's time "
            f"from {time_ns / NS_PER_S!r} s to {end_ns / NS_PER_S!r} s; allowed "
            f"t + h <= {_INT64_MAX_S!r} s (int64 nanoseconds)"
        )


def check_time(current_time_s: float, expected_ns: int) -> None:
    t_ns = time_to_ns(current_time_s, name="communication point")
    if abs(t_ns - expected_ns) > TIME_TOLERANCE_NS:
        raise TimingError(
            f"communication point {current_time_s!r} s is not the FMU's time "
            f"{expected_ns / NS_PER_S!r} s (steps must follow each other without gaps)"
        )


def check_finite(name: str, value: float, unit: str) -> float:
    """``value`` as a float when it is finite; InputError naming it, its unit and the range."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{name} = {value!r} {unit} is out of range: allowed a finite number "
                         "(NaN and +/-inf are refused)")
    return float(value)


def check_gain(name: str, value: float, unit: str) -> float:
    v = check_finite(name, value, unit)
    if v < 0.0:
        raise InputError(f"{name} = {value!r} {unit} is out of range: allowed 0 <= x (finite)")
    return v


def check_healthy(value: int, p: SlewingParams) -> int:
    n = p.motor.motors_installed
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= n:
        raise InputError(
            f"healthy_motors = {value!r} (-) is out of range: allowed 1 <= x <= {n} "
            "(motor.motors_installed)"
        )
    return value


class ThrusterInputs(NamedTuple):
    """The thruster FMU's inputs, as set before a communication step (held over it)."""

    azimuth_setpoint_rad: float
    load_torque_Nm: float
    healthy_motors: int
    motor_angle_target_rad: float
    kp_rad_per_rad: float
    kd_rad_s_per_rad: float


@dataclass(frozen=True, slots=True)
class ThrusterConfig:
    """What is fixed when the FMU leaves initialization mode."""

    params: SlewingParams
    clock: Clock
    start_ns: int
    initial_azimuth_rad: float
    optimize: bool
    external_outer_loop: bool

    @classmethod
    def create(cls, params: SlewingParams, *, inner_period_s: float, outer_period_s: float,
               start_time_s: float, initial_azimuth_rad: float, optimize: bool,
               external_outer_loop: bool) -> ThrusterConfig:
        """Validate the FMU-only parameters (the physical ones are validated by the schema)."""
        check_period(inner_period_s, "inner_period_s")
        if external_outer_loop:
            # the outer period is the other FMU's business; only T_in has to be valid
            clock = Clock.from_seconds(inner_period_s=inner_period_s,
                                       outer_period_s=inner_period_s)
        else:
            clock = Clock.from_seconds(inner_period_s=inner_period_s,
                                       outer_period_s=check_period(outer_period_s,
                                                                   "outer_period_s"))
        return cls(params, clock, time_to_ns(start_time_s, name="start time"),
                   check_finite("initial_azimuth_rad", initial_azimuth_rad, "rad"),
                   bool(optimize), bool(external_outer_loop))


class ThrusterOutputs(NamedTuple):
    azimuth_rad: float
    slew_rate_rad_per_s: float
    motor_angle_rad: float
    motor_speed_rad_per_s: float
    pump_flow_m3_per_s: float
    pressure_Pa: float
    motor_torque_Nm: float
    swash_angle_rad: float


def thruster_outputs(x: PlantState, p: SlewingParams, healthy_motors: int) -> ThrusterOutputs:
    """The outputs at a communication point from the plant state there (as scheduler's rows)."""
    k = p.motor.gear_ratio
    disp = p.total_displacement_m3_per_rad(healthy_motors)
    f = flows(x.swash_rad, x.pressure_Pa, x.motor_speed_rad_per_s, disp, plant_constants(p))
    d = slewing_outputs(x.motor_angle_rad, x.motor_speed_rad_per_s, x.pressure_Pa, disp, k)
    return ThrusterOutputs(
        azimuth_rad=d.azimuth_rad,
        slew_rate_rad_per_s=d.slew_rate_rad_per_s,
        motor_angle_rad=x.motor_angle_rad,
        motor_speed_rad_per_s=x.motor_speed_rad_per_s,
        pump_flow_m3_per_s=f.pump_delivery_m3_per_s,
        pressure_Pa=x.pressure_Pa,
        motor_torque_Nm=d.motor_torque_Nm,
        swash_angle_rad=x.swash_rad,
    )


def initial_state(p: SlewingParams, initial_azimuth_rad: float) -> PlantState:
    """The plant at rest at the initial azimuth (the scheduler's row 0)."""
    return PlantState(0.0, 0.0, 0.0,
                      motor_angle_from_azimuth(initial_azimuth_rad, p.motor.gear_ratio))


class ThrusterCore:
    """One thruster advanced tick by tick; the state only changes by a whole, accepted step."""

    def __init__(self, config: ThrusterConfig) -> None:
        p = config.params
        self.config = config
        self.constants = plant_constants(p)
        self.tick = 0
        self.state = initial_state(p, config.initial_azimuth_rad)
        # the held outer command (phi*, delta_beta, K_P, K_D) as step_loop keeps it; NaN: none yet
        self.command = np.full(4, math.nan)
        self.healthy_motors = p.motor.motors_installed
        self.diverged: str | None = None

    @property
    def time_ns(self) -> int:
        return self.config.start_ns + self.tick * self.config.clock.inner_period_ns

    def outputs(self) -> ThrusterOutputs:
        return thruster_outputs(self.state, self.config.params, self.healthy_motors)

    def check_inputs(self, u: ThrusterInputs) -> ThrusterInputs:
        """Every input, whether this mode uses it or not: a NaN is a host's error either way."""
        return ThrusterInputs(
            azimuth_setpoint_rad=check_finite("azimuth_setpoint_rad", u.azimuth_setpoint_rad,
                                              "rad"),
            load_torque_Nm=check_finite("load_torque_Nm", u.load_torque_Nm, "N*m"),
            healthy_motors=check_healthy(u.healthy_motors, self.config.params),
            motor_angle_target_rad=check_finite("motor_angle_target_rad",
                                                u.motor_angle_target_rad, "rad"),
            kp_rad_per_rad=check_gain("kp_rad_per_rad", u.kp_rad_per_rad, "rad/rad"),
            kd_rad_s_per_rad=check_gain("kd_rad_s_per_rad", u.kd_rad_s_per_rad, "rad*s/rad"))

    def step(self, current_time_s: float, step_s: float, inputs: ThrusterInputs) -> None:
        """Advance over one communication step; raises (state unchanged) if it is refused."""
        if self.diverged is not None:
            raise DivergenceError(self.diverged)
        cfg = self.config
        clock, p = cfg.clock, cfg.params
        n = whole_steps(step_s, clock.inner_period_ns, period_name="inner period",
                        max_periods=MAX_PERIODS_PER_STEP)
        check_end_time(self.time_ns, step_s, self.time_ns + n * clock.inner_period_ns)
        check_time(current_time_s, self.time_ns)
        u = self.check_inputs(inputs)
        if cfg.external_outer_loop:
            # delta_beta is the controller's output; the inner loop uses phi* and the gains only
            held = np.array([u.motor_angle_target_rad, math.nan, u.kp_rad_per_rad,
                             u.kd_rad_s_per_rad])
        else:
            held = self.command.copy()  # the state changes only by a whole, accepted step
        x = np.array(self.state, dtype=float)
        cfg_loop = step_loop_config(
            p, clock, u.healthy_motors, n_ticks=n, optimize=cfg.optimize,
            load_torque_Nm=u.load_torque_Nm, first_tick=self.tick,
            outer_updates=not cfg.external_outer_loop, record=False)
        stop = step_loop(setpoint_rad=np.full(n + 1, u.azimuth_setpoint_rad), cfg=cfg_loop,
                         c=self.constants, x=x, command=held, out=_NO_ROWS)
        if stop != n:
            t_s = (self.time_ns + (stop + 1) * clock.inner_period_ns) / NS_PER_S
            self.diverged = diagnose(p, PlantState(*(float(v) for v in x)), t_s,
                                     clock.inner_period_s)
            raise DivergenceError(self.diverged)
        self.state = PlantState(*(float(v) for v in x))
        self.command = held
        self.tick += n
        self.healthy_motors = u.healthy_motors


def controller_command(p: SlewingParams, optimize: bool, setpoint_rad: float,
                       motor_angle_rad: float) -> OuterCommand:
    """Eqs. (13), (10), (14), (12) for the controller's inputs at a communication point.

    Raises InputError for a non-finite input, and for finite inputs so large that the command
    is not finite (|theta_M| near 1e308 rad)."""
    c = outer_update(check_finite("azimuth_setpoint_rad", setpoint_rad, "rad"),
                     check_finite("motor_angle_rad", motor_angle_rad, "rad"), optimize, p)
    if not all(math.isfinite(v) for v in (c.motor_angle_target_rad, c.delta_beta_rad,
                                          c.gains.kp_rad_per_rad, c.gains.kd_rad_s_per_rad)):
        raise InputError(f"motor_angle_rad = {motor_angle_rad!r} rad with azimuth_setpoint_rad "
                         f"= {setpoint_rad!r} rad gives a non-finite command: allowed inputs "
                         "whose motor-angle target is a finite number")
    return c


@dataclass(slots=True)
class ControllerCore:
    """The outer loop sampled at the communication points (a multiple of ``outer_period_ns``)."""

    params: SlewingParams
    outer_period_ns: int
    start_ns: int
    optimize: bool
    tick: int = 0

    @classmethod
    def create(cls, params: SlewingParams, *, outer_period_s: float, start_time_s: float,
               optimize: bool) -> ControllerCore:
        return cls(params, seconds_to_ns(check_period(outer_period_s, "outer_period_s"),
                                         name="outer_period_s"),
                   time_to_ns(start_time_s, name="start time"), bool(optimize))

    def command(self, setpoint_rad: float, motor_angle_rad: float) -> OuterCommand:
        return controller_command(self.params, self.optimize, setpoint_rad, motor_angle_rad)

    @property
    def time_ns(self) -> int:
        return self.start_ns + self.tick * self.outer_period_ns

    def step(self, current_time_s: float, step_s: float, setpoint_rad: float,
             motor_angle_rad: float) -> OuterCommand:
        """One communication step; raises (nothing changed) if the step or an input is refused.

        Returns the command for the inputs (the outputs over the step)."""
        n = whole_steps(step_s, self.outer_period_ns, period_name="outer period",
                        max_periods=MAX_PERIODS_PER_STEP)
        check_end_time(self.time_ns, step_s, self.time_ns + n * self.outer_period_ns)
        check_time(current_time_s, self.time_ns)
        c = self.command(setpoint_rad, motor_angle_rad)
        self.tick += n
        return c
