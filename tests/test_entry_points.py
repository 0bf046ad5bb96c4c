"""The console scripts of setup.cfg: one per ``python -m runs.NAME`` command, each a callable
that takes no arguments and returns what a console script may exit with."""
from __future__ import annotations

import configparser
import importlib
import inspect
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from runs import report
from runs.argtypes import fail
from runs.launch.flags import launcher_parser
from runs.launch.launchers import LAUNCHERS

ROOT = Path(__file__).resolve().parents[1]


def _console_scripts() -> dict[str, str]:
    """``{script name: "module:function"}`` as setup.cfg declares them."""
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    lines = cfg["options.entry_points"]["console_scripts"].strip().splitlines()
    return dict((part.strip() for part in line.split("=", 1)) for line in lines)


def test_every_command_has_a_console_script_named_after_it() -> None:
    # the commands are the runs/NAME.py modules that run as `python -m runs.NAME`
    commands = sorted(p.stem for p in (ROOT / "runs").glob("*.py")
                      if 'if __name__ == "__main__":' in p.read_text())
    assert len(commands) == 17
    # a tool that returns what it found to Python callers is installed as its console(), which
    # keeps that from the exit status (runs.argtypes.command)
    entry = {name: "console" if hasattr(importlib.import_module(f"runs.{name}"), "console")
             else "main" for name in commands}
    expected = {f"pets-{name.replace('_', '-')}": f"runs.{name}:{entry[name]}" for name in commands}
    assert _console_scripts() == expected


def test_each_target_imports_and_runs_without_arguments() -> None:
    for script, target in _console_scripts().items():
        module_name, _, attr = target.partition(":")
        fn = getattr(importlib.import_module(module_name), attr)
        sig = inspect.signature(fn, eval_str=True)
        required = [p.name for p in sig.parameters.values()
                    if p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        assert not required, f"{script}: {target} needs {required}"
        # the wrapper calls sys.exit(fn()): None is 0, an int its status, anything else exit 1
        assert sig.return_annotation in (None, int, int | None), \
            f"{script}: {target} -> {sig.return_annotation}"


def test_a_console_script_names_itself_in_its_usage_and_errors(monkeypatch, capsys) -> None:
    """Run as ``pets-report``, the command says ``pets-report``, not ``python -m runs.report``;
    run as a module, the module form."""
    monkeypatch.setattr("sys.argv", [str(ROOT / ".venv" / "bin" / "pets-report"), "--bogus"])
    with pytest.raises(SystemExit):
        report.main(["--bogus"])
    assert capsys.readouterr().err == "pets-report: error: unrecognized arguments: --bogus\n"
    monkeypatch.setattr("sys.argv", ["/usr/bin/pets-cartpole"])
    assert launcher_parser(LAUNCHERS["cartpole"]).format_usage().startswith(
        "usage: pets-cartpole [-h]")
    with pytest.raises(SystemExit):
        fail("python -m runs.cartpole", "--trials 0: must be >= 1")
    assert capsys.readouterr().err == "pets-cartpole: error: --trials 0: must be >= 1\n"
    monkeypatch.setattr("sys.argv", [str(ROOT / "runs" / "cartpole.py")])  # python -m
    assert launcher_parser(LAUNCHERS["cartpole"]).format_usage().startswith(
        "usage: python -m runs.cartpole [-h]")


def test_an_installed_console_script_says_its_own_name() -> None:
    script = Path(sys.executable).parent / "pets-record"
    if not script.is_file() and shutil.which("pets-record") is None:
        pytest.skip("the console scripts are not installed beside this interpreter")
    proc = subprocess.run([str(script if script.is_file() else "pets-record"), "--bogus"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith("pets-record: error: ")
