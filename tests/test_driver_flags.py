"""The launcher flags that ``runs.compare`` and ``runs.sweep`` set for every run themselves
(:data:`runs.drive.plan.OWNED_FLAGS`): refused after ``--``, in any form argparse would take
them, before anything runs; and the tables' ``seeds`` column, which counts seeds, not runs."""
from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import pytest

from runs import compare, sweep
from runs.drive import summary
from runs.drive.plan import OWNED_FLAGS, owned_flag
from runs.launch.custom_launcher import custom_parser
from runs.launch.flags import flag_keywords, launcher_parser
from runs.launch.launchers import LAUNCHERS
from runs.launch.owners import CUSTOM_LAUNCHER
from usage import usage_error

DRIVERS = {"compare": (compare.main, "the comparison"), "sweep": (sweep.main, "the sweep")}

VALUES = {"--env": ["cartpole"], "--model": ["epinet"], "--seed": ["3"],
          "--epistemic-bonus": ["1"], "--eval-every": ["2"], "--preset": ["paper"],
          "--trials": ["2"], "--out": ["elsewhere"], "--threads": ["2"], "--resume": ["run"],
          "--no-progress": []}
"""A value each owned flag takes, other than its default (so a parse shows it was set)."""


def _refusal(driver: str, tmp_path: Path, capsys, *flags: str) -> str:
    """The one line with which ``driver`` refuses ``flags`` after ``--``; nothing was written."""
    main, _ = DRIVERS[driver]
    err = usage_error(main, ["--seeds", "0,1", "--out", str(tmp_path), "--", *flags], capsys)
    assert list(tmp_path.iterdir()) == []  # refused before any run, or its record, was written
    return err


@pytest.mark.parametrize("driver", DRIVERS)
def test_a_seed_after_dashdash_is_refused_not_run_for_every_seed(driver, tmp_path, capsys):
    """``--seeds 0,1 -- --seed 3`` would run seed 3 twice and call it two seeds."""
    _, tool = DRIVERS[driver]
    assert _refusal(driver, tmp_path, capsys, "--seed", "3") == (
        f"python -m runs.{driver}: error: '--seed' after -- is set by {tool} for every run; "
        "use --seeds")


@pytest.mark.parametrize("driver", DRIVERS)
@pytest.mark.parametrize("flags, flag, hint", [
    (["--se", "3"], "--seed", "use --seeds"),
    (["--se=3"], "--seed", "use --seeds"),
    (["--mod", "epinet"], "--model", "use --models"),
    (["--tr", "2"], "--trials", "use --trials"),
    (["--ou=x"], "--out", "use --out"),
    (["--res", "run"], "--resume", "run the same command again"),
    (["--no-p"], "--no-progress", "leave it out"),
    (["--epist", "1"], "--epistemic-bonus", "use --epistemic-bonus"),
])
def test_an_abbreviation_of_an_owned_flag_is_refused(driver, tmp_path, capsys, flags, flag, hint):
    _, tool = DRIVERS[driver]
    name = flags[0].split("=")[0]
    err = _refusal(driver, tmp_path, capsys, "--horizon", "5", *flags)
    assert err.startswith(f"python -m runs.{driver}: error: '{name}' after -- abbreviates "
                          f"{flag}, which is set by {tool} for every run; {hint}"), err


@pytest.mark.parametrize("driver", DRIVERS)
@pytest.mark.parametrize("flag", OWNED_FLAGS)
def test_every_owned_flag_is_refused_and_named(driver, tmp_path, capsys, flag):
    err = _refusal(driver, tmp_path, capsys, flag, *VALUES[flag])
    assert err.startswith(f"python -m runs.{driver}: error: '{flag}' after -- is set by"), err
    if VALUES[flag]:
        assert f"'{flag}' after --" in _refusal(driver, tmp_path, capsys,
                                                f"{flag}={VALUES[flag][0]}")


@pytest.mark.parametrize("flag, compare_hint, sweep_hint", [
    ("--env", "use --env", "use --envs"),
    ("--threads", "use --threads", "use --cpus-per-run"),
])
def test_each_driver_names_its_own_option(tmp_path, capsys, flag, compare_hint, sweep_hint):
    assert _refusal("compare", tmp_path, capsys, flag, *VALUES[flag]).endswith(compare_hint)
    assert sweep_hint in _refusal("sweep", tmp_path, capsys, flag, *VALUES[flag])


def _sets(parser, flag: str, token: str) -> bool:
    """Whether the launcher ``parser`` takes ``token`` (with a value of ``flag``'s) for
    ``flag``."""
    [action] = [a for a in parser._actions if flag in a.option_strings]
    value = [action.choices[0]] if flag == "--env" else VALUES[flag]
    unset = object()
    parser.set_defaults(**{action.dest: unset})
    with contextlib.redirect_stderr(io.StringIO()):
        try:
            args = parser.parse_args([token, *value])
        except SystemExit:  # ambiguous: the launcher refuses it itself
            return False
    return getattr(args, action.dest) is not unset


