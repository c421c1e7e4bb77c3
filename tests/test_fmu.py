"""The FMUs as built: modelDescription (fmpy validate, units, starts), the CLI, bad values.

Runs of the FMUs in fmpy and libcosim against the native scheduler: tests/test_fmu_hosts.py.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import fields
from pathlib import Path

import pytest
from typer.testing import CliRunner

from azimuthsim.cli import app
from azimuthsim.errors import TimingError
from azimuthsim.fmu import hosts
from azimuthsim.fmu.build import build_controller_fmu, build_thruster_fmu
from azimuthsim.fmu.core import whole_steps
from azimuthsim.fmu.variables import (
    CONTROLLER_VARIABLES,
    DIMENSIONLESS,
    THRUSTER_VARIABLES,
    FmuVariable,
    base_unit_exponents,
    markdown_table,
)
from azimuthsim.params import SlewingParams, load_params
from azimuthsim.params.schema import SECTIONS, describe_range

FMI2_DISCARD = 2  # what pythonfmu returns for a refused doStep (see azimuthsim.fmu.slaves)
FMI2_ERROR = 3
FMI2_FATAL = 4
DOCS = Path(__file__).resolve().parents[1] / "docs" / "fmu.md"


_BUILT: dict[str, Path] = {}


def built_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The two FMUs of the paper set, built once per test session (tests/test_fmu_strict.py
    drives the same files)."""
    if not _BUILT:
        out = tmp_path_factory.mktemp("fmus")
        _BUILT["thruster"] = build_thruster_fmu("fs3510-paper", out)
        _BUILT["controller"] = build_controller_fmu("fs3510-paper", out)
    return dict(_BUILT)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return built_fmus(tmp_path_factory)


def model_description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


# --------------------------------------------------------------------------- build, validate


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_fmpy_validate_reports_no_problems(fmus: dict[str, Path], kind: str) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus[kind])) == []


@pytest.mark.parametrize(("kind", "variables"), [("thruster", THRUSTER_VARIABLES),
                                                 ("controller", CONTROLLER_VARIABLES)])
def test_model_description_declares_every_variable_with_its_unit(
    fmus: dict[str, Path], kind: str, variables: tuple[FmuVariable, ...]
) -> None:
    root = model_description(fmus[kind])
    declared = {u.get("name") for u in root.findall("./UnitDefinitions/Unit")}
    scalars = {sv.get("name"): sv for sv in root.findall("./ModelVariables/ScalarVariable")}
    assert set(scalars) == {v.name for v in variables}
    for v in variables:
        sv = scalars[v.name]
        assert sv.get("causality") == v.causality
        assert sv.get("description") == v.description
        typ = sv[0]
        if v.kind == "real" and v.unit != DIMENSIONLESS:
            assert typ.get("unit") == v.unit
            assert v.unit in declared
        else:
            assert typ.get("unit") is None
    # outputs are calculated at initialization; the thruster's have no direct feedthrough
    outputs = root.findall("./ModelStructure/Outputs/Unknown")
    initial = root.findall("./ModelStructure/InitialUnknowns/Unknown")
    assert len(outputs) == len(initial) == sum(v.causality == "output" for v in variables)
    inputs = " ".join(str(i + 1) for i, v in enumerate(variables) if v.causality == "input")
    deps = {u.get("dependencies") for u in outputs}
    assert deps == ({""} if kind == "thruster" else {inputs})


def test_parameter_starts_are_the_parameter_set_exactly(fmus: dict[str, Path],
                                                        paper_params: SlewingParams) -> None:
    """The start values round-trip to the very doubles of the set (libcosim sets them)."""
    root = model_description(fmus["thruster"])
    starts = {sv.get("name"): sv[0].get("start")
              for sv in root.findall("./ModelVariables/ScalarVariable")}
    for section, cls in SECTIONS.items():
        for f in fields(cls):  # type: ignore[arg-type]
            if "choices" in f.metadata:  # a text choice is fixed at build (no FMU variable)
                assert f"{section}.{f.name}" not in starts
                continue
            value = getattr(getattr(paper_params, section), f.name)
            text = starts[f"{section}.{f.name}"]
            assert text is not None
            assert (int(text) if isinstance(value, int) else float(text)) == value


def test_schema_parameters_carry_unit_description_and_range_from_the_schema() -> None:
    by_name = {v.name: v for v in THRUSTER_VARIABLES}
    for section, cls in SECTIONS.items():
        for f in fields(cls):  # type: ignore[arg-type]
            if "choices" in f.metadata:
                continue
            v = by_name[f"{section}.{f.name}"]
            assert v.unit == f.metadata["unit"]
            assert v.description.startswith(f.metadata["doc"])
            assert describe_range(f.metadata["range"]) in v.description


