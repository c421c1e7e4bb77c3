"""The FMUs in real hosts (fmpy, libcosim) against azimuthsim's native two-rate run.

Each FMU run is compared with the native run of the same case, hold semantics included: the
thruster FMU alone (its outer loop inside) and both FMUs in the native order (the controller's
command handed over before the thruster steps) with the paper's scheme
(``command_delay_periods = 0``); both FMUs in libcosim, whose fixed-step algorithm hands the
1 s controller's command over at the end of its step, with the native run that delays the outer
command one outer period (``command_delay_periods = 1``, docs/fmu.md "Hold and ordering
semantics").

Tolerances. The issue's acceptance bound is 0.1 deg. In each like-for-like pair the FMU calls the
very functions the scheduler calls, in the same order, on the same doubles (FMI passes doubles
through unchanged), so the runs agree to rounding: measured 0 deg exactly against the Python
engine (and ~1e-14 deg against the compiled one, whose floating-point contractions differ). These
tests ask for EXACT_DEG = 1e-9 deg: five orders of magnitude above that rounding, and far below
what a semantic slip gives (the wrong command delay: 13.7 deg for the 180 deg step; an inner
tick out of step: the slew rate times 0.01 s, up to 0.14 deg at top speed, which 0.1 deg alone
would not always catch). The delay-0 difference of the OSP run is asserted as a measured fact
(> 1 deg after the gain switch), which shows that the like-for-like check tells the two
semantics apart.

Every comparison runs on both runtimes (``runtime``: the native C binaries, the default, and the
pythonfmu build), which give the same doubles.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

import azimuthsim
from azimuthsim.cosim.scheduler import SlewingRun, StepScenario, simulate_step
from azimuthsim.fmu import hosts
from azimuthsim.fmu.build import build_controller_fmu, build_thruster_fmu
from azimuthsim.fmu.native_build import build_native_fmu
from azimuthsim.params import SlewingParams

ROOT = Path(__file__).resolve().parents[1]
STRUCTURE = ROOT / "examples" / "osp" / "OspSystemStructure.xml"
EXACT_DEG = 1e-9
ISSUE_DEG = 0.1
DURATION_S = 40.0  # the 180 deg step has turned and settled to within 1 deg by then


def build_pair(runtime: str, set_name: str, out: Path) -> Path:
    """Both FMUs of ``set_name`` in ``out``, native (linux64 only) or pythonfmu."""
    if runtime == "native":
        build_native_fmu("thruster", set_name, out, win64=False, strict=True)
        build_native_fmu("controller", set_name, out, win64=False, strict=True)
    else:
        build_thruster_fmu(set_name, out)
        build_controller_fmu(set_name, out)
    return out


@pytest.fixture(scope="module", params=["native", "python"])
def fmu_dir(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = build_pair(request.param, "fs3510-paper", tmp_path_factory.mktemp(request.param))
    shutil.copyfile(STRUCTURE, out / STRUCTURE.name)
    return out


@pytest.fixture(scope="module")
def python_fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = build_pair("python", "fs3510-paper", tmp_path_factory.mktemp("python-only"))
    shutil.copyfile(STRUCTURE, out / STRUCTURE.name)
    return out


@pytest.fixture(scope="module")
def native_fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_pair("native", "fs3510-paper", tmp_path_factory.mktemp("native-only"))


@pytest.fixture(scope="module")
def native_180(paper_params: SlewingParams) -> SlewingRun:
    """The paper's scheme: the command computed at t_k acts from t_k."""
    return simulate_step(paper_params, StepScenario(target_rad=math.pi, duration_s=DURATION_S))


@pytest.fixture(scope="module")
def native_180_delay_1(paper_params: SlewingParams) -> SlewingRun:
    """libcosim's exchange: the command computed at t_k acts from t_{k+1}."""
    return simulate_step(paper_params, StepScenario(
        target_rad=math.pi, duration_s=DURATION_S,
        command_delay_periods=hosts.LIBCOSIM_COMMAND_DELAY_PERIODS))


def staged_structure(fmu_dir: Path, name: str, setpoint_rad: float) -> Path:
    """The checked-in structure with another setpoint (same FMUs, same folder)."""
    ns = {"osp": "http://opensimulationplatform.com/MSMI/OSPSystemStructure"}
    ET.register_namespace("", ns["osp"])
    tree = ET.parse(STRUCTURE)
    for iv in tree.getroot().iterfind(".//osp:InitialValue", ns):
        if iv.get("variable") == "azimuth_setpoint_rad":
            iv[0].set("value", repr(setpoint_rad))
    path = fmu_dir / name
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


