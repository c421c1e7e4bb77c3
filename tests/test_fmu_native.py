"""The native FMUs (azimuthsim fmu build, the default runtime): C binaries, no Python needed.

* what the binaries are: the .so links only libc, libm and the loader (ldd); the .dll is a
  PE32+ x86-64 DLL that exports the FMI 2.0 functions; fmpy validate is clean;
* what they compute: the thruster FMU, loaded by fmpy in a process that cannot import
  azimuthsim, gives the outputs of ``simulate_step`` (the readable path) over reference series
  of every shipped set, with load and lost motors, to 1e-9 relative (they are in fact the same
  doubles: tests/test_cgen.py shows the C is the Python, operation by operation), and a 1 %
  change of any one physical coefficient moves the outputs beyond that bound.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from azimuthsim.cosim.scheduler import SlewingRun, StepScenario, simulate_step
from azimuthsim.fmu import hosts
from azimuthsim.fmu.native_build import build_native_fmu, find_compiler
from azimuthsim.fmu.variables import THRUSTER_VARIABLES
from azimuthsim.params import load_params, params_to_dict

SETS = ("fs3510-paper", "fs3510-physical", "fs3510-realistic")
RELATIVE = 1e-9
OUTPUTS = ("azimuth_rad", "slew_rate_rad_per_s", "motor_speed_rad_per_s", "pressure_Pa",
           "pump_flow_m3_per_s", "motor_torque_Nm")


def _have(target: str) -> bool:
    try:
        find_compiler(target)  # type: ignore[arg-type]
    except Exception:
        return False
    return True


# CI installs both compilers (.ci/run): there a missing one fails instead of skipping
_CI = os.environ.get("CI") == "true"
pytestmark = pytest.mark.skipif(
    not _CI and (not _have("linux64") or not sys.platform.startswith("linux")),
    reason="needs a C compiler on Linux")
needs_mingw = pytest.mark.skipif(not _CI and not _have("win64"),
                                 reason="needs x86_64-w64-mingw32-gcc")


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Both FMUs of every set; linux64 and (if MinGW is there) win64 binaries."""
    out: dict[str, Path] = {}
    win64 = _CI or _have("win64")
    for s in SETS:
        d = tmp_path_factory.mktemp(s)
        out[s] = build_native_fmu("thruster", s, d, win64=win64, strict=True)
        out[s + "/controller"] = build_native_fmu("controller", s, d, win64=win64, strict=True)
    return out


def _extract(fmu: Path, member: str, tmp: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        return Path(z.extract(member, tmp))


# ----------------------------------------------------------------------------- the binaries


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_the_linux_binary_needs_no_python_only_libc_libm_and_the_loader(
        built: dict[str, Path], kind: str, tmp_path: Path) -> None:
    fmu = built["fs3510-realistic" + ("" if kind == "thruster" else "/controller")]
    name = fmu.stem
    so = _extract(fmu, f"binaries/linux64/{name}.so", tmp_path)
    ldd = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout
    libs = {line.split()[0] for line in ldd.splitlines() if line.strip()}
    allowed = ("linux-vdso.so", "libc.so", "libm.so", "ld-linux", "/lib64/ld-linux")
    assert libs and all(any(a in lib for a in allowed) for lib in libs), ldd
    assert "python" not in ldd.lower()
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True,
                        check=True).stdout
    exported = {line.split()[-1] for line in nm.splitlines()}
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2Reset", "fmi2GetReal",
            "fmi2GetRealStatus"} <= exported
    assert not any(s.startswith("as_") for s in exported)  # the kernel stays internal


