"""requirements.lock is one universal lock that installs on every supported Python (offline, fast).

A lock compiled for one Python (no ``--universal``) carries no markers: it looks complete for every
version, yet it lacks whatever another version alone needs (a dependency behind ``python_version >=
"3.13"``) and may pin a release with no wheel or no support there. So the checks are: the header says
``--universal`` from the lowest supported version; requires-python covers every supported version;
and, for each supported Python on Linux (x86_64 and aarch64), at most one entry per package applies,
and every package that the direct dependencies need there, followed through the installed
distributions' ``Requires-Dist`` with their markers evaluated for that target, has exactly one
applying entry whose version satisfies what asks for it.
"""

from __future__ import annotations

import functools
import re
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
SUPPORTED = ("3.11", "3.12", "3.13")
MACHINES = ("x86_64", "aarch64")


@dataclass(frozen=True)
class Pin:
    name: str  # canonical
    version: str
    marker: Marker | None
    hashes: int


def parse_lock(text: str) -> tuple[list[str], list[Pin]]:
    """(header comment lines, pinned entries) of a pip-compile style lock with hashes."""
    header: list[str] = []
    lines = text.splitlines()
    while lines and lines[0].startswith("#"):
        header.append(lines.pop(0))
    logical: list[str] = []
    for line in lines:
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if line[0].isspace() and logical:
            logical[-1] += " " + stripped
        else:
            logical.append(stripped)
    pins = []
    for entry in logical:
        entry = entry.replace("\\", " ")
        hashes = re.findall(r"--hash=sha256:[0-9a-f]{64}", entry)
        req = Requirement(re.sub(r"\s*--hash=\S+", "", entry).strip())
        specs = list(req.specifier)
        assert len(specs) == 1 and specs[0].operator == "==", f"not an exact pin: {entry[:80]}"
        pins.append(Pin(canonicalize_name(req.name), specs[0].version, req.marker, len(hashes)))
    return header, pins


def target(python: str, machine: str, full: str | None = None) -> dict[str, str]:
    """Marker environment of CPython `python` on Linux `machine`."""
    full = full or f"{python}.0"
    return {
        "implementation_name": "cpython",
        "implementation_version": full,
        "os_name": "posix",
        "platform_machine": machine,
        "platform_python_implementation": "CPython",
        "platform_release": "",
        "platform_system": "Linux",
        "platform_version": "",
        "python_full_version": full,
        "python_version": python,
        "sys_platform": "linux",
    }


TARGETS = {
    f"cp{py.replace('.', '')}-{machine}-{full}": target(py, machine, full)
    for py in SUPPORTED
    for machine in MACHINES
    for full in (f"{py}.0", f"{py}.99")
}


def applies(marker: Marker | None, env: dict[str, str], extra: str = "") -> bool:
    return marker is None or marker.evaluate({**env, "extra": extra})


def direct_requirements(root: Path = ROOT) -> list[Requirement]:
    """What the lock is compiled from: the project's dependencies, its dev extra, the build backend."""
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    reqs = [*project["dependencies"], *project["optional-dependencies"]["dev"]]
    for line in (root / "requirements-build.in").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            reqs.append(line)
    return [Requirement(r) for r in reqs]


@functools.cache
def installed() -> dict[str, metadata.Distribution]:
    return {canonicalize_name(d.metadata["Name"]): d for d in metadata.distributions()}


@functools.cache
def installed_requires(name: str, version: str) -> list[Requirement] | None:
    """Requires-Dist of the installed distribution, if it is that version (else unknown: None)."""
    dist = installed().get(name)
    if dist is None or dist.version != version:
        return None
    return [Requirement(r) for r in dist.requires or []]


def problems(
    header: list[str],
    pins: list[Pin],
    direct: Iterable[Requirement],
    requires: Callable[[str, str], list[Requirement] | None],
    targets: dict[str, dict[str, str]],
) -> list[str]:
    """Everything wrong with the lock for the targets; empty when it is a complete universal lock."""
    found: list[str] = []
    command = " ".join(line.lstrip("# ") for line in header if "compile" in line)
    if "--universal" not in command.split():
        found.append(f"lock header is not a universal resolution: {command or '(no compile command)'}")
    if f"--python-version {SUPPORTED[0]}" not in command:
        found.append(f"lock header does not resolve from Python {SUPPORTED[0]} up: {command}")
    for pin in pins:
        if pin.hashes == 0:
            found.append(f"{pin.name}=={pin.version} has no hash")
    direct = list(direct)
    for label, env in targets.items():
        active: dict[str, list[Pin]] = {}
        for pin in pins:
            if applies(pin.marker, env):
                active.setdefault(pin.name, []).append(pin)
        for name, entries in active.items():
            if len(entries) > 1:
                found.append(f"{label}: {name} pinned {len(entries)} times: {[p.version for p in entries]}")
        # Walk what the direct requirements need on this target, with extras.
        todo = [(req, "pyproject.toml") for req in direct if applies(req.marker, env)]
        seen: set[tuple[str, frozenset[str]]] = set()
        while todo:
            req, why = todo.pop()
            name = canonicalize_name(req.name)
            entries = active.get(name, [])
            if not entries:
                found.append(f"{label}: {name} (needed by {why}) has no entry that applies")
                continue
            pin = entries[0]
            if not req.specifier.contains(pin.version, prereleases=True):
                found.append(f"{label}: {name}=={pin.version} does not satisfy {req} (needed by {why})")
            key = (name, frozenset(req.extras))
            if key in seen:
                continue
            seen.add(key)
            children = requires(name, pin.version)
            if children is None:  # not installed here at that version: its own needs are unknown
                continue
            for child in children:
                if any(applies(child.marker, env, extra) for extra in ("", *req.extras)):
                    todo.append((child, f"{name}=={pin.version}"))
    return found


