"""The headline: which records it pools (none but full-length runs at today's preset, one per
seed), its interval estimates against the values ``rliable`` gives on fixed numbers, and what
``runs.report`` says it changed."""
from __future__ import annotations

import json

import numpy as np
import pytest
from rliable import metrics

from runs import record, report
from runs.curate import headline, scores, stats
from runs.curate.records import Published, load_published, load_records
from test_record_report import fake_run

TODAY = ("--optimizer", "icem")  # cartpole's preset plans with iCEM; fake_run says CEM unless told


@pytest.fixture(autouse=True)
def fewer_replications(monkeypatch):
    """Fewer bootstrap draws than a report makes: the comparison with rliable draws as many."""
    monkeypatch.setattr(stats, "REPS", 1000)
    monkeypatch.setattr(stats, "POI_REPS", 200)


def _t_ci(values: list[float]) -> tuple[float, float]:
    """The Student-t 95% interval of the mean, by SciPy's own routine."""
    from scipy import stats as sps

    lo, hi = sps.t.interval(0.95, len(values) - 1, loc=np.mean(values), scale=sps.sem(values))
    return float(lo), float(hi)


def test_the_mean_interval_is_scipys_t_interval_on_fixed_numbers():
    values = [179.7, 180.1, 179.9, 180.5, 178.2]
    e = stats.mean_interval(values)
    assert e.point == pytest.approx(179.68) and e.n == 5
    assert (e.lo, e.hi) == pytest.approx(_t_ci(values))


def test_an_interval_is_the_same_each_time_and_leaves_numpys_draws_alone():
    np.random.seed(123)
    expected = np.random.rand()
    np.random.seed(123)
    a = stats.aggregate({"a": [0.0, 1.0, 2.0], "b": [1.0, 2.0, 4.0]})
    assert np.random.rand() == expected  # the global generator's state came back
    assert stats.aggregate({"a": [0.0, 1.0, 2.0], "b": [1.0, 2.0, 4.0]}) == a


def test_one_run_gets_no_interval():
    assert stats.mean_interval([2.0]) == stats.Estimate(2.0, None, None, 1)
    assert stats.mean_interval([2.0]).text() == "2.0"
    assert stats.Estimate(2.0, 1.0, 3.25, 3).text() == "2.0 [1.0, 3.2]"


