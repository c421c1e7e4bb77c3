"""OSP-ready FMUs: ``<Name>_OspModelDescription.xml`` beside each FMU (OSP-IS 1.0 variable
groups and units), libcosim running a structure wired by ``VariableGroupConnection`` only, and
an FMU instance that imports no heavy package (numba, scipy, matplotlib, ...).

Structure of the file: OSP-IS 1.0 (``OspModelDescription-1.0.0.xsd``,
open-simulation-platform/osp-validator) as OSP's dp-ship demo case writes it
(open-simulation-platform/demo-cases ``dp-ship/OSOM_OspModelDescription.xml``); libcosim's
reading of it: ``src/cosim/osp_config_parser.cpp`` (groups by name, variables by ``ref``,
connected one by one in order).
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from azimuthsim.cli import app
from azimuthsim.cosim.scheduler import simulate_step
from azimuthsim.fmu import hosts
from azimuthsim.fmu.build import (
    build_controller_fmu,
    build_thruster_fmu,
    osp_model_description,
    osp_model_description_path,
)
from azimuthsim.fmu.native_build import build_native_fmu
from azimuthsim.fmu.variables import (
    CONTROLLER_OSP_GROUPS,
    CONTROLLER_VARIABLES,
    OSP_GROUP_ORDER,
    OSP_MODEL_DESCRIPTION_NS,
    THRUSTER_OSP_GROUPS,
    THRUSTER_VARIABLES,
    OspGroup,
    base_unit_exponents,
    check_osp_groups,
    osp_groups_markdown,
)
from azimuthsim.params import load_params

ROOT = Path(__file__).resolve().parents[1]
STRUCTURE = ROOT / "examples" / "osp" / "OspSystemStructure.xml"
OSP_NS = {"o": OSP_MODEL_DESCRIPTION_NS}
SS_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
EXACT_DEG = 1e-9  # as tests/test_fmu_hosts.py: 5 orders above the rounding seen (4e-14 deg)
DURATION_S = 20.0  # the 180 deg step switches gains at 14 s / 15 s (docs/fmu.md): inside
HEAVY = ("numba", "llvmlite", "scipy", "matplotlib", "control", "pyarrow", "dask",
         "distributed", "pandas", "typer")


@pytest.fixture(scope="module", params=["native", "python"])
def fmu_dir(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Both FMUs of fs3510-paper, for each runtime (the same variables and groups)."""
    out = tmp_path_factory.mktemp(f"osp-groups-{request.param}")
    if request.param == "native":
        build_native_fmu("thruster", "fs3510-paper", out, win64=False, strict=True)
        build_native_fmu("controller", "fs3510-paper", out, win64=False, strict=True)
    else:
        build_thruster_fmu("fs3510-paper", out)
        build_controller_fmu("fs3510-paper", out)
    return out


