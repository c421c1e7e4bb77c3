"""The pythonfmu slaves (``Fmi2Slave`` subclasses) of the thruster and controller FMUs.

A host loads an FMU's binary, which runs these classes in the host's Python (see docs/fmu.md).
They hold no physics: :mod:`azimuthsim.fmu.core` does the work and calls the package's element
functions; the variables come from :mod:`azimuthsim.fmu.variables`.

pythonfmu 0.7 turns a Python exception in any FMI call into fmi2Fatal and frees the Python
object while the host still holds the instance, so a later call by the host would touch freed
memory; it ignores what a Python method returns, except ``do_step``'s truth value (false:
fmi2Discard). So a Python slave can answer fmi2OK, fmi2Discard (from ``fmi2DoStep`` only) or
fmi2Fatal, never fmi2Error (docs/fmu.md, "Errors"; the probe test in tests/test_fmu.py pins
it). Nothing here ever raises into pythonfmu: every entry point catches and logs.

Each instance keeps the FMI 2.0 co-simulation state machine (instantiated, initialization
mode, stepping, terminated) and an *error state* that stands in for fmi2Error: a call the
standard forbids (a fixed parameter set after initialization, an output set, a call out of
order), parameters refused when initialization mode ends, a run that diverged or an internal
error put the instance there; the call is ignored, its message is logged with status error, and
from then on every ``fmi2DoStep`` is refused (fmi2Discard, with the reason) and every set is
ignored. After ``fmi2Terminate`` everything but a get is ignored and logged (``fmi2DoStep``:
fmi2Discard). The getters answer in every state, with the last good values. A refusal of one
step (a step that is no whole multiple of the period, beyond the maximum or the int64
nanosecond clock, not at the FMU's time, or a non-finite or out-of-range input) changes
nothing and is not sticky: the host may retry. docs/fmu.md, "Errors", has the table.
"""

from __future__ import annotations

import contextlib
import json
import math
import traceback
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Any, ClassVar

from pythonfmu import (
    Boolean,
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
)
from pythonfmu.enums import Fmi2Status

import azimuthsim
from azimuthsim.errors import AzimuthsimError, DivergenceError
from azimuthsim.fmu.core import (
    ControllerCore,
    ThrusterConfig,
    ThrusterCore,
    ThrusterInputs,
    ThrusterOutputs,
    check_finite,
    controller_command,
    initial_state,
    thruster_outputs,
)
from azimuthsim.fmu.variables import (
    CONTROLLER_VARIABLES,
    SCENARIO_DEFAULTS,
    THRUSTER_VARIABLES,
    FmuVariable,
    fmu_start_values,
)
from azimuthsim.params import SlewingParams, load_params, params_from_dict, params_to_dict
from azimuthsim.slewing.slewing_system import OuterCommand

PARAMS_FILE = "azimuthsim_params.toml"
BUILD_INFO_FILE = "azimuthsim_fmu.json"


Value = float | int | bool

_ENTRY_GLOBALS: list[dict[str, Any]] = []


def keep_module_globals(namespace: dict[str, Any]) -> None:
    """Hold one more reference to an FMU entry module's namespace; its code calls this.

    pythonfmu 0.7 finds the slave class by importing the entry module named in
    ``resources/slavemodule.txt`` and executing its source again in the module's namespace; it
    then releases that namespace once more than it took it (``PyModule_GetDict`` returns a
    borrowed reference). The second instance of an FMU in one process then finds the
    namespace freed ("module has no attribute"). The entry module calls this function each time
    its code runs (the import and every re-execution), which gives back the reference that is
    taken away; each call costs one list entry.
    """
    _ENTRY_GLOBALS.append(namespace)


class Phase(Enum):
    """Where an instance is in FMI 2.0's co-simulation state machine (the error state aside)."""

    INSTANTIATED = "instantiated"
    INITIALIZATION = "initialization mode"
    STEPPING = "stepping"  # after fmi2ExitInitializationMode
    TERMINATED = "terminated"


