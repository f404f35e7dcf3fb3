"""The one atomic writer and the checks that a run folder or output file can be written."""

from __future__ import annotations

import ast
import stat
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pandas as pd
import pytest

from vahead_cli.errors import OutputError
from vahead_cli.runfolder import files
from vahead_cli.runfolder.files import (
    DATA_FILES,
    check_output_file,
    check_run_dir,
    write_bytes_atomic,
    write_csv_atomic,
    write_json_atomic,
)


def test_csv_files_are_replaced_whole_with_the_users_permissions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "t.csv"
    path.write_text("old")
    frame = pd.DataFrame({"t_s": [0.0, 0.05], "x": [1 / 3, np.nan]})
    floats = write_csv_atomic(path, frame)
    assert path.read_text() == "t_s,x\n0,0.3333333333\n0.05,\n"
    np.testing.assert_array_equal(floats["x"], [0.3333333333, np.nan])
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]
    assert stat.S_IMODE(path.stat().st_mode) & 0o044  # not mkstemp's 0600

    def half_then_fail(handle: BinaryIO, table: pd.DataFrame) -> dict[str, np.ndarray]:
        handle.write(b"t_s,x\n0,")
        raise OSError("disk full")

    monkeypatch.setattr(files, "write_csv", half_then_fail)
    with pytest.raises(OutputError, match=r"t\.csv: cannot write \(disk full\)"):
        write_csv_atomic(path, frame)
    assert path.read_text() == "t_s,x\n0,0.3333333333\n0.05,\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_a_run_folder_is_checked_before_any_work(tmp_path: Path) -> None:
    check_run_dir(tmp_path / "new" / "run", ("slettengren",))  # may be created: fine
    assert not (tmp_path / "new").exists()  # and the check wrote nothing
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match=r"file is a file, not a folder"):
        check_run_dir(tmp_path / "file" / "run")
    with pytest.raises(OutputError, match=r"file: exists and is not a folder"):
        check_run_dir(tmp_path / "file")
    run = tmp_path / "run"
    (run / "results.json").mkdir(parents=True)
    with pytest.raises(OutputError, match=r"results\.json: is in the way \(vahead writes a file"):
        check_run_dir(run)
    (run / "results.json").rmdir()
    (run / "figures").write_text("")
    with pytest.raises(OutputError, match=r"figures: is in the way \(vahead writes a folder"):
        check_run_dir(run)
    (run / "figures").unlink()
    (run / "slettengren").write_text("")
    check_run_dir(run)
    with pytest.raises(OutputError, match=r"slettengren: exists and is not a folder"):
        check_run_dir(run, ("slettengren",))


def test_an_unwritable_folder_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # As root, chmod does not stop writes; os.access is what answers for a read-only disk.
    monkeypatch.setattr(files.os, "access", lambda path, mode: False)
    with pytest.raises(OutputError, match=r"the folder is not writable"):
        check_run_dir(tmp_path)
    with pytest.raises(OutputError, match=rf"--junit {tmp_path}/j\.xml: cannot create"):
        check_output_file(tmp_path / "j.xml", "--junit")


def test_an_output_file_path_that_is_a_folder(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match=r"--baseline .*: is a folder, expected a file path"):
        check_output_file(tmp_path, "--baseline")
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match=r"file is a file, not a folder"):
        check_output_file(tmp_path / "file" / "b.json", "--baseline")
    with pytest.raises(OutputError, match=r"file: cannot create the folder \(File exists\)"):
        write_json_atomic(tmp_path / "file" / "b.json", {})


def test_json_is_written_whole_with_null_for_non_finite_values(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "doc.json"
    write_json_atomic(path, {"a": np.float64(1.5), "b": float("nan"), "c": (1, np.int64(2))})
    assert path.read_text() == '{\n  "a": 1.5,\n  "b": null,\n  "c": [\n    1,\n    2\n  ]\n}'
    write_bytes_atomic(path, b"new")
    assert path.read_bytes() == b"new" and [p.name for p in path.parent.iterdir()] == ["doc.json"]


#: Calls that write a file (or format one to be written).
WRITERS = frozenset(
    {"dump", "dumps", "to_csv", "write_text", "write_bytes", "open", "copyfile",
     "write_bytes_atomic", "write_json_atomic", "write_csv_atomic"}
)  # fmt: skip
PACKAGE = Path(files.__file__).resolve().parents[1]


def _writes_of_run_files(source: str) -> list[tuple[int, str]]:
    """(line, file name) of every writer call that names a run file in its arguments."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
        if name not in WRITERS:
            continue
        for arg in [*node.args, *(k.value for k in node.keywords)]:
            for const in ast.walk(arg):
                value = getattr(const, "value", None)
                if isinstance(value, str) and value.endswith((*DATA_FILES, ".truth.json", ".toml")):
                    found.append((node.lineno, value))
    return found


def test_the_check_finds_a_run_file_written_by_hand() -> None:
    source = 'import json\njson.dump(doc, open(out / "results.json", "w"))\n'
    assert _writes_of_run_files(source) == [(2, "results.json"), (2, "results.json")]
    assert _writes_of_run_files('write_estimates(out / "estimates.csv", table)\n') == []


def test_no_module_outside_the_run_folder_writes_a_run_file() -> None:
    """Only vahead_cli.runfolder writes run files; the simulator writes its own truth file
    (it may import nothing of the estimating side), read back through runfolder.truth."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE)
        if relative.parts[0] in ("runfolder", "simulate"):
            continue
        for line, name in _writes_of_run_files(path.read_text(encoding="utf-8")):
            offenders.append(f"{relative}:{line} writes {name}")
    assert offenders == []
