#!/usr/bin/env python3
"""CPU per step of the thruster FMU in libcosim: native binary against the pythonfmu build.

    python benchmarks/fmu.py            # 200 s simulated, best of 3, writes benchmarks/fmu.json
    python benchmarks/fmu.py --quick    # 20 s, one repeat

Both FMUs are built here from the same parameter set (fs3510-realistic, the FMU default) and
run alone in libcosim (libcosimpy's ``CosimExecution.from_step_size``), stepped every 0.01 s
(one inner tick a step, the hardest case for a per-step overhead) and every 0.04 s (dp-ship's
base step: four ticks), the 180 deg turn of the paper with its outer loop inside. Measured:
the process's CPU time (time.process_time: the host's and the FMU's, all threads) of
``simulate_until``, for three figures per runtime:

* **added**: what one more thruster FMU adds to the execution, as in the dp-ship case where two
  thruster FMUs added 3-8 s of CPU per 200 s: the execution with one thruster and with
  1 + MORE, the difference divided by MORE x the steps;
* **libcosim per slave**: the same with MORE native controller FMUs instead (outer period set
  to the step: one ``outer_command`` a step, a few ns): what libcosim spends on any slave a step
  (its worker threads, the calls around ``fmi2DoStep``), whatever the FMU does;
* **the FMU's own**: ``fmi2DoStep`` in a loop in a minimal C host compiled here
  (:data:`C_HOST`), timed with the process CPU clock; the pythonfmu build with libpython
  preloaded and azimuthsim on ``PYTHONPATH`` (docs/fmu.md). (Added less libcosim per slave is
  the difference of two figures of about 5 us, too noisy for the native FMU's fraction of a
  microsecond: it is not reported.)

All are timed in this one process; the ratios are python / native. The final azimuths of the
two runtimes are compared as well (the same doubles).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from azimuthsim import __version__
from azimuthsim.fmu.build import build_fmu
from azimuthsim.fmu.hosts import pythonfmu_sys_path
from azimuthsim.fmu.native_build import build_native_fmu
from azimuthsim.timing import NS_PER_S

PARAMS = "fs3510-realistic"


MORE = 8

C_HOST = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>
typedef void *C;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocate)(size_t, size_t); void (*release)(void *); void *step_finished; void *env;
} Callbacks;
static void logger(void *e, const char *n, int s, const char *c, const char *m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}
int main(int argc, char **argv) {
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h || argc < 7) return 1;
    C (*inst)(const char *, int, const char *, const char *, const Callbacks *, int, int) =
        dlsym(h, "fmi2Instantiate");
    int (*setup)(C, int, double, double, int, double) = dlsym(h, "fmi2SetupExperiment");
    int (*enter)(C) = dlsym(h, "fmi2EnterInitializationMode");
    int (*leave)(C) = dlsym(h, "fmi2ExitInitializationMode");
    int (*step)(C, double, double, int) = dlsym(h, "fmi2DoStep");
    int (*set_real)(C, const unsigned *, size_t, const double *) = dlsym(h, "fmi2SetReal");
    Callbacks cb = {logger, calloc, free, NULL, NULL};
    C c = inst("bench", 1, argv[2], argv[3], &cb, 0, 0);
    if (!c) return 2;
    unsigned vr = (unsigned)atoi(argv[4]);
    double setpoint = 3.141592653589793, dt = atof(argv[5]);
    long n = atol(argv[6]);
    set_real(c, &vr, 1, &setpoint);
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || leave(c)) return 3;
    struct timespec a, b;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &a);
    for (long k = 0; k < n; k++)
        if (step(c, k * dt, dt, 1)) return 4;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &b);
    printf("%.6f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / n / 1e3);
    fflush(stdout);
    _exit(0); /* no exit handlers: pythonfmu 0.7's crash at exit is not measured here */
}
"""


def c_host_us_per_step(fmu: Path, tmp: Path, step_s: float, steps: int) -> float:
    """CPU per fmi2DoStep of ``fmu`` in the minimal C host (best of 3)."""
    import os
    import shutil
    import subprocess
    import sysconfig
    import xml.etree.ElementTree as ET
    import zipfile

    import azimuthsim

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return math.nan
    host = tmp / "c_host"
    if not host.exists():
        (tmp / "c_host.c").write_text(C_HOST)
        subprocess.run([cc, "-O2", "-o", str(host), str(tmp / "c_host.c"), "-ldl"], check=True)
    unzipped = tmp / f"unzipped-{fmu.parent.name}"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    vr = next(sv.get("valueReference") for sv in root.iter("ScalarVariable")
              if sv.get("name") == "azimuth_setpoint_rad")
    env = dict(os.environ)
    if root.get("generationTool", "").startswith("PythonFMU"):
        env["LD_PRELOAD"] = str(Path(str(sysconfig.get_config_var("LIBDIR")))
                                / str(sysconfig.get_config_var("LDLIBRARY")))
        env["PYTHONPATH"] = os.pathsep.join([sysconfig.get_path("purelib"),
                                             str(Path(azimuthsim.__file__).parents[1])])
    best = math.inf
    for _ in range(3):
        out = subprocess.run(
            [str(host), str(unzipped / "binaries" / "linux64" / f"{fmu.stem}.so"),
             str(root.get("guid")), (unzipped / "resources").as_uri(), str(vr), repr(step_s),
             str(steps)], env=env, capture_output=True, text=True, check=True)
        best = min(best, float(out.stdout))
    return best