@pytest.fixture(scope="module")
def lock() -> tuple[list[str], list[Pin]]:
    return parse_lock((ROOT / "requirements.lock").read_text())


def test_requires_python_covers_the_supported_versions() -> None:
    spec = SpecifierSet(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["requires-python"])
    for python in SUPPORTED:
        assert spec.contains(f"{python}.0") and spec.contains(f"{python}.99"), (spec, python)
    assert not spec.contains("3.10.99"), spec


def test_every_direct_dependency_is_pinned_exactly(lock: tuple[list[str], list[Pin]]) -> None:
    names = {pin.name for pin in lock[1]}
    for req in direct_requirements():
        assert canonicalize_name(req.name) in names, f"{req} is not in requirements.lock"
        if len(req.specifier) == 1 and next(iter(req.specifier)).operator == "==":
            versions = {p.version for p in lock[1] if p.name == canonicalize_name(req.name)}
            assert versions == {next(iter(req.specifier)).version}, (str(req), versions)


def test_lock_is_universal_and_complete_for_each_supported_python(
    lock: tuple[list[str], list[Pin]],
) -> None:
    header, pins = lock
    assert problems(header, pins, direct_requirements(), installed_requires, TARGETS) == []


# The checker itself must be able to fail: small made-up locks.
UNIVERSAL = [
    "# This file was autogenerated by uv via the following command:",
    "#    uv pip compile pyproject.toml --universal --python-version 3.11 --generate-hashes -o x",
]
HASH = "    --hash=sha256:" + "0" * 64


def fake(*entries: str, header: list[str] = UNIVERSAL) -> tuple[list[str], list[Pin]]:
    return parse_lock("\n".join([*header, *(f"{e} \\\n{HASH}" for e in entries)]) + "\n")


META = {
    ("app", "1.0"): [Requirement("lib>=2"), Requirement('backport>=1; python_version < "3.13"')],
    ("lib", "2.1"): [Requirement('helper; python_version >= "3.13"'), Requirement("opt; extra == 'x'")],
}
APP = [Requirement("app==1.0")]


def check(header: list[str], pins: list[Pin], direct: list[Requirement] = APP) -> list[str]:
    return problems(header, pins, direct, lambda n, v: META.get((n, v), []), TARGETS)


def test_checker_accepts_a_complete_universal_lock() -> None:
    header, pins = fake(
        "app==1.0",
        "lib==2.1",
        "backport==1.2 ; python_full_version < '3.13'",
        "helper==3.0 ; python_version >= '3.13'",
    )
    assert check(header, pins) == []


def test_checker_rejects_a_single_version_lock() -> None:
    single = [UNIVERSAL[0], "#    uv pip compile pyproject.toml --python-version 3.11 --generate-hashes -o x"]
    header, pins = fake("app==1.0", "lib==2.1", "backport==1.2", header=single)
    found = check(header, pins)
    assert any("not a universal resolution" in p for p in found)
    # ... and what it lacks: lib needs helper on 3.13 only.
    assert any(p.startswith("cp313-") and "helper (needed by lib==2.1)" in p for p in found), found
    assert not any(p.startswith(("cp311-", "cp312-")) for p in found), found


def test_checker_rejects_a_dependency_whose_marker_leaves_out_a_version() -> None:
    header, pins = fake(
        "app==1.0 ; python_version < '3.13'",
        "lib==2.1",
        "backport==1.2 ; python_version < '3.13'",
        "helper==3.0",
    )
    assert [p for p in check(header, pins) if "app" in p and "no entry" in p]


def test_checker_rejects_two_pins_for_one_target_and_a_wrong_version() -> None:
    header, pins = fake(
        "app==1.0",
        "lib==1.9",
        "lib==2.1 ; python_version >= '3.12'",
        "backport==1.2 ; python_version < '3.13'",
        "helper==3.0",
    )
    found = check(header, pins)
    assert any("lib pinned 2 times" in p for p in found), found
    assert any(p.startswith("cp311-") and "lib==1.9 does not satisfy lib>=2" in p for p in found), found


def test_checker_follows_extras() -> None:
    header, pins = fake("app==1.0", "lib==2.1", "backport==1.2", "helper==3.0")
    found = check(header, pins, [Requirement("app==1.0"), Requirement("lib[x]>=2")])
    assert any("opt (needed by lib==2.1)" in p for p in found), found
