"""Mutation fuzzing of the readers through the CLI, as a hostile disk would damage a log.

Seeds are logs written by the project's simulator writers (``vahead_cli.simulate``: CSV,
MCAP ROS 2 and JSON, ROS 1 bag, ROS 2 bags with sqlite3 and mcap storage, MF4, BLF), by the
test writers of ``tests/test_readers_logs.py`` (MCAP ROS 1 and protobuf), by python-can
(ASC, candump) and, when ``../shared/external`` exists, third-party files. Each seed is
mutated (truncation, bit flips, zeroed blocks, length fields and counts set to 0xFFFFFFFF,
duplicated chunks, appended bytes) and every mutant is run through ``vahead inspect`` and
``vahead analyze --no-report`` in a forked child of a warmed-up parent, with a time limit
and an address-space limit. The outcome of each run is one of

``exit 0``      exit status 0, something on stdout and on stderr only vahead's warnings
``exit 2``      exit status 2, ONE error line on stderr (after vahead's warnings, if any),
                nothing written
``traceback``   any other status, a signal, or "Traceback" anywhere in the output
``noise``       exit 0 or 2, but other lines on stderr (a library's own log lines)
``leftover``    a failed ``analyze`` left files behind
``hang``        still running after ``--timeout-s``
``memory``      a MemoryError, or more than ``--memory-factor`` × the input's size (plus
                the run's base allocation) resident

Usage::

    python scripts/fuzz_readers.py --budget-s 600 --seed 1 --formats mf4,asc

prints a table of inputs and outcomes per format; ``--save DIR`` keeps every bad mutant.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import io
import os
import random
import resource
import shutil
import signal
import struct
import sys
import tempfile
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

ROOT: Final = Path(__file__).resolve().parents[1]
#: Third-party logs: ../shared/external beside the checkout, or $VAHEAD_EXTERNAL (a git
#: worktree elsewhere).
EXTERNAL: Final = Path(os.environ.get("VAHEAD_EXTERNAL", ROOT.parent / "shared" / "external"))
#: Outcomes that are bugs.
BAD: Final = ("traceback", "noise", "leftover", "hang", "memory")
OUTCOMES: Final = ("exit 0", "exit 2", *BAD)
#: Resident memory a run may add beyond ``memory_factor`` × the input's size [bytes]: the
#: CLI's own frames, tables and a decoded chunk of a small log.
BASE_ALLOWANCE_B: Final = 300 * 2**20
#: Address space a child may add to the parent's [bytes]; beyond it allocations fail.
ADDRESS_LIMIT_B: Final = 3 * 2**30


@dataclass(frozen=True, kw_only=True)
class Seed:
    """One intact log to mutate."""

    #: Format label of the table (``mcap-ros2``, ``ros1``, ``csv-gz``, ...).
    format: str
    #: The file or ROS 2 bag folder.
    path: Path
    #: The file inside ``path`` that is mutated (a bag folder's storage file), or ``path``.
    target: Path
    #: ``simulator`` or ``external``.
    origin: str


@dataclass(frozen=True, kw_only=True)
class Settings:
    """Options of one fuzzing session."""

    seed: int = 1
    #: Wall-clock budget of the whole session [s]; None = ``mutants_per_seed`` each.
    budget_s: float | None = None
    #: Mutants per seed when there is no budget.
    mutants_per_seed: int = 4
    #: A run still going after this long is a hang [s].
    timeout_s: float = 30.0
    #: Resident memory a run may use, as a multiple of the input's size (plus the base).
    memory_factor: float = 10.0
    #: Commands each mutant goes through.
    commands: tuple[str, ...] = ("inspect", "analyze")
    #: Format labels to fuzz; empty = all.
    formats: tuple[str, ...] = ()
    #: Use the third-party files of ../shared/external when present.
    external: bool = True
    #: Keep bad mutants here.
    save: Path | None = None


@dataclass(kw_only=True)
class Run:
    """The result of one command on one mutant."""

    format: str
    seed: str
    mutation: str
    command: str
    outcome: str
    exit_code: int
    seconds: float
    memory_b: int
    size_b: int
    stderr: str
    stdout: str


@dataclass(kw_only=True)
class Session:
    """All runs of a session."""

    runs: list[Run] = field(default_factory=list)
    inputs: Counter[str] = field(default_factory=Counter)

    def bad(self) -> list[Run]:
        """The runs whose outcome is a bug."""
        return [r for r in self.runs if r.outcome in BAD]


# --- seeds --------------------------------------------------------------------------------


def simulator_seeds(folder: Path) -> list[Seed]:
    """Logs of a 30 s simulated drive, written by the simulator's and the tests' writers."""
    from vahead_cli.simulate import load_scenario, simulate, write_drive

    folder.mkdir(parents=True, exist_ok=True)
    drive = simulate(dataclasses.replace(load_scenario("short"), duration_s=30.0), seed=1)
    seeds: list[Seed] = []
    written = {
        "csv": ("drive.csv", "csv"),
        "csv-gz": ("drive.csv.gz", "csv"),
        "mcap-ros2": ("drive-ros2.mcap", "mcap-ros2"),
        "mcap-json": ("drive-json.mcap", "mcap-json"),
        "ros1": ("drive.bag", "ros1"),
        "ros2-sqlite3": ("bag-sqlite3", "ros2-sqlite3"),
        "ros2-mcap": ("bag-mcap", "ros2-mcap"),
        "mf4": ("bus.mf4", "mf4"),
        "blf": ("bus.blf", "blf"),
    }
    for label, (name, fmt) in written.items():
        path = write_drive(drive, folder / name, fmt).path
        seeds.append(_seed(label, path, "simulator"))
    seeds.append(_seed("csv-zst", _zstd_copy(folder / "drive.csv"), "simulator"))
    seeds.extend(_test_writer_seeds(folder))
    seeds.extend(_python_can_seeds(drive, folder))
    return seeds


def _seed(label: str, path: Path, origin: str) -> Seed:
    target = path
    if path.is_dir():
        target = next(p for p in sorted(path.iterdir()) if p.suffix in (".db3", ".mcap"))
    return Seed(format=label, path=path, target=target, origin=origin)


def _zstd_copy(csv: Path) -> Path:
    import zstandard

    out = csv.with_name(csv.name + ".zst")
    out.write_bytes(zstandard.ZstdCompressor().compress(csv.read_bytes()))
    return out


def _test_module(name: str) -> Any:
    """A module of the tests folder (their writers)."""
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.pop(0)


def _test_writer_seeds(folder: Path) -> list[Seed]:
    """MCAP with ROS 1 and protobuf messages (no simulator writer has these encodings)."""
    writers = _test_module("test_readers_logs")
    samples = writers.drive_samples(duration_s=10.0)
    return [
        _seed(fmt, writers.write_drive_as(fmt, folder, samples), "simulator")
        for fmt in ("mcap-ros1", "mcap-protobuf")
    ]


def _python_can_seeds(drive: Any, folder: Path) -> list[Seed]:
    """The simulated bus's first 2 000 frames as Vector ASC and candump ``-l`` (python-can's
    writers, as tests/test_can_logs.py uses them) and as ``candump -t a`` prints them."""
    from vahead_cli.simulate.can import own_can_frames

    logs = _test_module("test_can_logs")
    frames = own_can_frames(drive)
    first = dataclasses.replace(
        frames, t_ns=frames.t_ns[:2000], can_id=frames.can_id[:2000], data=frames.data[:2000]
    )
    messages = logs._messages(first, drive.start_time_ns / 1e9)
    seeds = [
        _seed(label, logs._write_python_can(folder / name, messages), "simulator")
        for label, name in (("asc", "bus.asc"), ("candump", "bus.log"))
    ]
    screen = _test_module("test_can_candump")  # candump -t a, as tests/test_can_candump.py
    line = screen._screen(lambda _k, t: screen._seconds(t))
    start_ns = drive.start_time_ns // 1000 * 1000
    seeds.append(
        _seed("candump", screen._write(folder / "bus-t-a.txt", first, start_ns, line), "simulator")
    )
    return seeds


def external_seeds() -> list[Seed]:
    """Third-party files of ../shared/external (none when the folder is absent)."""
    if not EXTERNAL.is_dir():
        return []
    picks: list[tuple[str, str]] = [
        ("ros1", "rosbagjs/example-lz4.bag"),
        ("ros1", "rosbagjs/example-bz2.bag"),
        ("blf", "python-can/test_CanMessage.blf"),
        ("blf", "python-can/test_CanFdMessage.blf"),
        ("asc", "python-can/logfile.asc"),
        ("asc", "python-can/test_CanMessage.asc"),
    ]
    seeds = [
        Seed(format=label, path=EXTERNAL / rel, target=EXTERNAL / rel, origin="external")
        for label, rel in picks
        if (EXTERNAL / rel).is_file()
    ]
    mf4 = sorted(EXTERNAL.glob("css-electronics/**/*.MF4"), key=lambda p: p.stat().st_size)
    seeds += [Seed(format="mf4", path=p, target=p, origin="external") for p in mf4[:2]]
    for storage in ("sqlite3", "mcap"):
        folders = sorted(
            (p.parent for p in (EXTERNAL / "rosbag2").rglob("metadata.yaml")),
            key=lambda f: sum(x.stat().st_size for x in f.iterdir()),
        )
        for bag in folders:
            files = [
                x
                for x in bag.iterdir()
                if x.suffix == (".db3" if storage == "sqlite3" else ".mcap")
            ]
            if len(files) == 1 and files[0].stat().st_size > 0:
                seeds.append(
                    Seed(format=f"ros2-{storage}", path=bag, target=files[0], origin="external")
                )
                break
    conformance = EXTERNAL / "mcap-conformance"
    for name in ("OneMessage-ch-chx-mx-st-sum-zstd.mcap", "TenMessages-ch-chx-mx-rch-rsh-st.mcap"):
        hits = sorted(conformance.rglob(name)) if conformance.is_dir() else []
        seeds += [Seed(format="mcap-ros2", path=p, target=p, origin="external") for p in hits[:1]]
    return seeds


# --- mutations ----------------------------------------------------------------------------

Mutator = Callable[[bytes, random.Random, list[int]], bytes]


def _truncate(data: bytes, rng: random.Random, lengths: list[int]) -> bytes:
    return data[: rng.randrange(1, max(2, len(data)))]


def _bit_flips(data: bytes, rng: random.Random, lengths: list[int]) -> bytes:
    out = bytearray(data)
    for _ in range(rng.choice((1, 1, 2, 8))):
        i = rng.randrange(len(out))
        out[i] ^= 1 << rng.randrange(8)
    return bytes(out)


def _zero_block(data: bytes, rng: random.Random, lengths: list[int]) -> bytes:
    out = bytearray(data)
    start = rng.randrange(len(out))
    size = min(len(out) - start, rng.choice((1, 16, 256, 4096)))
    out[start : start + size] = bytes(size)
    return bytes(out)


def _huge_length(data: bytes, rng: random.Random, lengths: list[int]) -> bytes:
    """A length field or count (one the format walk found, else anywhere) set huge."""
    out = bytearray(data)
    at = rng.choice(lengths) if lengths and rng.random() < 0.8 else rng.randrange(len(out))
    value = rng.choice((b"\xff\xff\xff\xff", b"\xff\xff\xff\x7f", b"\xff" * 8))
    out[at : at + len(value)] = value
    return bytes(out[: len(data)])


def _duplicate(data: bytes, rng: random.Random, lengths: list[int]) -> bytes:
    start = rng.randrange(len(data))
    end = min(len(data), start + rng.choice((64, 1024, 16384)))
    return data[:end] + data[start:end] + data[end:]


def _append(data: bytes, rng: random.Random, lengths: list[int]) -> bytes:
    tail = rng.choice((data[-rng.randrange(1, 512) :], rng.randbytes(rng.randrange(1, 4096))))
    return data + tail


MUTATORS: Final[dict[str, Mutator]] = {
    "truncate": _truncate,
    "bit-flips": _bit_flips,
    "zero-block": _zero_block,
    "huge-length": _huge_length,
    "duplicate": _duplicate,
    "append": _append,
}


def length_offsets(data: bytes) -> list[int]:
    """Offsets of length fields and counts the formats' record walks find."""
    if data.startswith(b"\x89MCAP0\r\n"):
        return _walk(data, 8, lambda p: (p + 1, 1 + 8 + _u64(data, p + 1)))
    if data.startswith(b"#ROSBAG V2.0\n"):
        return _ros1_offsets(data)
    if data.startswith((b"MDF     ", b"UnFinMF ")):
        return [o + k for o in _find_all(data, b"##") for k in (8, 16) if o % 8 == 0]
    if data.startswith(b"LOGG"):
        return [4, 8, 16, 24] + [o + 8 for o in _find_all(data, b"LOBJ")]
    if data.startswith(b"SQLite format 3\x00"):
        return [16, 28, 32, 36, 52, 56]
    return []


