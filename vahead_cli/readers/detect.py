"""Which reader a path needs, by its first bytes (magic), not only its suffix.

========================  ======================================  ===========
input                     recognised by                           format
========================  ======================================  ===========
MCAP file                 ``\\x89MCAP0\\r\\n``                       ``mcap``
ROS 1 bag                 ``#ROSBAG V2.0``                        ``ros1``
ROS 2 bag folder          a folder holding ``metadata.yaml``      ``ros2``
ROS 2 ``metadata.yaml``   the file name; reads its folder         ``ros2``
ROS 2 sqlite3 file        ``SQLite format 3\\0``                   ``ros2``
CSV                       UTF-8 text with a delimited first line  ``csv``
compressed CSV            gzip/bzip2/xz/zstd magic, CSV inside    ``csv``
ASAM MDF (CAN)            ``MDF     `` or ``UnFinMF `` (unfinished)   ``mdf``
Vector BLF                ``LOGG``                                ``blf``
Vector ASC                text: ``date ...`` / ``base hex|dec``   ``asc``
candump log or screen     text: ``(1436509052.249713) can0 ...``  ``candump``
========================  ======================================  ===========

The four CAN log formats are read by :mod:`vahead_cli.readers.can`; text is tried as ASC
and candump before CSV. candump is recognised by its lines, whatever the file's name:
``-l``/``-L`` logs (``(1436509052.249713) can0 0CF00400#...``, also without interface, and
``##`` CAN FD) and the screen formats (``candump -t a|d|z|A``, e.g.
`` (000.000000)  can0  0CF00400   [8]  FF FF FF 7D 00 00 F0 FF``, also without time or
interface).

A folder without ``metadata.yaml`` that holds log files (e.g. the parts of a split bag whose
metadata was lost) stands for those files, sorted by name (``*.truth.*`` files, which
``vahead simulate`` writes beside a drive, are not parts). An empty file, a missing path, a
path that is neither a regular file nor a folder (a FIFO would block the read) and anything
else raise :class:`~vahead_cli.errors.InputFileError` naming the file and, for an unknown
format, the first bytes seen; a damaged or truncated compressed file raises
:class:`~vahead_cli.errors.CorruptLogError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

from vahead_cli.errors import InputFileError
from vahead_cli.readers.compressed import DAMAGE, damage_error, open_decompressed

Format = Literal["mcap", "ros1", "ros2", "csv", "mdf", "blf", "asc", "candump"]
Compression = Literal["gzip", "bz2", "xz", "zstd"]

MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
ROS1_MAGIC: Final = b"#ROSBAG V2.0\n"
SQLITE_MAGIC: Final = b"SQLite format 3\x00"
#: ASAM MDF identification block: finished, and unfinished (a recording cut off) files.
MDF_MAGICS: Final = (b"MDF     ", b"UnFinMF ")
BLF_MAGIC: Final = b"LOGG"
LOG_SUFFIXES: Final = (".mcap", ".bag", ".db3", ".csv", ".mf4", ".blf", ".asc")
#: Formats that are CAN logs (decoded with DBC files).
CAN_FORMATS: Final = ("mdf", "blf", "asc", "candump")
#: Magic bytes of formats these readers do not read, for a helpful message.
_OTHER_MAGICS: Final[tuple[tuple[bytes, str], ...]] = (
    (b"#ROSBAG V1.", "a ROS bag of format 1.x (only 2.0 is read); migrate it with rosbag"),
    (b"PK\x03\x04", "a zip archive; extract it first"),
)
#: One candump line, every form (``-l``/``-L`` logs, with or without interface, classic
#: ``#`` and FD ``##``; the screen formats of ``candump [-t a|d|z|A]`` with ``[len]``, also
#: without interface); :mod:`vahead_cli.readers.can.candump` parses with it.
CANDUMP_PATTERN: Final = (
    r"^\s*(?:\((?P<time>\d{4}-\d\d-\d\d \d\d:\d\d:\d\d(?:\.\d+)?|\d+\.\d+)\)\s+)?"
    r"(?:(?P<iface>[A-Za-z][\w.\-]*)\s+)?"
    r"(?:[RT]X\s+[-B]\s+[-E]\s+)?"
    r"(?P<id>[0-9A-Fa-f]{1,8})"
    r"(?:##(?P<flags>[0-9A-Fa-f])(?P<fdhex>[0-9A-Fa-f]*)"
    r"|#(?P<hex>[0-9A-Fa-f]*|[Rr]\d*)"
    r"|\s+\[(?P<len>\d{1,2})\](?P<bytes>(?:\s+[0-9A-Fa-f]{2})*)(?P<rest>(?:\s.*)?))"
    r"(?:\s+[RT])?\s*$"
)
_CANDUMP_LINE: Final = re.compile(CANDUMP_PATTERN.encode())
#: Lines that open a Vector ASC file.
_ASC_LINE: Final = re.compile(rb"^(date\s+\S+|base\s+(hex|dec)\b|begin\s+triggerblock\b)", re.I)
#: Compressions a CSV may come in (pandas reads them), by magic bytes.
_COMPRESSIONS: Final[tuple[tuple[bytes, Compression], ...]] = (
    (b"\x1f\x8b", "gzip"),
    (b"BZh", "bz2"),
    (b"\xfd7zXZ\x00", "xz"),
    (b"\x28\xb5\x2f\xfd", "zstd"),
)
_HEAD_BYTES: Final = 4096


@dataclass(frozen=True, kw_only=True)
class DetectedInput:
    """One input the readers can open.

    Parameters
    ----------
    path
        The path to open: the file, or the ROS 2 bag folder.
    format
        ``"mcap"``, ``"ros1"``, ``"ros2"``, ``"csv"``, or a CAN log: ``"mdf"``, ``"blf"``,
        ``"asc"``, ``"candump"``.
    given
        The path as the user gave it, for messages.
    """

    path: Path
    format: Format
    given: str
    #: Compression of a CSV file (``"gzip"``, ``"bz2"``, ``"xz"``, ``"zstd"``) or None.
    compression: Compression | None = None


def detect_inputs(path: str | Path) -> list[DetectedInput]:
    """The input(s) one path stands for (a folder of parts stands for several).

    Parameters
    ----------
    path
        A log file, a ROS 2 bag folder or its ``metadata.yaml``, or a folder of log files.

    Returns
    -------
    list of DetectedInput
        One entry, or one per log file of a folder without ``metadata.yaml``.

    Raises
    ------
    InputFileError
        Missing path, not a regular file or folder, empty file, unknown format, or a folder
        without logs (:class:`~vahead_cli.errors.CorruptLogError`: a damaged or truncated
        compressed file).
    """
    given = str(path)
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"{given}: no such file or folder")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return [DetectedInput(path=p, format="ros2", given=given)]
        parts = sorted(x for x in p.iterdir() if x.is_file() and _is_log_part(x))
        if not parts:
            listing = ", ".join(sorted(x.name for x in p.iterdir())[:10]) or "empty"
            raise InputFileError(
                f"{given}: folder has no metadata.yaml and no log files "
                f"({', '.join(LOG_SUFFIXES)}); it holds: {listing}"
            )
        return [_detected(x, str(x)) for x in parts]
    if not p.is_file():
        # reading a FIFO would wait for a writer, reading a device might never end
        raise InputFileError(
            f"{given}: not a regular file (a FIFO, socket or device); give a log file or folder"
        )
    if p.name == "metadata.yaml":
        return [DetectedInput(path=p.parent, format="ros2", given=given)]
    return [_detected(p, given)]


def _is_log_part(path: Path) -> bool:
    """A log file in a folder of parts; truth files written beside a drive are not."""
    name = path.name.lower()
    if ".truth." in name:
        return False
    return path.suffix.lower() in LOG_SUFFIXES or name.endswith(".csv.gz")


def _detected(path: Path, given: str) -> DetectedInput:
    fmt = detect_format(path)
    return DetectedInput(path=path, format=fmt, given=given, compression=csv_compression(path))


def csv_compression(path: Path) -> Compression | None:
    """The compression of a file by its magic bytes (gzip, bz2, xz, zstd), or None."""
    try:
        with path.open("rb") as f:
            head = f.read(8)
    except OSError:
        return None
    return next((name for magic, name in _COMPRESSIONS if head.startswith(magic)), None)


def detect_format(path: Path) -> Format:
    """The format of one file from its first bytes (see the module docstring).

    Raises
    ------
    InputFileError
        Unreadable or empty file, or a format these readers do not read.
    """
    try:
        with path.open("rb") as f:
            head = f.read(_HEAD_BYTES)
    except OSError as err:
        raise InputFileError(f"{path}: cannot read: {err.strerror or err}") from err
    if not head:
        raise InputFileError(f"{path}: empty file (0 bytes)")
    if head.startswith(MCAP_MAGIC[:5]):
        if not head.startswith(MCAP_MAGIC):
            raise InputFileError(f"{path}: MCAP with unsupported version {head[:8]!r}")
        return "mcap"
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(SQLITE_MAGIC):
        return "ros2"
    if head.startswith(MDF_MAGICS):
        return "mdf"
    if head.startswith(BLF_MAGIC):
        return "blf"
    for magic, what in _OTHER_MAGICS:
        if head.startswith(magic):
            raise InputFileError(f"{path}: {what} (first bytes {head[:16]!r})")
    for magic, compression in _COMPRESSIONS:
        if head.startswith(magic):
            inner = _decompressed_head(path, compression)
            if inner and _looks_like_csv(inner, Path(path.stem)):
                return "csv"
            raise InputFileError(
                f"{path}: {compression}-compressed, and not a CSV inside "
                f"(first bytes {inner[:16]!r}); decompress it first"
            )
    text = _text_format(head)
    if text is not None:
        return text
    if _looks_like_csv(head, path):
        return "csv"
    raise InputFileError(
        f"{path}: unknown format (first bytes {head[:16]!r}); expected MCAP, a ROS 1 bag, "
        "a ROS 2 bag (folder, metadata.yaml or .db3), CSV, or a CAN log (MDF 4, BLF, ASC, "
        "candump)"
    )


def _text_format(head: bytes) -> Format | None:
    """``asc`` or ``candump`` when the first non-comment line says so."""
    if b"\x00" in head:
        return None
    for raw in head.splitlines()[:8]:
        line = raw.strip().lstrip(b"\xef\xbb\xbf")
        if not line or line.startswith(b"//"):
            continue
        if _ASC_LINE.match(line):
            return "asc"
        if _CANDUMP_LINE.match(line):
            return "candump"
        return None
    return None


def _decompressed_head(path: Path, compression: Compression) -> bytes:
    try:
        with open_decompressed(path, compression) as f:
            return f.read(_HEAD_BYTES)
    except DAMAGE as err:
        raise damage_error(path, compression, err) from err


def _looks_like_csv(head: bytes, path: Path) -> bool:
    if b"\x00" in head:
        return False
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as err:
        # a multi-byte character cut at the end of the sample is still text
        if err.start < len(head) - 4:
            return False
        text = head[: err.start].decode("utf-8")
    first = text.lstrip("\ufeff").splitlines()[0] if text.strip() else ""
    if any(sep in first for sep in (",", ";", "\t")):
        return True
    return path.suffix.lower() in (".csv", ".tsv") and bool(first.strip())
