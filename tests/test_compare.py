"""The comparison command: its table and plot, and reuse of finished runs only when their
settings still match."""
import csv
import json
import re
from pathlib import Path

import pytest

from runs import compare
from runs.drive import plan, reuse, summary
from runs.rundir import COMPARE_ARGV, read_trials
from usage import usage_error

TINY = ["--episode-length", "10", "--population", "20", "--particles", "5", "--horizon", "4",
        "--epochs", "1"]


def _compare(out, capsys, *more: str) -> str:
    compare.main(["--env", "cartpole", "--models", "ensemble", "--seeds", "0", "--trials", "1",
                  "--threads", "1", "--eval-every", "1", "--out", str(out), *more, "--", *TINY])
    return capsys.readouterr().err


@pytest.mark.slow
def test_compare_writes_table_and_reuses_only_matching_runs(tmp_path, capsys):
    err = _compare(tmp_path, capsys)
    assert "running ensemble seed 0" in err
    with (tmp_path / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["model"] for r in rows] == ["ensemble"] and rows[0]["seeds"] == "1"
    # 10-step episodes are not scored against cartpole's 170 (a return over 200 steps)
    assert "note: the target return 170 is for 200-step episodes" in err
    # no target: no columns of reaching one
    assert not any(k.startswith(("trials_to", "eval_trials_to", "wall_s_to")) for k in rows[0])
    assert rows[0]["best_eval_return_n"] == "1"
    run_rows = read_trials(next((tmp_path / "runs").iterdir()) / "trials.csv")
    assert float(rows[0]["best_eval_return_mean"]) == pytest.approx(
        float(run_rows[1]["eval_return"]), abs=1e-4)
    assert f"ensemble seed 0: trial 1/1 return {float(run_rows[1]['return']):.1f}" in err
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


@pytest.mark.slow
def test_an_interrupted_run_is_resumed_in_place(tmp_path, capsys, monkeypatch):
    """Stopped in its second MPC trial, after the first one's checkpoint, the run goes on from
    there at the next comparison, in its own directory (not a fresh ``-2`` one), and ends as a
    whole run does."""
    shown = compare.trial_line

    def stop_at_trial_2(run):
        show = shown(run)

        def trial(r):
            show(r)
            if r.trial == 2:
                raise KeyboardInterrupt

        return trial

    monkeypatch.setattr(compare, "trial_line", stop_at_trial_2)
    with pytest.raises(SystemExit):
        _compare(tmp_path / "cut", capsys, "--trials", "3")
    [run] = (tmp_path / "cut" / "runs").iterdir()
    # printed with this interpreter (the venv's), so that it runs as printed
    assert " -m runs.cartpole --resume" in capsys.readouterr().err.split("continue with: ")[1]
    monkeypatch.setattr(compare, "trial_line", shown)
    err = _compare(tmp_path / "cut", capsys, "--trials", "3")
    assert f"resuming ensemble seed 0 in {run}" in err and "running" not in err
    assert list((tmp_path / "cut" / "runs").iterdir()) == [run]
    assert [r["trial"] for r in read_trials(run / "trials.csv")] == ["0", "1", "2", "3"]
    [resume] = json.loads((run / "code.json").read_text())["resumed"]
    assert resume["after_trial"] == 1  # the checkpoint of trial 1; trial 2 ran again

    _compare(tmp_path / "whole", capsys, "--trials", "3")
    [whole] = (tmp_path / "whole" / "runs").iterdir()
    returns = [[r["return"] for r in read_trials(d / "trials.csv")] for d in (run, whole)]
    assert returns[0] == returns[1]  # resumed to the same results


def _plan(*argv: str) -> list[plan.PlannedRun]:
    """What the comparison of ``argv`` (cartpole, seed 0 unless told) plans."""
    p = compare.build_parser()
    return compare.plan(p, p.parse_args(["--env", "cartpole", "--seeds", "0", *argv]))