def test_the_structure_file_is_the_papers_two_rate_case(fmu_dir: Path) -> None:
    sims = {Path(s.source).stem: s for s in hosts.read_osp_structure(STRUCTURE).values()}
    assert sims["AzimuthThruster"].step_size_s == 0.01
    assert sims["AzimuthController"].step_size_s == 1.0
    assert sims["AzimuthThruster"].initial_values["external_outer_loop"] is True
    s = hosts.native_scenario(STRUCTURE, DURATION_S)
    assert (s.target_rad, s.inner_period_s, s.outer_period_s) == (math.pi, 0.01, 1.0)
    assert s.command_delay_periods == 0
    assert hosts.native_scenario(STRUCTURE, DURATION_S,
                                 command_delay_periods=1).command_delay_periods == 1


@pytest.mark.parametrize("step_s", [0.01, 1.0])
def test_thruster_alone_in_fmpy_is_the_native_run(fmu_dir: Path, native_180: SlewingRun,
                                                  step_s: float) -> None:
    run = hosts.run_thruster_fmpy(fmu_dir / "AzimuthThruster.fmu", duration_s=DURATION_S,
                                  step_s=step_s, start_values={"azimuth_setpoint_rad": math.pi})
    assert run.time_s[0] == 0.0 and run.time_s[-1] == pytest.approx(DURATION_S)
    assert hosts.max_azimuth_difference_deg(run, native_180) <= EXACT_DEG
    idx = np.rint(run.time_s / 0.01).astype(int)
    np.testing.assert_allclose(run.outputs["pressure_Pa"], native_180.pressure_Pa[idx],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(run.outputs["pump_flow_m3_per_s"],
                               native_180.pump_flow_m3_per_s[idx], rtol=0, atol=1e-15)
    np.testing.assert_allclose(run.outputs["motor_torque_Nm"], native_180.motor_torque_Nm[idx],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.outputs["slew_rate_rad_per_s"],
                               native_180.slew_rate_rad_per_s[idx], rtol=0, atol=1e-15)


def test_motor_loss_and_load_torque_inputs_match_the_native_run(
    fmu_dir: Path, paper_params: SlewingParams
) -> None:
    """Three of six motors, 20 N*m against the turn, no optimizer, 120 deg from -30 deg."""
    case = {"azimuth_setpoint_rad": math.radians(90.0), "initial_azimuth_rad": math.radians(-30.0),
            "healthy_motors": 3, "load_torque_Nm": 20.0, "optimize": False}
    run = hosts.run_thruster_fmpy(fmu_dir / "AzimuthThruster.fmu", duration_s=20.0,
                                  start_values=case)
    native = simulate_step(paper_params, StepScenario(
        target_rad=math.radians(90.0), initial_azimuth_rad=math.radians(-30.0),
        healthy_motors=3, load_torque_Nm=20.0, optimize=False, duration_s=20.0))
    assert hosts.max_azimuth_difference_deg(run, native) <= EXACT_DEG
    # half the displacement: at the pressure limit, half the torque of six motors
    assert np.max(np.abs(run.outputs["motor_torque_Nm"])) <= (
        paper_params.circuit.pressure_limit_Pa * 3
        * paper_params.motor.displacement_per_motor_m3_per_rad * (1 + 1e-12))


def test_thruster_alone_in_libcosim_is_the_native_run(fmu_dir: Path,
                                                      native_180: SlewingRun) -> None:
    run = hosts.run_thruster_libcosim(fmu_dir / "AzimuthThruster.fmu", duration_s=DURATION_S,
                                      start_values={"azimuth_setpoint_rad": math.pi})
    assert run.time_s.size == native_180.time_s.size
    assert hosts.max_azimuth_difference_deg(run, native_180) <= EXACT_DEG


def test_two_fmus_in_native_order_are_the_native_two_rate_run(
    fmu_dir: Path, native_180: SlewingRun
) -> None:
    run = hosts.run_pair_fmpy(fmu_dir / "AzimuthThruster.fmu",
                              fmu_dir / "AzimuthController.fmu", duration_s=DURATION_S,
                              ordering="gauss-seidel",
                              controller_values={"azimuth_setpoint_rad": math.pi})
    assert hosts.max_azimuth_difference_deg(run, native_180) <= EXACT_DEG


def first_changed_command_time(native: SlewingRun, ratio: int) -> float:
    """The first outer tick whose command (gains by eq. 12, target by eq. 14) differs from the
    previous tick's: from there on a one-period delay applies a different command."""
    db = native.delta_beta_rad[::ratio]
    far = np.abs(db) > math.pi / 2
    target = native.steering_target_rad[::ratio]
    changed = (far[1:] != far[:-1]) | (np.abs(np.diff(target)) > 1e-9)
    return float(native.time_s[::ratio][1:][np.argmax(changed)])


@pytest.mark.parametrize("setpoint_deg", [180.0, 185.0])
def test_osp_two_rate_run_is_the_native_run_with_a_one_period_command_delay(
    fmu_dir: Path, paper_params: SlewingParams, setpoint_deg: float
) -> None:
    """Issue #5's OSP check, like-for-like: libcosim's run of the structure file is the native
    run with command_delay_periods = 1 (within EXACT_DEG, measured 0 deg). 180 deg (the
    checked-in case) and 185 deg (the other way round, to -175 deg) both switch gains (eq. 12)
    half-way, where the two hold semantics part."""
    structure = (fmu_dir / STRUCTURE.name if setpoint_deg == 180.0 else
                 staged_structure(fmu_dir, "s185.xml", math.radians(setpoint_deg)))
    delay_1 = simulate_step(paper_params, hosts.native_scenario(
        structure, DURATION_S, command_delay_periods=hosts.LIBCOSIM_COMMAND_DELAY_PERIODS))
    delay_0 = simulate_step(paper_params, hosts.native_scenario(structure, DURATION_S))
    osp = hosts.run_osp(structure, duration_s=DURATION_S)
    np.testing.assert_array_equal(osp.time_s, delay_1.time_s)
    assert hosts.max_azimuth_difference_deg(osp, delay_1) <= EXACT_DEG
    np.testing.assert_allclose(osp.outputs["pressure_Pa"], delay_1.pressure_Pa, rtol=0,
                               atol=1e-6)
    np.testing.assert_allclose(osp.outputs["slew_rate_rad_per_s"], delay_1.slew_rate_rad_per_s,
                               rtol=0, atol=1e-15)
    # The paper's scheme (no delay), a measured fact: the same run up to the first outer tick
    # whose command differs from the one before (the far -> near gain switch), more than 1 deg
    # off after it (docs/fmu.md: 13.72 deg for 180 deg, 4.88 deg for 185 deg).
    d_deg = np.degrees(np.abs(hosts.azimuth_difference_rad(osp, delay_0)))
    t_change = first_changed_command_time(delay_0, 100)
    assert 10.0 < t_change < 20.0
    same = osp.time_s <= t_change + 1e-9
    assert d_deg[same].max() <= EXACT_DEG
    assert d_deg[~same].max() > 1.0


def test_fmpy_master_in_libcosims_order_is_the_native_delay_1_run(
    fmu_dir: Path, native_180_delay_1: SlewingRun
) -> None:
    """The same exchange in a master written here (Jacobi) gives the same run: the delay is the
    exchange's, not something of libcosim's or of the FMUs'."""
    jacobi = hosts.run_pair_fmpy(fmu_dir / "AzimuthThruster.fmu",
                                 fmu_dir / "AzimuthController.fmu", duration_s=DURATION_S,
                                 ordering="jacobi",
                                 controller_values={"azimuth_setpoint_rad": math.pi})
    assert hosts.max_azimuth_difference_deg(jacobi, native_180_delay_1) <= EXACT_DEG


def test_osp_two_rate_run_without_a_gain_switch_is_either_native_run(
    fmu_dir: Path, paper_params: SlewingParams
) -> None:
    """90 deg: near gains and the same target (eq. 14) at every outer tick, so the delayed
    command is the same command and the two semantics give the same run."""
    structure = staged_structure(fmu_dir, "ninety.xml", math.pi / 2)
    osp = hosts.run_osp(structure, duration_s=20.0)
    assert math.degrees(osp.azimuth_rad[-1]) > 80.0  # most of the turn (near gains: slow)
    delay_1 = simulate_step(paper_params, hosts.native_scenario(structure, 20.0,
                                                                command_delay_periods=1))
    assert hosts.max_azimuth_difference_deg(osp, delay_1) <= EXACT_DEG
    delay_0 = simulate_step(paper_params, hosts.native_scenario(structure, 20.0))
    assert hosts.max_azimuth_difference_deg(osp, delay_0) <= 1e-6  # eq. (14) rounds per tick


def test_libcosim_refuses_bad_parameters_of_the_python_fmu_without_crashing(
        python_fmu_dir: Path) -> None:
    """The pythonfmu build answers fmi2OK at initialization and refuses the first step; the
    native one answers fmi2Error there, at which libcosim ends the process
    (tests/test_fmu_native_states.py pins that)."""
    fmu_dir = python_fmu_dir
    text = STRUCTURE.read_text("utf-8").replace(
        '<InitialValue variable="load_torque_Nm">',
        '<InitialValue variable="circuit.bulk_modulus_Pa">\n'
        '                    <Real value="-1.0"/>\n                </InitialValue>\n'
        '                <InitialValue variable="load_torque_Nm">')
    bad = fmu_dir / "bad.xml"
    bad.write_text(text, "utf-8")
    with pytest.raises(hosts.FmuHostError, match="simulation failed"):
        hosts.run_osp(bad, duration_s=1.0)
    # the process (the host) is alive and the FMUs still load
    assert hosts.run_osp(fmu_dir / STRUCTURE.name, duration_s=1.0).time_s.size == 101


def test_the_osp_example_runs_in_a_fresh_process(tmp_path: Path) -> None:
    """From a fresh interpreter (the FMUs import azimuthsim themselves): build, run, plot."""
    res = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "osp" / "run_libcosim.py"), "--out",
         str(tmp_path), "--duration-s", "20"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr  # exit 1 if like-for-like > 0.1 deg
    osp_lines = [ln for ln in res.stdout.splitlines() if ln.lstrip().startswith("libcosim ")]
    assert len(osp_lines) == 2
    assert "command delay 1" in osp_lines[0] and "<= 0.1 deg: yes" in osp_lines[0]
    assert "paper's scheme" in osp_lines[1] and "hold semantics" in osp_lines[1]
    png = tmp_path / "osp_vs_native.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (tmp_path / "osp_azimuth.csv").read_text().splitlines()[0]  # no comment lines
    assert header.startswith(
        "time_s,native_delay_1_azimuth_deg,native_delay_0_azimuth_deg,libcosim_azimuth_deg")
    made = json.loads((tmp_path / "osp_azimuth.csv.json").read_text())  # its sidecar
    assert made["azimuthsim"] == azimuthsim.__version__ and made["params"] == "fs3510-paper"