def test_every_schema_unit_has_si_base_exponents() -> None:
    for v in THRUSTER_VARIABLES + CONTROLLER_VARIABLES:
        if v.unit != DIMENSIONLESS:
            base_unit_exponents(v.unit)  # raises for a unit the table does not know
    assert base_unit_exponents("N*m") == {"kg": 1, "m": 2, "s": -2}
    assert base_unit_exponents("(m^3/s)/Pa") == {"kg": -1, "m": 4, "s": 1}
    assert base_unit_exponents("N*m*s/rad") == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    assert base_unit_exponents("rad*s/rad") == {"s": 1}
    assert base_unit_exponents("kg*m^2") == {"kg": 1, "m": 2}
    for bad in ("furlong", "m^", "(m/s", "m//s", "bar"):
        with pytest.raises(ValueError):
            base_unit_exponents(bad)


def test_build_info_and_parameter_file_are_in_the_resources(fmus: dict[str, Path]) -> None:
    with zipfile.ZipFile(fmus["thruster"]) as z:
        names = set(z.namelist())
        assert {"resources/azimuthsim_params.toml", "resources/azimuthsim_fmu.json",
                "resources/azimuthsim_thruster.py", "binaries/linux64/AzimuthThruster.so"
                } <= names


def test_docs_variables_tables_are_the_generated_ones() -> None:
    text = DOCS.read_text("utf-8")
    assert markdown_table(THRUSTER_VARIABLES) in text
    assert markdown_table(CONTROLLER_VARIABLES) in text


# --------------------------------------------------------------------------- CLI

runner = CliRunner()


def test_cli_help_and_build(tmp_path: Path) -> None:
    for cmd in (["fmu", "--help"], ["fmu", "build", "--help"],
                ["fmu", "build-controller", "--help"]):
        res = runner.invoke(app, cmd)
        assert res.exit_code == 0 and "Usage" in res.stdout
    res = runner.invoke(app, ["fmu", "build", "--params", "fs3510-physical", "--out",
                              str(tmp_path / "new")])
    assert res.exit_code == 0, res.stdout + res.stderr
    fmu = tmp_path / "new" / "AzimuthThruster.fmu"
    assert fmu.is_file() and str(fmu) in res.stdout
    starts = {sv.get("name"): sv[0].get("start")
              for sv in model_description(fmu).findall("./ModelVariables/ScalarVariable")}
    assert float(str(starts["motor.shaft_inertia_kg_m2"])) == load_params(
        "fs3510-physical").motor.shaft_inertia_kg_m2
    res = runner.invoke(app, ["fmu", "build-controller", "--out", str(tmp_path / "new")])
    assert res.exit_code == 0
    assert (tmp_path / "new" / "AzimuthController.fmu").is_file()


def test_cli_bad_params_is_one_line_exit_2_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    text = (Path(__file__).resolve().parents[1] / "src/azimuthsim/params/data/"
            "fs3510-paper.toml").read_text("utf-8")
    bad.write_text(text.replace("bulk_modulus_Pa = 7.0e8", "bulk_modulus_Pa = -7.0e8"),
                   "utf-8")
    out = tmp_path / "o"
    res = runner.invoke(app, ["fmu", "build", "--params", str(bad), "--out", str(out)])
    assert res.exit_code == 2
    assert res.stderr.count("\n") == 1 and "circuit.bulk_modulus_Pa" in res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    assert not out.exists()
    res = runner.invoke(app, ["fmu", "build-controller", "--params", "nope"])
    assert res.exit_code == 2 and "unknown parameter set" in res.stderr


# --------------------------------------------------------------------------- core timing


@pytest.mark.parametrize(("step", "n"), [(0.01, 1), (1.0, 100), (0.3, 30), (40.0, 4000),
                                         (0.1 + 0.2, 30), (1.1 - 1.09, 1)])
def test_whole_steps_counts_ticks_from_integer_nanoseconds(step: float, n: int) -> None:
    # 0.1 + 0.2 and 1.1 - 1.09 are not 0.3 and 0.01 as doubles: hosts compute steps like this
    assert whole_steps(step, 10_000_000, period_name="inner period") == n


@pytest.mark.parametrize("step", [0.015, 0.005, 1.005, 0.0, -0.01, math.nan, math.inf])
def test_whole_steps_refuses_instead_of_rounding(step: float) -> None:
    with pytest.raises(TimingError):
        whole_steps(step, 10_000_000, period_name="inner period")


