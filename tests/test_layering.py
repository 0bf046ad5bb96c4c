"""The import rules of DESIGN.md section 2, enforced in fresh interpreters."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_IMPORT_ALL = """
import importlib, pkgutil, sys
sys.modules[{blocked!r}] = None  # any `import {blocked}`, however indirect, now raises ImportError
for name in {packages!r}:
    package = importlib.import_module(name)
    for info in pkgutil.walk_packages(package.__path__, prefix=name + "."):
        importlib.import_module(info.name)
"""


def _import_with_blocked(blocked: str, packages: list[str]) -> subprocess.CompletedProcess:
    """Import ``packages`` and every module below them with ``blocked`` unimportable."""
    code = _IMPORT_ALL.format(blocked=blocked, packages=packages)
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def test_epinet_jax_never_imports_torch():
    result = _import_with_blocked("torch", ["epinet_jax"])
    assert result.returncode == 0, result.stderr


def test_pets_torch_never_imports_jax():
    """All of pets_torch, including pets_torch.dynamics and pets_torch.tasks."""
    result = _import_with_blocked("jax", ["pets_torch"])
    assert result.returncode == 0, result.stderr


def test_blocking_really_blocks():
    """Guard for the two tests above: a blocked framework does fail the import."""
    result = _import_with_blocked("jax", ["epinet_jax"])
    assert result.returncode != 0 and "None in sys.modules" in result.stderr
