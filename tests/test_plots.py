"""The paper's figures and the one-run overview: files, formats, atomic writes, input checks."""

from __future__ import annotations

import os
import struct
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from azimuthsim.analysis.comparison import compare, fidelity_passed, run_paper_scenarios
from azimuthsim.cosim.scheduler import SlewingRun, healthy_count
from azimuthsim.errors import InputError, OutputError
from azimuthsim.params.loader import load_params
from azimuthsim.plots import (
    FIGURE_NAMES,
    figure_names,
    required_run_keys,
    run_figure,
    write_paper_figures,
    write_run_figure,
)
from azimuthsim.plots.common import figure_bytes
from azimuthsim.plots.paper_figures import paper_figures
from azimuthsim.reports.paper import comparison_markdown

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXPECTED = [f"fig5{c}.png" for c in "abcdefghij"] + ["fig6.png"]


@pytest.fixture(scope="module")
def runs() -> dict[str, SlewingRun]:
    return run_paper_scenarios(load_params("fs3510-paper"))


@pytest.fixture(scope="module")
def written(runs: dict[str, SlewingRun],
            tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    out = tmp_path_factory.mktemp("figs") / "not" / "yet" / "there"  # created on demand
    return out, write_paper_figures(runs, out)


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_eleven_named_figures(written: tuple[Path, list[Path]]) -> None:
    out, paths = written
    assert [p.name for p in paths] == EXPECTED
    assert list(FIGURE_NAMES) == EXPECTED
    assert all(p.parent == out for p in paths)
    assert sorted(os.listdir(out)) == sorted(EXPECTED)  # no temporary files left behind


def test_figures_are_valid_pngs_of_reasonable_size(written: tuple[Path, list[Path]]) -> None:
    for path in written[1]:
        assert path.is_file()
        assert 15_000 < path.stat().st_size < 2_000_000, path.name  # drawn, not blank or huge
        assert png_size(path) == (840, 480), path.name  # 7 x 4 in at 120 dpi


def test_rewrite_replaces_files_and_leaves_no_temporaries(
    runs: dict[str, SlewingRun], tmp_path: Path
) -> None:
    for p in EXPECTED:
        (tmp_path / p).write_bytes(b"stale")
    paths = write_paper_figures(runs, tmp_path / ".")
    assert sorted(os.listdir(tmp_path)) == sorted(EXPECTED)
    assert all(p.read_bytes()[:8] == PNG_MAGIC for p in paths)


@pytest.mark.parametrize("missing", ["opt_180deg_sync", "noopt_185deg_async", "opt_270deg_async"])
def test_missing_run_is_refused_before_anything_is_written(
    runs: dict[str, SlewingRun], tmp_path: Path, missing: str
) -> None:
    assert missing in required_run_keys()
    partial = {k: v for k, v in runs.items() if k != missing}
    with pytest.raises((KeyError, ValueError), match=missing) as info:
        write_paper_figures(partial, tmp_path)
    assert "missing" in str(info.value)
    assert os.listdir(tmp_path) == []


def test_all_required_runs_come_from_run_paper_scenarios(runs: dict[str, SlewingRun]) -> None:
    assert set(required_run_keys()) <= set(runs)


def test_failed_write_leaves_no_temporary_file(
    runs: dict[str, SlewingRun], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fail(src: str | Path, dst: str | Path) -> None:
        raise OSError("disk full")

    (tmp_path / "run.png").write_bytes(b"previous")
    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OutputError, match="disk full"):  # one line, exit 2 at the CLI
        write_run_figure(runs["opt_90deg_async"], tmp_path / "run.png", "90 deg")
    assert os.listdir(tmp_path) == ["run.png"]
    assert (tmp_path / "run.png").read_bytes() == b"previous"  # the old file is untouched


def test_run_figure(runs: dict[str, SlewingRun], tmp_path: Path) -> None:
    target = tmp_path / "sub" / "run.png"
    out = write_run_figure(runs["opt_270deg_async"], target, "270 deg, optimized")
    assert out == target
    assert png_size(target) == (1320, 840)  # 11 x 7 in at 120 dpi
    assert target.stat().st_size > 30_000
    assert os.listdir(target.parent) == ["run.png"]


# --------------------------------------------------------------------------- issue 13, item 8


def _data_lines(ax: Any) -> list[Any]:
    """The curves of an axes (the zero reference line left out)."""
    return [ln for ln in ax.lines if not ln.get_label().startswith("_")]


def test_run_figure_draws_each_quantity_once(runs: dict[str, SlewingRun]) -> None:
    run = runs["opt_270deg_async"]
    fig = run_figure(run, "270 deg")
    assert len(fig.axes) == 4  # no twin axes
    az, slew, pressure, flow = fig.axes
    assert [ln.get_label() for ln in _data_lines(az)] == ["azimuth", "setpoint",
                                                         "steering target"]
    for ax in (slew, pressure, flow):
        assert len(_data_lines(ax)) == 1  # the proportional partner is a scale, not a curve
    # the right-hand scales read the proportional quantity: motor speed = gear ratio x slew
    # rate, torque = D_M x pressure, swash = flow / full-stroke flow (cosim.scheduler)
    p = load_params("fs3510-paper")
    checks = ((slew, run.slew_rate_rad_per_s, run.motor_speed_rad_per_s, "Motor speed"),
              (pressure, run.pressure_Pa, run.motor_torque_Nm, "Motor torque"),
              (flow, run.pump_flow_m3_per_s, run.swash_fraction, "Swash"))
    ratios = {"Motor speed": p.motor.gear_ratio,
              "Motor torque": p.total_displacement_m3_per_rad(healthy_count(p, None)) * 1e6,
              "Swash": 100.0 / (p.full_stroke_flow_m3_per_s * 1e3)}  # % per L/s
    for ax, _base, _partner, label in checks:
        (sec,) = ax.child_axes
        assert sec.get_ylabel().startswith(label)
        forward = sec._functions[0]
        assert forward(1.0) == pytest.approx(ratios[label], rel=1e-9)


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_run_figure_in_vector_formats(runs: dict[str, SlewingRun], tmp_path: Path,
                                      fmt: str) -> None:
    path = write_run_figure(runs["opt_90deg_async"], tmp_path / f"run.{fmt}", "90 deg")
    data = path.read_bytes()
    if fmt == "pdf":
        assert data[:5] == b"%PDF-"
    else:
        assert ET.fromstring(data).tag == "{http://www.w3.org/2000/svg}svg"


def test_run_figure_refuses_an_unknown_suffix(runs: dict[str, SlewingRun],
                                              tmp_path: Path) -> None:
    with pytest.raises(InputError, match="png, svg, pdf"):
        write_run_figure(runs["opt_90deg_async"], tmp_path / "run.jpg", "90 deg")
    assert os.listdir(tmp_path) == []


def test_paper_figure_names_follow_the_format() -> None:
    assert figure_names("pdf") == tuple(n.replace(".png", ".pdf") for n in EXPECTED)


def test_a_paper_figure_as_svg(runs: dict[str, SlewingRun]) -> None:
    data = figure_bytes(paper_figures(runs)["fig6"](), "svg")
    assert ET.fromstring(data).tag == "{http://www.w3.org/2000/svg}svg"


def test_paper_comparison_says_what_each_target_applies_to(
        runs: dict[str, SlewingRun]) -> None:
    rows = compare(runs)
    md = comparison_markdown(load_params("fs3510-paper"), rows, fidelity_passed(rows))
    table = [ln for ln in md.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert "target applies to" in header
    cells = {ln.split("|")[1].strip(): [c.strip() for c in ln.strip("|").split("|")]
             for ln in table[2:]}
    assert all(len(c) == len(header) for c in cells.values())  # no "|" inside a cell
    on = header.index("target applies to")
    settling = cells["settling async vs sync 180deg"]
    assert settling[header.index("pass")] == "yes"
    assert "model value" in settling[on] and "not model vs paper" in settling[on]
    assert cells["peak slew rate noopt 90deg"][on] == "model vs paper (relative)"
    assert cells["final azimuth opt 185deg"][on] == "model - paper, deg"
    for row in cells.values():  # a target, and only then what it applies to
        assert bool(row[header.index("target")]) == bool(row[on])
