"""The workers' fork server: started early by ``ev-energy run``, with the preload every worker shares."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from pipelines.workers import FORKSERVER_PRELOAD

ROOT = Path(__file__).resolve().parents[2]
# A fresh process, so no earlier test's pool has started the server: its children's command lines.
CHILDREN = """
import os, sys
from pipelines.cli import main
{start}
me = str(os.getpid())
for pid in os.listdir("/proc"):
    try:
        stat = open(f"/proc/{{pid}}/stat").read().rsplit(")", 1)[1].split()
        if stat[1] == me:
            print(open(f"/proc/{{pid}}/cmdline").read().replace("\\0", " "))
    except OSError:
        pass
"""


def _python(code: str) -> list[str]:
    """The lines ``code`` prints, run in a fresh interpreter from the repository."""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    return out.stdout.splitlines()


def _children(start: str) -> list[str]:
    return _python(CHILDREN.format(start=start))


def test_start_fork_server_starts_it_with_the_preload_before_any_pool() -> None:
    assert not any("forkserver" in c for c in _children(""))  # nothing starts it on import
    started = [c for c in _children("from pipelines.workers import start_fork_server; start_fork_server()")]
    servers = [c for c in started if "multiprocessing.forkserver" in c]
    assert len(servers) == 1
    assert all(module in servers[0] for module in FORKSERVER_PRELOAD)


def test_a_run_starts_the_fork_server_first_unless_it_is_short_on_a_new_home(tmp_path: Path) -> None:
    from pipelines.cli import fork_server_first
    from pipelines.layout import HomeLayout

    home = tmp_path / "home"
    assert fork_server_first(home, short=False)  # a backfill dates its uploads on the pool
    assert not fork_server_first(home, short=True)  # a first day: nothing to refit
    HomeLayout(home).build_db.parent.mkdir(parents=True)
    HomeLayout(home).build_db.touch()
    assert fork_server_first(home, short=True)  # the daily run on a history refits on the pool


# A fresh process, so its pool's workers come from a server started with this preload.
FIRST_FIT_IMPORTS = """
from pipelines.workers import shared_pool
in_worker = "sorted(m for m in {modules!r} if m in __import__('sys').modules)"
print(shared_pool(1).submit(eval, in_worker).result())
"""


def test_a_worker_has_the_fits_statsmodels_before_its_first_fit() -> None:
    # pipelines.models.fit imports statsmodels only when it fits; the worker must not pay it then.
    fitting = [m for m in FORKSERVER_PRELOAD if m.startswith("statsmodels.")]
    assert "statsmodels.regression.linear_model" in fitting
    assert _python(FIRST_FIT_IMPORTS.format(modules=fitting)) == [str(sorted(fitting))]