def test_what_counts_as_an_owned_flag_is_what_the_launchers_take_for_one():
    """Every prefix of every owned flag: refused exactly when a launcher's argparse would set
    the flag from it (in the custom launcher, with its own flags, some are ambiguous)."""
    parsers = [launcher_parser(l) for l in LAUNCHERS.values()]
    custom = custom_parser(CUSTOM_LAUNCHER)
    assert _sets(custom, "--seed", "--se") and not _sets(custom, "--env", "--en")  # ambiguous
    for flag in OWNED_FLAGS:
        for end in range(3, len(flag) + 1):
            token = flag[:end]
            sets = {_sets(p, flag, token) for p in parsers}
            assert sets == {owned_flag(token) == flag}, token
            if _sets(custom, flag, token):
                assert owned_flag(token) == flag, token
    assert all(owned_flag(name) is None for name in flag_keywords() if name not in OWNED_FLAGS)
    for token in ("--env-id", "--env-kwargs", "--e", "--ep", "--dev", "--", "-s", "3"):
        assert owned_flag(token) is None, token


@pytest.mark.parametrize("driver", DRIVERS)
def test_an_ambiguous_abbreviation_is_the_launchers_error(driver, tmp_path, capsys):
    err = _refusal(driver, tmp_path, capsys, "--e", "3")
    assert err.startswith("python -m runs.cartpole: error: ambiguous option: --e could match"), err


@pytest.mark.parametrize("driver", DRIVERS)
@pytest.mark.parametrize("flags, first, second", [
    (["--epistemic-bonus", "0.5,0.50"], "β=0.5 s0", "β=0.50 s0"),
    (["--seeds", "0,00"], "β=0 s0", "β=0 s00"),
])
def test_two_runs_of_equal_settings_are_refused(driver, tmp_path, capsys, flags, first, second):
    """Typed apart, planned alike: one run, which the table would count twice."""
    main, _ = DRIVERS[driver]
    err = usage_error(main, ["--seeds", "0", *flags, "--out", str(tmp_path)], capsys)
    assert err == (f"python -m runs.{driver}: error: cartpole ensemble {first} and cartpole "
                   f"ensemble {second} are the same run (equal settings)")
    assert list(tmp_path.iterdir()) == []


def test_compare_refuses_a_seed_listed_twice(tmp_path, capsys):
    err = usage_error(compare.main, ["--seeds", "0,1,0", "--out", str(tmp_path)], capsys)
    assert err == "python -m runs.compare: error: --seeds lists '0' twice"
    assert list(tmp_path.iterdir()) == []


def test_the_sweeps_help_names_custom_among_the_envs():
    [envs] = [a for a in sweep.build_parser()._actions if "--envs" in a.option_strings]
    assert "custom" in envs.help.split("(default")[0]
    assert "--env-id" in envs.help and "--reward" in envs.help


def _run(root: Path, name: str, seed: int | None, returns: list[float]) -> Path:
    run = root / name
    run.mkdir()
    rows = ["trial,return,wall_s,train_s,plan_ms_per_step,eval_return"]
    rows += [f"{t},{ret},{10 * t},1,5," for t, ret in enumerate(returns)]
    (run / "trials.csv").write_text("\n".join(rows) + "\n")
    if seed is not None:
        (run / "config.json").write_text(json.dumps({"task": "cartpole", "seed": seed}))
    return run


def test_the_seeds_column_counts_distinct_seeds_not_runs(tmp_path):
    twice = [_run(tmp_path, "a", 3, [0, 100, 180]), _run(tmp_path, "b", 3, [0, 90, 175])]
    two = [twice[0], _run(tmp_path, "c", 4, [0, 50, 60])]
    unknown = [_run(tmp_path, "d", None, [0, 1, 2]), _run(tmp_path, "e", None, [0, 3, 4])]
    row = summary.summary_values("ensemble", twice, 170.0)
    assert row.seeds == 1 and row.runs == 2
    assert row.cells()["seeds"] == "1"
    assert row.cells()["trials_to_170"] == "2.0 (2.0–2.0), 2/2 reached"  # of the runs
    assert summary.summary_values("ensemble", two, 170.0).seeds == 2
    assert summary.summary_values("ensemble", unknown, 170.0).seeds == 2  # no config: one each
    summary.write_tables(tmp_path, [row])
    with (tmp_path / "summary.csv").open() as f:
        [written] = list(csv.DictReader(f))
    assert written["seeds"] == "1" and written["best_return_n"] == "2"
    assert (tmp_path / "summary.md").read_text().splitlines()[4].startswith("| ensemble | 1 |")
