"""FMI 2.0's state machine of the native FMUs, in fmpy and in libcosim.

fmi2Error where the standard has the FMU fail (a call out of order, an output or a fixed
parameter set, refused parameters, a diverged run), after which only getters, fmi2Reset,
fmi2Terminate and fmi2FreeInstance are taken; fmi2Reset brings the instance back to its
instantiated state; fmi2Discard for a step it cannot take (nothing changes; fmi2GetStatus and
fmi2LastSuccessfulTime say so); messages through the host's logger with the declared categories.
In libcosim: a refused step stops the run with the FMU's message, and the execution runs on once
the input is fixed; an error is reported and the process lives on.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.fmu import hosts
from azimuthsim.fmu.native_build import build_native_fmu, find_compiler
from azimuthsim.params import load_params
from azimuthsim.timing import NS_PER_S


def _have_cc() -> bool:
    try:
        find_compiler("linux64")
    except Exception:
        return False
    return sys.platform.startswith("linux")


pytestmark = pytest.mark.skipif(not _have_cc() and os.environ.get("CI") != "true",
                                reason="needs a C compiler on Linux")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("native-states")
    return {k: build_native_fmu(k, "fs3510-paper", out, win64=False, strict=True)
            for k in ("thruster", "controller")}


# ----------------------------------------------------------------------------- libcosim


def _libcosim_thruster(fmu: Path) -> tuple[object, object, int, dict[str, int]]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(round(0.01 * NS_PER_S))
    slave = execution.add_local_slave(CosimLocalSlave(str(fmu), "thruster"))
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(slave)}
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    execution.real_initial_value(slave, refs["azimuth_setpoint_rad"], math.pi)
    return execution, manipulator, slave, refs


def test_libcosim_runs_on_after_a_refused_step(fmus: dict[str, Path]) -> None:
    """A NaN load from t = 1 s: the step is refused (fmi2Discard), libcosim stops with "Step not
    complete"; with the input fixed the execution is stopped and simulated on to 20 s, and the
    thruster is where an uninterrupted run is (the refused step changed nothing)."""
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimObserver import CosimObserver

    execution, manipulator, slave, refs = _libcosim_thruster(fmus["thruster"])
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)  # type: ignore[attr-defined]
    assert execution.simulate_until(1 * NS_PER_S)  # type: ignore[attr-defined]
    manipulator.slave_real_values(slave, [refs["load_torque_Nm"]], [math.nan])  # type: ignore[attr-defined]
    assert not execution.simulate_until(2 * NS_PER_S)  # type: ignore[attr-defined]
    assert "Step not complete" in get_last_error_message()
    assert execution.status().current_time == 1 * NS_PER_S  # type: ignore[attr-defined]
    manipulator.slave_real_values(slave, [refs["load_torque_Nm"]], [0.0])  # type: ignore[attr-defined]
    assert execution.stop()  # type: ignore[attr-defined]
    assert execution.simulate_until(20 * NS_PER_S)  # type: ignore[attr-defined]
    azimuth = observer.last_real_values(slave, [refs["azimuth_rad"]])[0]
    native = simulate_step(load_params("fs3510-paper"),
                           StepScenario(target_rad=math.pi, duration_s=20.0))
    assert azimuth == native.azimuth_rad[-1]


def test_libcosim_reports_a_diverged_run_with_the_fmus_message_and_lives_on(
        fmus: dict[str, Path]) -> None:
    """J a million times too small for one RK4 substep: fmi2Error from fmi2DoStep, libcosim
    reports the FMU's diagnosis; stopped, the execution can be called again and the instance
    refuses (the error state holds until fmi2Reset, which libcosim does not call); a new
    execution in the same process runs."""
    from libcosimpy._internal import get_last_error_message

    execution, _, slave, refs = _libcosim_thruster(fmus["thruster"])
    execution.real_initial_value(slave, refs["motor.shaft_inertia_kg_m2"], 1e-5)  # type: ignore[attr-defined]
    assert not execution.simulate_until(1 * NS_PER_S)  # type: ignore[attr-defined]
    first = get_last_error_message()
    assert "Model error" in first and "the slewing diverged" in first
    assert execution.stop()  # type: ignore[attr-defined]
    assert not execution.simulate_until(2 * NS_PER_S)  # type: ignore[attr-defined]
    assert "error state" in get_last_error_message()
    again = hosts.run_thruster_libcosim(fmus["thruster"], duration_s=2.0,
                                        start_values={"azimuth_setpoint_rad": math.pi})
    assert again.time_s[-1] == pytest.approx(2.0)


def test_libcosim_aborts_on_an_error_during_initialization(fmus: dict[str, Path],
                                                           tmp_path: Path) -> None:
    """Pins a limitation of the host, not of the FMU: libcosim (libcosimpy 0.0.6) ends the
    process ("terminate called after throwing an instance of 'cosim::error'") when an FMU
    answers fmi2Error while it initializes, here fmi2ExitInitializationMode refusing a negative
    bulk modulus set as an initial value. docs/fmu.md says how to keep clear of it (the
    parameter set checked when the FMU is built: ``--params``). If a libcosim release handles
    it, this test fails and the docs can drop the warning."""
    script = textwrap.dedent(f"""
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimSlave import CosimLocalSlave
        log_output_level(CosimLogLevel.ERROR)
        e = CosimExecution.from_step_size(10_000_000)
        s = e.add_local_slave(CosimLocalSlave({str(fmus["thruster"])!r}, "thruster"))
        refs = {{v.name.decode(): v.reference for v in e.slave_variables(s)}}
        e.real_initial_value(s, refs["circuit.bulk_modulus_Pa"], -1.0)
        print("simulated", e.simulate_until(1_000_000_000), flush=True)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert done.returncode != 0 and "simulated" not in done.stdout
    assert "circuit.bulk_modulus_Pa = -1.0 Pa is out of range" in done.stderr
    assert "terminate called" in done.stderr


