"""Throwaway servers for the cluster tests and bench/cluster_vs_local.py: Redis, PostgreSQL, an S3 endpoint.

Each listens on 127.0.0.1 only, on a free port, keeps its data in a temporary folder and is stopped (by
its own pid) when its context exits. Redis and PostgreSQL come from Debian's packages (``scripts/test.sh``
installs them when it runs as root); the S3 endpoint is moto's server from the lock. PostgreSQL refuses
to run as root, so as root it runs as the ``postgres`` user the Debian package creates.

:class:`ServiceUnavailable` says why a server could not start; the fixtures turn it into a skip, or into
a failure under ``CI=true``, where every test must run.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

VENV_BIN = Path(sys.executable).parent
START_TIMEOUT_S = 60.0


class ServiceUnavailable(RuntimeError):
    """A server could not be started here (not installed, or it did not come up)."""


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _wait(ready: Callable[[], bool], proc: subprocess.Popen | None, what: str, log: Path) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise ServiceUnavailable(f"{what} exited with {proc.returncode}: {_tail(log)}")
        with contextlib.suppress(OSError):
            if ready():
                return
        time.sleep(0.2)
    raise ServiceUnavailable(f"{what} did not answer within {START_TIMEOUT_S:.0f} s: {_tail(log)}")


def _tail(log: Path) -> str:
    with contextlib.suppress(OSError):
        return log.read_text(errors="replace")[-600:].strip()
    return "(no log)"


def _stop(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def _port_open(port: int) -> bool:
    with socket.create_connection(("127.0.0.1", port), timeout=1):
        return True


@contextlib.contextmanager
def redis_server(root: Path) -> Iterator[str]:
    """A Redis on 127.0.0.1 (no persistence); yields its URL without a database number."""
    exe = shutil.which("redis-server")
    if exe is None:
        raise ServiceUnavailable("redis-server is not installed (apt-get install redis-server)")
    port = free_port()
    folder = root / "redis"
    folder.mkdir(parents=True)
    log = folder / "redis.log"
    args = [exe, "--bind", "127.0.0.1", "--port", str(port), "--dir", str(folder)]
    args += ["--save", "", "--appendonly", "no", "--protected-mode", "yes", "--logfile", str(log)]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        _wait(lambda: _port_open(port), proc, "redis-server", log)
        yield f"redis://127.0.0.1:{port}"
    finally:
        _stop(proc)


@dataclass(frozen=True)
class Postgres:
    host: str
    port: int
    user: str
    password: str
    db: str

    def env(self) -> dict[str, str]:
        """The ``DAGSTER_PG_*`` variables ``deploy/dagster-postgres.yaml`` reads."""
        return {
            "DAGSTER_PG_HOST": self.host,
            "DAGSTER_PG_PORT": str(self.port),
            "DAGSTER_PG_USER": self.user,
            "DAGSTER_PG_PASSWORD": self.password,
            "DAGSTER_PG_DB": self.db,
        }


def _pg_bin() -> Path:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which("initdb")
    if initdb is None:
        raise ServiceUnavailable("PostgreSQL is not installed (apt-get install postgresql)")
    return Path(initdb).parent


@contextlib.contextmanager
def postgres_server(root: Path) -> Iterator[Postgres]:
    """A PostgreSQL cluster on 127.0.0.1 with one database, ``dagster`` (password auth over TCP)."""
    bindir = _pg_bin()
    folder = root / "postgres"
    folder.mkdir(parents=True)
    data, log = folder / "data", folder / "postgres.log"
    password, port = "ev-energy-test", free_port()
    (folder / "pw").write_text(password + "\n")
    run_as: dict = {}
    if os.geteuid() == 0:
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            raise ServiceUnavailable(
                "running as root and there is no postgres user to run PostgreSQL"
            ) from None
        os.chown(root, user.pw_uid, user.pw_gid)
        for path in (folder, folder / "pw"):
            os.chown(path, user.pw_uid, user.pw_gid)
        run_as = {"user": user.pw_uid, "group": user.pw_gid}
    initdb = subprocess.run(
        [
            str(bindir / "initdb"),
            "-D",
            str(data),
            "-U",
            "postgres",
            f"--pwfile={folder / 'pw'}",
            "--auth-local=trust",
            "--auth-host=scram-sha-256",
            "-E",
            "UTF8",
            "--no-sync",
        ],
        capture_output=True,
        text=True,
        **run_as,
    )
    if initdb.returncode != 0:
        raise ServiceUnavailable(f"initdb failed: {initdb.stderr[-600:]}")
    options = f"-c listen_addresses=127.0.0.1 -p {port} -k {folder} -c fsync=off -c max_connections=100"
    proc = subprocess.Popen(
        [str(bindir / "postgres"), "-D", str(data), *options.split()],
        stdout=open(log, "w"),  # noqa: SIM115 (closed with the process)
        stderr=subprocess.STDOUT,
        **run_as,
    )
    try:
        _wait(lambda: _port_open(port), proc, "postgres", log)
        created = subprocess.run(
            [str(bindir / "createdb"), "-h", str(folder), "-p", str(port), "-U", "postgres", "dagster"],
            capture_output=True,
            text=True,
            **run_as,
        )
        if created.returncode != 0:
            raise ServiceUnavailable(f"createdb failed: {created.stderr[-600:]}")
        yield Postgres("127.0.0.1", port, "postgres", password, "dagster")
    finally:
        _stop(proc, signal.SIGINT)  # "fast" shutdown: it does not wait for clients to disconnect


@dataclass(frozen=True)
class S3:
    endpoint: str
    key: str = "ev-energy-test"
    secret: str = "ev-energy-test-secret"

    def env(self) -> dict[str, str]:
        """The standard AWS variables and ``EV_ENERGY_S3_ENDPOINT``."""
        return {
            "AWS_ACCESS_KEY_ID": self.key,
            "AWS_SECRET_ACCESS_KEY": self.secret,
            "AWS_DEFAULT_REGION": "us-east-1",
            "EV_ENERGY_S3_ENDPOINT": self.endpoint,
        }

    def make_bucket(self, name: str) -> None:
        import s3fs

        fs = s3fs.S3FileSystem(
            endpoint_url=self.endpoint, key=self.key, secret=self.secret, skip_instance_cache=True
        )
        fs.mkdir(name)


@contextlib.contextmanager
def s3_server(root: Path) -> Iterator[S3]:
    """moto's S3 server on 127.0.0.1 (in memory: gone when it stops)."""
    exe = VENV_BIN / "moto_server"
    if not exe.exists():
        raise ServiceUnavailable(f"{exe} is missing (moto[server] is in the lock: bash scripts/setup.sh)")
    port = free_port()
    folder = root / "s3"
    folder.mkdir(parents=True)
    log = folder / "moto.log"
    proc = subprocess.Popen(
        [str(exe), "-H", "127.0.0.1", "-p", str(port)],
        stdout=open(log, "w"),  # noqa: SIM115 (closed with the process)
        stderr=subprocess.STDOUT,
    )
    endpoint = f"http://127.0.0.1:{port}"

    def ready() -> bool:
        with urllib.request.urlopen(endpoint, timeout=2):
            return True

    try:
        _wait(ready, proc, "moto_server", log)
        yield S3(endpoint)
    finally:
        _stop(proc)


@contextlib.contextmanager
def temp_root() -> Iterator[Path]:
    """A temporary folder the servers' users can enter (PostgreSQL runs as ``postgres``)."""
    folder = Path(tempfile.mkdtemp(prefix="ev-energy-services-"))
    os.chmod(folder, 0o755)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)
