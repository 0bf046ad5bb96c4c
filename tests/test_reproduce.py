"""``runs.reproduce``: the published figures it compares against and its report line (the
reproductions themselves are the ``long`` tier, tests/test_published.py)."""
import ast
import math
from pathlib import Path

import pytest

from runs import reproduce
from runs.reproduce import main, report
from runs.rundir.published import published_figures
from usage import usage_error


def test_published_figures_are_recorded_with_sources():
    figures = published_figures()
    assert set(figures) == {"cartpole", "reacher3d", "pusher", "halfcheetah"}
    for fig in figures.values():
        assert math.isfinite(fig["return"]) and fig["trials"] > 0 and fig["tolerance"] > 0
        assert fig["source"]


def _numbers(tree: ast.AST) -> list[tuple[int, float]]:
    """``(line, value)`` of every number literal in ``tree``, a negated one as its negative."""
    found, negated = [], set()
    for node in ast.walk(tree):
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            negated.add(id(node.operand))
            if isinstance(node.operand, ast.Constant) and type(node.operand.value) in (int, float):
                found.append((node.lineno, -node.operand.value))
        elif (isinstance(node, ast.Constant) and type(node.value) in (int, float)
              and id(node) not in negated):
            found.append((node.lineno, node.value))
    return found


def test_no_published_figure_is_spelled_outside_its_file():
    """The figures live in runs/data/published_pets.json alone: no module of the packages
    writes one of their returns as a number (the task registry, runs.compare's targets and the
    report read the file)."""
    returns = {float(fig["return"]) for fig in published_figures().values()}
    root = Path(__file__).resolve().parents[1]
    spelled = [f"{path.relative_to(root)}:{line}: {value}"
               for package in ("pets_torch", "epinet_jax", "bridge", "runs", "tools")
               for path in sorted((root / package).rglob("*.py"))
               for line, value in _numbers(ast.parse(path.read_text())) if value in returns]
    assert not spelled, spelled


def _fake_run(tmp_path, returns):
    from runs.rundir import TRIAL_COLUMNS

    (tmp_path / "config.json").write_text('{"task": "cartpole", "model": "epinet", "preset": "fast"}')
    lines = [",".join(TRIAL_COLUMNS)]
    for t, ret in enumerate(returns):
        row = dict.fromkeys(TRIAL_COLUMNS, "")
        row.update(trial=str(t), env_steps=str(200 * (t + 1)), **{"return": str(ret)})
        lines.append(",".join(row[c] for c in TRIAL_COLUMNS))
    (tmp_path / "trials.csv").write_text("\n".join(lines) + "\n")
    return tmp_path


def test_report_puts_best_mpc_return_beside_published_figure(tmp_path):
    fig = published_figures()["cartpole"]
    run = _fake_run(tmp_path, [500.0, 20.0, 175.5, 160.0])  # trial 0 (random) does not count
    line = report(run, fig)
    assert line.startswith("cartpole epinet fast: best return 175.5 in 3 trials")
    assert line.endswith(": reached")  # 175.5 >= 180 - 10
    assert report(_fake_run(tmp_path, [0.0, 20.0, 169.0]), fig).endswith(": not reached")


@pytest.mark.parametrize("args, needle", [
    (["--trials", "0"], "0 must be >= 1"),
    (["--seed", "-1"], "-1 must be >= 0"),
    (["--preset", "slow"], "invalid choice: 'slow'"),
    (["--threads", "x"], "'x' is not an integer"),
])
def test_bad_flags_are_typed_as_the_launchers_type_them(capsys, args, needle):
    err = usage_error(main, ["--task", "cartpole", *args], capsys)
    assert err.startswith("python -m runs.reproduce: error:") and needle in err


class _Launched(Exception):
    """Stands for the run: the test stops at the command line it would be launched with."""


@pytest.mark.parametrize("args, prog, argv", [
    (["--task", "cartpole"], "python -m runs.cartpole",  # a CPU: the fast preset
     ["--env", "cartpole", "--model", "ensemble", "--seed", "0", "--preset", "fast", "--trials",
      "15", "--device", "cpu", "--out", "results/reproduce"]),
    (["--task", "cartpole", "--preset", "paper"], "python -m runs.cartpole",
     ["--env", "cartpole", "--model", "ensemble", "--seed", "0", "--preset", "paper", "--trials",
      "15", "--device", "cpu", "--out", "results/reproduce"]),
    (["--task", "pusher", "--model", "epinet", "--trials", "3", "--seed", "2", "--threads", "1",
      "--device", "cuda", "--out", "x"], "python -m runs.pusher",
     ["--env", "pusher", "--model", "epinet", "--seed", "2", "--preset", "paper", "--trials",
      "3", "--device", "cuda", "--out", "x", "--threads", "1"]),
    (["--task", "cartpole", "--resume", "results/reproduce/run"], "python -m runs.cartpole",
     ["--resume", "results/reproduce/run"]),
])
def test_the_launcher_gets_the_published_trials_and_the_given_flags(monkeypatch, args, prog, argv):
    def launched(launcher, given):
        raise _Launched(launcher.prog, given)

    monkeypatch.setattr(reproduce, "resolve", launched)
    with pytest.raises(_Launched) as run:
        main(args)
    assert run.value.args == (prog, argv)


def test_a_best_return_after_the_published_trials_does_not_count(tmp_path):
    """Cartpole's figure is 180 within 15 trials: a run that reaches 190 only at trial 16 is
    scored on its first 15 (best 100), and says so."""
    fig = published_figures()["cartpole"]
    run = _fake_run(tmp_path, [0.0] + [100.0] * 15 + [190.0])
    line = report(run, fig)
    assert line.startswith("cartpole epinet fast: best return 100.0 in 15 trials")
    assert line.endswith(": not reached")