# ----------------------------------------------------------------------------- fmpy

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
DO_STEP_STATUS, LAST_SUCCESSFUL_TIME = 0, 2


class Raw:
    """One native instance in fmpy, driven through the raw FMI functions (fmpy raises on
    anything above fmi2Warning; the statuses are what is tested here)."""

    def __init__(self, fmu: Path, name: str) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(fmu))
        self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                           modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=name)
        self.s.instantiate(callbacks=hosts._fmpy_callbacks(), loggingOn=False)
        self.c = self.s.component
        self.first = len(hosts.fmpy_messages())

    def call(self, function: str, *args: object) -> int:
        """The FMI function itself (fmpy's wrapper raises above fmi2Warning): its status."""
        return int(self.s._functions[function](self.c, *args))

    def log(self) -> list[tuple[int, str, str]]:
        """(status, category, message) logged by this instance since it was made."""
        msgs, cats = hosts.fmpy_messages(), hosts.fmpy_categories()
        return [(st, cats[i], m) for i, (name, st, m) in enumerate(msgs)
                if i >= self.first and name == self.s.instanceName]

    def set_real(self, name: str, value: float) -> int:
        from ctypes import c_double, c_uint

        return self.call("fmi2SetReal", (c_uint * 1)(self.vr[name]), 1, (c_double * 1)(value))

    def get_real(self, name: str) -> float:
        from ctypes import c_double, c_uint

        out = (c_double * 1)()
        assert self.call("fmi2GetReal", (c_uint * 1)(self.vr[name]), 1, out) == OK
        return float(out[0])

    def setup_and_init(self) -> tuple[int, int, int]:
        return (self.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0),
                self.call("fmi2EnterInitializationMode"),
                self.call("fmi2ExitInitializationMode"))

    def step(self, t: float, h: float) -> int:
        return self.call("fmi2DoStep", t, h, 1)

    def run(self, seconds: float, h: float = 0.01) -> int:
        for k in range(round(seconds / h)):
            status = self.step(k * h, h)
            if status != OK:
                return status
        return OK

    def reset(self) -> int:
        return self.call("fmi2Reset")

    def free(self) -> None:
        self.s._functions["fmi2FreeInstance"](self.c)