# A minimal FMI 2.0 importer in C, standing in for hosts that are not Python (OSP's cosim, ...):
# load the binary, instantiate (argv[6]: the GUID, "" if left out), set the setpoint, step 40 s
# by 0.01 s, print the azimuth, then try a 0.015 s step (refused: status 2).
C_HOST = r"""
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
typedef void *C;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocate)(size_t, size_t); void (*release)(void *); void *step_finished; void *env;
} Callbacks;
static void logger(void *e, const char *n, int s, const char *c, const char *m, ...) {
    va_list ap; va_start(ap, m); printf("log %d: ", s); vprintf(m, ap); printf("\n"); va_end(ap);
}
int main(int argc, char **argv) {
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen failed: %s\n", dlerror()); return 1; }
    C (*inst)(const char *, int, const char *, const char *, const Callbacks *, int, int) =
        dlsym(h, "fmi2Instantiate");
    int (*setup)(C, int, double, double, int, double) = dlsym(h, "fmi2SetupExperiment");
    int (*enter)(C) = dlsym(h, "fmi2EnterInitializationMode");
    int (*leave)(C) = dlsym(h, "fmi2ExitInitializationMode");
    int (*step)(C, double, double, int) = dlsym(h, "fmi2DoStep");
    int (*set_real)(C, const unsigned *, size_t, const double *) = dlsym(h, "fmi2SetReal");
    int (*get_real)(C, const unsigned *, size_t, double *) = dlsym(h, "fmi2GetReal");
    Callbacks cb = {logger, calloc, free, NULL, NULL};
    C c = inst("c-host", 1, argc > 6 ? argv[6] : "", argv[2], &cb, 0, 1);
    if (!c) { printf("instantiate failed\n"); return 2; }
    unsigned vr_setpoint = atoi(argv[3]), vr_azimuth = atoi(argv[4]);
    double setpoint = atof(argv[5]), azimuth = 0.0;
    set_real(c, &vr_setpoint, 1, &setpoint);
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || leave(c)) return 3;
    int status = 0;
    for (int k = 0; k < 4000 && status == 0; k++) status = step(c, k * 0.01, 0.01, 1);
    get_real(c, &vr_azimuth, 1, &azimuth);
    printf("status %d azimuth_rad %.17g\n", status, azimuth);
    printf("refused %d\n", step(c, 40.0, 0.015, 1));
    return 0;
}
"""


