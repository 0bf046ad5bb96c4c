"""Writing a run directory so that a kill at any instant leaves each file either as it was or
as it was meant to be, never in between (:func:`write_files`), and the test hooks that break
those writes on purpose (:data:`WRITE_FAULT`, :data:`WRITE_TRACE`)."""
from __future__ import annotations

import errno
import os
import signal
from collections.abc import Mapping
from pathlib import Path

from runs.rundir.errors import RunWriteError

WRITE_FAULT = "PETS_WRITE_FAULT"
"""Test hook, an environment variable: ``kill@N`` sends the process SIGKILL at the N-th write
step of :func:`write_files` (counted from 1 in each process), ``ENOSPC@N`` (any errno name:
``EIO``, ``EROFS``...) makes that step fail with that error, as a full disk, a failing device
or a read-only mount would. A write step is an instant inside :func:`write_files`: ``half``
(half of a file's bytes in its temporary file), ``rename`` (its temporary file complete and
fsynced, before the rename that puts it in place) and ``dirsync`` (every file of the call in
place, before the directory's fsync). Counting starts again whenever the value changes."""
WRITE_TRACE = "PETS_WRITE_TRACE"
"""Test hook, an environment variable: a file to which each write step appends a line
``N NAME STAGE`` (``7 checkpoint.pt rename``), so that a test can choose where to kill."""


class _WriteSteps:
    """The write steps of this process, and the fault :data:`WRITE_FAULT` asks for."""

    def __init__(self) -> None:
        self.spec: str | None = None
        self.count = 0

    def step(self, path: Path, stage: str) -> None:
        """Count one step; record it, and kill the process or raise where asked."""
        spec = os.environ.get(WRITE_FAULT)
        if spec != self.spec:
            self.spec, self.count = spec, 0
        self.count += 1
        trace = os.environ.get(WRITE_TRACE)
        if trace:
            with open(trace, "a") as f:
                f.write(f"{self.count} {path.name} {stage}\n")
        if not spec:
            return
        fault = _parse_fault(spec)
        if fault is None or fault[1] != self.count:
            return
        kind = fault[0]
        if kind == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        code = getattr(errno, kind)
        raise OSError(code, os.strerror(code), str(path))


def _parse_fault(spec: str) -> tuple[str, int] | None:
    """``("kill", 7)`` from ``kill@7``; None for a value that is not a fault."""
    kind, _, at = spec.partition("@")
    if (kind == "kill" or (kind.startswith("E") and isinstance(getattr(errno, kind, None), int))
            ) and at.isdigit() and int(at) > 0:
        return kind, int(at)
    return None


_STEPS = _WriteSteps()


def _fsync_dir(directory: Path) -> None:
    """Make the renames in ``directory`` durable; a file system that cannot fsync a
    directory (EINVAL) has nothing to make durable this way."""
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError as err:
        if err.errno != errno.EINVAL:
            raise
    finally:
        os.close(fd)


def _temporary(path: Path) -> Path:
    # hidden, and per process: a second writer of the same run (a lost node's task still
    # dying while Ray reruns it) never writes into this one's half-written file
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def write_files(files: Mapping[Path, bytes]) -> None:
    """Write each of ``files`` (path: contents) so that a kill at any instant leaves every one
    of them whole, as it was or as given; they are put in place in the order given. Every
    temporary file is complete and fsynced before the first rename, so a write that fails
    (no space, an I/O error, a read-only directory) changes none of them:
    :class:`RunWriteError` names the file, and its temporary file is gone."""
    spec = os.environ.get(WRITE_FAULT)
    if spec and _parse_fault(spec) is None:  # refused before anything is written
        first = next(iter(files), Path("."))
        raise RunWriteError(first, f"{WRITE_FAULT}={spec} is not kill@N or ERRNO@N, such as "
                            "ENOSPC@3", changed=False)
    staged: list[tuple[Path, Path]] = []
    current, renamed = Path("."), 0
    try:
        for path, data in files.items():
            current, tmp = path, _temporary(path)
            staged.append((path, tmp))
            view, half = memoryview(data), len(data) // 2  # no copy of a large checkpoint
            with open(tmp, "wb") as f:
                f.write(view[:half])
                f.flush()
                _STEPS.step(path, "half")
                f.write(view[half:])
                f.flush()
                os.fsync(f.fileno())
        for path, tmp in staged:
            current = path
            _STEPS.step(path, "rename")
            os.replace(tmp, path)
            renamed += 1
        for directory in dict.fromkeys(path.parent for path, _ in staged):
            _STEPS.step(current, "dirsync")
            _fsync_dir(directory)
    except OSError as err:
        for _, tmp in staged[renamed:]:
            try:
                tmp.unlink(missing_ok=True)
            except OSError:  # the directory itself refuses: nothing was written there either
                pass
        raise RunWriteError(current, err.strerror or str(err), renamed > 0) from None


def write_file(path: Path, data: bytes) -> None:
    """Write one file as :func:`write_files` does."""
    write_files({path: data})


def remove_temporaries(run_dir: Path) -> None:
    """Delete the temporary files killed writers left in ``run_dir``."""
    for tmp in run_dir.glob(".*.tmp"):
        try:
            tmp.unlink()
        except OSError:  # gone already, or not ours to remove: harmless either way
            pass


def new_run_dir(root: Path, name: str) -> Path:
    """A fresh directory ``root/name`` (``name-2``, ``name-3``... if taken); never reuses one."""
    root.mkdir(parents=True, exist_ok=True)
    k = 1
    while True:
        path = root / (name if k == 1 else f"{name}-{k}")
        try:
            path.mkdir()
        except FileExistsError:
            k += 1
            continue
        _fsync_dir(root)
        return path
