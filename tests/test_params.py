"""Parameter sets: the reference sets, field metadata, validation errors and TOML round trip."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest

from azimuthsim.errors import ParameterError
from azimuthsim.params import (
    CircuitParams,
    SlewingParams,
    load_params,
    params_from_dict,
    params_to_toml,
    reference_names,
)
from azimuthsim.params.loader import params_to_dict
from azimuthsim.params.schema import SECTIONS

ALL_FIELDS = [
    (section, f) for section, cls in SECTIONS.items() for f in dataclasses.fields(cls)
]
NUMBER_FIELDS = [(section, f) for section, f in ALL_FIELDS if "choices" not in f.metadata]
CHOICE_FIELDS = [(section, f) for section, f in ALL_FIELDS if "choices" in f.metadata]


def _field_id(item: tuple[str, dataclasses.Field[Any]]) -> str:
    return f"{item[0]}.{item[1].name}"


def _within(value: float, rng: tuple[float, float, bool, bool]) -> bool:
    """Independent reading of the documented range tuple (low, high, low_open, high_open)."""
    low, high, low_open, high_open = rng
    above = value > low if low_open else value >= low
    below = value < high if high_open else value <= high
    return above and below


# --------------------------------------------------------------------------- reference sets


@pytest.mark.parametrize("name", ["fs3510-paper", "fs3510-physical"])
def test_reference_set_loads(name: str) -> None:
    p = load_params(name)
    assert isinstance(p, SlewingParams)
    assert p.name == name
    assert name in reference_names()


def test_default_set_is_the_paper_set(paper_params: SlewingParams) -> None:
    assert load_params() == paper_params


def test_reference_values_lie_in_their_documented_ranges(reference_params: SlewingParams) -> None:
    for section, f in NUMBER_FIELDS:
        value = getattr(getattr(reference_params, section), f.name)
        assert _within(float(value), f.metadata["range"]), f"{section}.{f.name} = {value}"
    for section, f in CHOICE_FIELDS:
        assert getattr(getattr(reference_params, section), f.name) in f.metadata["choices"]


def test_paper_set_carries_table_1(paper_params: SlewingParams) -> None:
    # Table 1 of the paper: D_M = 1.2e-5 m^3/rad for the set of six motors, k = 695,
    # V_0 = 0.38 L, beta_e = 700 MPa, C_t = 2e-12 (m^3/s)/Pa; Section 2.1: 21 MPa working pressure.
    p = paper_params
    assert p.total_displacement_m3_per_rad(6) == pytest.approx(1.2e-5, rel=1e-12)
    assert p.motor.gear_ratio == 695.0
    assert p.circuit.chamber_volume_m3 == pytest.approx(0.38e-3, rel=1e-12)
    assert p.circuit.bulk_modulus_Pa == pytest.approx(7.0e8, rel=1e-12)
    assert p.circuit.leakage_coefficient_m3_per_s_per_Pa == pytest.approx(2e-12, rel=1e-12)
    assert p.circuit.pressure_limit_Pa == pytest.approx(21e6, rel=1e-12)


def test_the_two_sets_reflect_the_same_load_inertia(
    paper_params: SlewingParams, physical_params: SlewingParams
) -> None:
    # Both describe Table 1's J = 1e4 kg m^2: the paper set divides it by k once, the physical
    # set by k^2 (reflection through a gear of ratio k).
    k = paper_params.motor.gear_ratio
    assert paper_params.motor.shaft_inertia_kg_m2 * k == pytest.approx(1e4, rel=1e-12)
    assert physical_params.motor.shaft_inertia_kg_m2 * k**2 == pytest.approx(1e4, rel=1e-12)
    # ... and they differ in nothing else that is physical.
    same_motor = dataclasses.replace(
        physical_params.motor, shaft_inertia_kg_m2=paper_params.motor.shaft_inertia_kg_m2
    )
    assert same_motor == paper_params.motor
    for section in ("pump", "circuit", "controller"):
        assert getattr(paper_params, section) == getattr(physical_params, section)


def test_derived_quantities(paper_params: SlewingParams) -> None:
    p = paper_params
    full = p.pump.speed_rad_per_s * p.pump.max_displacement_m3_per_rad  # eq. (17), alpha_max
    assert p.full_stroke_flow_m3_per_s == pytest.approx(full, rel=1e-15)
    assert p.pump_gain_m3_per_s_per_rad == pytest.approx(full / p.pump.swash_limit_rad, rel=1e-15)
    for n in range(7):
        assert p.total_displacement_m3_per_rad(n) == pytest.approx(
            n * p.motor.displacement_per_motor_m3_per_rad, rel=1e-15
        )
    # flow-limited speed: Q_max / D, twice as high with half the motors
    assert p.max_motor_speed_rad_per_s() == pytest.approx(
        p.pump.flow_limit_m3_per_s / 1.2e-5, rel=1e-12
    )
    assert p.max_motor_speed_rad_per_s(3) == pytest.approx(2 * p.max_motor_speed_rad_per_s())


# --------------------------------------------------------------------------- metadata


@pytest.mark.parametrize("item", CHOICE_FIELDS, ids=_field_id)
def test_every_choice_field_documents_its_choices(item: tuple[str, dataclasses.Field[Any]]
                                                  ) -> None:
    section, f = item
    choices = f.metadata.get("choices")
    assert isinstance(choices, tuple) and choices and all(isinstance(c, str) for c in choices)
    assert isinstance(f.metadata.get("doc"), str) and f.metadata["doc"].strip()
    # an unknown choice is refused naming the field and the allowed values
    p = load_params("fs3510-paper")
    d = params_to_dict(p)
    d[section][f.name] = "euler"
    with pytest.raises(ParameterError, match=rf"{section}\.{f.name}.*{choices[0]!r}"):
        params_from_dict(d)


@pytest.mark.parametrize("item", NUMBER_FIELDS, ids=_field_id)
def test_every_field_documents_unit_doc_and_range(item: tuple[str, dataclasses.Field[Any]]) -> None:
    _, f = item
    unit, doc, rng = f.metadata.get("unit"), f.metadata.get("doc"), f.metadata.get("range")
    assert isinstance(unit, str) and unit.strip()
    assert isinstance(doc, str) and doc.strip()
    assert isinstance(rng, tuple) and len(rng) == 4
    low, high, low_open, high_open = rng
    assert isinstance(low_open, bool) and isinstance(high_open, bool)
    assert math.isfinite(low) and low < high


def test_the_schema_has_the_five_sections() -> None:
    assert set(SECTIONS) == {"motor", "pump", "circuit", "controller", "numerics"}


# --------------------------------------------------------------------------- validation errors


def _set(d: dict[str, Any], section: str, key: str, value: Any) -> dict[str, Any]:
    d[section][key] = value
    return d


def _top(d: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    d[key] = value
    return d


def _drop(d: dict[str, Any], section: str, key: str | None = None) -> dict[str, Any]:
    if key is None:
        del d[section]
    else:
        del d[section][key]
    return d


# (mutation of the paper set's dict, substrings the message must contain)
BAD_CASES: dict[str, tuple[Any, tuple[str, ...]]] = {
    "unknown key": (lambda d: _set(d, "circuit", "bulk_modulus_psi", 1e5),
                    ("circuit.bulk_modulus_psi",)),
    "unknown section": (lambda d: _top(d, "valves", {"x": 1.0}), ("valves",)),
    "missing key": (lambda d: _drop(d, "circuit", "bulk_modulus_Pa"),
                    ("circuit.bulk_modulus_Pa", "Pa")),
    "missing section": (lambda d: _drop(d, "numerics"), ("numerics",)),
    "section not a table": (lambda d: _top(d, "motor", 3), ("motor",)),
    "string": (lambda d: _set(d, "circuit", "bulk_modulus_Pa", "7e8"),
               ("circuit.bulk_modulus_Pa", "(Pa)")),
    "bool": (lambda d: _set(d, "circuit", "bulk_modulus_Pa", True),
             ("circuit.bulk_modulus_Pa", "(Pa)")),
    "nan": (lambda d: _set(d, "circuit", "bulk_modulus_Pa", math.nan),
            ("circuit.bulk_modulus_Pa", "(Pa)", "finite")),
    "inf": (lambda d: _set(d, "circuit", "bulk_modulus_Pa", math.inf),
            ("circuit.bulk_modulus_Pa", "(Pa)", "finite")),
    "-inf": (lambda d: _set(d, "circuit", "leakage_coefficient_m3_per_s_per_Pa", -math.inf),
             ("circuit.leakage_coefficient_m3_per_s_per_Pa", "finite")),
    # declared range of bulk_modulus_Pa: 0 < x <= 1e11
    "negative bulk modulus": (lambda d: _set(d, "circuit", "bulk_modulus_Pa", -7e8),
                              ("circuit.bulk_modulus_Pa", "Pa", "0 < x", "1e+11")),
    "bulk modulus above range": (lambda d: _set(d, "circuit", "bulk_modulus_Pa", 2e11),
                                 ("circuit.bulk_modulus_Pa", "Pa", "0 < x", "1e+11")),
    # declared range of the displacement: 0 < x <= 1e-2 (open at zero)
    "zero displacement": (lambda d: _set(d, "motor", "displacement_per_motor_m3_per_rad", 0.0),
                          ("motor.displacement_per_motor_m3_per_rad", "m^3/rad", "0 < x",
                           "0.01")),
    "non-integer motor count": (lambda d: _set(d, "motor", "motors_installed", 6.0),
                                ("motor.motors_installed", "integer")),
    "bool substeps": (lambda d: _set(d, "numerics", "substeps", True),
                      ("numerics.substeps", "integer")),
    # declared range of motors_installed: 1 <= x <= 64 (closed)
    "no motors installed": (lambda d: _set(d, "motor", "motors_installed", 0),
                            ("motor.motors_installed", "1 <= x <= 64")),
    "zero substeps": (lambda d: _set(d, "numerics", "substeps", 0),
                      ("numerics.substeps", "1 <= x")),
    "coulomb above 0.5": (lambda d: _set(d, "motor", "coulomb_friction_coefficient", 0.5000001),
                          ("motor.coulomb_friction_coefficient", "0.5")),
    "gear ratio below 1": (lambda d: _set(d, "motor", "gear_ratio", 0.5),
                           ("motor.gear_ratio", "1 <= x")),
    # the flow limit may not exceed the pump's full-stroke flow n_p * D_p,max
    "flow limit above full stroke": (
        lambda d: _set(d, "pump", "flow_limit_m3_per_s", 1.01 * d["pump"]["speed_rad_per_s"]
                       * d["pump"]["max_displacement_m3_per_rad"]),
        ("pump.flow_limit_m3_per_s", "m^3/s"),
    ),
    "non-string name": (lambda d: _top(d, "name", 3), ("name",)),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_invalid_parameters_are_rejected_with_a_clear_message(
    case: str, paper_dict: dict[str, Any]
) -> None:
    mutate, must_contain = BAD_CASES[case]
    bad = mutate(paper_dict)
    with pytest.raises(ParameterError) as info:
        params_from_dict(bad, source="test.toml")
    message = str(info.value)
    for part in must_contain:
        assert part in message, f"{part!r} not in {message!r}"


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("motor", "viscous_damping_Nm_s_per_rad", 0.0),  # closed at 0: B_M = 0 is physical
        ("motor", "coulomb_friction_coefficient", 0.0),
        ("motor", "coulomb_friction_coefficient", 0.5),
        ("circuit", "leakage_coefficient_m3_per_s_per_Pa", 0.0),
        ("motor", "gear_ratio", 1.0),  # direct drive
        ("motor", "motors_installed", 1),
        ("circuit", "bulk_modulus_Pa", 1e11),  # upper bound is closed
    ],
)
def test_values_on_a_closed_bound_are_accepted(
    section: str, key: str, value: float, paper_dict: dict[str, Any]
) -> None:
    paper_dict[section][key] = value
    p = params_from_dict(paper_dict)
    assert getattr(getattr(p, section), key) == value


def test_integers_are_accepted_for_float_fields_and_stored_as_floats(
    paper_dict: dict[str, Any],
) -> None:
    paper_dict["circuit"]["bulk_modulus_Pa"] = 700_000_000
    p = params_from_dict(paper_dict)
    assert type(p.circuit.bulk_modulus_Pa) is float
    assert p.circuit.bulk_modulus_Pa == 7e8


def test_direct_construction_and_replace_are_validated(paper_params: SlewingParams) -> None:
    with pytest.raises(ParameterError, match=r"circuit\.bulk_modulus_Pa"):
        dataclasses.replace(paper_params.circuit, bulk_modulus_Pa=-1.0)
    good = dataclasses.asdict(paper_params.circuit)
    good["pressure_limit_Pa"] = math.nan
    with pytest.raises(ParameterError, match=r"circuit\.pressure_limit_Pa"):
        CircuitParams(**good)


# --------------------------------------------------------------------------- files


def _paper_toml_text() -> str:
    return params_to_toml(load_params("fs3510-paper"))


@pytest.mark.parametrize(("literal", "word"), [("nan", "finite"), ("inf", "finite"),
                                              ("-7.0e8", "out of range"), ('"high"', "number")])
def test_bad_value_in_a_toml_file(tmp_path: Path, literal: str, word: str) -> None:
    text = _paper_toml_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("bulk_modulus_Pa ="))
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(line, f"bulk_modulus_Pa = {literal}"), encoding="utf-8")
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert "circuit.bulk_modulus_Pa" in str(info.value)
    assert word in str(info.value)


def test_broken_toml_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(_paper_toml_text().replace("[circuit]", "[circuit", 1), encoding="utf-8")
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "does-not-exist.toml"
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert str(path) in str(info.value)


def test_unknown_reference_name() -> None:
    with pytest.raises(ParameterError, match="fs3510-paper"):
        load_params("fs9999")


def test_round_trip_through_a_file(tmp_path: Path, reference_params: SlewingParams) -> None:
    path = tmp_path / "copy.toml"
    path.write_text(params_to_toml(reference_params), encoding="utf-8")
    again = load_params(path)
    assert again == reference_params
    assert params_to_dict(again) == params_to_dict(reference_params)


def test_round_trip_keeps_every_bit_and_escapes_strings(
    tmp_path: Path, paper_params: SlewingParams, with_section: Any
) -> None:
    # values without a short decimal form, and a description with quotes and a backslash
    odd = with_section(paper_params, "circuit", bulk_modulus_Pa=7e8 / 3.0,
                       chamber_volume_m3=math.pi * 1e-4)
    odd = dataclasses.replace(odd, name="odd", description='say "hi" to C:\\oil')
    path = tmp_path / "odd.toml"
    path.write_text(params_to_toml(odd), encoding="utf-8")
    assert load_params(path) == odd


# --------------------------------------------------------------------------- immutability


def test_parameter_objects_are_frozen(paper_params: SlewingParams) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_params.circuit.bulk_modulus_Pa = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_params.name = "changed"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_params.motor = paper_params.motor  # type: ignore[misc]
    assert paper_params.circuit.bulk_modulus_Pa == pytest.approx(7e8)