def _c_host(fmu_dir: Path, tmp_path: Path) -> tuple[list[str], str]:
    """The C host above, compiled, and its arguments for the thruster FMU in ``fmu_dir``."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("needs a C compiler")
    (tmp_path / "host.c").write_text(C_HOST)
    subprocess.run([cc, "-o", str(tmp_path / "host"), str(tmp_path / "host.c"), "-ldl"],
                   check=True, capture_output=True)
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fmu_dir / "AzimuthThruster.fmu") as z:
        z.extractall(unzipped)
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    vr = {sv.get("name"): sv.get("valueReference") for sv in root.iter("ScalarVariable")}
    return [str(tmp_path / "host"), str(unzipped / "binaries/linux64/AzimuthThruster.so"),
            (unzipped / "resources").as_uri(), str(vr["azimuth_setpoint_rad"]),
            str(vr["azimuth_rad"]), repr(math.pi)], str(root.get("guid"))


def _check_c_host_run(res: subprocess.CompletedProcess[str], native_180: SlewingRun) -> None:
    assert res.returncode == 0, res.stdout + res.stderr
    lines = dict(line.split(" ", 1) for line in res.stdout.splitlines() if " " in line)
    status, _, azimuth = lines["status"].partition(" azimuth_rad ")
    assert status == "0"
    assert abs(math.degrees(float(azimuth) - native_180.azimuth_rad[-1])) <= EXACT_DEG
    assert lines["refused"] == "2"
    assert "not a whole multiple of the inner period" in res.stdout


def test_a_host_without_python_runs_the_native_fmu_with_nothing_set(
    native_fmu_dir: Path, tmp_path: Path, native_180: SlewingRun
) -> None:
    """The native binary in a C host with a bare environment: no libpython, no PYTHONPATH."""
    args, guid = _c_host(native_fmu_dir, tmp_path)
    res = subprocess.run([*args, guid], env={"PATH": "/usr/bin:/bin"}, capture_output=True,
                         text=True, timeout=60)
    _check_c_host_run(res, native_180)
    wrong = subprocess.run([*args, "{not-this-fmu}"], env={}, capture_output=True, text=True,
                           timeout=60)
    assert wrong.returncode == 2  # fmi2Instantiate refuses another FMU's GUID


def test_a_host_without_python_runs_the_python_fmu_with_libpython_preloaded(
    python_fmu_dir: Path, tmp_path: Path, native_180: SlewingRun
) -> None:
    """docs/fmu.md's recipe for hosts that are not Python and the pythonfmu build:
    LD_PRELOAD=libpython and PYTHONPATH=site-packages (+ src for an editable install)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    libpython = Path(str(sysconfig.get_config_var("LIBDIR"))) / str(
        sysconfig.get_config_var("LDLIBRARY"))
    if cc is None or libpython.suffix != ".so" or not libpython.is_file():
        pytest.skip("needs a C compiler and a shared libpython")
    (tmp_path / "host.c").write_text(C_HOST)
    subprocess.run([cc, "-o", str(tmp_path / "host"), str(tmp_path / "host.c"), "-ldl"],
                   check=True, capture_output=True)
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(python_fmu_dir / "AzimuthThruster.fmu") as z:
        z.extractall(unzipped)
    vr = {sv.get("name"): sv.get("valueReference") for sv in
          ET.parse(unzipped / "modelDescription.xml").getroot().iter("ScalarVariable")}
    args = [str(tmp_path / "host"), str(unzipped / "binaries/linux64/AzimuthThruster.so"),
            (unzipped / "resources").as_uri(), str(vr["azimuth_setpoint_rad"]),
            str(vr["azimuth_rad"]), repr(math.pi)]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["LD_PRELOAD"] = str(libpython)
    without = subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)
    assert without.returncode == 2 and "No module named 'azimuthsim'" in without.stdout
    env["PYTHONPATH"] = os.pathsep.join([sysconfig.get_path("purelib"),
                                         str(Path(azimuthsim.__file__).parents[1])])
    res = subprocess.run(args, env=env, capture_output=True, text=True, timeout=120)
    _check_c_host_run(res, native_180)
