"""A fuzz corpus of hostile landing zones: real-looking uploads of every supported format, mutated.

:func:`write_seeds` writes one valid upload per format (candump -L plain and gzip, NMEA, Vector ASC
and BLF, PEAK TRC, ASAM MF4, Leaf Spy CSV, a TUM i3 trip with its overview sheet) and one good vehicle
(a simulated day, candump + NMEA). :func:`cases` yields cases; each writes into an empty landing zone
the good vehicle, untouched, and a vehicle folder ``fuzz`` holding one seed mutated one way:

bit flips, truncation, duplicated lines, reordered lines, wrong encodings (UTF-16, a BOM, CRLF, Latin-1),
a huge line, odd time zones in ``vehicle.toml`` (and broken ones), empty files, a gigantic sparse file,
symlinks (to the good vehicle's file, outside the landing, dangling, a loop, a folder link back up) and
odd file names (spaces, a leading dash, a newline, non-UTF-8 bytes, 250 characters, upper-case suffixes).

The same ``seed`` gives the same cases. Used by ``tests/fuzz/test_fuzz.py`` (a sample) and
``bench/fuzz_check.py`` (the whole loop).
"""

from __future__ import annotations

import gzip
import os
import random
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, date, datetime
from pathlib import Path

import can
from ingest.leafgen import candump_lines, frames_of, leafspy_corpus, make_drive, nmea_lines
from ingest.test_mf4 import write_mf4
from ingest.test_pythoncan_formats import write_bus_log

from pipelines.simulate import simulate
from pipelines.simulate.faults import FaultConfig

GOOD = "leaf01"  # the simulator names its first vehicle so
FUZZ = "fuzz"
GOOD_DAY = date(2013, 3, 5)
T0 = datetime(2013, 3, 6, 8, 0, tzinfo=UTC)  # the fuzz seeds' day, apart from the good vehicle's
TUM_DIR = Path(__file__).resolve().parents[1] / "data" / "tum_i3"

MUTATIONS = (
    "bitflip",
    "truncate",
    "dup_lines",
    "reorder_lines",
    "encoding",
    "huge_line",
    "timezone",
    "empty",
    "gigantic",
    "symlink",
    "odd_name",
)
ODD_ZONES = (
    "Pacific/Kiritimati",  # UTC+14
    "Pacific/Pago_Pago",  # UTC-11
    "Asia/Kathmandu",  # UTC+5:45
    "America/St_Johns",  # UTC-3:30, with DST
    "Australia/Lord_Howe",  # a 30-minute DST shift
    "Etc/GMT+12",
    "UTC",
    "Mars/Olympus_Mons",  # no such zone
    "",
    "Europe/Brussels\n",
    "../../etc/localtime",
)


@dataclass(frozen=True)
class Seed:
    """One valid upload: its files (name -> bytes) and the ``vehicle.toml`` that goes with them."""

    fmt: str
    files: dict[str, bytes]
    toml: str | None


@dataclass(frozen=True)
class Case:
    """One hostile landing: ``write(landing)`` fills an empty folder; ``bad_names``: the files it mutated."""

    name: str
    fmt: str
    mutation: str
    write: Callable[[Path], list[str]]


def _bus_log(path: Path, writer: type, lines: list[str]) -> bytes:
    write_bus_log(writer(str(path)), lines)
    return path.read_bytes()


def write_seeds(root: Path) -> dict[str, Seed]:
    """Write the good vehicle under ``root/good`` and return one valid seed upload per format."""
    root.mkdir(parents=True, exist_ok=True)
    if not (root / "good" / GOOD).exists():
        simulate(
            root / "good",
            root / "truth",
            start=GOOD_DAY,
            end=GOOD_DAY,
            seed=5,
            faults=FaultConfig.none(),
            progress=False,
        )
    drive = make_drive(T0.timestamp(), n=240)
    lines = candump_lines(drive, rate_hz=2)
    scratch = root / "scratch"
    scratch.mkdir(exist_ok=True)
    text = ("\n".join(lines) + "\n").encode()
    nmea = ("\n".join(nmea_lines(drive)) + "\n").encode()
    can_toml = 'format = "{}"\nmodel = "nissan_leaf_2012"\n'
    seeds = {
        "candump": Seed("candump", {"drive.log": text, "drive.nmea": nmea}, can_toml.format("candump")),
        "candump_gz": Seed("candump", {"drive.log.gz": gzip.compress(text, mtime=0)}, None),
        "asc": Seed("asc", {"drive.asc": _bus_log(scratch / "d.asc", can.ASCWriter, lines)}, None),
        "blf": Seed("blf", {"drive.blf": _bus_log(scratch / "d.blf", can.BLFWriter, lines)}, None),
        "trc": Seed("trc", {"drive.trc": _bus_log(scratch / "d.trc", can.TRCWriter, lines)}, None),
    }
    seeds["mf4"] = Seed(
        "mf4", {"drive.mf4": write_mf4(scratch / "d.mf4", {"can0": frames_of(lines)}).read_bytes()}, None
    )
    leaf_dir = scratch / "leafspy"
    if not leaf_dir.exists():
        leafspy_corpus(leaf_dir, days=1, seed=1)
    seeds["leafspy"] = Seed(
        "leafspy",
        {p.name: p.read_bytes() for p in sorted(leaf_dir.iterdir()) if p.name != "vehicle.toml"},
        (leaf_dir / "vehicle.toml").read_text(),
    )
    trip = min(TUM_DIR.glob("Trip*.csv.gz"), key=lambda p: p.stat().st_size)
    sheet = (TUM_DIR / "overview.csv").read_text().splitlines()
    rows = [sheet[0], *(r for r in sheet[1:] if r.startswith(trip.name.split(".")[0] + ","))]
    seeds["tum_i3"] = Seed(
        "tum_i3",
        {trip.name: trip.read_bytes(), "overview.csv": ("\n".join(rows) + "\n").encode()},
        'format = "tum_i3"\ntimezone = "Europe/Berlin"\n',
    )
    seeds["nmea"] = Seed("nmea", {"drive.log": text, "drive.nmea": nmea}, can_toml.format("candump"))
    return seeds


