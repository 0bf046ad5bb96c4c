"""A record is data from outside: the one reader of ``trials.csv`` and the report refuse, in one
line naming the record and the row, what would otherwise move a headline number or end in a
traceback. Each case is made on a copy of the repository's own pusher records."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from runs import record
from runs.curate import headline, scores
from runs.curate.records import load_published, load_record, load_records
from runs.rundir.errors import RunFileError
from runs.rundir.trials import read_trials

REPO = Path(__file__).resolve().parents[1]
PUSHER = REPO / "docs" / "results" / "pusher"
S0 = "pusher-ensemble-tsinf-fast-bp0.002-s0"
S2 = "pusher-ensemble-tsinf-fast-s2"


@pytest.fixture
def records(tmp_path) -> Path:
    """A copy of the pusher ensemble's three headline records."""
    root = tmp_path / "results"
    for name in (S0, "pusher-ensemble-tsinf-fast-bp0.002-s1", S2):
        shutil.copytree(PUSHER / name, root / "pusher" / name)
    return root


def _lines(root: Path, name: str = S0) -> tuple[Path, list[str]]:
    path = root / "pusher" / name / "trials.csv"
    return path, path.read_text().splitlines(keepends=True)


def _set_return(line: str, value: str) -> str:
    fields = line.split(",")
    fields[2] = value  # trial, env_steps, return, ...
    return ",".join(fields)


def _refused(root: Path, match: str) -> str:
    with pytest.raises(record.RecordError, match=match) as err:
        load_records(root)
    message = str(err.value)
    assert "\n" not in message and "trials.csv" in message
    return message


@pytest.mark.parametrize("trial", [1, 50, 95])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_a_return_that_is_not_finite_is_refused_wherever_it_is(records, trial, value):
    path, lines = _lines(records)
    lines[trial + 1] = _set_return(lines[trial + 1], value)
    path.write_text("".join(lines))
    message = _refused(records, "not a finite number")
    assert f"line {trial + 2} " in message and S0 in message


def test_a_row_written_twice_is_refused(records):
    path, lines = _lines(records)
    better = _set_return(lines[41], "-40.0")  # trial 40 again, better than the best
    path.write_text("".join([*lines[:42], better, *lines[42:]]))
    _refused(records, "line 43 is not the row of trial 41 .trial 40.")


def test_a_missing_trial_is_refused(records):
    path, lines = _lines(records)
    path.write_text("".join([*lines[:31], *lines[32:]]))
    _refused(records, "line 32 is not the row of trial 30 .trial 31.")


def test_a_record_holding_another_seeds_trials_is_refused(records):
    fake = records / "pusher" / "pusher-ensemble-tsinf-fast-s3"
    shutil.copytree(records / "pusher" / S2, fake)
    config = json.loads((fake / "config.json").read_text())
    config["seed"] = 3
    (fake / "config.json").write_text(json.dumps(config))
    message = _refused(records, "its returns are those of")
    assert "seed 2" in message and "seed 3" in message


@pytest.mark.parametrize("keep", [50, 95])
def test_fewer_rows_than_run_json_claims_are_refused(records, keep):
    path, lines = _lines(records)
    path.write_text("".join(lines[: keep + 2]))  # header, trials 0..keep
    _refused(records, f"holds trials 0-{keep}, but run.json says 100 MPC trials")


def test_a_row_cut_after_its_return_is_refused(records):
    path, lines = _lines(records)
    cut = ",".join(lines[61].split(",")[:3]) + "\n"
    path.write_text("".join([*lines[:61], cut, *lines[62:]]))
    _refused(records, "line 62 is not the row of trial 60 .3 fields where the header has")


def test_a_last_row_cut_without_its_newline_is_refused(records):
    path, lines = _lines(records)
    path.write_text("".join(lines)[:-5])
    _refused(records, "cut short")


def test_the_reader_refuses_a_file_that_is_not_a_trial_log(tmp_path):
    path = tmp_path / "trials.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(RunFileError, match="not a trial log"):
        read_trials(path)
    path.write_text("trial,return\n0,-3.5\n1,\n")
    with pytest.raises(RunFileError, match="line 3 .*no return"):
        read_trials(path)


def test_the_repositorys_records_all_pass_the_checks():
    assert len(load_records(REPO / "docs" / "results")) > 100


def test_the_last_ten_window_is_capped_at_the_headlines_trials():
    # a 100-trial record read at 30 trials: the last-10 mean is of trials 21-30, not 91-100
    r = load_record(PUSHER / S0)
    wanted = [ret for t, ret in zip(r.trial, r.returns) if 21 <= t <= 30]
    assert scores.last_mean(r, 30) == pytest.approx(sum(wanted) / 10)
    assert scores.last_mean(r, 30) != pytest.approx(scores.last_mean(r, 100))


def test_the_headline_reads_every_statistic_within_its_trials(records):
    recs = load_records(records)
    h = scores.headline(headline.select(recs), load_published())
    row = next(r for r in h.rows if r.model == "ensemble")
    assert row.trials == headline.HEADLINE_TRIALS["pusher"]
    expected = [scores.last_mean(r, row.trials) for r in recs]
    assert row.last is not None and row.last.point == pytest.approx(sum(expected) / 3)
    assert row.best is not None and row.best.lo is not None  # three seeds: a t-interval