def run_libcosim(fmu: Path, duration_s: float, step_s: float, instances: int = 1,
                 others: Path | None = None) -> tuple[float, float, int]:
    """(CPU seconds of simulate_until, final azimuth of the first, steps) of ``instances``
    unconnected thrusters (with ``others``: one thruster and ``instances - 1`` controllers of
    that file, their outer period the step)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    with pythonfmu_sys_path():
        execution = CosimExecution.from_step_size(round(step_s * NS_PER_S))
        files = [fmu] + [others or fmu] * (instances - 1)
        slaves = [execution.add_local_slave(CosimLocalSlave(str(f), f"slave{i}"))
                  for i, f in enumerate(files)]
        slave = slaves[0]
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(slave)}
        execution.real_initial_value(slave, refs["azimuth_setpoint_rad"], math.pi)
        for s in slaves[1:]:
            if others is None:
                execution.real_initial_value(s, refs["azimuth_setpoint_rad"], math.pi)
            else:
                crefs = {v.name.decode(): v.reference for v in execution.slave_variables(s)}
                execution.real_initial_value(s, crefs["outer_period_s"], step_s)
        # one observed variable (a last-value observer would read every variable of every
        # slave at every step: libcosim's cost, not the FMU's)
        observer = CosimObserver.create_time_series()
        execution.add_observer(observer)
        observer.start_time_series(slave, refs["azimuth_rad"], CosimVariableType.REAL)
        t0 = time.process_time()
        ok = execution.simulate_until(round(duration_s * NS_PER_S))
        cpu = time.process_time() - t0
        if not ok:
            raise RuntimeError("libcosim failed")
        steps = round(duration_s / step_s)
        _, _, values = observer.time_series_real_samples(slave, refs["azimuth_rad"],
                                                         from_step=steps, sample_count=1)
        azimuth = values[-1] if len(values) else math.nan
    return cpu, float(azimuth), steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 s simulated, one repeat")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("fmu.json"))
    args = ap.parse_args(argv)
    duration_s, repeats = (20.0, 1) if args.quick else (200.0, 3)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        native_dir, python_dir = Path(tmp) / "native", Path(tmp) / "python"
        native_dir.mkdir()
        python_dir.mkdir()
        fmus = {"native": build_native_fmu("thruster", PARAMS, native_dir, win64=False),
                "python": build_fmu("thruster", PARAMS, python_dir)}
        null = build_native_fmu("controller", PARAMS, native_dir, win64=False)
        for step_s in (0.01, 0.04):
            result: dict[str, Any] = {"step_s": step_s, "duration_s": duration_s}
            base = math.inf
            for _ in range(repeats):
                base = min(base, run_libcosim(fmus["native"], duration_s, step_s, 1 + MORE,
                                              others=null)[0])
            for runtime, fmu in fmus.items():
                one, many, azimuth, steps = math.inf, math.inf, math.nan, 0
                for _ in range(repeats):
                    cpu, azimuth, steps = run_libcosim(fmu, duration_s, step_s)
                    one = min(one, cpu)
                    cpu, _, _ = run_libcosim(fmu, duration_s, step_s, 1 + MORE)
                    many = min(many, cpu)
                result[f"{runtime}_cpu_s_1_instance"] = one
                result[f"{runtime}_cpu_s_{1 + MORE}_instances"] = many
                result[f"{runtime}_us_per_step"] = (many - one) / (MORE * steps) * 1e6  # added
                result[f"{runtime}_final_azimuth_rad"] = azimuth
            per_slave = (base - result["native_cpu_s_1_instance"]) / (MORE * steps) * 1e6
            result["libcosim_per_slave_us_per_step"] = per_slave
            result["ratio_added"] = (result["python_us_per_step"]
                                     / result["native_us_per_step"])
            for runtime, fmu in fmus.items():
                result[f"{runtime}_c_host_us_per_step"] = c_host_us_per_step(
                    fmu, Path(tmp), step_s, 200_000 if runtime == "native" else 10_000)
            result["ratio_c_host"] = (result["python_c_host_us_per_step"]
                                      / result["native_c_host_us_per_step"])
            result["same_final_azimuth"] = bool(np.isclose(
                result["native_final_azimuth_rad"], result["python_final_azimuth_rad"],
                rtol=0.0, atol=1e-12))
            rows.append(result)
    print(f"thruster FMU ({PARAMS}) in libcosim, {duration_s:g} s simulated, CPU of "
          f"simulate_until, 1 and {1 + MORE} slaves, best of {repeats}; us per FMU step")
    print("| step | libcosim per slave | native FMU added | python FMU added | "
          "python / native |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['step_s']:g} s | {r['libcosim_per_slave_us_per_step']:.2f} | "
              f"{r['native_us_per_step']:.2f} | {r['python_us_per_step']:.1f} | "
              f"{r['ratio_added']:.0f}x |")
    print("\nthe FMU's own CPU: fmi2DoStep alone in a minimal C host, us per step (best of 3)")
    print("| step | native | python | python / native |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['step_s']:g} s | {r['native_c_host_us_per_step']:.3f} | "
              f"{r['python_c_host_us_per_step']:.1f} | {r['ratio_c_host']:.0f}x |")
    args.out.write_text(json.dumps({
        "azimuthsim": __version__, "python": sys.version.split()[0],
        "machine": platform.processor() or platform.machine(), "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