# ------------------------------------------------------------------------------------- mutations
def _plain(name: str, data: bytes) -> tuple[bytes, bool]:
    """The text of a file, and whether it was gzipped (mutated as text, then gzipped again)."""
    if name.endswith(".gz"):
        try:
            return gzip.decompress(data), True
        except (OSError, EOFError):
            return data, False
    return data, False


def _repack(data: bytes, gz: bool) -> bytes:
    return gzip.compress(data, mtime=0) if gz else data


def bitflip(data: bytes, rng: random.Random) -> bytes:
    """Flip 1 to 64 random bits."""
    out = bytearray(data)
    for _ in range(rng.randint(1, 64)):
        if out:
            i = rng.randrange(len(out))
            out[i] ^= 1 << rng.randrange(8)
    return bytes(out)


def truncate(data: bytes, rng: random.Random) -> bytes:
    """Cut the file anywhere (also inside the header, or a gzip member)."""
    return data[: rng.randrange(len(data) + 1)] if data else data


def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def dup_lines(data: bytes, rng: random.Random) -> bytes:
    """Repeat a random block of lines, once or many times (a logger that re-sent a buffer)."""
    lines = _lines(data)
    if not lines:
        return data
    i = rng.randrange(len(lines))
    block = lines[i : i + rng.randint(1, 50)]
    return b"".join(lines[:i] + block * rng.randint(2, 20) + lines[i:])


def reorder_lines(data: bytes, rng: random.Random) -> bytes:
    """Shuffle a block of lines (or swap the header with a data line)."""
    lines = _lines(data)
    if len(lines) < 3:
        return data
    if rng.random() < 0.2:
        j = rng.randrange(1, len(lines))
        lines[0], lines[j] = lines[j], lines[0]
        return b"".join(lines)
    i = rng.randrange(len(lines) - 2)
    block = lines[i : i + rng.randint(2, 200)]
    rng.shuffle(block)
    return b"".join(lines[:i] + block + lines[i + len(block) :])


def encoding(data: bytes, rng: random.Random) -> bytes:
    """The same text in a wrong encoding: UTF-16 (with or without BOM), a UTF-8 BOM, CRLF, Latin-1 noise."""
    text = data.decode("latin-1")
    kind = rng.choice(["utf-16", "utf-16-le", "bom", "crlf", "latin1", "cp1252_mix"])
    if kind in ("utf-16", "utf-16-le"):
        return text.encode(kind)
    if kind == "bom":
        return b"\xef\xbb\xbf" + data
    if kind == "crlf":
        return data.replace(b"\n", b"\r\n")
    if kind == "latin1":
        return ("\u00e9\u00e8\u00fc\u00df," + text).encode("latin-1", "replace")
    return data.replace(b",", "\u00a7".encode("cp1252"), rng.randint(1, 20))


def huge_line(data: bytes, rng: random.Random) -> bytes:
    """Insert one line of 1-8 MB (digits, or binary) somewhere."""
    lines = _lines(data)
    size = rng.randint(1, 8) * 1024 * 1024
    line = (b"9" * size if rng.random() < 0.5 else rng.randbytes(size).replace(b"\n", b"x")) + b"\n"
    i = rng.randrange(len(lines) + 1)
    return b"".join([*lines[:i], line, *lines[i:]])


def empty(data: bytes, rng: random.Random) -> bytes:
    """Nothing, a header line alone, or whitespace."""
    lines = _lines(data)
    return rng.choice([b"", lines[0] if lines else b"", b"\n\n\n", b"\0"])


TEXT_MUTATIONS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "bitflip": bitflip,
    "truncate": truncate,
    "dup_lines": dup_lines,
    "reorder_lines": reorder_lines,
    "encoding": encoding,
    "huge_line": huge_line,
    "empty": empty,
}


def _write_seed(
    folder: Path, seed: Seed, files: dict[str, bytes] | None = None, toml: str | None = None
) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if (toml if toml is not None else seed.toml) is not None:
        (folder / "vehicle.toml").write_text(toml if toml is not None else seed.toml or "")
    for name, data in (files if files is not None else seed.files).items():
        (folder / name).write_bytes(data)


