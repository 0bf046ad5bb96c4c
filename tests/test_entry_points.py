"""The console scripts of setup.cfg: one per ``python -m runs.NAME`` command, each a callable
that takes no arguments and returns what a console script may exit with."""
from __future__ import annotations

import configparser
import importlib
import inspect
from pathlib import Path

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
    expected = {f"pets-{name.replace('_', '-')}": f"runs.{name}:main" for name in commands}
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
        assert sig.return_annotation in (None, int), f"{script}: {target} -> {sig.return_annotation}"