# --------------------------------------------------------------------------- bad values via FMI


def refused_step(fmu: Path, values: dict[str, float | int | bool], step_s: float) -> str:
    """Instantiate, set ``values``, initialize, step once: the step must come back fmi2Discard
    (an exception from fmpy, not a crash); returns what the FMU logged."""
    from fmpy.fmi1 import FMICallException

    before = len(hosts.fmpy_messages())
    with hosts.fmpy_instance(fmu, "bad") as inst:
        inst.set(values)
        inst.initialize()
        inst.fmu.exitInitializationMode()
        with pytest.raises(FMICallException) as info:
            inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=step_s)
        assert info.value.status == FMI2_DISCARD
    logged = [m for _, status, m in hosts.fmpy_messages()[before:] if status == 3]
    assert logged, "the refusal must be logged with status error"
    return "\n".join(logged)


@pytest.mark.parametrize(("values", "expected"), [
    ({"circuit.bulk_modulus_Pa": -1.0}, ["circuit.bulk_modulus_Pa", "Pa", "allowed 0 < x"]),
    ({"motor.gear_ratio": 0.5}, ["motor.gear_ratio", "allowed 1 <= x"]),
    ({"numerics.substeps": 0}, ["numerics.substeps", "allowed 1 <= x <= 10000"]),
    ({"pump.flow_limit_m3_per_s": 1.0}, ["pump.flow_limit_m3_per_s", "m^3/s", "full-stroke"]),
    ({"healthy_motors": 0}, ["healthy_motors", "allowed 1 <= x <= 6"]),
    ({"healthy_motors": 7}, ["healthy_motors", "allowed 1 <= x <= 6"]),
    ({"motor.motors_installed": 4, "healthy_motors": 6}, ["allowed 1 <= x <= 4"]),
    ({"inner_period_s": 0.003}, ["not an integer multiple", "0.003"]),
    ({"load_torque_Nm": math.nan}, ["load_torque_Nm", "finite"]),
    ({"external_outer_loop": True, "kp_rad_per_rad": -1.0}, ["kp_rad_per_rad", "0 <= x"]),
])
def test_bad_thruster_values_are_refused_with_a_message(
    fmus: dict[str, Path], values: dict[str, float | int | bool], expected: list[str]
) -> None:
    text = refused_step(fmus["thruster"], values, 0.01)
    for part in expected:
        assert part in text


def test_bad_controller_values_are_refused_with_a_message(fmus: dict[str, Path]) -> None:
    text = refused_step(fmus["controller"], {"controller.kd_far_rad_s_per_rad": -2.0}, 1.0)
    assert "controller.kd_far_rad_s_per_rad" in text and "rad*s/rad" in text
    assert "not a whole multiple of the outer period" in refused_step(fmus["controller"], {},
                                                                       0.5)


def test_a_step_that_is_no_multiple_of_the_inner_period_is_refused_not_rounded(
    fmus: dict[str, Path]
) -> None:
    from fmpy.fmi1 import FMICallException

    with hosts.fmpy_instance(fmus["thruster"], "steps") as inst:
        inst.set({"azimuth_setpoint_rad": math.pi / 2})
        inst.initialize()
        inst.fmu.exitInitializationMode()
        for t, h in ((0.0, 0.015), (0.0, 0.005), (0.02, 0.01)):  # not a multiple; a gap
            with pytest.raises(FMICallException) as info:
                inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            assert info.value.status == FMI2_DISCARD
            assert inst.get(("azimuth_rad",)) == [0.0]  # nothing moved
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.02)  # 2 ticks
        moved = inst.get(("azimuth_rad",))[0]
        assert moved > 0.0
        inst.fmu.doStep(currentCommunicationPoint=0.02, communicationStepSize=0.01)
        assert inst.get(("azimuth_rad",))[0] > moved
    texts = [m for _, _, m in hosts.fmpy_messages()]
    assert any("0.015 s is not a whole multiple of the inner period 0.01 s" in m for m in texts)
    assert any("0.02 s is not the FMU's time 0.0 s" in m for m in texts)


def test_a_diverging_run_is_refused_from_then_on(fmus: dict[str, Path]) -> None:
    """J a million times too small for one RK4 substep per tick: the run blows up, the FMU
    reports the integrator's stability margin (scheduler.diagnose) and refuses every step."""
    from fmpy.fmi1 import FMICallException

    before = len(hosts.fmpy_messages())
    with hosts.fmpy_instance(fmus["thruster"], "diverge") as inst:
        inst.set({"motor.shaft_inertia_kg_m2": 1e-5, "azimuth_setpoint_rad": math.pi})
        inst.initialize()
        inst.fmu.exitInitializationMode()
        with pytest.raises(FMICallException):
            for k in range(200):
                inst.fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    text = "\n".join(m for _, _, m in hosts.fmpy_messages()[before:])
    assert "diverged" in text and "substeps" in text