def _copy_good(good_root: Path, landing: Path) -> None:
    shutil.copytree(good_root / GOOD, landing / GOOD, copy_function=shutil.copy2)


def _target(seed: Seed, rng: random.Random) -> str:
    """Which of the seed's files to mutate: the data file mostly, the side file (NMEA, sheet) sometimes."""
    names = sorted(seed.files)
    data = [n for n in names if not n.endswith((".nmea", "overview.csv"))]
    if seed.fmt == "nmea":
        return "drive.nmea"
    return rng.choice(names) if rng.random() < 0.25 else rng.choice(data or names)


def make_case(
    index: int, key: str, seed: Seed, mutation: str, good_root: Path, rng: random.Random, gigantic_mb: int
) -> Case:
    """One case: ``key``'s seed mutated by ``mutation`` with the choices drawn from ``rng`` now."""
    target = _target(seed, rng)
    files = dict(seed.files)
    toml = seed.toml
    extra: Callable[[Path], None] | None = None
    if mutation in TEXT_MUTATIONS:
        plain, gz = _plain(target, files[target])
        raw_level = mutation in ("bitflip", "truncate") and gz and rng.random() < 0.5
        if raw_level:  # the compressed bytes themselves: a CRC error, a cut gzip member
            files[target] = TEXT_MUTATIONS[mutation](files[target], rng)
        else:
            files[target] = _repack(TEXT_MUTATIONS[mutation](plain, rng), gz)
    elif mutation == "timezone":
        zone = rng.choice(ODD_ZONES)
        toml = (toml or "").replace('timezone = "Europe/Berlin"\n', "") + f"timezone = {zone!r}\n".replace(
            "'", '"'
        )
        if rng.random() < 0.2:
            toml += "timezone = 5\n" if rng.random() < 0.5 else "timezone = [1, 2]\n"
    elif mutation == "gigantic":
        size = gigantic_mb * 1024 * 1024
        head = files[target] if rng.random() < 0.5 else b""

        def extra(folder: Path, name: str = target, head: bytes = head, size: int = size) -> None:
            with open(folder / name, "wb") as f:  # sparse: gigantic to read, nothing on disk
                f.write(head)
                f.truncate(size)

    elif mutation == "symlink":
        kind = rng.choice(["to_good", "outside", "dangling", "loop", "dir_up", "dev_zero", "fifo"])

        def extra(folder: Path, kind: str = kind) -> None:
            good_file = sorted((folder.parent / GOOD).glob("*.log.gz"))[0]
            if kind == "to_good":
                os.symlink(good_file, folder / "linked.log.gz")
            elif kind == "outside":
                os.symlink("/etc/hostname", folder / "outside.log")
            elif kind == "dangling":
                os.symlink(folder / "nowhere.log", folder / "dangling.log")
            elif kind == "loop":
                os.symlink(folder / "b.log", folder / "a.log")
                os.symlink(folder / "a.log", folder / "b.log")
            elif kind == "dir_up":
                os.symlink("..", folder / "up")
            elif kind == "dev_zero":
                os.symlink("/dev/zero", folder / "zero.log")
            else:
                os.mkfifo(folder / "pipe.log")

    elif mutation == "odd_name":
        odd = rng.choice(
            [
                "name with spaces.log",
                "-rf.log",
                "new\nline.log",
                "ünïcödé 名前.log",
                "x" * 240 + ".log",
                "DRIVE.LOG.GZ",
                "no_suffix",
                "%s{0}$(rm).log",
                "sub/dir/deep.log",
            ]
        )
        suffix_ok = not odd.endswith((".log", ".GZ")) or target.endswith((".log", ".log.gz"))
        files[odd if suffix_ok else odd + "." + target.split(".", 1)[1]] = files.pop(target)
        if rng.random() < 0.3:
            # A name that is not UTF-8 at all (a Latin-1 file system's upload), beside the seed.
            def extra(folder: Path) -> None:
                with open(os.path.join(os.fsencode(folder), b"caf\xe9.log"), "wb") as f:
                    f.write(seed.files[target])

    name = f"{index:04d}-{key}-{mutation}"

    def write(landing: Path) -> list[str]:
        _copy_good(good_root, landing)
        folder = landing / FUZZ
        for rel in files:
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        _write_seed(folder, seed, files, toml)
        if extra is not None:
            extra(folder)
        return sorted(files)

    return Case(name, key, mutation, write)


def cases(
    good_root: Path, seeds: dict[str, Seed], n: int, seed: int = 0, gigantic_mb: int = 256
) -> Iterator[Case]:
    """``n`` cases, cycling over every (seed format, mutation) pair, the choices drawn from ``seed``."""
    rng = random.Random(seed)
    pairs = [(k, m) for m in MUTATIONS for k in sorted(seeds)]
    for i in range(n):
        key, mutation = pairs[i % len(pairs)]
        yield make_case(i, key, seeds[key], mutation, good_root, rng, gigantic_mb)
