"""The walk a launcher's settings make through runs/ before the loop (tools/settings_walk.py):
down the layers, without going back to a room they had finished with more than a few times."""
from __future__ import annotations

import pytest

from tools.settings_walk import Walk, floor, main


def test_floors_follow_the_layering():
    assert [floor(m) for m in ("runs.rundir.atomic", "runs.argtypes", "runs.launch.settings",
                               "runs.inspect.run_model", "runs.curate.records", "runs.record",
                               "runs.cartpole")] == [0, 0, 1, 2, 3, 9, 9]


def test_a_run_s_settings_walk_down_without_climbing_back(capsys):
    w = main([])  # a tiny cartpole run, stopped where the runner calls the PETS loop
    assert isinstance(w, Walk)
    assert w.stays[:3] == ("runs.cartpole", "runs.launch.runner", "runs.launch.settings")
    assert w.climbs == ()
    # 11 when this was written (from 37): a new return means the runner or the settings went
    # back for something they could have taken the first time
    assert len(w.returns) <= 11, w.returns
    # every run-directory step comes after every step of the settings
    last_settings = max(i for i, m in enumerate(w.stays) if m == "runs.launch.settings")
    first_rundir = min(i for i, m in enumerate(w.stays) if m.startswith("runs.rundir.atomic"))
    assert last_settings < first_rundir
    assert "0 climbs back up" in capsys.readouterr().out


def test_down_to_cem_the_walk_passes_the_first_trial_s_hooks(capsys):
    """``--to cem``: on through the random trial and the first fit to the first plan; the
    loop's calls back into the runner (a trial's row, its checkpoint) are the only new rooms."""
    to_loop = main([])
    w = main(["--to", "cem"])
    assert w.stays[:len(to_loop.stays)] == to_loop.stays
    after = w.stays[len(to_loop.stays):]
    assert {"runs.rundir.trials", "runs.rundir.checkpoint"} <= set(after)
    assert w.climbs == ()
    # 14 when this was written: the trial's row and its checkpoint both write through
    # runs.rundir.atomic, which the run directory's start had used
    assert len(w.returns) <= 14, w.returns
    capsys.readouterr()


def test_an_unknown_stop_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--to", "mpc"])
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "python -m tools.settings_walk: error: argument --to: invalid choice: 'mpc' (choose "
        "from 'loop', 'cem')")


def test_the_walk_leaves_no_run_directory_behind(tmp_path, monkeypatch, capsys):
    """With flags of one's own (``--out`` among them) too: the run directory the runner makes
    before the loop goes into a temporary folder."""
    monkeypatch.chdir(tmp_path)
    main(["--trials", "1", "--no-progress", "--no-tensorboard", "--seed", "3"])
    main(["--trials", "1", "--no-progress", "--no-tensorboard", "--out", "mine"])
    assert list(tmp_path.iterdir()) == []
    assert "0 climbs back up" in capsys.readouterr().out