def pe_exports(data: bytes) -> tuple[int, bool, set[str]]:
    """(machine, is a DLL, exported names) of a PE image (PE/COFF specification, sections 3
    and 6.3): the DOS header's e_lfanew, the COFF header, the PE32+ optional header's data
    directory 0 (export table) mapped through the section table."""
    assert data[:2] == b"MZ"
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    assert data[pe:pe + 4] == b"PE\0\0"
    machine, n_sections = struct.unpack_from("<HH", data, pe + 4)
    opt_size, characteristics = struct.unpack_from("<HH", data, pe + 20)
    opt = pe + 24
    assert struct.unpack_from("<H", data, opt)[0] == 0x20B  # PE32+
    export_rva = struct.unpack_from("<I", data, opt + 112)[0]
    sections: list[tuple[int, int, int]] = []
    for i in range(n_sections):
        s = opt + opt_size + 40 * i
        vsize, vaddr, raw_size, raw_ptr = struct.unpack_from("<IIII", data, s + 8)
        sections.append((int(vaddr), int(max(vsize, raw_size)), int(raw_ptr)))

    def offset(rva: int) -> int:
        for vaddr, size, raw in sections:
            if vaddr <= rva < vaddr + size:
                return rva - vaddr + raw
        raise AssertionError(f"rva {rva:#x} in no section")

    names: set[str] = set()
    if export_rva:
        e = offset(export_rva)
        n_names, _, names_rva = struct.unpack_from("<III", data, e + 24)
        for i in range(n_names):
            p = offset(struct.unpack_from("<I", data, offset(names_rva) + 4 * i)[0])
            names.add(data[p:data.index(b"\0", p)].decode())
    return machine, bool(characteristics & 0x2000), names


@needs_mingw
@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_the_win64_binary_is_an_x86_64_dll_that_exports_fmi2(built: dict[str, Path],
                                                              kind: str) -> None:
    fmu = built["fs3510-realistic" + ("" if kind == "thruster" else "/controller")]
    with zipfile.ZipFile(fmu) as z:
        data = z.read(f"binaries/win64/{fmu.stem}.dll")
    machine, dll, names = pe_exports(data)
    assert machine == 0x8664 and dll  # IMAGE_FILE_MACHINE_AMD64, IMAGE_FILE_DLL
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2Reset", "fmi2FreeInstance",
            "fmi2GetTypesPlatform"} <= names
    assert b"python" not in data.lower()


@pytest.mark.parametrize("kind", ["thruster", "controller"])
def test_fmpy_validate_is_clean(built: dict[str, Path], kind: str) -> None:
    from fmpy.validation import validate_fmu

    fmu = built["fs3510-realistic" + ("" if kind == "thruster" else "/controller")]
    assert validate_fmu(str(fmu)) == []