def test_the_paired_difference_uses_only_common_seeds():
    e = stats.paired_difference({0: 5.0, 1: 7.0, 2: 9.0, 3: 100.0}, {0: 4.0, 1: 5.0, 2: 6.0})
    assert e.point == pytest.approx(2.0) and e.n == 3  # differences 1, 2, 3; seed 3 unpaired
    assert (e.lo, e.hi) == pytest.approx(_t_ci([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="no seed in common"):
        stats.paired_difference({0: 1.0}, {1: 1.0})


def test_aggregate_mean_and_iqm_on_fixed_numbers():
    a = stats.aggregate({"a": [0.0, 1.0, 2.0, 3.0], "b": [10.0, 20.0, 30.0, 40.0, 50.0]})
    assert a.tasks == ("a", "b")
    assert a.mean.point == pytest.approx((1.5 + 30.0) / 2)  # mean of the per-task means
    pooled = np.array([0.0, 1.0, 2.0, 3.0, 10.0, 20.0, 30.0, 40.0, 50.0])
    assert a.iqm.point == pytest.approx(metrics.aggregate_iqm(pooled))
    assert a.iqm.point == pytest.approx(np.mean([2.0, 3.0, 10.0, 20.0, 30.0]))  # 25% cut off
    assert a.mean.lo < a.mean.point < a.mean.hi and a.mean.n == 9


def test_probability_of_improvement_on_fixed_numbers():
    always = stats.probability_of_improvement({"t": [5.0, 6.0, 7.0]}, {"t": [1.0, 2.0, 3.0]})
    assert always.point == pytest.approx(1.0)
    # 1 beats none, 3 beats 2 of 3, 5 beats all: (0 + 2 + 3) / 9 against 2, 4, 4
    some = stats.probability_of_improvement({"t": [1.0, 3.0, 5.0]}, {"t": [2.0, 2.0, 4.0]})
    assert some.point == pytest.approx(5 / 9)
    assert some.point == pytest.approx(metrics.probability_of_improvement(
        np.array([[1.0], [3.0], [5.0]]), np.array([[2.0], [2.0], [4.0]])))
    assert 0.0 <= some.lo <= some.point <= some.hi <= 1.0


@pytest.mark.parametrize("lo, hi, word", [
    (1.5, 3.0, "ahead"), (-3.0, -1.5, "behind"), (-0.5, 0.9, "level"),
    (-0.5, 1.5, "inconclusive"), (-1.5, 0.5, "inconclusive")])
def test_verdict_words_from_the_interval_and_the_margin(lo, hi, word):
    assert scores.verdict(stats.Estimate(0.0, lo, hi, 3), margin=1.0) == word


def test_a_verdict_without_an_interval_is_inconclusive_with_its_n():
    assert scores.verdict(stats.Estimate(5.0, None, None, 1), 1.0) == "inconclusive (n = 1)"


def test_a_reading_precision_widens_the_interval_before_the_verdict():
    inside = stats.Estimate(0.0, -0.5, 0.5, 3)
    assert scores.verdict(inside, margin=1.0) == "level"
    assert scores.verdict(inside, margin=1.0, slack=0.6) == "inconclusive"
    assert scores.verdict(stats.Estimate(3.0, 2.0, 4.0, 3), 1.0, slack=0.9) == "ahead"
    assert scores.verdict(stats.Estimate(3.0, 2.0, 4.0, 3), 1.0, slack=1.1) == "inconclusive"


# The pooling rule -----------------------------------------------------------------------------

def _returns(seed: int, trials: int = 15) -> list[float]:
    """A learning curve whose best within 15 trials is 170 + seed (trial 0: random actions)."""
    rets = [-5.0] + [10.0 * t for t in range(1, trials + 1)]
    rets[min(trials, 14)] = 170.0 + seed
    return rets


@pytest.fixture
def headline_records(tmp_path, git_repo):
    """Epinet and ensemble records of cartpole seeds 0-2, 15 trials at today's preset."""
    dest = tmp_path / "docs" / "results"
    for model in ("ensemble", "epinet"):
        for seed in range(3):
            run = fake_run(tmp_path / "runs", f"cartpole-{model}-s{seed}", _returns(seed),
                           model=model, seed=seed, planned=15, extra_argv=TODAY)
            record.record_run(run, dest, repo=git_repo)
    return dest


def _report(dest, tmp_path):
    out = tmp_path / "docs" / "results.md"
    return report.write_report(dest, out, readme=None), out.read_text()


def _headline_rows(md: str) -> list[str]:
    top = md.split("## Headline")[1].split("Paired differences")[0]
    return [line for line in top.splitlines() if line.startswith("| cartpole")]


def test_a_short_or_second_record_of_a_seed_never_moves_the_headline(headline_records,
                                                                      tmp_path, git_repo):
    first, md = _report(headline_records, tmp_path)
    rows = _headline_rows(md)
    assert rows[1].startswith("| cartpole | epinet | 171.0 [168.5, 173.5] |")  # ± t(0.975, 2) / √3
    assert "| 3 (0, 1, 2) | 15 | 180 in 15 trials |" in rows[1]
    # what a new user did: a 2-trial run of seed 0 at the default preset, recorded
    short = fake_run(tmp_path / "more", "cartpole-epinet-short", [-5.0, 20.0, 30.0],
                     model="epinet", seed=0, planned=2, extra_argv=TODAY)
    record.record_run(short, headline_records, repo=git_repo, name="cartpole-epinet-short-s0")
    # a second full-length record of seed 0, luckier
    again = fake_run(tmp_path / "more", "cartpole-epinet-again", [-5.0] + [199.0] * 15,
                     model="epinet", seed=0, planned=15, extra_argv=TODAY)
    record.record_run(again, headline_records, repo=git_repo, name="cartpole-epinet-x-s0")
    # and a run at another population
    other = fake_run(tmp_path / "more", "cartpole-epinet-pop", [-6.0] + [199.0] * 15,
                     model="epinet", seed=3, planned=15, extra_argv=(*TODAY, "--population", "50"))
    record.record_run(other, headline_records, repo=git_repo)
    second, md = _report(headline_records, tmp_path)
    assert _headline_rows(md) == rows
    assert second.changes == ("headline unchanged",)
    archive = md.split("## Archive")[1]
    assert "| cartpole-epinet-short-s0 | 2 of the headline's 15 trials |" in archive
    assert ("| cartpole-epinet-x-s0 | a second record of seed 0 (the headline keeps "
            "cartpole-epinet-tsinf-icem-fast-s0) |") in archive
    assert "settings other than today's preset: population 100 -> 50" in archive


def test_the_report_says_what_it_changed(headline_records, tmp_path, git_repo):
    first, _ = _report(headline_records, tmp_path)
    assert first.changes == ("headline written for the first time",)
    run = fake_run(tmp_path / "more", "cartpole-epinet-s3", _returns(3), model="epinet", seed=3,
                   planned=15, extra_argv=TODAY)
    record.record_run(run, headline_records, repo=git_repo)
    second, _ = _report(headline_records, tmp_path)
    kept = json.loads((headline_records / "headline.json").read_text())
    assert kept["cartpole/epinet"]["records"][-1] == "cartpole-epinet-tsinf-icem-fast-s3"
    (line,) = second.changes
    assert line.startswith(
        "headline cartpole/epinet: best 171.0 [168.5, 173.5] -> 171.5 [169.4, 173.6]")
    assert line.endswith("records added: cartpole-epinet-tsinf-icem-fast-s3")


def test_headline_statistics_on_hand_worked_records(headline_records):
    sel = headline.select(load_records(headline_records))
    assert [r.seed for r in sel.rows["cartpole", "epinet"]] == [0, 1, 2] and not sel.archive
    top = scores.headline(sel, load_published())
    ens, epi = top.rows
    assert (ens.model, epi.model) == ("ensemble", "epinet")
    assert ens.best.point == pytest.approx(171.0)  # 170, 171, 172
    # last 10 trials (6..15): 60..150 but 170 + seed at trial 14: (60+...+130 + 170+s + 150)/10
    assert ens.last.point == pytest.approx((sum(range(60, 140, 10)) + 171.0 + 150.0) / 10)
    assert epi.diff.point == 0.0 and epi.word == "level" and epi.against == "ensemble"
    assert ens.against == "published" and ens.diff.point == pytest.approx(-9.0)
    assert ens.word == "level"  # within 18 of 180 all through its interval
    (d,) = top.differences
    assert d.seeds == (0, 1, 2) and d.best.point == 0.0
    random = -5.0
    norm = (171.0 - random) / (180.0 - random)
    assert top.aggregates["epinet"].mean.point == pytest.approx(norm)
    assert top.improvement.point == pytest.approx(0.5)  # the same scores: neither beats


def test_a_run_short_of_the_headline_trials_cannot_be_scored_there():
    with pytest.raises(KeyError):
        headline.HEADLINE_TRIALS["custom_pendulum_v1"]
    assert set(headline.HEADLINE_TRIALS) <= set(load_published()) and isinstance(
        load_published()["cartpole"], Published)
