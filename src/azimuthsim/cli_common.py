"""Pieces shared by every command module: option types, the one-line error convention, output
directory checks and the progress bar. Kept free of heavy imports so ``--help`` stays fast."""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from azimuthsim.errors import AzimuthsimError, finite_number

F = TypeVar("F", bound=Callable[..., Any])

ParamsOpt = Annotated[
    str,
    typer.Option("--params", help="Parameter set: fs3510-paper, fs3510-physical, "
                              "fs3510-realistic or FILE.toml."),
]

HealthyOpt = Annotated[
    int | None, typer.Option("--healthy-motors", help="Healthy motors (default: all).")
]
LoadTorqueOpt = Annotated[
    float, typer.Option("--load-torque-Nm", help="Load torque T_L at the motor shaft, N*m.")
]


def fail(message: str) -> None:
    """Print one clear line and exit 2 (the convention of click for usage errors)."""
    typer.echo(f"azimuthsim: error: {message}", err=True)
    raise typer.Exit(code=2)


def user_errors(func: F) -> F:
    """Turn the package's user errors into one line + exit 2, never a traceback."""

    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except AzimuthsimError as exc:
            fail(str(exc))
        except KeyboardInterrupt:
            typer.echo("azimuthsim: interrupted", err=True)
            raise typer.Exit(code=130) from None

    return wrapper  # type: ignore[return-value]


def finite(name: str, value: float) -> float:
    """A command-line number that must be finite (typer has parsed it as a float already).
    The InputError becomes one line and exit 2 through :func:`user_errors`."""
    return finite_number(value, name)


def check_out_file(out: Path, suffix: str) -> None:
    if out.suffix.lower() != suffix:
        fail(f"--out must name a {suffix} file, got {out}")
    if out.exists() and out.is_dir():
        fail(f"--out {out} is a directory")
    if not out.parent.exists():
        fail(f"output directory {out.parent} does not exist")


def make_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        fail(f"--out {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(f"cannot create output directory {out}: {exc}")


def progress_bar(total: int, label: str) -> Any:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TextColumn("{task.description}"), transient=True,
                    disable=not sys.stderr.isatty())
    return prog