def test_the_default_out_is_named_from_the_resolved_settings():
    """Another comparison gets another directory; the same one (other threads, flags in
    another order, a flag at its default) finds its runs again."""
    def out(*argv: str):
        return compare.default_out("cartpole", _plan(*argv))

    base = out("--horizon", "5", "--trials", "3")
    assert re.fullmatch(r"results/compare-cartpole-[0-9a-f]{8}", base.as_posix())
    assert out("--trials", "3", "--horizon", "5", "--threads", "2", "--device", "cpu") == base
    assert out("--trials", "3", "--", "--horizon", "5") == base
    assert out("--horizon", "6", "--trials", "3") != base
    assert out("--horizon", "5", "--trials", "4") != base
    assert out("--horizon", "5", "--trials", "3", "--epochs", "2") != base
    assert out("--horizon", "5", "--trials", "3", "--seeds", "0,1") != base


def test_launcher_flags_are_the_launchers_own_and_reach_every_run():
    from runs.launch.flags import flag_keywords

    [ens, epi] = _plan("--population", "30", "--epinet-hidden", "15,15", "--no-tensorboard",
                       "--dtype", "auto", "--models", "ensemble,epinet")
    assert list(epi.argv) == [
        "--env", "cartpole", "--model", "epinet", "--seed", "0", "--preset", "fast",
        "--trials", "15", "--population", "30", "--epinet-hidden", "15,15", "--no-tensorboard"]
    assert ens.settings.preset.planner.cem.population == 30
    assert epi.settings.model_config.epinet_hidden == (15, 15) and not epi.settings.tensorboard
    helps = {a.option_strings[0]: a.help for a in compare.build_parser()._actions
             if a.option_strings}
    keywords = flag_keywords()
    passed = [f for f in keywords if f not in plan.OWNED_FLAGS]
    assert "--population" in passed and "--episode-length" in passed
    assert all(helps[f] == keywords[f]["help"] for f in passed)


def test_the_runs_command_lines_are_those_of_the_runs_already_on_disk():
    """The command lines (argv.json, compare_argv.json) that existing runs were launched with:
    a plan launches the same run with the very same one, in the same order."""
    planned = _plan("--models", "ensemble,epinet", "--epistemic-bonus", "0,0.5", "--seeds", "3",
                    "--trials", "4", "--eval-every", "2", "--threads", "1", "--population", "30",
                    "--no-tensorboard", "--dtype", "auto", "--", "--horizon", "4")
    head = ["--env", "cartpole", "--model"]
    tail = ["--seed", "3", "--preset", "fast", "--trials", "4", "--population", "30",
            "--no-tensorboard", "--horizon", "4"]
    assert [list(run.argv) for run in planned] == [
        [*head, "ensemble", *tail, "--eval-every", "2", "--threads", "1"],
        [*head, "ensemble", *tail, "--epistemic-bonus", "0.5", "--eval-every", "2", "--threads", "1"],
        [*head, "epinet", *tail, "--eval-every", "2", "--threads", "1"],
        [*head, "epinet", *tail, "--epistemic-bonus", "0.5", "--eval-every", "2", "--threads", "1"],
    ]
    assert [run.row for run in planned] == ["ensemble β=0", "ensemble β=0.5", "epinet β=0",
                                            "epinet β=0.5"]


def _on_disk(runs_dir: Path, name: str, config: dict, argv: list[str], rows: int,
             checkpoint: bool = True) -> Path:
    """A run directory as compare and sweep leave one: tag, argv, config, ``rows`` trials."""
    run = runs_dir / name
    run.mkdir(parents=True)
    (run / COMPARE_ARGV).write_text(json.dumps(argv))
    (run / "argv.json").write_text(json.dumps([*argv, "--out", str(runs_dir), "--no-progress"]))
    (run / "config.json").write_text(json.dumps(config, indent=2))
    lines = ["trial,return,wall_s,train_s,plan_ms_per_step,eval_return"]
    lines += [f"{t},{10 * t},{t},1,5," for t in range(rows)]
    (run / "trials.csv").write_text("\n".join(lines) + "\n")
    if checkpoint:
        (run / "checkpoint.pt").write_bytes(b"")
    return run


