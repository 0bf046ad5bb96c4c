"""The import rules of docs/design.md section 2, enforced in fresh interpreters."""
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


_ENSEMBLE_RUN = """
import sys
from runs import cli
from runs.launchers import LAUNCHERS
launcher = LAUNCHERS["cartpole"]
cli.main(launcher.prog, launcher.envs, launcher.default_env, {argv!r})
assert "jax" not in sys.modules, sorted(m for m in sys.modules if m.split(".")[0] == "jax")[:5]
"""


def test_an_ensemble_run_never_imports_jax(tmp_path):
    """The epinet's config is built without jax; jax loads only when an epinet is made."""
    argv = ["--trials", "1", "--episode-length", "5", "--population", "10", "--particles", "5",
            "--horizon", "3", "--epochs", "1", "--no-progress", "--threads", "1",
            "--out", str(tmp_path)]
    result = subprocess.run([sys.executable, "-c", _ENSEMBLE_RUN.format(argv=argv)], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr


def test_epinet_jax_config_needs_no_jax():
    code = ("import sys; sys.modules['jax'] = None\n"
            "from epinet_jax import EpinetConfig; EpinetConfig()\n"
            "import epinet_jax\n"
            "try:\n    epinet_jax.predict\nexcept ImportError:\n    pass\n"
            "else:\n    raise SystemExit('the jax parts loaded without jax')")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_epinet_jax_exports_load_on_first_use():
    import epinet_jax

    assert callable(epinet_jax.predict) and epinet_jax.Epinet.__name__ == "Epinet"
    assert set(epinet_jax.__all__) >= {"EpinetConfig", "predict", "fit", "Epinet"}
