"""The errors of reading and writing a run directory's files: one line naming the file."""
from __future__ import annotations

from pathlib import Path


class RunFileError(ValueError):
    """A file of a run directory or record that is missing, malformed, or holds what it must
    not; the message is one line naming the file."""


class RunWriteError(RunFileError):
    """A file that could not be written (no space, an I/O error, a read-only directory)."""

    def __init__(self, path: Path, reason: str, changed: bool) -> None:
        super().__init__(f"{path}: cannot write it ({reason})")
        self.path = path
        """The file being written when it failed."""
        self.reason = reason
        """The system's words for the failure: ``No space left on device``."""
        self.changed = changed
        """Whether any file of the failed :func:`runs.rundir.atomic.write_files` was already replaced (only a
        failing rename or directory fsync, after every temporary file was complete, leaves
        one replaced)."""