def test_a_run_is_found_by_its_settings_not_its_command_line(tmp_path):
    """A directory an older version wrote (its tag's flags in another order, its config.json
    under older names, made on another device) is the planned run; a run of more trials is
    reused for fewer, not resumed to fewer; one of another setting is neither."""
    [run] = _plan("--trials", "3", "--", "--horizon", "4")
    old = {**run.config, "device": "cuda"}
    del old["planner"]["index_spread_weight"]  # added since, at the value older runs had
    old["model_config"]["inference_dtype"] = old["model_config"].pop("planning_dtype")
    tag = ["--env", "cartpole", "--horizon", "4", "--model", "ensemble", "--seed", "0",
           "--trials", "3", "--preset", "fast"]
    found = _on_disk(tmp_path / "a", "old", old, tag, 4)
    assert reuse.find_finished_run(tmp_path / "a", run.config, 3) == found
    assert reuse.find_finished_run(tmp_path / "a", run.config, 4) is None
    assert reuse.find_resumable_run(tmp_path / "a", run.config) == found

    longer = _on_disk(tmp_path / "b", "longer", {**run.config, "trials": 5}, tag, 6)
    assert reuse.find_finished_run(tmp_path / "b", run.config, 3) == longer
    _on_disk(tmp_path / "c", "cut", {**run.config, "trials": 5}, tag, 3)
    assert reuse.find_finished_run(tmp_path / "c", run.config, 3) is None
    assert reuse.find_resumable_run(tmp_path / "c", run.config) is None  # it would go on to 5

    other = {**run.config, "planner": {**run.config["planner"], "horizon": 5}}
    _on_disk(tmp_path / "d", "other", other, tag, 4)
    assert reuse.find_finished_run(tmp_path / "d", run.config, 3) is None
    assert reuse.find_resumable_run(tmp_path / "d", run.config) is None


def test_a_restart_removes_only_starts_killed_before_their_first_checkpoint(tmp_path):
    """Tagged directories of the run without a checkpoint go; its partial run, another run's
    start, and an untagged start (a launcher's own) stay."""
    [run, seed1] = _plan("--seeds", "0,1", "--trials", "3")
    stale = _on_disk(tmp_path, "stale", run.config, list(run.argv), 1, checkpoint=False)
    partial = _on_disk(tmp_path, "partial", run.config, list(run.argv), 2)
    other = _on_disk(tmp_path, "other", seed1.config, list(seed1.argv), 1, checkpoint=False)
    mine = _on_disk(tmp_path, "mine", run.config, list(run.argv), 1, checkpoint=False)
    (mine / COMPARE_ARGV).unlink()
    assert reuse.remove_stale_starts(tmp_path, run.config) == [stale]
    assert not stale.exists() and partial.is_dir() and other.is_dir() and mine.is_dir()


def test_a_reused_run_of_more_trials_is_tabled_over_the_trials_asked(tmp_path):
    """Runs of 2 trials: a reused run of 4 counts its first 2 in the table and the plot."""
    planned = _plan("--seeds", "0,1", "--trials", "2")
    dirs = [_on_disk(tmp_path / "runs", f"s{i}", run.config, list(run.argv), rows)
            for i, (run, rows) in enumerate(zip(planned, (3, 5)))]
    summary_md = plan.write_summary(tmp_path, list(zip(planned, dirs)))
    with (tmp_path / "summary.csv").open() as f:
        [row] = list(csv.DictReader(f))
    assert row["final_return_max"] == row["best_return_max"] == "20"  # trial 2's, not 4's
    assert row["wall_s_max"] == "2"
    assert "| ensemble | 2 | 20.0 (20.0–20.0) |" in summary_md.read_text()
    assert (tmp_path / "learning_curves.png").stat().st_size > 1000


