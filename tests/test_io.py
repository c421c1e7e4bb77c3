"""io: atomic files, all-or-nothing run folders, short temporaries cleaned by the next run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from azimuthsim import io
from azimuthsim.errors import InputError, OutputError


def _names(p: Path) -> list[str]:
    return sorted(e.name for e in p.iterdir())


def test_a_staged_folder_replaces_only_its_own_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "other-command.csv").write_text("keep")
    with io.staged_folder(out, {"seed": 1}) as stage:
        (stage / "a.csv").write_text("1")
        (stage / "old-only.txt").write_text("1")
        assert not (out / "a.csv").exists()  # nothing visible before the commit
    assert _names(out) == ["a.csv", "azimuthsim-run.json", "old-only.txt", "other-command.csv"]
    manifest = json.loads((out / io.MANIFEST).read_text())
    assert manifest == {"files": ["a.csv", "old-only.txt"], "seed": 1}
    with io.staged_folder(out, {"seed": 2}) as stage:
        (stage / "a.csv").write_text("2")
    # the previous run's own file that this run lacks is gone; the other command's stays
    assert _names(out) == ["a.csv", "azimuthsim-run.json", "other-command.csv"]
    assert (out / "a.csv").read_text() == "2"
    assert json.loads((out / io.MANIFEST).read_text())["seed"] == 2
    assert _names(tmp_path) == ["run"]  # no temporaries


@pytest.mark.parametrize("exc", [KeyboardInterrupt, InputError, RuntimeError])
def test_a_failed_run_leaves_the_folder_as_it_was(tmp_path: Path,
                                                  exc: type[BaseException]) -> None:
    out = tmp_path / "run"
    with io.staged_folder(out, {"seed": 1}) as stage:
        (stage / "a.csv").write_text("1")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(exc), io.staged_folder(out, {"seed": 2}) as stage:
        (stage / "a.csv").write_text("2")
        raise exc("cut short")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _names(tmp_path) == ["run"]


def test_a_first_run_that_fails_creates_no_folder(tmp_path: Path) -> None:
    with pytest.raises(InputError), io.staged_folder(tmp_path / "new") as stage:
        (stage / "a.csv").write_text("1")
        raise InputError("no")
    assert _names(tmp_path) == []


def test_temporaries_of_killed_runs_are_removed_by_the_next_write(tmp_path: Path) -> None:
    target = tmp_path / "table.csv"
    stem = io._temp_stem(target)
    (tmp_path / f"{stem}.abcd1234.tmp").write_text("left by a SIGKILL")
    (tmp_path / f"{stem}.efgh5678.partial").mkdir()
    (tmp_path / ".azs-000000000000.x.tmp").write_text("another target's: kept")
    io.write_text(target, "new")
    assert _names(tmp_path) == [".azs-000000000000.x.tmp", "table.csv"]


def test_a_long_name_gets_a_short_temporary(tmp_path: Path) -> None:
    name = "y" * 250 + ".csv"  # 254 bytes: the old ".<name>.XXXXXXXX.tmp" would exceed 255
    io.write_text(tmp_path / name, "ok")
    assert (tmp_path / name).read_text() == "ok"
    with pytest.raises(OutputError, match="too long"):
        io.write_text(tmp_path / ("z" * 300), "no")


def test_several_files_appear_together_or_not_at_all(tmp_path: Path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.png"
    with pytest.raises(RuntimeError), io.atomic_files(a, b) as (ta, tb):
        ta.write_text("a")
        raise RuntimeError("the plot failed")
    assert _names(tmp_path) == []
    with io.atomic_files(a, b) as (ta, tb):
        ta.write_text("a")
        tb.write_text("b")
    assert _names(tmp_path) == ["a.csv", "b.png"]


def test_unwritable_or_missing_places_are_refused(tmp_path: Path) -> None:
    io.check_output_file(tmp_path / "no" / "a.csv")  # missing folders are created on writing
    assert not (tmp_path / "no").exists()
    io.write_text(tmp_path / "no" / "a.csv", "x")
    assert (tmp_path / "no" / "a.csv").read_text() == "x"
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="is not a directory"):
        io.check_output_file(tmp_path / "file" / "a.csv")
    with pytest.raises(OutputError, match="is a directory"):
        io.check_output_file(tmp_path)
    with pytest.raises(OutputError, match="/proc"):
        io.check_writable_dir(Path("/proc"))


def test_memory_estimate_refuses_what_cannot_fit() -> None:
    io.check_memory(1e6, "a small run")
    with pytest.raises(InputError, match=r"needs about .* GB of memory"):
        io.check_memory(1e18, "a huge run")
