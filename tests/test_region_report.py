"""The report's share of steps in a task's marked region (the noisy TV's band), and the labels
that keep a variance-bonus or terminal-value record apart from a plain bonus one."""
from __future__ import annotations

import csv

from runs import record
from runs.curate import render
from runs.curate.records import load_record
from runs.rundir.trials import TRIAL_COLUMNS
from test_record_report import fake_run


def _with_shares(run, shares):
    """``run``'s trials.csv with ``region_share`` set per MPC trial (trial 0 keeps 0.2)."""
    path = run / "trials.csv"
    rows = list(csv.DictReader(path.open()))
    for row, share in zip(rows, [0.2, *shares]):
        row["region_share"] = f"{share:g}"
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=TRIAL_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return run


def _recorded(run, tmp_path, git_repo):
    return load_record(record.record_run(run, tmp_path / "records", repo=git_repo))


def test_the_region_table_weighs_each_trial_by_its_steps(tmp_path, git_repo):
    variance = ("--epistemic-bonus", "10", "--bonus-kind", "variance")
    runs = [_recorded(_with_shares(fake_run(tmp_path, f"v{seed}", [-30.0, -5.0, -9.0, -12.0],
                                            env="mountain_car_tv", seed=seed, planned=3,
                                            extra_argv=variance), shares), tmp_path, git_repo)
            for seed, shares in ((0, [0.1, 0.3, 0.5]), (1, [0.0, 0.0, 0.9]))]
    plain = _recorded(_with_shares(fake_run(tmp_path, "p0", [-30.0, -0.3, -0.3, -0.3],
                                            env="mountain_car_tv", planned=3), [0.0, 0.0, 0.0]),
                      tmp_path, git_repo)
    lines = render._region_table([*runs, plain])
    # 200 steps a trial: seed 0 spends 30% of its MPC steps in the band, 50% in its last
    # trial; seed 1 30% and 90%
    assert "| ensemble, β=10 on the variance | 2 (0, 1) | 30.0 (30.0–30.0) | 70.0 (50.0–90.0) |" \
        in lines
    assert "| ensemble | 1 (0) | 0.0 | 0.0 |" in lines


def test_no_region_no_table(tmp_path, git_repo):
    run = _recorded(fake_run(tmp_path, "c0", [0.0, 100.0, 150.0], planned=2), tmp_path, git_repo)
    assert render._region_table([run]) == []


def test_labels_name_the_bonus_measure_and_the_terminal_value(tmp_path, git_repo):
    def label(name, *argv):
        return _recorded(fake_run(tmp_path, name, [-30.0, -1.0], env="mountain_car", planned=1,
                                  extra_argv=argv), tmp_path, git_repo).label

    assert label("a", "--epistemic-bonus", "1") == "ensemble, β=1"
    assert label("b", "--epistemic-bonus", "10", "--bonus-kind", "variance") == \
        "ensemble, β=10 on the variance"
    assert label("c", "--epistemic-bonus", "1", "--terminal-value") == \
        "ensemble, β=1, terminal value"