def test_summary_csv_is_numbers_and_summary_md_says_its_spread(tmp_path):
    runs = []
    for seed, returns in enumerate(([-5, 100, 180, 150], [-5, 60, 120, 175])):
        run = tmp_path / f"s{seed}"
        run.mkdir()
        rows = ["trial,return,wall_s,train_s,plan_ms_per_step,eval_return"]
        rows += [f"{t},{ret},{10 * t + seed},1,{5 + seed},"
                 for t, ret in enumerate(returns)]
        (run / "trials.csv").write_text("\n".join(rows) + "\n")
        runs.append(run)
    summary.write_tables(tmp_path, [summary.summary_values("ensemble", runs, 170.0)])
    with (tmp_path / "summary.csv").open() as f:
        [row] = list(csv.DictReader(f))
    assert {k: v for k, v in row.items() if k.startswith(("best_return", "trials_to"))} == {
        "best_return_mean": "177.5", "best_return_std": "3.5355", "best_return_min": "175",
        "best_return_max": "180", "best_return_n": "2",
        "trials_to_170_mean": "2.5", "trials_to_170_std": "0.7071", "trials_to_170_min": "2",
        "trials_to_170_max": "3", "trials_to_170_n": "2"}
    assert row["best_eval_return_n"] == "0" and row["best_eval_return_mean"] == ""
    md = (tmp_path / "summary.md").read_text().splitlines()
    assert md[0] == ("Mean over seeds (min–max); summary.csv has each column's mean, std, min, "
                     "max and n. Target return: 170.")
    assert md[2].startswith("| model | seeds | best_return | final_return | trials_to_170 |")
    assert md[4] == ("| ensemble | 2 | 177.5 (175.0–180.0) | 162.5 (150.0–175.0) "
                     "| 2.5 (2.0–3.0), 2/2 reached | 25.5 (20.0–31.0) | 30.5 (30.0–31.0) "
                     "| 3.0 (3.0–3.0) | 5.5 (5.0–6.0) | – | – |")


def test_a_table_reads_the_first_trials_of_a_longer_run(tmp_path):
    """Over 2 trials, a run of 4 counts its trials 0-2: its best and final return are trial 2's."""
    run = tmp_path / "run"
    run.mkdir()
    rows = ["trial,return,wall_s,train_s,plan_ms_per_step,eval_return"]
    rows += [f"{t},{10 * t},{t},1,5," for t in range(5)]
    (run / "trials.csv").write_text("\n".join(rows) + "\n")
    row = summary.summary_values("ensemble", [run], 170.0, trials=2)
    assert row.metrics["best_return"] == row.metrics["final_return"] == [20.0]
    assert row.metrics["wall_s"] == [2.0] and row.metrics["train_s"] == [2.0]
    assert summary.summary_values("ensemble", [run], 170.0).metrics["final_return"] == [40.0]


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


def test_targets_come_from_the_task_registry_and_the_published_figures():
    # The target_return of each registered task that has one (pets_torch/tasks/__init__.py):
    # cartpole's 170 is the project's bar, mountain car's 1 is the goal's +100 paid at all;
    # the other PETS tasks' are their published figures (runs/data/published_pets.json). The
    # gymnasium variants (inverted_pendulum, *_gym) have none, so compare has no default there.
    assert plan.TARGETS == {"cartpole": 170.0, "reacher3d": -40.0, "pusher": -67.0,
                               "halfcheetah": 7000.0, "mountain_car": 1.0,
                               "mountain_car_tv": 1.0}


def test_the_target_is_not_scored_on_episodes_of_another_length(capsys):
    """Cartpole's 170 is a return over 200 steps: a comparison of 50-step episodes scores no
    run against it, and says why."""
    assert plan.task_target("cartpole", _plan()) == 170.0
    assert capsys.readouterr().err == ""
    assert plan.task_target("cartpole", _plan("--episode-length", "50")) == float("inf")
    assert capsys.readouterr().err == (
        "note: the target return 170 is for 200-step episodes; these are 50 steps, so no run "
        "is scored against it (give --target R)\n")


def test_compare_runs_a_custom_env_without_a_target_column(tmp_path, capsys):
    """``--env custom``: runs.custom's run; no target (give --target R), so no reach columns."""
    compare.main(["--env", "custom", "--models", "ensemble", "--seeds", "0", "--trials", "1",
                  "--threads", "1", "--out", str(tmp_path), "--", "--env-id", "Pendulum-v1",
                  "--reward", "runs.examples.pendulum:pendulum_reward", *TINY])
    table = capsys.readouterr().out
    assert "| model | seeds | best_return | final_return | wall_s |" in table
    assert "trials_to" not in table
    [run] = (tmp_path / "runs").iterdir()
    assert run.name == "custom_pendulum_v1-ensemble-tsinf-fast-pop20-h4-len10-ep1-s0"
    assert [r["trial"] for r in read_trials(run / "trials.csv")] == ["0", "1"]
