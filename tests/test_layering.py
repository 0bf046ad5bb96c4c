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
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
launcher = LAUNCHERS["cartpole"]
runner.main(launcher, {argv!r})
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


# --- runs/: rooms by job, imported downwards only ------------------------------------------------

RUNS_LAYERS = {"rundir": 0, "argtypes": 0, "launch": 1, "inspect": 2, "drive": 2, "curate": 3}
"""The rank of each part of ``runs``: a module imports only from lower ranks and its own
subpackage; the commands (``runs/<command>.py``, ``runs.api``) sit above all of them."""


def _runs_imports() -> dict[str, set[str]]:
    """Every ``runs`` module's imports of other ``runs`` modules, wherever they are written
    (module level, in functions, under ``TYPE_CHECKING``)."""
    import ast

    def name_of(path: Path) -> str:
        parts = path.relative_to(ROOT).with_suffix("").parts
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    modules = {name_of(p): p for p in (ROOT / "runs").rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("runs"):
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    found.add(sub if sub in modules else node.module)
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.startswith("runs.")}
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def _rank(module: str) -> int:
    parts = module.split(".")
    return RUNS_LAYERS.get(parts[1], 9) if len(parts) > 1 else 9


def test_runs_has_no_import_cycle() -> None:
    graph = _runs_imports()
    assert {"runs.launch.runner", "runs.rundir", "runs.report"} <= set(graph)
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> None:
        if module in path:
            raise AssertionError("import cycle: " + " -> ".join(path[path.index(module):] + [module]))
        if module not in done:
            for dep in sorted(graph[module]):
                visit(dep, [*path, module])
            done.add(module)

    for module in sorted(graph):
        visit(module, [])


def test_runs_imports_only_downwards() -> None:
    upward = [f"{m} -> {d}" for m, deps in sorted(_runs_imports().items()) for d in sorted(deps)
              if _rank(d) >= _rank(m) and d.split(".")[:2] != m.split(".")[:2]]
    assert not upward, upward


def test_the_rundir_module_is_torch_free() -> None:
    """The record tools read run directories without torch (or matplotlib) installed."""
    code = ("import sys; sys.modules['torch'] = sys.modules['matplotlib'] = None\n"
            "import runs.rundir, runs.argtypes, runs.launch.run_names, runs.drive.summary")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_run_directory_files_are_named_in_rundir_only() -> None:
    """No module of ``runs`` outside ``runs/rundir/`` spells a file name of a run directory or
    a record; each takes it from :mod:`runs.rundir.names`."""
    import ast

    from runs.rundir import names

    files = {v for k, v in vars(names).items() if k.isupper() and isinstance(v, str)}
    spelled = [f"{path.relative_to(ROOT)}:{node.lineno}: {node.value}"
               for path in sorted((ROOT / "runs").rglob("*.py"))
               if "rundir" not in path.relative_to(ROOT / "runs").parts
               for node in ast.walk(ast.parse(path.read_text()))
               if isinstance(node, ast.Constant) and node.value in files]
    assert files >= {"argv.json", "trials.csv", "compare_argv.json", "run.json"}
    assert not spelled, spelled


def test_no_two_modules_share_a_file_name() -> None:
    """A file name says its module's job: two files of one name across the packages (a command
    beside its tool, a task beside its env, two configs) would be two jobs under one name."""
    paths: dict[str, list[str]] = {}
    for package in ("runs", "pets_torch", "bridge", "epinet_jax"):
        for path in sorted((ROOT / package).rglob("*.py")):
            # a launcher's command is named for the task family it runs (runs/cartpole.py runs
            # pets_torch/tasks/cartpole.py's tasks): one subject, the documented command name
            if path.parent == ROOT / "runs" and path.stem in LAUNCHER_MODULES:
                continue
            if path.name not in ("__init__.py", "__main__.py"):
                paths.setdefault(path.name, []).append(str(path.relative_to(ROOT)))
    assert len(paths) > 60
    assert not {name: where for name, where in paths.items() if len(where) > 1}


def test_a_tool_is_its_commands_module() -> None:
    """``python -m runs.NAME`` of a tool runs the module that does its work, not a module that
    forwards to one elsewhere: no module at the top of runs/ is only imports and a call."""
    import ast

    for path in sorted((ROOT / "runs").glob("*.py")):
        tree = ast.parse(path.read_text())
        defined = [n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        calls = sum(isinstance(n, ast.Call) for d in defined for n in ast.walk(d))
        if path.stem in LAUNCHER_MODULES or path.name == "__init__.py":
            continue
        assert defined and calls > 3, f"{path.name} only forwards"


LAUNCHER_MODULES = ("cartpole", "reacher", "pusher", "halfcheetah", "mountain_car", "custom")
"""The launchers' commands: each names its family's launcher for the one runner."""