def test_the_model_description_says_no_execution_tool_and_lists_the_sources(
        built: dict[str, Path]) -> None:
    with zipfile.ZipFile(built["fs3510-realistic"]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = set(z.namelist())
        info = json.loads(z.read("resources/azimuthsim_fmu.json"))
    cs = root.find("CoSimulation")
    assert cs is not None and cs.get("needsExecutionTool") == "false"
    files = [f.get("name") for f in cs.iter("File")]
    assert files == ["thruster.c"] and "sources/thruster.c" in names
    assert {"sources/azimuthsim_kernel.h", "sources/azimuthsim_model.h"} <= names
    assert info["runtime"] == "native" and info["params"] == "fs3510-realistic"
    cats = [c.get("name") for c in root.iter("Category")]
    assert cats == ["logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                    "logCalls"]
    by_name = {sv.get("name"): sv for sv in root.iter("ScalarVariable")}
    assert list(by_name) == [v.name for v in THRUSTER_VARIABLES]
    p = load_params("fs3510-realistic")
    start = by_name["motor.shaft_inertia_kg_m2"][0].get("start")
    assert start is not None and float(start) == p.motor.shaft_inertia_kg_m2


def test_the_build_is_reproducible(built: dict[str, Path], tmp_path: Path) -> None:
    """The same set builds the same .fmu, byte for byte (model description and GUID, both
    binaries, the sources: no path of the build machine, no time stamp); another set, another
    GUID."""
    win64 = _CI or _have("win64")
    again = build_native_fmu("thruster", "fs3510-realistic", tmp_path, win64=win64, strict=True)
    assert again.read_bytes() == built["fs3510-realistic"].read_bytes()
    with zipfile.ZipFile(again) as z:
        kernel = z.read("sources/azimuthsim_kernel.h").decode()
        guid = ET.fromstring(z.read("modelDescription.xml")).get("guid")
    assert str(Path(__file__).resolve().parents[1]) not in kernel
    with zipfile.ZipFile(built["fs3510-paper"]) as c:
        assert ET.fromstring(c.read("modelDescription.xml")).get("guid") != guid


# ----------------------------------------------------------------------------- the physics

# The reference series: a far turn just past eq. (12)'s threshold (90.5 deg: far gains; a 1 %
# larger threshold makes it near), a near correction, load or lost motors, and a long turn on
# far gains.
CASES: tuple[dict[str, Any], ...] = (
    {"target_rad": math.radians(90.5), "duration_s": 14.0},
    {"target_rad": math.radians(-175.0), "duration_s": 16.0, "load_torque_Nm": 45.0,
     "healthy_motors": 3},
    {"target_rad": math.radians(12.0), "duration_s": 6.0, "load_torque_Nm": -20.0,
     "initial_azimuth_rad": math.radians(4.0), "healthy_motors": 5},
    # without eq. (10): 300 deg the long way, far gains for several outer periods
    {"target_rad": math.radians(300.0), "duration_s": 12.0, "optimize": False},
    # a 4 s outer period: the unsaturated far gains of the 90.5 deg turn act for 4 s
    {"target_rad": math.radians(90.5), "duration_s": 12.0, "outer_period_s": 4.0},
)

_RUNNER = r"""
import json, sys, importlib.util
assert importlib.util.find_spec("azimuthsim") is None, "azimuthsim is importable"
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
import numpy as np
job = json.loads(sys.argv[1])
md = read_model_description(job["fmu"])
vr = {v.name: v.valueReference for v in md.modelVariables}
kind = {v.name: v.type for v in md.modelVariables}
result = []
for case in job["cases"]:
    unzipped = extract(job["fmu"])
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    for name, value in {**job["params"], **case["start"]}.items():
        if kind[name] == "Real":
            s.setReal([vr[name]], [float(value)])
        elif kind[name] == "Integer":
            s.setInteger([vr[name]], [int(value)])
        else:
            s.setBoolean([vr[name]], [bool(value)])
    s.enterInitializationMode()
    s.exitInitializationMode()
    outs = [vr[n] for n in job["outputs"]]
    rows = [s.getReal(outs)]
    for k in range(case["steps"]):
        s.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
        rows.append(s.getReal(outs))
    s.terminate()
    s.freeInstance()
    result.append(rows)
print(json.dumps(result))
"""


def _isolated_env() -> dict[str, str]:
    """A process that finds fmpy and numpy (site-packages) but not azimuthsim: ``-S`` skips
    site.py and with it the editable install's .pth hook; the site-packages folder is added
    as a plain path entry."""
    import fmpy

    return {"PYTHONPATH": str(Path(fmpy.__file__).parents[1]), "PATH": "/usr/bin:/bin"}


def _start_values(case: dict[str, Any]) -> dict[str, Any]:
    start = {"azimuth_setpoint_rad": case["target_rad"]}
    for key in ("load_torque_Nm", "healthy_motors", "initial_azimuth_rad", "optimize",
                "outer_period_s"):
        if key in case:
            start[key] = case[key]
    return start


def run_isolated(fmu: Path, params: dict[str, float], cases: tuple[dict[str, Any], ...]
                 ) -> list[np.ndarray]:
    job = {"fmu": str(fmu), "params": params, "outputs": list(OUTPUTS),
           "cases": [{"start": _start_values(c), "steps": round(c["duration_s"] / 0.01)}
                     for c in cases]}
    done = subprocess.run([sys.executable, "-S", "-c", _RUNNER, json.dumps(job)],
                          capture_output=True, text=True, check=False, env=_isolated_env())
    assert done.returncode == 0, done.stderr
    return [np.array(rows) for rows in json.loads(done.stdout)]


def native_runs(p: Any) -> list[SlewingRun]:
    return [simulate_step(p, StepScenario(**c)) for c in CASES]


def max_relative_error(fmu_rows: np.ndarray, run: SlewingRun) -> float:
    worst = 0.0
    for j, name in enumerate(OUTPUTS):
        want = getattr(run, name)
        scale = max(float(np.max(np.abs(want))), 1e-300)
        worst = max(worst, float(np.max(np.abs(fmu_rows[:, j] - want))) / scale)
    return worst


@pytest.mark.parametrize("set_name", SETS)
def test_the_native_fmu_without_azimuthsim_is_simulate_step(built: dict[str, Path],
                                                            set_name: str) -> None:
    """fmpy in a process that cannot import azimuthsim; the outputs at every 0.01 s step are
    the readable path's (each relative to the output's largest magnitude in the run)."""
    rows = run_isolated(built[set_name], {}, CASES)
    for fmu_rows, run in zip(rows, native_runs(load_params(set_name)), strict=True):
        assert fmu_rows.shape == (len(run.time_s), len(OUTPUTS))
        assert max_relative_error(fmu_rows, run) <= RELATIVE
        assert np.max(np.abs(run.azimuth_rad - run.azimuth_rad[0])) > math.radians(5.0)


def _coefficients() -> list[str]:
    return [v.name for v in THRUSTER_VARIABLES if v.is_schema_parameter and v.kind == "real"]


def _worst_after_change(built: dict[str, Path], set_name: str, name: str,
                        reference: list[SlewingRun]) -> float:
    section, field = name.split(".")
    value = float(params_to_dict(load_params(set_name))[section][field])
    changed = value * 1.01 if value != 0.0 else 1e-3
    if name == "pump.flow_limit_m3_per_s":  # at the full-stroke flow in some sets: 1 % less
        changed = value * 0.99
    rows = run_isolated(built[set_name], {name: changed}, CASES)
    return max(max_relative_error(r, run) for r, run in zip(rows, reference, strict=True))


def test_a_one_percent_change_of_any_coefficient_fails_the_comparison(
        built: dict[str, Path]) -> None:
    """Each physical coefficient, 1 % larger in the FMU only, moves its outputs by more than
    the bound of the test above: the comparison sees every coefficient (none is ignored,
    swapped or hard-wired in the glue). fs3510-realistic first; its far gains equal the near
    ones and act only while eq. (11) is saturated, so they and eq. (12)'s threshold cannot
    show there, and are checked on fs3510-physical, whose far gains differ (the paper set's
    inertia makes its motor too slow for K_D,far to move it by 1e-9: 2.5e-10)."""
    other = "fs3510-physical"
    reference = {s: native_runs(load_params(s)) for s in ("fs3510-realistic", other)}
    missed = []
    for name in _coefficients():
        worst = {s: _worst_after_change(built, s, name, reference[s])
                 for s in ("fs3510-realistic",)}
        if worst["fs3510-realistic"] <= RELATIVE:
            worst[other] = _worst_after_change(built, other, name, reference[other])
        if max(worst.values()) <= RELATIVE:
            missed.append(f"{name}: {worst}")
    assert not missed, missed


def test_the_native_thruster_matches_in_fmpy_and_libcosim_hosts(built: dict[str, Path]) -> None:
    """The ordinary host runners (hosts.py) give the same run for the native FMU."""
    p = load_params("fs3510-paper")
    native = simulate_step(p, StepScenario(target_rad=math.pi, duration_s=20.0))
    for run in (hosts.run_thruster_fmpy(built["fs3510-paper"], duration_s=20.0,
                                        start_values={"azimuth_setpoint_rad": math.pi}),
                hosts.run_thruster_libcosim(built["fs3510-paper"], duration_s=20.0,
                                            start_values={"azimuth_setpoint_rad": math.pi})):
        assert hosts.max_azimuth_difference_deg(run, native) <= 1e-9
    assert shutil.which("ldd") is not None


@pytest.mark.parametrize(("cc", "says"), [
    ("false", "the linux64 compiler failed (false, exit 1)"),
    ("gcc -fsyntax-only", "exited 0 but wrote no library"),
    ("'unterminated", "cannot be read as a command"),
    ("/nonexistent/cc", "is not an executable"),
])
def test_a_compiler_that_fails_is_one_line_exit_2_and_leaves_no_folder(
        tmp_path: Path, cc: str, says: str) -> None:
    out = tmp_path / "new" / "deep"
    env = {**os.environ, "CC": cc}
    cli = Path(sys.executable).with_name("azimuthsim")  # the venv's console script
    done = subprocess.run([str(cli), "fmu", "build", "--no-win64", "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=120, check=False)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], done.stderr
    assert not (tmp_path / "new").exists()
