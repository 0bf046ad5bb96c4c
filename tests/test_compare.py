"""The comparison command: its table and plot, and reuse of finished runs only when their
settings still match."""
import csv
import json

import pytest

from runs import compare
from usage import usage_error

TINY = ["--episode-length", "10", "--population", "20", "--particles", "5", "--horizon", "4",
        "--epochs", "1"]


def _compare(out, capsys) -> str:
    compare.main(["--env", "cartpole", "--models", "ensemble", "--seeds", "0", "--trials", "1",
                  "--threads", "1", "--eval-every", "1", "--out", str(out), "--", *TINY])
    return capsys.readouterr().err


@pytest.mark.slow
def test_compare_writes_table_and_reuses_only_matching_runs(tmp_path, capsys):
    err = _compare(tmp_path, capsys)
    assert "running ensemble seed 0" in err
    with (tmp_path / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["model"] for r in rows] == ["ensemble"] and rows[0]["seeds"] == "1"
    assert "(0/1 reached)" in rows[0]["trials_to_170"]  # 10-step episodes cannot reach 170
    assert "(0/1 reached)" in rows[0]["eval_trials_to_170"]
    run_rows = compare.read_trials(next((tmp_path / "runs").iterdir()) / "trials.csv")
    assert float(rows[0]["best_eval_return"]) == pytest.approx(float(run_rows[1]["eval_return"]), abs=0.05)
    assert (tmp_path / "learning_curves.png").stat().st_size > 1000
    assert "reusing" in _compare(tmp_path, capsys)
    assert len(list((tmp_path / "runs").iterdir())) == 1

    # A run made under other settings (as if the preset had changed since) is not reused.
    run = next((tmp_path / "runs").iterdir())
    config = json.loads((run / "config.json").read_text())
    config["planner"]["horizon"] += 1
    (run / "config.json").write_text(json.dumps(config))
    assert "running ensemble seed 0" in _compare(tmp_path, capsys)
    assert len(list((tmp_path / "runs").iterdir())) == 2


def test_a_setting_that_cannot_run_fails_before_any_run_starts(tmp_path, capsys):
    """The epinet takes 7 particles, the ensemble's 5 members do not: neither runs."""
    err = usage_error(compare.main, ["--env", "cartpole", "--models", "epinet,ensemble",
                                     "--seeds", "0,1", "--trials", "1", "--out", str(tmp_path),
                                     "--", "--particles", "7"], capsys)
    assert "num_particles=7 must be a multiple of num_members=5" in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("args, needle", [
    (["--seeds", "0,x"], "'x' is not an integer"),
    (["--trials", "0"], "0 must be >= 1"),
    (["--threads", "-1"], "-1 must be >= 1"),
    (["--models", "ensemble,mlp"], "model 'mlp' is not one of"),
    (["--epistemic-bonus", "0,nan"], "'nan' must be finite"),
    (["--env", "pong"], "invalid choice: 'pong'"),
])
def test_bad_flags_are_typed_as_the_launchers_type_them(tmp_path, capsys, args, needle):
    err = usage_error(compare.main, [*args, "--out", str(tmp_path)], capsys)
    assert err.startswith("python -m runs.compare: error:") and needle in err


def test_targets_come_from_the_task_registry():
    from pets_torch.tasks import TASKS

    assert compare.TARGETS["cartpole"] == TASKS["cartpole"].target_return == 170.0
    assert set(compare.TARGETS) == {n for n, e in TASKS.items() if e.target_return is not None}
