"""The FMUs' FMI 2.0 co-simulation state machine, driven through fmpy's low-level API.

Every FMI call is made on ``fmpy.fmi2.FMU2Slave`` (``hosts.fmpy_instance`` only adds a logger
that lives as long as the process) and its status is checked: fmpy raises ``FMICallException``
for a status above fmi2Warning (``.status`` 2 = fmi2Discard, 3 = fmi2Error, 4 = fmi2Fatal) and
returns the status otherwise. pythonfmu 0.7 gives a Python slave fmi2OK, fmi2Discard (from
``fmi2DoStep``) and fmi2Fatal only (tests/test_fmu.py's probe), so where FMI would have the FMU
return fmi2Error the instance enters its error state instead: the call returns fmi2OK, is
ignored, the reason is logged with status error and every later ``fmi2DoStep`` returns
fmi2Discard (docs/fmu.md, "Errors").
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from azimuthsim.errors import TimingError
from azimuthsim.fmu import hosts
from azimuthsim.fmu.core import INT64_MAX_NS, MAX_PERIODS_PER_STEP, whole_steps
from test_fmu import FMI2_DISCARD, built_fmus

FMI2_OK = 0
LOG_ERROR = 3  # the status the FMUs log their refusals with
T_IN = 0.01  # the thruster's inner period (paper set); the controller's outer period is 1 s
THRUSTER_OUTPUTS = ("azimuth_rad", "slew_rate_rad_per_s", "motor_angle_rad",
                    "motor_speed_rad_per_s", "pump_flow_m3_per_s", "pressure_Pa",
                    "motor_torque_Nm", "swash_angle_rad")
CONTROLLER_OUTPUTS = ("motor_angle_target_rad", "kp_rad_per_rad", "kd_rad_s_per_rad",
                      "delta_beta_rad")
OUTPUTS = {"thruster": THRUSTER_OUTPUTS, "controller": CONTROLLER_OUTPUTS}
STEP = {"thruster": T_IN, "controller": 1.0}
_NAMES = itertools.count()


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return built_fmus(tmp_path_factory)


class Slave:
    """One FMU instance: FMI calls by variable name, each returning its status."""

    def __init__(self, inst: hosts.FmpyInstance, name: str) -> None:
        self.inst = inst
        self.fmu = inst.fmu
        self.name = name
        self._log_start = len(hosts.fmpy_messages())

    def call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> int:
        from fmpy.fmi1 import FMICallException

        try:
            status = fn(*args, **kwargs)
        except FMICallException as exc:
            return int(exc.status)
        return FMI2_OK if status is None else int(status)

    def set(self, name: str, value: float | int | bool) -> int:
        v = self.inst.variables[name]
        setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                  "Boolean": self.fmu.setBoolean}[v.type]
        return self.call(setter, [v.valueReference], [value])

    def get(self, name: str) -> float:
        v = self.inst.variables[name]
        getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                  "Boolean": self.fmu.getBoolean}[v.type]
        return float(getter([v.valueReference])[0])

    def outputs(self, kind: str) -> list[float]:
        return [self.get(n) for n in OUTPUTS[kind]]

    def setup(self, start_time_s: float = 0.0) -> int:
        return self.call(self.fmu.setupExperiment, startTime=start_time_s)

    def enter(self) -> int:
        return self.call(self.fmu.enterInitializationMode)

    def exit(self) -> int:
        return self.call(self.fmu.exitInitializationMode)

    def initialize(self, start_time_s: float = 0.0) -> None:
        assert (self.setup(start_time_s), self.enter(), self.exit()) == (FMI2_OK,) * 3

    def step(self, t_s: float, h_s: float) -> int:
        return self.call(self.fmu.doStep, currentCommunicationPoint=t_s,
                         communicationStepSize=h_s)

    def errors(self) -> list[str]:
        """What this instance logged with status error so far."""
        return [m for name, status, m in hosts.fmpy_messages()[self._log_start:]
                if name == self.name and status == LOG_ERROR]

    def error_text(self) -> str:
        return "\n".join(self.errors())


@contextmanager
def slave(fmus: dict[str, Path], kind: str,
          values: dict[str, float | int | bool] | None = None) -> Iterator[Slave]:
    """A fresh instance of ``kind`` with ``values`` set right after fmi2Instantiate."""
    name = f"{kind}-{next(_NAMES)}"
    with hosts.fmpy_instance(fmus[kind], name) as inst:
        s = Slave(inst, name)
        for key, value in (values or {}).items():
            assert s.set(key, value) == FMI2_OK
        yield s


def assert_one_line(text: str, *parts: str) -> None:
    assert text and "\n" not in text, text
    for part in parts:
        assert part in text, (part, text)


def assert_in_error_state(s: Slave, kind: str, t_s: float) -> None:
    """Every later step is refused, the outputs still read, and each refusal is logged."""
    before = s.outputs(kind)
    for _ in range(2):
        n_logged = len(s.errors())
        assert s.step(t_s, STEP[kind]) == FMI2_DISCARD
        assert "error state" in s.errors()[-1] and len(s.errors()) == n_logged + 1
    assert s.outputs(kind) == before


# --------------------------------------------------------------------------- non-finite inputs

BAD_NUMBERS = (math.nan, math.inf, -math.inf)


@pytest.mark.parametrize("external", [False, True])
@pytest.mark.parametrize(("name", "unit"), [
    ("azimuth_setpoint_rad", "rad"), ("load_torque_Nm", "N*m"), ("motor_angle_target_rad", "rad"),
    ("kp_rad_per_rad", "rad/rad"), ("kd_rad_s_per_rad", "rad*s/rad")])
def test_thruster_refuses_a_non_finite_input_and_stays_usable(
    fmus: dict[str, Path], name: str, unit: str, external: bool
) -> None:
    """Every real input, used in this mode or not: NaN and +/-inf are fmi2Discard with nothing
    changed; with the input corrected the same step is accepted."""
    good = {"azimuth_setpoint_rad": 1.0, "load_torque_Nm": 0.0, "motor_angle_target_rad": 100.0,
            "kp_rad_per_rad": 0.01, "kd_rad_s_per_rad": 0.001}
    with slave(fmus, "thruster", {"external_outer_loop": external, **good}) as s:
        s.initialize()
        assert s.step(0.0, 0.1) == FMI2_OK
        before = s.outputs("thruster")
        for bad in BAD_NUMBERS:
            assert s.set(name, bad) == FMI2_OK  # pythonfmu: a setter cannot refuse
            assert s.step(0.1, 0.1) == FMI2_DISCARD
            assert s.outputs("thruster") == before
            assert_one_line(s.errors()[-1], f"{name} = {bad!r} {unit}", "finite")
        assert s.set(name, good[name]) == FMI2_OK
        assert s.step(0.1, 0.1) == FMI2_OK
        assert s.outputs("thruster") != before
        assert s.step(0.2, 0.1) == FMI2_OK


@pytest.mark.parametrize(("name", "good"), [("azimuth_setpoint_rad", 1.0),
                                            ("motor_angle_rad", 300.0)])
def test_controller_refuses_a_non_finite_input_and_keeps_its_last_outputs(
    fmus: dict[str, Path], name: str, good: float
) -> None:
    """The audit's case: NaN/inf stepped with fmi2OK and read NaN. Now the set is logged, the
    outputs keep the command of the last accepted inputs, the step is fmi2Discard and a
    corrected input is stepped normally."""
    with slave(fmus, "controller", {"azimuth_setpoint_rad": 2.0}) as s:
        s.initialize()
        assert s.step(0.0, 1.0) == FMI2_OK
        before = s.outputs("controller")
        assert all(math.isfinite(v) for v in before)
        for bad in BAD_NUMBERS:
            assert s.set(name, bad) == FMI2_OK
            assert_one_line(s.errors()[-1], f"{name} = {bad!r} rad", "finite",
                            "outputs keep their last values")
            assert s.outputs("controller") == before
            assert s.step(1.0, 1.0) == FMI2_DISCARD
            assert_one_line(s.errors()[-1], "step at t = 1.0 s refused", f"{name} = {bad!r}")
            assert s.outputs("controller") == before
        assert s.set(name, good) == FMI2_OK
        after = s.outputs("controller")
        assert after != before and all(math.isfinite(v) for v in after)
        assert s.step(1.0, 1.0) == FMI2_OK
        assert s.step(2.0, 1.0) == FMI2_OK


def test_controller_refuses_inputs_whose_command_is_not_finite(fmus: dict[str, Path]) -> None:
    """Finite but huge: without the optimizer, k * (theta_d - theta_M / k) overflows."""
    with slave(fmus, "controller", {"optimize": False}) as s:
        s.initialize()
        before = s.outputs("controller")
        assert s.set("azimuth_setpoint_rad", 1e308) == FMI2_OK
        assert_one_line(s.errors()[-1], "non-finite command", "azimuth_setpoint_rad = 1e+308")
        assert s.outputs("controller") == before
        assert s.step(0.0, 1.0) == FMI2_DISCARD
        assert s.set("azimuth_setpoint_rad", 1.0) == FMI2_OK
        assert s.step(0.0, 1.0) == FMI2_OK


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(("kind", "name", "value"), [
    ("thruster", "motor.gear_ratio", 2.0),
    ("thruster", "motor.motors_installed", 4),
    ("thruster", "inner_period_s", 0.02),
    ("thruster", "initial_azimuth_rad", 1.0),
    ("thruster", "external_outer_loop", True),
    ("controller", "motor.gear_ratio", 2.0),
    ("controller", "outer_period_s", 2.0),
    ("controller", "optimize", False),
])
def test_a_fixed_parameter_set_after_initialization_is_an_error(
    fmus: dict[str, Path], kind: str, name: str, value: float | int | bool
) -> None:
    """The audit's case: fmi2OK and silently ignored. fmi2SetXXX cannot return fmi2Error from
    pythonfmu, so the value is ignored, the reason logged and the instance is in the error
    state: every later step is fmi2Discard (a host cannot run on unaware)."""
    with slave(fmus, kind) as s:
        s.initialize()
        assert s.step(0.0, STEP[kind]) == FMI2_OK
        old = s.get(name)
        assert s.set(name, value) == FMI2_OK
        assert s.get(name) == old
        assert_one_line(s.errors()[-1], name, "fixed parameter",
                        "before fmi2ExitInitializationMode", f"{value!r} ignored", "error state")
        assert_in_error_state(s, kind, STEP[kind])


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_parameters_are_taken_until_initialization_mode_ends(fmus: dict[str, Path],
                                                              kind: str) -> None:
    """Set after fmi2Instantiate and in initialization mode: taken, no error, steps run."""
    with slave(fmus, kind, {"motor.gear_ratio": 600.0}) as s:
        assert s.setup() == FMI2_OK and s.enter() == FMI2_OK
        assert s.set("controller.kp_far_rad_per_rad", 2.0) == FMI2_OK
        assert (s.get("motor.gear_ratio"), s.get("controller.kp_far_rad_per_rad")) == (600.0,
                                                                                       2.0)
        assert s.exit() == FMI2_OK
        assert s.step(0.0, STEP[kind]) == FMI2_OK
        assert s.errors() == []


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_setting_an_output_is_an_error(fmus: dict[str, Path], kind: str) -> None:
    name = OUTPUTS[kind][0]
    with slave(fmus, kind) as s:
        s.initialize()
        old = s.get(name)
        assert s.set(name, 5.0) == FMI2_OK
        assert s.get(name) == old
        assert_one_line(s.errors()[-1], name, "is an output", "5.0 ignored", "error state")
        assert_in_error_state(s, kind, 0.0)


# --------------------------------------------------------------------------- call order


def _step_before_exit(s: Slave) -> int:
    assert s.setup() == FMI2_OK and s.enter() == FMI2_OK
    status = s.step(0.0, 0.01)
    assert s.exit() == FMI2_OK
    return status


def _exit_without_enter(s: Slave) -> int:
    assert s.setup() == FMI2_OK
    return s.exit()


def _setup_in_initialization_mode(s: Slave) -> int:
    assert s.setup() == FMI2_OK and s.enter() == FMI2_OK
    status = s.setup()
    assert s.exit() == FMI2_OK
    return status


def _enter_twice(s: Slave) -> int:
    assert s.setup() == FMI2_OK and s.enter() == FMI2_OK
    status = s.enter()
    assert s.exit() == FMI2_OK
    return status


def _exit_twice(s: Slave) -> int:
    s.initialize()
    return s.exit()


@pytest.mark.parametrize(("sequence", "call", "status"), [
    (_step_before_exit, "fmi2DoStep", FMI2_DISCARD),
    (_exit_without_enter, "fmi2ExitInitializationMode", FMI2_OK),
    (_setup_in_initialization_mode, "fmi2SetupExperiment", FMI2_OK),
    (_enter_twice, "fmi2EnterInitializationMode", FMI2_OK),
    (_exit_twice, "fmi2ExitInitializationMode", FMI2_OK),
])
@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_a_call_out_of_order_is_an_error(fmus: dict[str, Path], kind: str,
                                         sequence: Callable[[Slave], int], call: str,
                                         status: int) -> None:
    with slave(fmus, kind) as s:
        assert sequence(s) == status
        assert_one_line(s.errors()[0], call, "is not allowed when the instance is",
                        "error state")
        assert_in_error_state(s, kind, 0.0)


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_calls_after_terminate_are_refused(fmus: dict[str, Path], kind: str) -> None:
    """The audit's case: fmi2DoStep after fmi2Terminate was fmi2OK and advanced. Now it is
    fmi2Discard; sets and the initialization calls are ignored (fmi2OK: pythonfmu); gets
    still answer with the final values (FMI 2.0 allows them after fmi2Terminate)."""
    h = STEP[kind]
    with slave(fmus, kind, {"azimuth_setpoint_rad": 1.0}) as s:
        s.initialize()
        assert s.step(0.0, h) == FMI2_OK
        final = s.outputs(kind)
        assert s.call(s.fmu.terminate) == FMI2_OK
        assert s.errors() == []
        assert s.step(h, h) == FMI2_DISCARD
        assert_one_line(s.errors()[-1], "fmi2DoStep", "after fmi2Terminate")
        assert s.set("azimuth_setpoint_rad", 2.0) == FMI2_OK
        assert s.get("azimuth_setpoint_rad") == 1.0
        assert s.set("motor.gear_ratio", 2.0) == FMI2_OK
        assert s.get("motor.gear_ratio") != 2.0
        for fn in (s.setup, s.enter, s.exit, lambda: s.call(s.fmu.terminate)):
            n_logged = len(s.errors())
            assert fn() == FMI2_OK
            assert len(s.errors()) == n_logged + 1
            assert_one_line(s.errors()[-1], "after fmi2Terminate")
        assert s.step(h, h) == FMI2_DISCARD
        assert s.outputs(kind) == final


def test_a_step_after_terminate_says_so_in_the_error_state_too(fmus: dict[str, Path]) -> None:
    with slave(fmus, "thruster") as s:
        s.initialize()
        assert s.set("motor.gear_ratio", 2.0) == FMI2_OK  # the error state
        assert s.call(s.fmu.terminate) == FMI2_OK
        assert s.step(0.0, T_IN) == FMI2_DISCARD
        assert_one_line(s.errors()[-1], "fmi2DoStep at t = 0.0 s is not allowed after "
                        "fmi2Terminate")


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_reset_leaves_the_error_state(fmus: dict[str, Path], kind: str) -> None:
    """fmi2Reset (pythonfmu makes a new slave object): instantiated again, fresh values."""
    with slave(fmus, kind, {"azimuth_setpoint_rad": 1.0}) as s:
        s.initialize()
        assert s.step(0.0, STEP[kind]) == FMI2_OK
        assert s.set("motor.gear_ratio", 2.0) == FMI2_OK  # the error state
        assert s.step(STEP[kind], STEP[kind]) == FMI2_DISCARD
        assert s.call(s.fmu.reset) == FMI2_OK
        assert s.get("azimuth_setpoint_rad") == 0.0  # the start value again
        assert s.set("azimuth_setpoint_rad", 1.0) == FMI2_OK
        s.initialize()
        assert s.step(0.0, STEP[kind]) == FMI2_OK


# --------------------------------------------------------------------------- refused parameters


def test_refused_parameters_leave_the_thruster_outputs_at_the_last_accepted_values(
    fmus: dict[str, Path]
) -> None:
    """The audit's case: the outputs read NaN. Before initialization ends they are the plant
    at rest for the parameters as set while those are valid, the last accepted ones while they
    are refused; after a refused initialization they stay so (and every step is refused)."""
    with slave(fmus, "thruster") as s:
        assert s.setup() == FMI2_OK and s.enter() == FMI2_OK
        assert s.set("initial_azimuth_rad", 1.0) == FMI2_OK
        at_one = s.outputs("thruster")
        assert at_one[0] == 1.0 and all(math.isfinite(v) for v in at_one)
        assert s.set("circuit.bulk_modulus_Pa", -1.0) == FMI2_OK
        assert s.outputs("thruster") == at_one
        assert s.set("initial_azimuth_rad", math.nan) == FMI2_OK
        assert s.outputs("thruster") == at_one
        assert s.set("initial_azimuth_rad", 1.0) == FMI2_OK
        assert s.exit() == FMI2_OK  # fmi2ExitInitializationMode cannot refuse from pythonfmu
        assert_one_line(s.errors()[-1], "parameters refused", "circuit.bulk_modulus_Pa = -1.0 Pa",
                        "allowed 0 < x <= 1e+11", "error state")
        assert s.outputs("thruster") == at_one
        assert s.step(0.0, T_IN) == FMI2_DISCARD
        assert "circuit.bulk_modulus_Pa = -1.0 Pa" in s.errors()[-1]
        assert s.outputs("thruster") == at_one


def test_valid_parameters_set_in_initialization_mode_show_in_the_outputs(
    fmus: dict[str, Path]
) -> None:
    """The other half of "last accepted": a valid change is shown at once."""
    with slave(fmus, "thruster") as s:
        assert s.setup() == FMI2_OK and s.enter() == FMI2_OK
        assert s.get("motor_angle_rad") == 0.0
        assert s.set("initial_azimuth_rad", 0.5) == FMI2_OK
        assert s.get("azimuth_rad") == 0.5
        assert s.set("motor.gear_ratio", 100.0) == FMI2_OK
        assert s.get("motor_angle_rad") == pytest.approx(50.0, rel=1e-15)
        assert s.exit() == FMI2_OK and s.errors() == []
        assert s.get("motor_angle_rad") == pytest.approx(50.0, rel=1e-15)


def test_refused_parameters_leave_the_controller_outputs_at_the_last_accepted_values(
    fmus: dict[str, Path]
) -> None:
    with slave(fmus, "controller", {"azimuth_setpoint_rad": 2.0}) as s:
        assert s.setup() == FMI2_OK and s.enter() == FMI2_OK
        accepted = s.outputs("controller")
        assert all(math.isfinite(v) for v in accepted)
        assert s.set("controller.kd_far_rad_s_per_rad", -2.0) == FMI2_OK
        assert s.outputs("controller") == accepted
        assert s.exit() == FMI2_OK
        assert_one_line(s.errors()[-1], "controller.kd_far_rad_s_per_rad = -2.0 rad*s/rad")
        assert s.outputs("controller") == accepted
        assert s.step(0.0, 1.0) == FMI2_DISCARD
        assert s.outputs("controller") == accepted


# --------------------------------------------------------------------------- step size limits


def test_the_step_limit_is_counted_in_periods_exactly() -> None:
    """MAX_PERIODS_PER_STEP periods are a step, one more is refused; no step size overflows."""
    period_ns = 10_000_000
    assert whole_steps(10_000.0, period_ns, period_name="inner period",
                       max_periods=MAX_PERIODS_PER_STEP) == MAX_PERIODS_PER_STEP == 1_000_000
    for bad in (10_000.01, 1e5, 1e300, math.inf):
        with pytest.raises(TimingError, match=r"allowed 0 < h <= 10000\.0 s \(1000000 times "
                                              r"the inner period 0\.01 s\)"):
            whole_steps(bad, period_ns, period_name="inner period",
                        max_periods=MAX_PERIODS_PER_STEP)
    with pytest.raises(TimingError, match="int64 nanoseconds"):  # no OverflowError
        whole_steps(1e300, period_ns, period_name="step")


@pytest.mark.parametrize("step_s", [1e300, 1e5, 10_000.01, math.inf])
def test_a_thruster_step_beyond_the_maximum_is_discarded_at_once(fmus: dict[str, Path],
                                                                 step_s: float) -> None:
    """The audit's cases: 1e300 s failed with an OverflowError and every later step was
    refused; 1e5 s (1e7 ticks) blocked the host for minutes; 10000.01 s is one tick more than
    the maximum. Each is fmi2Discard at once, nothing changes, the next normal step runs."""
    with slave(fmus, "thruster", {"azimuth_setpoint_rad": 1.0}) as s:
        s.initialize()
        assert s.step(0.0, T_IN) == FMI2_OK
        before = s.outputs("thruster")
        t0 = time.perf_counter()
        assert s.step(T_IN, step_s) == FMI2_DISCARD
        assert time.perf_counter() - t0 < 1.0
        assert_one_line(s.errors()[-1], f"communication step {step_s!r} s is out of range",
                        "allowed 0 < h <= 10000.0 s", "inner period 0.01 s")
        assert "internal" not in s.error_text()
        assert s.outputs("thruster") == before
        assert s.step(T_IN, T_IN) == FMI2_OK
        assert s.outputs("thruster") != before


def test_the_controller_steps_up_to_the_maximum(fmus: dict[str, Path]) -> None:
    """The controller's step costs nothing per period; the same limit holds for uniformity."""
    with slave(fmus, "controller") as s:
        s.initialize()
        assert s.step(0.0, 1e300) == FMI2_DISCARD
        assert_one_line(s.errors()[-1], "allowed 0 < h <= 1000000.0 s", "outer period 1.0 s")
        assert s.step(0.0, 1_000_001.0) == FMI2_DISCARD
        assert s.step(0.0, 1_000_000.0) == FMI2_OK
        assert s.step(1_000_000.0, 1.0) == FMI2_OK


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_a_step_past_the_int64_nanosecond_clock_is_discarded(fmus: dict[str, Path],
                                                             kind: str) -> None:
    """From t = 9223372036 s (0.85 s below int64 nanoseconds) a 1 s step cannot be counted:
    fmi2Discard; 0.5 s can (thruster; the controller's period is 1 s: none is left)."""
    start = 9_223_372_036.0
    assert start * 1e9 < INT64_MAX_NS < (start + 1.0) * 1e9
    with slave(fmus, kind) as s:
        s.initialize(start)
        assert s.step(start, 1.0) == FMI2_DISCARD
        assert_one_line(s.errors()[-1], "communication step 1.0 s is out of range",
                        "int64 nanoseconds", "9223372036.854776 s")
        assert "internal" not in s.error_text()
        if kind == "thruster":
            assert s.step(start, 0.5) == FMI2_OK


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_a_start_time_beyond_the_clock_is_refused_when_initialization_ends(
    fmus: dict[str, Path], kind: str
) -> None:
    with slave(fmus, kind) as s:
        s.initialize(1e300)
        assert_one_line(s.errors()[-1], "parameters refused", "start time = 1e+300 s is out of "
                        "range", "int64 nanoseconds")
        assert "internal" not in s.error_text()
        assert_in_error_state(s, kind, 1e300)