def test_the_host_goes_on_after_refusals(fmus: dict[str, Path]) -> None:
    """After the refusals above (same process), a fresh instance runs normally."""
    run = hosts.run_thruster_fmpy(fmus["thruster"], duration_s=1.0,
                                  start_values={"azimuth_setpoint_rad": 1.0})
    assert run.time_s.size == 101 and run.azimuth_rad[-1] > 0.0


def test_fmpy_runner_reports_a_refused_run_instead_of_returning_it_cut_short(
    fmus: dict[str, Path]
) -> None:
    """fmpy.simulate_fmu ends a co-simulation early, silently, on fmi2Discard."""
    with pytest.raises(hosts.FmuHostError, match=r"circuit\.bulk_modulus_Pa = -1\.0 Pa"):
        hosts.run_thruster_fmpy(fmus["thruster"], duration_s=1.0,
                                start_values={"circuit.bulk_modulus_Pa": -1.0})
    with pytest.raises(hosts.FmuHostError, match="healthy_motors = 9"):
        hosts.run_pair_fmpy(fmus["thruster"], fmus["controller"], duration_s=1.0,
                            ordering="jacobi", thruster_values={"healthy_motors": 9})


# --------------------------------------------------------------------------- pythonfmu's statuses

PROBE_SLAVE = textwrap.dedent("""
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
    from pythonfmu.enums import Fmi2Status


    class Probe(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.mode = 0
            self.register_variable(Integer("mode", causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed))
            self.register_variable(Real("x", causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        getter=lambda: 0.0, setter=self.set_x))

        def set_x(self, value):
            if self.mode == 4:
                raise RuntimeError("raised in a setter")
            if self.mode == 5:
                return Fmi2Status.error  # ignored: pythonfmu returns fmi2OK

        def exit_initialization_mode(self):
            if self.mode == 3:
                raise RuntimeError("raised in exit_initialization_mode")
            if self.mode == 5:
                return Fmi2Status.error  # ignored as well

        def do_step(self, current_time, step_size):
            if self.mode == 1:
                return False
            if self.mode == 2:
                raise RuntimeError("raised in do_step")
            return True
""")

PROBE_HOST = textwrap.dedent("""
    import sys
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(sys.argv[1])
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier="Probe",
                    instanceName="probe")
    fmu.instantiate(loggingOn=True)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setInteger([vr["mode"]], [int(sys.argv[2])])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    try:
        fmu.exitInitializationMode()
        fmu.setReal([vr["x"]], [1.0])
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        print("status 0", flush=True)
    except FMICallException as exc:
        print(f"status {exc.status}", flush=True)
    # no further call: after fmi2Fatal pythonfmu has released the Python object
""")


def test_pythonfmu_offers_a_python_slave_discard_or_fatal_but_no_error(tmp_path: Path) -> None:
    """Why the FMUs refuse the way they do (docs/fmu.md, "Errors"): in pythonfmu 0.7 a
    ``do_step`` returning False is fmi2Discard and a Python exception, in ``do_step``, in
    ``exit_initialization_mode`` or in a variable's setter (``fmi2SetReal``), is fmi2Fatal (and
    releases the slave while the host still holds it); what any other method returns is
    ignored (fmi2OK); nothing a Python slave does yields fmi2Error. Should a pythonfmu release
    change this, the test says so. Each case runs in its own process (after fmi2Fatal the
    instance must not be touched again)."""
    (tmp_path / "probe.py").write_text(PROBE_SLAVE)
    (tmp_path / "host.py").write_text(PROBE_HOST)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(tmp_path / "probe.py"),
                    "-d", str(tmp_path)], check=True, capture_output=True, timeout=60)
    statuses = {}
    for mode in range(6):
        res = subprocess.run([sys.executable, str(tmp_path / "host.py"),
                              str(tmp_path / "Probe.fmu"), str(mode)],
                             capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert res.returncode == 0, res.stdout + res.stderr
        statuses[mode] = int(res.stdout.split("status ")[-1])
    assert statuses == {0: 0, 1: FMI2_DISCARD, 2: FMI2_FATAL, 3: FMI2_FATAL, 4: FMI2_FATAL,
                        5: 0}
    assert FMI2_ERROR not in statuses.values()
