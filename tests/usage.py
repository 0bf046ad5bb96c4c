"""The command lines' contract for bad input, checked the same way everywhere."""
from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest


def usage_error(main: Callable[[Sequence[str]], object], argv: Sequence[str], capsys) -> str:
    """Run ``main(argv)``, assert it exits with code 2 after exactly one line on stderr, and
    return that line."""
    with pytest.raises(SystemExit) as exit_info:
        main(list(argv))
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2, exit_info.value.code
    assert len(err) == 1, err
    return err[0]


def tiny_cartpole_run(out: Path, trials: int, episode_length: int, *extra: str) -> Path:
    """The directory of a tiny cartpole ensemble run made by the launcher under ``out``."""
    proc = subprocess.run(
        [sys.executable, "-m", "runs.cartpole", "--trials", str(trials), "--episode-length",
         str(episode_length), "--population", "20", "--particles", "5", "--horizon", "5",
         *extra, "--out", str(out), "--no-progress", "--no-tensorboard", "--threads", "1"],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    [run] = [p for p in out.iterdir() if p.is_dir()]
    return run