def _md(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _osp(path: Path) -> ET.Element:
    return ET.parse(path).getroot()


@pytest.mark.parametrize("name", ["AzimuthThruster", "AzimuthController"])
def test_build_writes_an_osp_model_description_whose_names_and_units_are_the_fmus(
        fmu_dir: Path, name: str) -> None:
    fmu = fmu_dir / f"{name}.fmu"
    osp_path = fmu_dir / f"{name}_OspModelDescription.xml"
    assert osp_model_description_path(fmu) == osp_path and osp_path.is_file()
    root = _osp(osp_path)
    assert root.tag == f"{{{OSP_MODEL_DESCRIPTION_NS}}}OspModelDescription"
    assert root.get("version") == "1.0"  # fixed="1.0" in the schema
    assert [c.tag.split("}")[1] for c in root] == ["UnitDefinitions", "VariableGroups"]
    md = _md(fmu)
    md_vars = {str(sv.get("name")): sv for sv in md.findall("./ModelVariables/ScalarVariable")}
    md_units = {str(u.get("name")): dict(u[0].attrib) for u in md.findall("./UnitDefinitions/Unit")}
    osp_units = {str(u.get("name")): {k: int(v) for k, v in u[0].attrib.items()}
                 for u in root.findall("./o:UnitDefinitions/o:Unit", OSP_NS)}
    refs = root.findall("./o:VariableGroups//o:Variable", OSP_NS)
    assert refs
    for var in refs:
        ref, unit = str(var.get("ref")), var.get("unit")
        assert ref in md_vars, ref  # OSP-IS: "must match exactly"
        typ = md_vars[ref][0]
        assert typ.tag == "Real"
        assert unit == typ.get("unit"), ref  # the unit modelDescription.xml declares
        assert unit in osp_units  # ... and declared here too, with the same exponents
        assert osp_units[unit] == {k: int(v) for k, v in md_units[unit].items()}
        assert osp_units[unit] == base_unit_exponents(unit)
    assert set(osp_units) == {v.get("unit") for v in refs}  # no unit left unused


def test_the_groups_follow_the_schema_order_and_sizes(fmu_dir: Path) -> None:
    """OSP-IS 1.0's VariableGroupsType is an xs:sequence (types in a fixed order) and each typed
    group holds one to three Variables; group names are unique."""
    for name in ("AzimuthThruster", "AzimuthController"):
        groups = list(_osp(fmu_dir / f"{name}_OspModelDescription.xml").find(
            "./o:VariableGroups", OSP_NS) or [])
        kinds = [g.tag.split("}")[1] for g in groups]
        assert [OSP_GROUP_ORDER.index(k) for k in kinds] == sorted(
            OSP_GROUP_ORDER.index(k) for k in kinds)
        names = [g.get("name") for g in groups]
        assert len(set(names)) == len(names)
        for g, kind in zip(groups, kinds, strict=True):
            assert 1 <= len(g) <= (10**9 if kind == "Generic" else 3)
            assert all(v.tag.split("}")[1] == "Variable" for v in g)


def test_the_azimuth_groups_are_dp_ships_command_and_actual_angle() -> None:
    """dp-ship connects ``azimuthAngleCommand`` (AngularDisplacement) to ``azimuthAngle``."""
    root = ET.fromstring(osp_model_description("thruster"))
    by_name = {g.get("name"): g for g in root.find("./o:VariableGroups", OSP_NS) or []}
    for group, ref, causality in (("azimuthAngleCommand", "azimuth_setpoint_rad", "input"),
                                  ("azimuthAngle", "azimuth_rad", "output")):
        el = by_name[group]
        assert el.tag == f"{{{OSP_MODEL_DESCRIPTION_NS}}}AngularDisplacement"
        assert [(v.get("ref"), v.get("unit")) for v in el] == [(ref, "rad")]
        assert {v.name: v.causality for v in THRUSTER_VARIABLES}[ref] == causality


def test_the_group_checker_refuses_what_the_schema_or_libcosim_would() -> None:
    good = THRUSTER_OSP_GROUPS
    check_osp_groups(good, THRUSTER_VARIABLES)
    check_osp_groups(CONTROLLER_OSP_GROUPS, CONTROLLER_VARIABLES)
    bad = {
        "order": (good[-1], good[0]),
        "duplicate name": (good[0], replace(good[1], name=good[0].name)),
        "four in a typed group": (OspGroup("AngularDisplacement", "x", (
            "azimuth_rad", "motor_angle_rad", "swash_angle_rad", "azimuth_rad")),),
        "unknown variable": (OspGroup("Torque", "x", ("no_such_Nm",)),),
        "a parameter": (OspGroup("Generic", "x", ("inner_period_s",)),),
        "mixed causality": (OspGroup("Generic", "x", ("azimuth_rad", "load_torque_Nm")),),
        "not a Real": (OspGroup("Generic", "x", ("healthy_motors",)),),
        "unknown type": (OspGroup("Angle", "x", ("azimuth_rad",)),),
    }
    for case, groups in bad.items():
        with pytest.raises(ValueError):
            check_osp_groups(groups, THRUSTER_VARIABLES)
            pytest.fail(case)


def _grouped_structure(folder: Path, *, mixed: bool = False) -> Path:
    """examples/osp/OspSystemStructure.xml (same case) with its four VariableConnections
    replaced by two VariableGroupConnections (``mixed``: the motor angle's stays scalar, as
    when the thruster goes into a structure whose other FMUs have no groups)."""
    ET.register_namespace("", SS_NS)
    tree = ET.parse(STRUCTURE)
    connections = tree.getroot().find(f"{{{SS_NS}}}Connections")
    assert connections is not None
    for child in list(connections):
        if not (mixed and child.find(f"{{{SS_NS}}}Variable[@name='motor_angle_rad']")
                is not None):
            connections.remove(child)
    links = [("controller", "thruster", "outerLoopCommand", "outerLoopCommand")]
    if not mixed:
        links.append(("thruster", "controller", "motorAngle", "motorAngle"))
    for a, b, group_a, group_b in links:
        conn = ET.SubElement(connections, f"{{{SS_NS}}}VariableGroupConnection")
        ET.SubElement(conn, f"{{{SS_NS}}}VariableGroup", {"simulator": a, "name": group_a})
        ET.SubElement(conn, f"{{{SS_NS}}}VariableGroup", {"simulator": b, "name": group_b})
    assert len(connections) == 2
    path = folder / "OspSystemStructure.xml"
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


@pytest.mark.parametrize("mixed", [False, True], ids=["groups only", "groups and scalars"])
def test_libcosim_runs_the_pair_wired_by_variable_group_connections(
        fmu_dir: Path, tmp_path: Path, mixed: bool) -> None:
    """Grouped links are the four scalar links: the run is the native run with libcosim's
    one-period command delay (docs/fmu.md), to the last bit. A group with K_P and K_D swapped,
    or a link missing, changes the run by degrees (far above EXACT_DEG)."""
    for fmu in fmu_dir.iterdir():
        if fmu.suffix in (".fmu", ".xml"):
            (tmp_path / fmu.name).write_bytes(fmu.read_bytes())
    structure = _grouped_structure(tmp_path, mixed=mixed)
    osp = hosts.run_osp(structure, duration_s=DURATION_S)
    case = hosts.native_scenario(structure, DURATION_S,
                                 command_delay_periods=hosts.LIBCOSIM_COMMAND_DELAY_PERIODS)
    native = simulate_step(load_params("fs3510-paper"), case)
    assert osp.time_s.size == native.time_s.size
    assert hosts.max_azimuth_difference_deg(osp, native) <= EXACT_DEG
    assert math.degrees(float(osp.outputs["azimuth_rad"][-1])) > 150.0  # it turned (166 deg)


def test_libcosim_needs_the_osp_model_description_for_group_connections(
        fmu_dir: Path, tmp_path: Path) -> None:
    """Without the file beside the FMU libcosim cannot resolve the groups: the file is used."""
    for fmu in ("AzimuthThruster.fmu", "AzimuthController.fmu"):
        (tmp_path / fmu).write_bytes((fmu_dir / fmu).read_bytes())
    structure = _grouped_structure(tmp_path)
    with pytest.raises(hosts.FmuHostError, match="extended model description"):
        hosts.run_osp(structure, duration_s=1.0)


def test_fmu_build_cli_writes_the_osp_model_description(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["fmu", "build-controller", "--params", "fs3510-paper",
                                   "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "AzimuthController_OspModelDescription.xml" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "AzimuthController.fmu", "AzimuthController_OspModelDescription.xml"]


def _modules_after(code: str) -> list[str]:
    probe = (f"import sys\n{code}\n"
             f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=120)
    return [m for m in out.stdout.strip().split(",") if m]


def test_the_slave_module_imports_no_heavy_package() -> None:
    """What an FMU instance imports (pythonfmu's entry module imports this module): numpy and
    the Python path of the model, not numba (0.25 s), scipy, plotting or the CLI."""
    assert _modules_after("import azimuthsim.fmu.slaves") == []


def test_numba_code_still_sees_every_jitable_function_once_numba_is_imported() -> None:
    """numba is imported lazily (azimuthsim.jit): importing the kernels does not load it, and a
    user's njit function calling an element function compiles once numba is imported later
    (the compiled engines against the Python ones: tests/test_kernels.py)."""
    code = textwrap.dedent("""
        import math
        import azimuthsim.slewing.kernels
        from azimuthsim.slewing.gear import motor_angle_from_azimuth
        from azimuthsim.mathfn import tanh, tanh_poly
        assert "numba" not in sys.modules
        import numba
        f = numba.njit(lambda a: motor_angle_from_azimuth(a, 10.0))
        assert f(0.5) == 5.0
        g = numba.njit(lambda x: tanh(x))
        assert g(0.3) == tanh_poly(0.3)  # the overload of mathfn, not math.tanh
    """)
    assert "numba" in _modules_after(code)



LEADER_FOLLOWER = f"""<?xml version="1.0" encoding="utf-8"?>
<OspSystemStructure xmlns="{SS_NS}" version="0.1">
    <StartTime>0.0</StartTime>
    <BaseStepSize>0.025</BaseStepSize>
    <Algorithm>fixedStep</Algorithm>
    <Simulators>
        <Simulator name="leader" source="AzimuthThruster.fmu" stepSize="0.025">
            <InitialValues>
                <InitialValue variable="inner_period_s"><Real value="0.005"/></InitialValue>
                <InitialValue variable="azimuth_setpoint_rad">
                    <Real value="1.5707963267948966"/>
                </InitialValue>
            </InitialValues>
        </Simulator>
        <Simulator name="follower" source="AzimuthThruster.fmu" stepSize="0.025">
            <InitialValues>
                <InitialValue variable="inner_period_s"><Real value="0.005"/></InitialValue>
            </InitialValues>
        </Simulator>
    </Simulators>
    <Connections>
        <VariableGroupConnection>
            <VariableGroup simulator="leader" name="azimuthAngle"/>
            <VariableGroup simulator="follower" name="azimuthAngleCommand"/>
        </VariableGroupConnection>
    </Connections>
</OspSystemStructure>
"""
"""docs/fmu.md's recipe on a host step that is no multiple of 0.01 s (0.025 s: inner_period_s
0.005 s, 5 ticks a step; outer_period_s 1 s = 200 ticks stays), two thrusters wired by their
azimuthAngle -> azimuthAngleCommand groups, both with the outer loop inside."""


def test_two_thrusters_on_a_0_025_s_host_step_follow_the_recipes_sampling(
        fmu_dir: Path) -> None:
    """The leader is the native run at T_in = 0.005 s to the last bit. The follower's setpoint
    is the leader's azimuth as libcosim hands it over (the value at each communication point,
    set before the step from there) and, with the outer loop inside, is sampled only at whole
    seconds: the follower equals ThrusterCore driven so, and stays at rest over [0, 1 s]."""
    from azimuthsim.cosim.scheduler import StepScenario
    from azimuthsim.fmu.core import ThrusterConfig, ThrusterCore, ThrusterInputs

    step_s, duration_s = 0.025, 10.0
    structure = fmu_dir / "LeaderFollower.xml"
    structure.write_text(LEADER_FOLLOWER, "utf-8")
    leader = hosts.run_osp(structure, duration_s=duration_s, thruster="leader")
    follower = hosts.run_osp(structure, duration_s=duration_s, thruster="follower")
    p = load_params("fs3510-paper")
    native = simulate_step(p, StepScenario(target_rad=math.pi / 2, duration_s=duration_s,
                                           inner_period_s=0.005))
    assert hosts.max_azimuth_difference_deg(leader, native) <= EXACT_DEG

    core = ThrusterCore(ThrusterConfig.create(
        p, inner_period_s=0.005, outer_period_s=1.0, start_time_s=0.0,
        initial_azimuth_rad=0.0, optimize=True, external_outer_loop=False))
    expected = [core.outputs().azimuth_rad]
    for k, theta_d in enumerate(leader.azimuth_rad[:-1]):
        core.step(k * step_s, step_s, ThrusterInputs(float(theta_d), 0.0,
                                                     p.motor.motors_installed, 0.0, 0.0, 0.0))
        expected.append(core.outputs().azimuth_rad)
    assert follower.time_s.size == len(expected)
    assert max(abs(a - b) for a, b in zip(follower.azimuth_rad, expected, strict=True)) <= (
        math.radians(EXACT_DEG))
    at_rest = follower.time_s <= 1.0  # setpoint sampled at t = 0: the leader's 0 rad
    assert np.all(follower.azimuth_rad[at_rest] == 0.0)
    assert follower.azimuth_rad[-1] > math.radians(10.0)  # and then it follows (15.6 deg)


def test_docs_list_the_groups_as_the_code_writes_them() -> None:
    text = (ROOT / "docs" / "fmu.md").read_text("utf-8")
    assert osp_groups_markdown(THRUSTER_OSP_GROUPS, THRUSTER_VARIABLES) in text
    assert osp_groups_markdown(CONTROLLER_OSP_GROUPS, CONTROLLER_VARIABLES) in text


def _subset_schema() -> str:
    """The part of OSP-IS 1.0's schema these files use, transcribed from
    ``OspModelDescription-1.0.0.xsd`` (osp-validator) and FMI 2.0's ``fmi2Unit``: the root with
    ``version`` fixed to 1.0, optional UnitDefinitions, VariableGroups as a sequence of the
    group types in the schema's order, typed groups of one to three Variables, Generic groups
    of Variables then nested groups."""
    typed = OSP_GROUP_ORDER[1:]
    group_seq = "".join(
        f'<xs:element name="{k}" type="osp:{"generic" if k == "Generic" else "typed"}" '
        'minOccurs="0" maxOccurs="unbounded"/>' for k in OSP_GROUP_ORDER)
    exps = "".join(f'<xs:attribute name="{b}" type="xs:int"/>'
                   for b in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
    return f"""<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema"
        xmlns:osp="{OSP_MODEL_DESCRIPTION_NS}" targetNamespace="{OSP_MODEL_DESCRIPTION_NS}"
        elementFormDefault="qualified">
      <xs:complexType name="variable">
        <xs:attribute name="ref" type="xs:string" use="required"/>
        <xs:attribute name="unit" type="xs:string"/>
      </xs:complexType>
      <xs:complexType name="typed">
        <xs:sequence><xs:element name="Variable" type="osp:variable" maxOccurs="3"/></xs:sequence>
        <xs:attribute name="name" type="xs:string" use="required"/>
      </xs:complexType>
      <xs:complexType name="generic">
        <xs:sequence>
          <xs:element name="Variable" type="osp:variable" minOccurs="0" maxOccurs="unbounded"/>
          <xs:element name="Generic" type="osp:generic" minOccurs="0" maxOccurs="unbounded"/>
          {"".join(f'<xs:element name="{k}" type="osp:typed" minOccurs="0" '
                   'maxOccurs="unbounded"/>' for k in typed)}
        </xs:sequence>
        <xs:attribute name="name" type="xs:string" use="required"/>
      </xs:complexType>
      <xs:element name="OspModelDescription">
        <xs:complexType>
          <xs:sequence>
            <xs:element name="UnitDefinitions" minOccurs="0"><xs:complexType><xs:sequence>
              <xs:element name="Unit" minOccurs="0" maxOccurs="unbounded"><xs:complexType>
                <xs:sequence><xs:element name="BaseUnit" minOccurs="0"><xs:complexType>
                  {exps}
                  <xs:attribute name="factor" type="xs:double"/>
                  <xs:attribute name="offset" type="xs:double"/>
                </xs:complexType></xs:element></xs:sequence>
                <xs:attribute name="name" type="xs:normalizedString" use="required"/>
              </xs:complexType></xs:element>
            </xs:sequence></xs:complexType></xs:element>
            <xs:element name="VariableGroups" minOccurs="0"><xs:complexType><xs:sequence>
              {group_seq}
            </xs:sequence></xs:complexType></xs:element>
          </xs:sequence>
          <xs:attribute name="version" type="xs:string" use="required" fixed="1.0"/>
        </xs:complexType>
      </xs:element>
    </xs:schema>"""


def test_the_files_are_valid_against_the_osp_is_schema_they_use() -> None:
    etree = pytest.importorskip("lxml.etree")  # fmpy's dependency
    schema = etree.XMLSchema(etree.fromstring(_subset_schema().encode()))
    for kind in ("thruster", "controller"):
        doc = etree.fromstring(osp_model_description(kind))
        assert schema.validate(doc), schema.error_log
    # and it can fail: two groups out of the schema's order, a typed group of four
    doc = etree.fromstring(osp_model_description("thruster"))
    groups = doc.find(f"{{{OSP_MODEL_DESCRIPTION_NS}}}VariableGroups")
    groups.insert(0, groups[-1])
    assert not schema.validate(doc)
    doc = etree.fromstring(osp_model_description("controller"))
    angle = doc.find(f".//{{{OSP_MODEL_DESCRIPTION_NS}}}AngularDisplacement")
    for _ in range(3):
        angle.append(etree.fromstring(f'<Variable xmlns="{OSP_MODEL_DESCRIPTION_NS}" '
                                      'ref="delta_beta_rad"/>'))
    assert not schema.validate(doc)
