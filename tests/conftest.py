"""How the suite shares a machine: one thread and one CPU per pytest-xdist worker, the longest
tests first, one XLA compilation cache for the whole run.

``make test`` runs two workers on two cores. Left alone, each worker's torch and XLA would size
their thread pools from the machine, so two workers would run four spinning threads on two cores
(XLA's even with its one-thread flag); pytest-xdist hands tests out in collection order, so the
learning regressions, collected last, would start last and run alone at the end; and every
epinet test, in-process or a command-line run in a subprocess, would compile the same XLA
programs again. Each costs minutes (README, "Tests").
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

_CACHE_VARIABLES = {"JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                    "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}
"""Cache every program, not only those that took a second to compile."""


def _pin_worker_to_one_cpu() -> None:
    """Under pytest-xdist with no more workers than CPUs, keep worker ``gwN`` and its
    subprocesses on CPU N: XLA's pool uses more cores than its flags say
    (docs/cluster.md, "Threads"), and only the CPU affinity holds a process to its share."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if worker.startswith("gw") and count and 1 < int(count) <= len(cpus):
        os.sched_setaffinity(0, {cpus[int(worker[2:]) % len(cpus)]})


if os.environ.get("PYTEST_XDIST_WORKER"):
    _pin_worker_to_one_cpu()
    # Before torch or jax is imported, so that it holds in this process; a test's subprocesses
    # inherit it. A variable the caller set is left alone. (The flag is the launcher's
    # XLA_ONE_THREAD, written out: importing runs.launch here would import torch first.)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")  # XLA_ONE_THREAD


def pytest_configure(config: pytest.Config) -> None:
    """In the process that starts the run (not in a worker: the workers, started after this,
    and their subprocesses inherit the environment): a fresh directory for JAX's persistent
    compilation cache, unless the caller named one. A compiled program is the same program,
    so no result changes; the cache only skips compiling it again."""
    if os.environ.get("PYTEST_XDIST_WORKER") or "JAX_COMPILATION_CACHE_DIR" in os.environ:
        return
    cache = tempfile.mkdtemp(prefix="pets-tests-xla-")
    config.stash[_CACHE_KEY] = cache
    os.environ["JAX_COMPILATION_CACHE_DIR"] = cache
    for name, value in _CACHE_VARIABLES.items():
        os.environ.setdefault(name, value)


def pytest_unconfigure(config: pytest.Config) -> None:
    """Remove the cache :func:`pytest_configure` made."""
    cache = config.stash.get(_CACHE_KEY, None)
    if cache is not None:
        shutil.rmtree(Path(cache), ignore_errors=True)


_CACHE_KEY = pytest.StashKey[str]()

LONGEST_FIRST = (
    "tests/test_learning.py::test_learns_cartpole_swingup_fast_preset[epinet]",
    "tests/test_custom_env.py::test_pendulum_swings_up_and_holds[ensemble]",
    "tests/test_learning.py::test_learns_cartpole_swingup_fast_preset[ensemble]",
    "tests/test_custom_env.py::test_pendulum_swings_up_and_holds[epinet]",
)
"""The learning regressions, each minutes long, in the order that gives each of two workers
one cartpole and one pendulum test: with ``--maxschedchunk 1`` (pyproject.toml) pytest-xdist
hands out two tests per worker, then one at a time. The other ``slow`` tests follow, then the
unit tests."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Longest first: :data:`LONGEST_FIRST`, then tests marked ``slow``, each group in the order
    collected (a stable sort), so the short tests fill the gaps at the end."""
    first = {nodeid: rank for rank, nodeid in enumerate(LONGEST_FIRST)}

    def rank(item: pytest.Item) -> tuple[int, int]:
        return first.get(item.nodeid, len(first)), 0 if item.get_closest_marker("slow") else 1

    items.sort(key=rank)


@pytest.fixture
def git_repo(tmp_path) -> Path:
    """A clean one-commit git repository."""
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "code.py").write_text("x = 1\n")
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.com"]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "code.py"], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "one"], check=True)
    return repo
