"""``azimuthsim fmu build`` and ``azimuthsim fmu build-controller``.

pythonfmu and the builder are imported inside the commands, so ``--help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from azimuthsim.cli_common import ParamsOpt, make_out_dir, user_errors
from azimuthsim.errors import require_extra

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


def _build(kind: str, params: str, out: Path) -> None:
    require_extra("fmu", f"azimuthsim fmu {'build' if kind == 'thruster' else 'build-controller'}",
                  ("pythonfmu",))  # building needs pythonfmu only; fmpy, libcosim are hosts
    from azimuthsim.fmu.build import build_fmu, osp_model_description_path
    from azimuthsim.fmu.variables import CONTROLLER_VARIABLES, THRUSTER_VARIABLES
    from azimuthsim.params import load_params

    p = load_params(params)
    make_out_dir(out)
    path = build_fmu("thruster" if kind == "thruster" else "controller", p, out)
    variables = THRUSTER_VARIABLES if kind == "thruster" else CONTROLLER_VARIABLES
    count = {c: sum(v.causality == c for v in variables) for c in ("parameter", "input", "output")}
    typer.echo(
        f"wrote {path} (parameter set {p.name}: {count['parameter']} parameters, "
        f"{count['input']} inputs, {count['output']} outputs) and its OSP variable groups "
        f"{osp_model_description_path(path).name}; the host needs a Python with azimuthsim "
        "installed, see docs/fmu.md"
    )


@fmu_app.command("build")
@user_errors
def build(params: ParamsOpt = "fs3510-realistic", out: OutOpt = Path("out/fmu")) -> None:
    """Build AzimuthThruster.fmu: one hydraulic azimuth thruster, internal step 0.01 s.

    Inputs: azimuth setpoint (rad), load torque (N*m), healthy motors, and the outer loop's
    command when that runs in AzimuthController.fmu. Outputs: azimuth (rad, continuous), slew
    rate, motor speed and angle, flow, pressure, torque, swash angle. Every physical parameter
    is an FMU parameter, its start value taken from --params.
    """
    _build("thruster", params, out)


@fmu_app.command("build-controller")
@user_errors
def build_controller(params: ParamsOpt = "fs3510-realistic", out: OutOpt = Path("out/fmu")) -> None:
    """Build AzimuthController.fmu: the outer loop (eqs. 10, 13, 14, 12), period 1 s.

    Inputs: azimuth setpoint and the thruster's motor angle; outputs: motor-angle target phi*,
    the scheduled gains K_P, K_D and delta_beta, for AzimuthThruster.fmu with
    external_outer_loop = true (examples/osp/OspSystemStructure.xml connects the two).
    """
    _build("controller", params, out)