# --------------------------------------------------------------------------- divergence, bugs


def test_a_diverging_run_puts_the_thruster_in_the_error_state(fmus: dict[str, Path]) -> None:
    """J a million times too small for one RK4 substep per tick: the step that blows up is
    fmi2Discard with scheduler.diagnose's message, the outputs stay at the last accepted
    point and no later step runs."""
    with slave(fmus, "thruster", {"motor.shaft_inertia_kg_m2": 1e-5,
                                  "azimuth_setpoint_rad": math.pi}) as s:
        s.initialize()
        k = 0
        while (status := s.step(k * T_IN, T_IN)) == FMI2_OK:
            k += 1
            last = s.outputs("thruster")
            assert k < 200
        assert status == FMI2_DISCARD and k > 0
        assert "diverged" in s.errors()[-1] and "error state" in s.errors()[-1]
        assert s.outputs("thruster") == last and all(math.isfinite(v) for v in last)
        assert_in_error_state(s, "thruster", k * T_IN)


@pytest.mark.parametrize("where", ["step", "get"])
def test_an_internal_error_is_the_error_state_not_fmi2_fatal(
    fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    """A bug (any exception but the package's own) must not reach pythonfmu, which would
    answer fmi2Fatal and free the slave under the host. The FMU runs in this interpreter, so
    a patched method stands in for the bug."""
    from azimuthsim.fmu import core, slaves

    def bug(*_args: object) -> None:
        raise ZeroDivisionError("a bug")

    with slave(fmus, "thruster") as s:
        s.initialize()
        with monkeypatch.context() as m:
            if where == "step":
                m.setattr(core.ThrusterCore, "step", bug)
                assert s.step(0.0, T_IN) == FMI2_DISCARD
            else:
                m.setattr(slaves.AzimuthThruster, "output", bug)
                assert math.isnan(s.get("azimuth_rad"))  # fmi2OK: pythonfmu's getter status
        assert "internal error" in s.error_text() and "ZeroDivisionError" in s.error_text()
        assert "error state" in s.error_text()
        assert s.step(0.0, T_IN) == FMI2_DISCARD  # the bug is gone, the error state stays
        assert "error state" in s.errors()[-1]