@pytest.fixture
def raw(fmus: dict[str, Path]) -> object:
    made: list[Raw] = []

    def make(kind: str = "thruster", name: str = "t") -> Raw:
        r = Raw(fmus[kind], name)
        made.append(r)
        return r

    yield make
    for r in made:
        r.free()


def _native_180(seconds: float) -> float:
    run = simulate_step(load_params("fs3510-paper"),
                        StepScenario(target_rad=math.pi, duration_s=seconds))
    return float(run.azimuth_rad[-1])


def test_fmi2_error_then_only_getters_reset_terminate_then_reset_runs_on(raw: object) -> None:
    """Setting an output is fmi2Error; from then on a set, a step, fmi2SetupExperiment are
    fmi2Error too (logged under logStatusError) while the getters answer; fmi2Reset brings the
    instance back to instantiated, start values and all, and the run that follows is the
    native one."""
    r = raw("thruster", "error-reset")  # type: ignore[operator]
    assert r.set_real("azimuth_setpoint_rad", math.pi) == OK
    assert r.setup_and_init() == (OK, OK, OK)
    assert r.run(1.0) == OK
    azimuth_1s = r.get_real("azimuth_rad")
    assert r.set_real("azimuth_rad", 0.0) == ERROR
    assert r.step(1.0, 0.01) == ERROR
    assert r.set_real("load_torque_Nm", 1.0) == ERROR
    assert r.get_real("azimuth_rad") == azimuth_1s  # the last good values
    assert r.get_real("load_torque_Nm") == 0.0  # the refused set left nothing
    errors = [(c, m) for st, c, m in r.log() if st == ERROR]
    assert errors[0][0] == "logStatusError" and "azimuth_rad is an output" in errors[0][1]
    assert "error state" in errors[1][1]
    assert r.reset() == OK
    assert r.get_real("azimuth_setpoint_rad") == 0.0  # the start value again
    assert r.get_real("azimuth_rad") == 0.0  # the plant at rest
    assert r.set_real("azimuth_setpoint_rad", math.pi) == OK
    assert r.setup_and_init() == (OK, OK, OK)
    assert r.run(20.0) == OK
    assert r.get_real("azimuth_rad") == _native_180(20.0)


def test_terminate_and_free_are_allowed_in_the_error_state(raw: object) -> None:
    r = raw("thruster", "error-terminate")  # type: ignore[operator]
    assert r.set_real("circuit.bulk_modulus_Pa", -1.0) == OK  # stored, refused at exit
    assert r.setup_and_init() == (OK, OK, ERROR)
    msg = next(m for st, _, m in r.log() if st == ERROR)
    assert ("parameters refused: circuit.bulk_modulus_Pa = -1.0 Pa is out of range: allowed "
            "0 < x <= 1e+11") in msg
    assert r.step(0.0, 0.01) == ERROR
    assert r.call("fmi2Terminate") == OK
    assert r.reset() == OK and r.setup_and_init() == (OK, OK, OK)
    assert r.run(0.5) == OK


