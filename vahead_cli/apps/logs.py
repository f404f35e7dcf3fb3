"""Finding drive logs in folders, and the truth files beside them (``batch`` and ``regress``).

One list of the names a log may have (:data:`LOG_NAME_SUFFIXES`, built on the readers'
:data:`~vahead_cli.readers.detect.LOG_SUFFIXES`), one walk over folders (:func:`walk_logs`) and
one rule for the truth beside a log (:func:`truth_beside`), so that ``vahead batch`` and
``vahead regress`` find the same logs and the same truth for every log kind: ``.mcap``,
``.bag``, ROS 2 bag folders, ``.csv`` (also gzip/bzip2/xz/zstd compressed), ``.mf4``,
``.blf``, ``.asc`` and candump ``.log``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Final

from vahead_cli.errors import InputFileError
from vahead_cli.readers.detect import CAN_FORMATS, LOG_SUFFIXES, detect_format

#: Compressions a text log (CSV) may come in, as file-name suffixes (pandas reads them).
COMPRESSION_SUFFIXES: Final = (".gz", ".bz2", ".xz", ".zst")
#: Suffixes that also name files that are not logs (PGP signatures, text logs): a file with
#: one of them is a log only when its content is an ASC or candump log.
AMBIGUOUS_SUFFIXES: Final = (".asc", ".log")
#: Every suffix a log's file name may end in, longest first (lower case): the readers' log
#: suffixes, tab-separated text, the compressed text logs and candump's ``.log``.
LOG_NAME_SUFFIXES: Final = tuple(
    sorted(
        {
            *LOG_SUFFIXES,
            ".tsv",
            ".log",
            *(f"{text}{packed}" for text in (".csv", ".tsv") for packed in COMPRESSION_SUFFIXES),
        },
        key=lambda s: (-len(s), s),
    )
)
#: Part of the name of the files ``vahead simulate`` writes beside a log (never logs).
TRUTH_MARK: Final = ".truth."
TRUTH_SUFFIX: Final = ".truth.json"
#: Formats whose messages carry calendar time, so a CAN log of the same drive merges on it.
CLOCKED_FORMATS: Final = ("mcap", "ros1", "ros2")


def log_stem(name: str) -> str:
    """The name of the drive a log file belongs to: ``drive42.csv.zst`` → ``drive42``.

    Only the first matching suffix of :data:`LOG_NAME_SUFFIXES` is taken off (case does not
    matter); a name without one (a ROS 2 bag folder) is its own stem.
    """
    lower = name.lower()
    for suffix in LOG_NAME_SUFFIXES:
        if lower.endswith(suffix):
            return name[: -len(suffix)]
    return name


def truth_beside(log: Path) -> Path | None:
    """``<log without suffix>.truth.json`` beside ``log`` when it exists, else None.

    The simulator writes it there, for every log kind (files and ROS 2 bag folders).
    """
    candidate = log.parent / f"{log_stem(log.name)}{TRUTH_SUFFIX}"
    return candidate if candidate.is_file() else None


def is_bag_folder(path: Path) -> bool:
    """A ROS 2 bag: a folder holding ``metadata.yaml``."""
    return (path / "metadata.yaml").is_file()


def is_log_folder(path: Path) -> bool:
    """A folder that is one log: a ROS 2 bag, or a folder with a truth file beside it (the
    parts of a split bag whose metadata was lost)."""
    return is_bag_folder(path) or truth_beside(path) is not None


def is_run_folder(path: Path) -> bool:
    """A vahead run folder (``results.json`` and ``estimates.csv``): output, not input."""
    return (path / "results.json").is_file() and (path / "estimates.csv").is_file()


def is_log_file(path: Path) -> bool:
    """A file meant to be a log: a log suffix that means nothing else, or a log's first bytes.

    A file with such a suffix is taken whatever its content, so an empty or corrupt log is
    reported instead of ignored; ``.asc``/``.log`` files and files without a log suffix only
    when their content is a known non-CSV format (notes are not taken for CSV).
    """
    lower = path.name.lower()
    if lower.endswith(LOG_NAME_SUFFIXES) and not lower.endswith(AMBIGUOUS_SUFFIXES):
        return True
    try:
        fmt = detect_format(path)
    except InputFileError:
        return False
    return fmt != "csv"


def walk_logs(root: Path, *, exclude: Sequence[Path] = ()) -> Iterator[Path]:
    """Every log under the folder ``root``, searched recursively, in sorted order.

    Hidden entries, run folders, truth files and everything under ``exclude`` (resolved
    paths) are skipped; a log folder (:func:`is_log_folder`) is yielded, not descended into.
    """
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        keep = []
        for name in sorted(dirnames):
            sub = here / name
            if name.startswith(".") or sub.resolve() in exclude or is_run_folder(sub):
                continue
            if is_log_folder(sub):
                yield sub
            elif not sub.is_symlink():
                keep.append(name)
        dirnames[:] = keep
        for name in sorted(filenames):
            if name.startswith(".") or TRUTH_MARK in name.lower():
                continue
            path = here / name
            if is_log_file(path):
                yield path


def walk_truths(root: Path) -> Iterator[Path]:
    """Every truth file (``*.truth.json``) under ``root`` outside hidden and log folders."""
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        dirnames[:] = [
            d
            for d in sorted(dirnames)
            if not d.startswith(".") and not is_bag_folder(here / d) and not (here / d).is_symlink()
        ]
        for name in sorted(filenames):
            if name.endswith(TRUTH_SUFFIX) and not name.startswith("."):
                yield here / name


def format_or_none(path: Path) -> str | None:
    """The readers' format of ``path`` (``ros2`` for a folder), None when unknown."""
    if path.is_dir():
        return "ros2"
    try:
        return detect_format(path)
    except InputFileError:
        return None


def group_drives(paths: Sequence[Path]) -> list[list[Path]]:
    """The drives among ``paths``: one per file, except CAN logs that go with a message log.

    A CAN log (MDF 4, BLF, ASC, candump) in the same folder and with the same stem as a
    message log with a calendar clock (MCAP, ROS 1/2 bag) is the own truck's bus of that drive
    (``drive42.mcap`` + ``drive42.mf4``) and is read with it, as ``vahead analyze`` merges the
    files it is given. A CSV has only relative time and stays alone; a CAN log without such a
    partner is a drive of its own.

    Returns
    -------
    list of list of Path
        Per drive its files, the message log first, in the order of ``paths``.
    """
    formats = {p: format_or_none(p) for p in paths}
    groups: dict[tuple[Path, str], list[Path]] = {}
    for p in paths:
        if p.is_file():
            groups.setdefault((p.parent, log_stem(p.name)), []).append(p)
    attached: dict[Path, list[Path]] = {}
    for members in groups.values():
        can = [p for p in members if formats[p] in CAN_FORMATS]
        clocked = [p for p in members if formats[p] in CLOCKED_FORMATS]
        if can and clocked:
            for p in clocked:
                attached[p] = can
    with_partner = {c for cans in attached.values() for c in cans}
    return [[p, *attached.get(p, [])] for p in paths if p not in with_partner]
