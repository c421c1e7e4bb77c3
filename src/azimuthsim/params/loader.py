"""Load parameter sets from TOML: named reference sets shipped in the package, or a user file.

Unknown sections or keys, missing keys, wrong types and out-of-range values are rejected with a
:class:`~azimuthsim.errors.ParameterError` that names the field, its unit and the allowed range.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path
from typing import Any

from azimuthsim.errors import ParameterError
from azimuthsim.io import load_named_toml
from azimuthsim.params.schema import (
    SECTIONS,
    SlewingParams,
    sections_from_dict,
    sections_to_dict,
)

REFERENCE_SETS = ("fs3510-paper", "fs3510-physical", "fs3510-realistic")
DEFAULT_SET = "fs3510-paper"


def reference_names() -> tuple[str, ...]:
    return REFERENCE_SETS


def params_from_dict(data: dict[str, Any], *, source: str = "<dict>") -> SlewingParams:
    """Build a validated :class:`SlewingParams` from a nested mapping (parsed TOML)."""
    built, name, description = sections_from_dict(data, SECTIONS, source, "parameter set")
    return SlewingParams(name=name, description=description, **built)  # type: ignore[arg-type]


def load_params(name_or_path: str | Path = DEFAULT_SET) -> SlewingParams:
    """Load a reference set by name (``fs3510-paper``, ``fs3510-physical``,
    ``fs3510-realistic``) or a TOML file."""
    data, source, _text = load_named_toml(str(name_or_path), REFERENCE_SETS, "azimuthsim.params",
                                          "data", "parameter set", ParameterError)
    return params_from_dict(data, source=source)


def params_to_dict(p: SlewingParams) -> dict[str, Any]:
    return sections_to_dict(p, SECTIONS)


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ParameterError(f"cannot write non-finite value {v!r}")
        return repr(v)
    return json.dumps(str(v), ensure_ascii=False)  # a valid TOML basic string


def params_to_toml(p: SlewingParams) -> str:
    """Serialise a parameter set to TOML (round-trips through :func:`load_params`)."""
    d = params_to_dict(p)
    lines = [f"name = {_fmt(d['name'])}", f"description = {_fmt(d['description'])}", ""]
    for s in SECTIONS:
        lines.append(f"[{s}]")
        sec = getattr(p, s)
        for f in fields(sec):
            lines.append(f"{f.name} = {_fmt(getattr(sec, f.name))}  # {f.metadata['unit']}")
        lines.append("")
    return "\n".join(lines)