class _Slave(Fmi2Slave):  # type: ignore[misc]  # pythonfmu is untyped
    """Variables, the state machine and the never-raise wrapper shared by both FMUs."""

    VARIABLES: ClassVar[tuple[FmuVariable, ...]] = ()
    author = "azimuthsim"
    license = "MIT"
    version = azimuthsim.__version__

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        resources = Path(kwargs.get("resources") or ".")
        built = load_params(resources / PARAMS_FILE)
        self._params: dict[str, Any] = params_to_dict(built)
        self._values: dict[str, Value] = dict(self.defaults(built))
        self._generation = 0  # bumped by every parameter change (invalidates _pending)
        self._pending: tuple[int, SlewingParams | str] | None = None
        self.phase = Phase.INSTANTIATED
        self.error: str | None = None  # the error state (sticky), with its first reason
        self._start_time_s = 0.0
        for v in self.VARIABLES:
            self.register_variable(self._scalar(v), nested=False)
        self._check_build_version(resources)
        self.parameters_changed()

    # -- to be provided by the FMUs
    def defaults(self, p: SlewingParams) -> dict[str, Value]:
        raise NotImplementedError

    def output(self, name: str) -> float:
        raise NotImplementedError

    def initialize(self, p: SlewingParams) -> None:
        raise NotImplementedError

    def advance(self, current_time_s: float, step_size_s: float) -> None:
        raise NotImplementedError

    def parameters_changed(self) -> None:
        """A parameter was set before initialization ended: update the outputs if it is valid."""

    def input_changed(self, name: str) -> None:
        """An input was set (and stored)."""

    # -- variables
    def _scalar(self, v: FmuVariable) -> Any:
        cls = {"real": Real, "integer": Integer, "boolean": Boolean}[v.kind]
        if v.causality == "parameter":
            variability = Fmi2Variability.fixed
        else:
            variability = Fmi2Variability.continuous if v.kind == "real" else (
                Fmi2Variability.discrete)
        getter: Callable[[], Any]
        setter: Callable[[Any], None]
        if v.causality == "output":
            getter = self._guard(lambda: self.output(v.name), default=math.nan)
            setter = self._guard(lambda value: self.forbidden(
                f"{v.name} is an output: a host may not set it ({value!r} ignored)"))
        elif v.is_schema_parameter:
            section, field = v.section_field
            getter = self._guard(lambda: self._params[section][field], default=math.nan)
            setter = self._guard(lambda value: self._set_parameter(v.name, value,
                                                                   (section, field)))
        elif v.causality == "parameter":
            getter = self._guard(lambda: self._values[v.name], default=math.nan)
            setter = self._guard(lambda value: self._set_parameter(v.name, value, None))
        else:
            getter = self._guard(lambda: self._values[v.name], default=math.nan)
            setter = self._guard(lambda value: self._set_input(v.name, value))
        return cls(v.name, causality=getattr(Fmi2Causality, v.causality),
                   variability=variability, description=v.description, getter=getter,
                   setter=setter)

    def _may_set(self, name: str, value: Value) -> bool:
        if self.phase is Phase.TERMINATED:
            self._after_terminate(f"setting {name} ({value!r} ignored)")
            return False
        if self.error is not None:
            self._log(f"{name} not set ({value!r} ignored): the instance is in the error state "
                      f"({self.error})")
            return False
        return True

    def _set_parameter(self, name: str, value: Value, key: tuple[str, str] | None) -> None:
        if self.phase is Phase.STEPPING:
            self.forbidden(f"{name} is a fixed parameter: it can be set only before "
                           f"fmi2ExitInitializationMode ({value!r} ignored)")
            return
        if not self._may_set(name, value):
            return
        if key is None:
            self._values[name] = value
        else:
            self._params[key[0]][key[1]] = value
        self._generation += 1
        self.parameters_changed()

    def _set_input(self, name: str, value: Value) -> None:
        if self._may_set(name, value):
            self._values[name] = value
            self.input_changed(name)

    def pending_params(self) -> SlewingParams | str:
        """The parameter set as set so far, validated, or the reason it is refused."""
        if self._pending is None or self._pending[0] != self._generation:
            try:
                result: SlewingParams | str = params_from_dict(self._params, source="FMU")
            except AzimuthsimError as exc:
                result = str(exc)
            self._pending = (self._generation, result)
        return self._pending[1]

    # -- the state machine
    def forbidden(self, message: str) -> None:
        """A call the FMI standard forbids (or that the FMU refuses as fmi2Error would): the
        instance enters the error state (the first reason is kept) and the message is logged."""
        if self.error is None:
            self.error = message
            self._log(f"{message}; the instance is now in the error state: every later "
                      "fmi2DoStep is refused")
        else:
            self._log(f"{message} (the instance is in the error state already)")

    def _after_terminate(self, call: str) -> None:
        """Anything but a get after fmi2Terminate: ignored and logged (the instance can only be
        read, reset or freed; no step can follow, so there is no error state to enter)."""
        self._log(f"{call} is not allowed after fmi2Terminate (only gets, fmi2Reset and "
                  "fmi2FreeInstance are); ignored")

    def _expect(self, call: str, phase: Phase) -> bool:
        """True when ``call`` comes in ``phase``; otherwise the error state."""
        if self.phase is phase:
            return True
        if self.phase is Phase.TERMINATED:
            self._after_terminate(call)
        else:
            self.forbidden(f"{call} is not allowed when the instance is {self.phase.value} "
                           f"(only when it is {phase.value})")
        return False

    # -- FMI calls (pythonfmu passes the start time only)
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._guard(self._setup_experiment)(start_time)

    def _setup_experiment(self, start_time: float) -> None:
        if self._expect("fmi2SetupExperiment", Phase.INSTANTIATED):
            self._start_time_s = start_time

    def enter_initialization_mode(self) -> None:
        self._guard(self._enter_initialization)()

    def _enter_initialization(self) -> None:
        if self._expect("fmi2EnterInitializationMode", Phase.INSTANTIATED):
            self.phase = Phase.INITIALIZATION

    def exit_initialization_mode(self) -> None:
        self._guard(self._exit_initialization)()

    def _exit_initialization(self) -> None:
        if not self._expect("fmi2ExitInitializationMode", Phase.INITIALIZATION):
            return
        self.phase = Phase.STEPPING
        if self.error is not None:
            return
        p = self.pending_params()
        try:
            if isinstance(p, str):
                raise AzimuthsimError(p)
            self.initialize(p)
        except AzimuthsimError as exc:
            self.forbidden(f"parameters refused: {exc}")
        except Exception:  # a bug; never let it reach pythonfmu (see module doc)
            self.forbidden(f"internal error: {traceback.format_exc()}")

    def terminate(self) -> None:
        self._guard(self._terminate)()

    def _terminate(self) -> None:
        if self.phase is Phase.TERMINATED:
            self._after_terminate("fmi2Terminate")
        self.phase = Phase.TERMINATED

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self.phase is Phase.TERMINATED:
                self._after_terminate(f"fmi2DoStep at t = {current_time!r} s")
                return False
            if self.error is not None:
                self._log(f"step at t = {current_time!r} s refused: the instance is in the error "
                          f"state ({self.error})")
                return False
            if not self._expect("fmi2DoStep", Phase.STEPPING):
                return False
            self.advance(current_time, step_size)
            return True
        except DivergenceError as exc:  # the state is no longer physical: no step can follow
            self.forbidden(f"step at t = {current_time!r} s refused: {exc}")
            return False
        except AzimuthsimError as exc:
            self._log(f"step at t = {current_time!r} s refused: {exc}")
            return False
        except Exception:  # a bug; never let it reach pythonfmu (see module doc)
            self.forbidden(f"internal error: {traceback.format_exc()}")
            return False

    # -- helpers
    def _log(self, message: str, status: Any = Fmi2Status.error) -> None:
        self.log(message, status)

    def _guard(self, fn: Callable[..., Any], default: Any = None) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            try:
                return fn(*args)
            except Exception:  # see the module doc: log, never raise into pythonfmu
                self.forbidden(f"internal error: {traceback.format_exc()}")
                return default

        return call

    def _check_build_version(self, resources: Path) -> None:
        info_file = resources / BUILD_INFO_FILE
        if not info_file.is_file():
            return
        built_with = json.loads(info_file.read_text("utf-8")).get("azimuthsim_version")
        if built_with != azimuthsim.__version__:
            self._log(f"FMU built with azimuthsim {built_with}, running with "
                      f"{azimuthsim.__version__}", Fmi2Status.warning)


