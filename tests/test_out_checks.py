"""Every command that takes ``--out`` checks it can write there before any work: one line naming
the value, exit code 2 (:func:`runs.argtypes.cannot_write`)."""
from __future__ import annotations

from pathlib import Path

import pytest

from runs import evaluate, quality, report, rollouts, video
from runs.argtypes import cannot_write
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from tools import gpu_check, plot_noisy_tv
from usage import usage_error


@pytest.fixture
def blocked(tmp_path) -> Path:
    """A plain file: nothing can be written below it (as root too, unlike a read-only mode)."""
    path = tmp_path / "a_file"
    path.write_text("")
    return path


def test_cannot_write_says_why_and_leaves_nothing_behind(tmp_path, blocked):
    assert cannot_write(tmp_path / "new" / "deeper" / "x.gif") is None  # made where missing
    assert cannot_write(tmp_path / "new" / "deeper", "dir") is None
    assert cannot_write(blocked / "x.gif") == f"{blocked} is not a directory"
    assert cannot_write(blocked, "dir") == "a file of that name is in the way"
    assert cannot_write(tmp_path) == "it is a directory"
    assert cannot_write(blocked) is None  # an existing file is replaced
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.parametrize("main, argv", [
    (video.main, ["RUN_DIR", "--out", "{out}/episode.gif"]),
    (evaluate.main, ["RUN_DIR", "--out", "{out}/eval.json"]),
    (quality.main, ["RUN_DIR", "--trials", "1", "--out", "{out}/quality"]),
    (rollouts.main, ["RUN_DIR", "--trial", "1", "--out", "{out}/rollouts"]),
    (plot_noisy_tv.main, ["RECORDS", "--out", "{out}/tv.png"]),
], ids=["video", "evaluate", "quality", "rollouts", "plot_noisy_tv"])
def test_a_tool_refuses_an_out_it_cannot_write_before_reading_anything(main, argv, blocked,
                                                                      capsys):
    """Refused right after parsing: before the run directory (which does not exist here) is
    read."""
    given = [a.replace("{out}", str(blocked)) for a in argv]
    out = given[given.index("--out") + 1]
    line = usage_error(main, given, capsys)
    assert line.endswith(f": error: --out {out}: cannot write there ({blocked} is not a "
                         "directory)"), line


def test_report_and_gpu_check_refuse_an_out_they_cannot_write(blocked, capsys):
    line = usage_error(report.main, ["--records", str(blocked.parent), "--out",
                                     str(blocked / "r.md")], capsys)
    assert line == (f"python -m runs.report: error: --out {blocked / 'r.md'}: cannot write "
                    f"there ({blocked} is not a directory)")
    line = usage_error(gpu_check.main, ["--out", str(blocked / "g.md"), "--parts", "bench"],
                       capsys)
    assert line == (f"python -m tools.gpu_check: error: --out {blocked / 'g.md'}: cannot write "
                    f"there ({blocked} is not a directory)")


def test_a_launcher_refuses_an_out_it_cannot_write_before_any_trial(blocked, capsys):
    line = usage_error(lambda argv: runner.main(LAUNCHERS["cartpole"], argv),
                       ["--trials", "1", "--no-progress", "--out", str(blocked / "runs")], capsys)
    assert line == (f"python -m runs.cartpole: error: --out {blocked / 'runs'}: cannot write a "
                    "run directory there (Not a directory)")


def test_tool_parser_checks_its_outs_default_included(blocked, capsys):
    from runs.argtypes import ToolParser

    p = ToolParser(prog="python -m runs.example")
    p.add_out("--out", kind="dir", default=blocked)
    with pytest.raises(SystemExit) as stop:
        p.parse_args([])
    assert stop.value.code == 2
    assert capsys.readouterr().err == (f"python -m runs.example: error: --out {blocked}: cannot "
                                       "write there (a file of that name is in the way)\n")
    assert p.parse_args(["--out", str(blocked.parent / "fresh")]).out == blocked.parent / "fresh"


def test_write_out_turns_a_failed_write_into_one_line(blocked, capsys):
    from runs.argtypes import write_out

    with pytest.raises(SystemExit) as stop:
        write_out("python -m runs.example", blocked, lambda: (blocked / "x.json").write_text("{}"))
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"python -m runs.example: error: --out {blocked}: cannot write there (")
    assert err.count("\n") == 1