def _u64(data: bytes, at: int) -> int:
    return int(struct.unpack_from("<Q", data, at)[0]) if at + 8 <= len(data) else len(data)


def _find_all(data: bytes, needle: bytes) -> list[int]:
    out, at = [], data.find(needle)
    while at >= 0 and len(out) < 10_000:
        out.append(at)
        at = data.find(needle, at + 1)
    return out


def _walk(data: bytes, start: int, step: Callable[[int], tuple[int, int]]) -> list[int]:
    out, p = [], start
    while p < len(data) - 9 and len(out) < 10_000:
        field_at, size = step(p)
        out.append(field_at)
        p += size
    return out


def _ros1_offsets(data: bytes) -> list[int]:
    out, p = [], 13
    while p + 4 <= len(data) and len(out) < 10_000:
        header_len = int(struct.unpack_from("<I", data, p)[0])
        data_at = p + 4 + header_len
        if data_at + 4 > len(data):
            break
        out += [p, data_at]
        p = data_at + 4 + int(struct.unpack_from("<I", data, data_at)[0])
    return out


def mutants(seed: Seed, rng: random.Random) -> Iterator[tuple[str, bytes]]:
    """(mutation name, mutated bytes) of one seed, endlessly, cycling the mutators."""
    data = seed.target.read_bytes()
    lengths = length_offsets(data)
    names = list(MUTATORS)
    while True:
        rng.shuffle(names)
        for name in names:
            yield name, MUTATORS[name](data, rng, lengths)


