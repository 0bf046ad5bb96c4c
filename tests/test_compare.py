"""The comparison command: its table and plot, and reuse of finished runs only when their
settings still match."""
import csv
import json

import pytest

from runs import compare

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