def test_a_step_the_fmu_cannot_take_is_discarded_and_changes_nothing(raw: object) -> None:
    """fmi2Discard (not sticky) for a step that is no whole multiple of the inner period, one
    not at the FMU's time, a NaN input; fmi2GetStatus has no asynchronous status to give
    (fmi2Discard, as FMI 2.0 says for a status the slave cannot retrieve) and
    fmi2LastSuccessfulTime is the end of the last accepted step."""
    from ctypes import byref, c_double, c_int

    r = raw("thruster", "discard")  # type: ignore[operator]
    r.set_real("azimuth_setpoint_rad", math.pi)
    assert r.setup_and_init() == (OK, OK, OK)
    assert r.run(0.5) == OK
    before = r.get_real("azimuth_rad")
    assert r.step(0.5, 0.015) == DISCARD
    assert r.step(0.6, 0.01) == DISCARD
    r.set_real("load_torque_Nm", math.nan)
    assert r.step(0.5, 0.01) == DISCARD
    discards = [(c, m) for st, c, m in r.log() if st == DISCARD]
    assert [c for c, _ in discards] == ["logStatusDiscard"] * 3
    assert "not a whole multiple of the inner period" in discards[0][1]
    assert "is not the FMU's time" in discards[1][1]
    assert "load_torque_Nm = nan" in discards[2][1]
    assert r.get_real("azimuth_rad") == before
    t = c_double()
    assert r.call("fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, byref(t)) == OK
    assert t.value == 0.5
    status = c_int()
    assert r.call("fmi2GetStatus", DO_STEP_STATUS, byref(status)) == DISCARD
    r.set_real("load_torque_Nm", 0.0)
    for k in range(50, 2000):  # the host retries and runs on: the native run
        assert r.step(k * 0.01, 0.01) == OK
    assert r.get_real("azimuth_rad") == _native_180(20.0)


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_calls_out_of_order_are_errors(raw: object, kind: str) -> None:
    r = raw(kind, f"order-{kind}")  # type: ignore[operator]
    assert r.step(0.0, 1.0) == ERROR  # before initialization
    assert r.reset() == OK
    assert r.call("fmi2EnterInitializationMode") == OK
    assert r.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == ERROR  # too late
    assert r.reset() == OK
    assert r.call("fmi2ExitInitializationMode") == ERROR  # without entering
    assert r.reset() == OK
    assert r.setup_and_init() == (OK, OK, OK)
    assert r.call("fmi2EnterInitializationMode") == ERROR  # twice
    assert r.reset() == OK
    assert r.setup_and_init() == (OK, OK, OK)
    assert r.set_real("motor.gear_ratio", 700.0) == ERROR  # a fixed parameter, stepping
    assert "fixed parameter" in [m for st, _, m in r.log() if st == ERROR][-1]


def test_unsupported_functions_are_errors(raw: object) -> None:
    from ctypes import byref, c_void_p

    r = raw("thruster", "unsupported")  # type: ignore[operator]
    state = c_void_p()
    assert r.call("fmi2GetFMUstate", byref(state)) == ERROR
    assert "canGetAndSetFMUstate" in r.log()[-1][2]


def test_a_diverged_run_is_an_error_with_its_diagnosis_and_reset_recovers(raw: object) -> None:
    r = raw("thruster", "diverge")  # type: ignore[operator]
    r.set_real("motor.shaft_inertia_kg_m2", 1e-5)
    r.set_real("azimuth_setpoint_rad", math.pi)
    assert r.setup_and_init() == (OK, OK, OK)
    assert r.run(2.0) == ERROR
    msg = [m for st, _, m in r.log() if st == ERROR][-1]
    assert "the slewing diverged" in msg and "error state" in msg
    assert math.isfinite(r.get_real("azimuth_rad"))  # the last accepted step's state
    assert r.reset() == OK
    r.set_real("azimuth_setpoint_rad", math.pi)
    assert r.setup_and_init() == (OK, OK, OK) and r.run(20.0) == OK
    assert r.get_real("azimuth_rad") == _native_180(20.0)


def test_debug_logging_switches_the_call_log_and_checks_its_categories(raw: object) -> None:
    """logCalls only when switched on; an unknown category is ignored with fmi2Warning (a host
    may pass generic names), the known ones are taken."""
    from ctypes import c_char_p

    r = raw("thruster", "logging")  # type: ignore[operator]
    cats = (c_char_p * 1)(b"logCalls")
    assert r.call("fmi2SetDebugLogging", 1, 1, cats) == OK
    r.setup_and_init()
    calls = [(st, c, m) for st, c, m in r.log() if c == "logCalls"]
    assert [m.split("(")[0] for _, _, m in calls][-3:] == [
        "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode"]
    assert r.call("fmi2SetDebugLogging", 0, 1, cats) == OK
    n = len(r.log())
    assert r.step(0.0, 0.01) == OK and len(r.log()) == n  # off: a good step logs nothing
    bad = (c_char_p * 2)(b"logEverything", b"logCalls")  # the unknown one is ignored
    assert r.call("fmi2SetDebugLogging", 1, 2, bad) == WARNING
    assert "unknown log category \"logEverything\" ignored" in r.log()[-1][2]
    assert r.step(0.01, 0.01) == OK and r.log()[-1][1] == "logCalls"  # logCalls taken


def test_instances_are_independent(raw: object) -> None:
    a = raw("thruster", "a")  # type: ignore[operator]
    b = raw("thruster", "b")  # type: ignore[operator]
    a.set_real("azimuth_setpoint_rad", math.pi)
    assert a.setup_and_init() == (OK, OK, OK) and b.setup_and_init() == (OK, OK, OK)
    assert a.set_real("azimuth_rad", 1.0) == ERROR  # a in the error state
    assert b.run(1.0) == OK and b.get_real("azimuth_rad") == 0.0  # b: setpoint 0, at rest
    assert a.step(0.0, 0.01) == ERROR


def test_the_controller_fmu_computes_the_outer_loop_and_refuses_bad_inputs(raw: object) -> None:
    from azimuthsim.slewing.slewing_system import outer_update

    p = load_params("fs3510-paper")
    r = raw("controller", "controller")  # type: ignore[operator]
    assert r.setup_and_init() == (OK, OK, OK)
    r.set_real("azimuth_setpoint_rad", 2.5)
    r.set_real("motor_angle_rad", 10.0)
    want = outer_update(2.5, 10.0, True, p)
    assert r.get_real("motor_angle_target_rad") == want.motor_angle_target_rad
    assert r.get_real("kp_rad_per_rad") == want.gains.kp_rad_per_rad
    assert r.get_real("delta_beta_rad") == want.delta_beta_rad
    assert r.step(0.0, 1.0) == OK
    assert r.step(1.0, 0.5) == DISCARD  # not a whole outer period
    r.set_real("motor_angle_rad", math.inf)
    assert r.step(1.0, 1.0) == DISCARD
    assert r.get_real("motor_angle_target_rad") == want.motor_angle_target_rad  # kept


def test_a_step_past_the_stop_time_is_an_error(raw: object) -> None:
    """FMI 2.0, fmi2SetupExperiment: computing past a defined stopTime is fmi2Error; up to it
    (the last step ending on it, within the 1 us of the communication points) is fine."""
    r = raw("thruster", "stop")  # type: ignore[operator]
    assert r.call("fmi2SetupExperiment", 0, 0.0, 0.0, 1, 0.05) == OK
    assert r.call("fmi2EnterInitializationMode") == OK
    assert r.call("fmi2ExitInitializationMode") == OK
    for k in range(5):
        assert r.step(k * 0.01, 0.01) == OK
    assert r.step(0.05, 0.01) == ERROR
    assert "past the stopTime 0.05 s" in next(m for st, _, m in r.log() if st == ERROR)
    assert r.reset() == OK
    assert r.call("fmi2SetupExperiment", 0, 0.0, 1.0, 1, 0.5) == ERROR  # stop before start


def test_terminated_is_asked_after_a_discard_and_clears_with_the_next_good_step(
        raw: object) -> None:
    from ctypes import byref, c_int

    fmi2_terminated = 3
    r = raw("thruster", "terminated")  # type: ignore[operator]
    assert r.setup_and_init() == (OK, OK, OK)
    flag = c_int(-1)
    assert r.call("fmi2GetBooleanStatus", fmi2_terminated, byref(flag)) == OK
    assert flag.value == 0
    assert r.step(0.0, 0.015) == DISCARD
    assert r.call("fmi2GetBooleanStatus", fmi2_terminated, byref(flag)) == OK
    assert flag.value == 1  # fmpy's simulate_fmu then ends the run instead of retrying
    assert r.step(0.0, 0.01) == OK
    assert r.call("fmi2GetBooleanStatus", fmi2_terminated, byref(flag)) == OK
    assert flag.value == 0