# --- running ------------------------------------------------------------------------------


def warm_up(seeds: list[Seed], work: Path) -> None:
    """Run every command once on every seed in this process: imports and JIT compile then
    happen once, and every forked child starts from the same state."""
    from vahead_cli.cli.main import main

    sink = io.StringIO()
    for k, seed in enumerate(seeds):
        for command in ("inspect", "analyze"):
            args = _command(command, seed.path, work / f"warm{k}")
            stdout, stderr = sys.stdout, sys.stderr
            sys.stdout = sys.stderr = sink
            try:
                main(args)
            except SystemExit:
                pass
            finally:
                sys.stdout, sys.stderr = stdout, stderr


def _command(command: str, path: Path, out: Path) -> list[str]:
    if command == "inspect":
        return ["inspect", str(path)]
    return ["analyze", str(path), "--no-report", "--out", str(out)]


def place_mutant(seed: Seed, data: bytes, folder: Path) -> Path:
    """Write the mutant into ``folder``: the file, or a copy of the bag folder."""
    folder.mkdir(parents=True)
    if seed.path.is_dir():
        copy = folder / seed.path.name
        shutil.copytree(seed.path, copy)
        (copy / seed.target.name).write_bytes(data)
        return copy
    path = folder / seed.path.name
    path.write_bytes(data)
    return path


