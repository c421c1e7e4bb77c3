"""``azimuthsim fmu build`` and ``azimuthsim fmu build-controller``.

The default runtime is native (C binaries for linux64 and win64, no Python on the host:
azimuthsim.fmu.native_build); ``--runtime python`` builds the pythonfmu FMUs. The builders are
imported inside the commands, so ``--help`` stays fast.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from azimuthsim.cli_common import ParamsOpt, make_out_dir, user_errors
from azimuthsim.errors import InputError, require_extra

fmu_app = typer.Typer(
    name="fmu",
    help="Build FMI 2.0 co-simulation FMUs of the thruster and its controller.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

OutOpt = Annotated[
    Path, typer.Option("--out", help="Directory the .fmu is written to (created if missing).")
]


class Runtime(StrEnum):
    native = "native"
    python = "python"


RuntimeOpt = Annotated[Runtime, typer.Option(
    "--runtime", help="native: C binaries (linux64 with the system's cc, win64 with MinGW-w64), "
    "no Python on the host; python: the pythonfmu build, which runs the package's Python in the "
    "host's interpreter (azimuthsim installed there; for stepping through the model in a "
    "debugger; docs/fmu.md).")]
Win64Opt = Annotated[bool | None, typer.Option(
    "--win64/--no-win64", show_default=False,
    help="native: cross-build binaries/win64 with x86_64-w64-mingw32-gcc (--win64: required; "
    "--no-win64: linux64 only; default: when MinGW-w64 is installed, else linux64 with a "
    "note).")]


def _build(kind: str, params: str, out: Path, runtime: Runtime, win64: bool | None) -> None:
    command = f"azimuthsim fmu {'build' if kind == 'thruster' else 'build-controller'}"
    from azimuthsim.fmu.build import FmuKind, osp_model_description_path
    from azimuthsim.fmu.native_build import build_fmu_with, find_compiler, win64_available
    from azimuthsim.fmu.variables import CONTROLLER_VARIABLES, THRUSTER_VARIABLES
    from azimuthsim.params import load_params

    p = load_params(params)
    fmu_kind: FmuKind = "thruster" if kind == "thruster" else "controller"
    if runtime is Runtime.python:
        if win64 is not None:
            raise InputError("--win64/--no-win64 apply to --runtime native only (the pythonfmu "
                             "build ships pythonfmu's own linux64 and win64 binaries)")
        require_extra("fmu", f"{command} --runtime python", ("pythonfmu",))
        host = "the host needs a Python with azimuthsim installed"
    else:
        find_compiler("linux64")
        if win64 is None:
            win64 = win64_available()
            if not win64:
                typer.echo("note: x86_64-w64-mingw32-gcc not found, no win64 binary (Debian: "
                           "apt-get install gcc-mingw-w64-x86-64)", err=True)
        elif win64:
            find_compiler("win64")
        host = ("native binaries for linux64" + (" and win64" if win64 else "")
                + ", no Python needed on the host")
    made = [d for d in (out, *out.parents) if not d.exists()]  # what make_out_dir creates
    make_out_dir(out)
    try:
        path = build_fmu_with("python" if runtime is Runtime.python else "native", fmu_kind, p,
                              out, win64=win64)
    except BaseException:
        for d in made:  # a failed build leaves no folder it made (the deepest first)
            if d.is_dir() and not any(d.iterdir()):
                d.rmdir()
        raise
    variables = THRUSTER_VARIABLES if kind == "thruster" else CONTROLLER_VARIABLES
    count = {c: sum(v.causality == c for v in variables) for c in ("parameter", "input", "output")}
    typer.echo(
        f"wrote {path} (parameter set {p.name}: {count['parameter']} parameters, "
        f"{count['input']} inputs, {count['output']} outputs) and its OSP variable groups "
        f"{osp_model_description_path(path).name}; {host}, see docs/fmu.md"
    )


@fmu_app.command("build")
@user_errors
def build(params: ParamsOpt = "fs3510-realistic", out: OutOpt = Path("out/fmu"),
          runtime: RuntimeOpt = Runtime.native, win64: Win64Opt = None) -> None:
    """Build AzimuthThruster.fmu: one hydraulic azimuth thruster, internal step 0.01 s.

    Inputs: azimuth setpoint (rad), load torque (N*m), healthy motors, and the outer loop's
    command when that runs in AzimuthController.fmu. Outputs: azimuth (rad, continuous), slew
    rate, motor speed and angle, flow, pressure, torque, swash angle. Every physical parameter
    is an FMU parameter, its start value taken from --params.
    """
    _build("thruster", params, out, runtime, win64)


@fmu_app.command("build-controller")
@user_errors
def build_controller(params: ParamsOpt = "fs3510-realistic", out: OutOpt = Path("out/fmu"),
                     runtime: RuntimeOpt = Runtime.native, win64: Win64Opt = None) -> None:
    """Build AzimuthController.fmu: the outer loop (eqs. 10, 13, 14, 12), period 1 s.

    Inputs: azimuth setpoint and the thruster's motor angle; outputs: motor-angle target phi*,
    the scheduled gains K_P, K_D and delta_beta, for AzimuthThruster.fmu with
    external_outer_loop = true (examples/osp/OspSystemStructure.xml connects the two).
    """
    _build("controller", params, out, runtime, win64)