_NO_THRUSTER_OUTPUTS = ThrusterOutputs(*([math.nan] * len(ThrusterOutputs._fields)))


class AzimuthThruster(_Slave):
    """One hydraulic azimuth thruster (FS-3510 slewing system): the inner loop at T_in."""

    description = ("Hydraulic slewing of one azimuth thruster (swash-plate pump, motors, gear; "
                   "PD eq. 11 at the inner period; optional outer loop eqs. 10, 12-14 inside)")
    default_experiment = DefaultExperiment(start_time=0.0,
                                           step_size=SCENARIO_DEFAULTS["inner_period_s"])
    VARIABLES = THRUSTER_VARIABLES

    def __init__(self, **kwargs: Any) -> None:
        self._core: ThrusterCore | None = None
        self._cache: ThrusterOutputs | None = None  # the core's outputs, until it steps
        # the outputs before initialization: the plant at rest for the last parameters accepted
        self._at_rest = _NO_THRUSTER_OUTPUTS
        super().__init__(**kwargs)

    def defaults(self, p: SlewingParams) -> dict[str, Value]:
        return fmu_start_values("thruster", p)

    def parameters_changed(self) -> None:
        p = self.pending_params()
        if isinstance(p, str):
            return  # refused (so far): the outputs stay those of the last accepted values
        try:
            azimuth = check_finite("initial_azimuth_rad", self._values["initial_azimuth_rad"],
                                   "rad")
        except AzimuthsimError:
            return
        self._at_rest = thruster_outputs(initial_state(p, azimuth), p, p.motor.motors_installed)

    def initialize(self, p: SlewingParams) -> None:
        v = self._values
        config = ThrusterConfig.create(
            p, inner_period_s=float(v["inner_period_s"]),
            outer_period_s=float(v["outer_period_s"]), start_time_s=self._start_time_s,
            initial_azimuth_rad=float(v["initial_azimuth_rad"]), optimize=bool(v["optimize"]),
            external_outer_loop=bool(v["external_outer_loop"]))
        self._core = ThrusterCore(config)
        self._cache = None

    def advance(self, current_time_s: float, step_size_s: float) -> None:
        if self._core is None:  # pragma: no cover - the state machine steps only after init
            raise AzimuthsimError("the FMU was not initialized")
        v = self._values
        u = ThrusterInputs(v["azimuth_setpoint_rad"], v["load_torque_Nm"],
                           v["healthy_motors"],  # type: ignore[arg-type]
                           v["motor_angle_target_rad"], v["kp_rad_per_rad"],
                           v["kd_rad_s_per_rad"])
        self._core.step(current_time_s, step_size_s, u)  # raises with the state unchanged
        self._cache = None

    def output(self, name: str) -> float:
        """The state at the last accepted communication point (before initialization: the
        plant at rest for the parameters as set, or the last accepted ones while refused)."""
        if self._core is None:
            return float(getattr(self._at_rest, name))
        if self._cache is None:
            self._cache = self._core.outputs()
        return float(getattr(self._cache, name))