def run_one(args: list[str], cwd: Path, timeout_s: float) -> tuple[int, float, int, str, str]:
    """(exit code or -signal, seconds, peak resident memory added [bytes], stdout, stderr)
    of ``vahead ARGS`` in a forked child; exit code 124 = killed after ``timeout_s``."""
    out_path, err_path = cwd / ".stdout", cwd / ".stderr"
    base_rss = _status_bytes("VmRSS")
    limit = _status_bytes("VmSize") + ADDRESS_LIMIT_B
    started = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        _child(args, cwd, out_path, err_path, limit)
    status, usage, timed_out = _wait(pid, timeout_s)
    seconds = time.monotonic() - started
    if timed_out:
        code = 124
    elif os.WIFSIGNALED(status):
        code = -os.WTERMSIG(status)
    else:
        code = os.WEXITSTATUS(status)
    memory = max(0, usage.ru_maxrss * 1024 - base_rss) if usage is not None else 0
    stdout = out_path.read_text(errors="replace")
    stderr = err_path.read_text(errors="replace")
    out_path.unlink()
    err_path.unlink()
    return code, seconds, memory, stdout, stderr


def _child(args: list[str], cwd: Path, out_path: Path, err_path: Path, limit: int) -> None:
    code = 98
    try:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        os.chdir(cwd)
        out_fd = os.open(out_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        err_fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(out_fd, 1)
        os.dup2(err_fd, 2)
        sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115 - the child's own streams
        sys.stderr = open(2, "w", closefd=False)  # noqa: SIM115
        from vahead_cli.cli.main import main

        try:
            main(args)
            code = 0
        except SystemExit as err:
            code = err.code if isinstance(err.code, int) else 1
    except BaseException:  # every escape is a finding
        import traceback

        traceback.print_exc()
        code = 99
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _wait(pid: int, timeout_s: float) -> tuple[int, Any, bool]:
    deadline = time.monotonic() + timeout_s
    delay = 0.002
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            return status, usage, False
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            _, status, usage = os.wait4(pid, 0)
            return status, usage, True
        time.sleep(delay)
        delay = min(0.05, delay * 1.5)


def _status_bytes(key: str) -> int:
    """A size of this process in /proc/self/status (``VmRSS``, ``VmSize``) [B]; 0 if absent."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(f"{key}:"):
            return int(line.split()[1]) * 1024
    return 0


def classify(
    code: int, memory_b: int, size_b: int, stdout: str, stderr: str, left: bool, factor: float
) -> str:
    """The outcome of one run (see the module docstring)."""
    text = stdout + stderr
    if code == 124:
        return "hang"
    if "MemoryError" in text or memory_b > BASE_ALLOWANCE_B + factor * size_b:
        return "memory"
    if code not in (0, 2) or "Traceback" in text:
        return "traceback"
    # vahead's own warnings may precede the outcome; anything else is a library talking
    lines = [line for line in stderr.splitlines() if line.strip() and not _warning(line)]
    if code == 2:
        if left:
            return "leftover"
        return "exit 2" if len(lines) == 1 else "noise"
    if lines or not stdout.strip():
        return "noise"
    return "exit 0"


def _warning(line: str) -> bool:
    return line.startswith(("warning: ", "vahead: warning: "))


def fuzz(settings: Settings, work: Path, log: Callable[[str], None] = print) -> Session:
    """Fuzz the seeds in ``work`` (a scratch folder) and return every run."""
    seeds = simulator_seeds(work / "seeds")
    if settings.external:
        seeds += external_seeds()
    if settings.formats:
        seeds = [s for s in seeds if s.format in settings.formats]
    warm_up(seeds, work / "warm")
    rng = random.Random(settings.seed)
    streams = [(seed, mutants(seed, random.Random(rng.random()))) for seed in seeds]
    session = Session()
    started = time.monotonic()
    number = 0
    rounds = 0
    while True:
        if settings.budget_s is None and rounds >= settings.mutants_per_seed:
            break
        for seed, stream in streams:
            if settings.budget_s is not None and time.monotonic() - started > settings.budget_s:
                return session
            mutation, data = next(stream)
            number += 1
            session.inputs[seed.format] += 1
            for run in _run_mutant(seed, mutation, data, work / f"m{number}", settings):
                session.runs.append(run)
                if run.outcome in BAD:
                    log(f"{run.outcome}: {run.format} {run.seed} {run.mutation} {run.command}: "
                        f"{_last_line(run.stderr + run.stdout)}")  # fmt: skip
        rounds += 1
    return session


def _run_mutant(
    seed: Seed, mutation: str, data: bytes, folder: Path, settings: Settings
) -> Iterator[Run]:
    path = place_mutant(seed, data, folder / "in")
    before = sorted(p.name for p in path.parent.iterdir())
    bad = False
    for command in settings.commands:
        cwd = folder / command
        cwd.mkdir()
        out = cwd / "out"
        code, seconds, memory, stdout, stderr = run_one(
            _command(command, path, out), cwd, settings.timeout_s
        )
        left = command == "analyze" and code != 0 and out.exists()
        left = left or sorted(p.name for p in path.parent.iterdir()) != before
        outcome = classify(code, memory, len(data), stdout, stderr, left, settings.memory_factor)
        bad = bad or outcome in BAD
        yield Run(
            format=seed.format,
            seed=f"{seed.origin}:{seed.path.name}",
            mutation=mutation,
            command=command,
            outcome=outcome,
            exit_code=code,
            seconds=seconds,
            memory_b=memory,
            size_b=len(data),
            stderr=stderr,
            stdout=stdout,
        )
    if bad and settings.save is not None:
        keep = settings.save / f"{seed.format}-{folder.name}-{mutation}"
        shutil.copytree(path.parent, keep / "in", dirs_exist_ok=True)
    shutil.rmtree(folder, ignore_errors=True)


def _last_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[-1][:200] if lines else ""


def table(session: Session) -> str:
    """Inputs and outcomes per format, as a Markdown table ("0 silent": exit 0 with no
    warning although the input was damaged — often harmless, e.g. a flipped bit in a value)."""
    counts: dict[str, Counter[str]] = defaultdict(Counter)
    silent: Counter[str] = Counter()
    slowest: dict[str, float] = defaultdict(float)
    biggest: dict[str, float] = defaultdict(float)
    for run in session.runs:
        counts[run.format][run.outcome] += 1
        silent[run.format] += run.outcome == "exit 0" and "warning" not in run.stdout + run.stderr
        slowest[run.format] = max(slowest[run.format], run.seconds)
        biggest[run.format] = max(biggest[run.format], run.memory_b / 2**20)
    head = ["format", "inputs", "runs", *OUTCOMES, "0 silent", "max s", "max MB"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    total: Counter[str] = Counter()
    for fmt in sorted(counts):
        c = counts[fmt]
        total.update(c)
        cells = [fmt, str(session.inputs[fmt]), str(sum(c.values()))]
        cells += [str(c[o]) for o in OUTCOMES]
        cells += [str(silent[fmt]), f"{slowest[fmt]:.1f}", f"{biggest[fmt]:.0f}"]
        rows.append("| " + " | ".join(cells) + " |")
    cells = ["all", str(sum(session.inputs.values())), str(sum(total.values()))]
    cells += [*(str(total[o]) for o in OUTCOMES), str(sum(silent.values()))]
    cells += [f"{max(slowest.values(), default=0):.1f}", f"{max(biggest.values(), default=0):.0f}"]
    rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    """Command line: fuzz and print the table; exit 1 when a run had a bad outcome."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget-s", type=float, default=300.0, help="time budget [s]")
    parser.add_argument("--seed", type=int, default=1, help="seed of the mutations")
    parser.add_argument("--formats", default="", help="comma-separated format labels")
    parser.add_argument("--timeout-s", type=float, default=30.0, help="hang limit per run [s]")
    parser.add_argument("--no-external", action="store_true", help="skip ../shared/external")
    parser.add_argument("--save", type=Path, default=None, help="keep bad mutants here")
    ns = parser.parse_args(argv)
    settings = Settings(
        seed=ns.seed,
        budget_s=ns.budget_s,
        timeout_s=ns.timeout_s,
        formats=tuple(f for f in ns.formats.split(",") if f),
        external=not ns.no_external,
        save=ns.save,
    )
    with tempfile.TemporaryDirectory(prefix="vahead-fuzz-") as tmp:
        session = fuzz(settings, Path(tmp))
    print(table(session))
    return 1 if session.bad() else 0


if __name__ == "__main__":
    sys.exit(main())