class AzimuthController(_Slave):
    """The outer loop of the slewing controller: optimizer (10), eqs. (13), (14), gains (12)."""

    description = ("Outer loop of the hydraulic slewing controller: shortest-direction "
                   "optimizer (eq. 10), motor-angle target (eq. 14), gain schedule (eq. 12)")
    default_experiment = DefaultExperiment(start_time=0.0,
                                           step_size=SCENARIO_DEFAULTS["outer_period_s"])
    VARIABLES = CONTROLLER_VARIABLES

    def __init__(self, **kwargs: Any) -> None:
        self._core: ControllerCore | None = None
        # the outputs: the command for the last inputs (and parameters) accepted
        self._command: OuterCommand | None = None
        super().__init__(**kwargs)

    def defaults(self, p: SlewingParams) -> dict[str, Value]:
        return fmu_start_values("controller", p)

    def _update_command(self) -> None:
        """The command for the inputs and parameters as set now; raises InputError (and keeps
        the last command) if an input is refused; keeps it silently while parameters are."""
        if self._core is not None:
            p, optimize = self._core.params, self._core.optimize
        else:  # before initialization ends: the parameters as set so far
            pending = self.pending_params()
            if isinstance(pending, str):
                return
            p, optimize = pending, bool(self._values["optimize"])
        self._command = controller_command(p, optimize, self._values["azimuth_setpoint_rad"],
                                           self._values["motor_angle_rad"])

    def parameters_changed(self) -> None:
        with contextlib.suppress(AzimuthsimError):  # logged when the input was set
            self._update_command()

    def input_changed(self, name: str) -> None:
        try:
            self._update_command()
        except AzimuthsimError as exc:
            self._log(f"{exc}; the outputs keep their last values and the next step is refused")

    def initialize(self, p: SlewingParams) -> None:
        v = self._values
        self._core = ControllerCore.create(p, outer_period_s=float(v["outer_period_s"]),
                                           start_time_s=self._start_time_s,
                                           optimize=bool(v["optimize"]))
        with contextlib.suppress(AzimuthsimError):  # an input refused: the next step says so
            self._update_command()

    def advance(self, current_time_s: float, step_size_s: float) -> None:
        if self._core is None:  # pragma: no cover - the state machine steps only after init
            raise AzimuthsimError("the FMU was not initialized")
        self._command = self._core.step(current_time_s, step_size_s,
                                        self._values["azimuth_setpoint_rad"],
                                        self._values["motor_angle_rad"])

    def output(self, name: str) -> float:
        """The command for the inputs as set now (sampled at each communication point); the
        last one accepted while an input or the parameters are refused."""
        c = self._command
        if c is None:  # pragma: no cover - the built parameter set always gives one
            return math.nan
        return {"motor_angle_target_rad": c.motor_angle_target_rad,
                "kp_rad_per_rad": c.gains.kp_rad_per_rad,
                "kd_rad_s_per_rad": c.gains.kd_rad_s_per_rad,
                "delta_beta_rad": c.delta_beta_rad}[name]
