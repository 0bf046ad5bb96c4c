"""``tools.replan_pairs``: per-run paired gains of ``runs.evaluate`` variants and their t
intervals, from the evaluation files."""
import json
import math
from pathlib import Path

import pytest

from tools import replan_pairs


def _file(tmp_path: Path, run: str, own: list[float], variant: list[float],
          ms: tuple[float, float] = (100.0, 110.0)) -> Path:
    path = tmp_path / f"{run}.json"
    path.write_text(json.dumps({"run_dir": f"docs/runs_in_progress/{run}", "results": [
        {"planner": "run", "returns": own, "ms_per_step": ms[0]},
        {"planner": "kappa=-1", "returns": variant, "ms_per_step": ms[1]}]}))
    return path


def test_gains_are_paired_per_run_and_the_interval_is_over_runs(tmp_path: Path) -> None:
    files = [_file(tmp_path, "pusher-ensemble-tsinf-fast-s0", [-80, -60], [-70, -60]),   # +5
             _file(tmp_path, "pusher-ensemble-tsinf-fast-s1", [-90, -100], [-95, -99]),  # -2
             _file(tmp_path, "pusher-epinet-tsinf-fast-s0", [-50, -70], [-40, -60])]     # +10
    replans = [replan_pairs.read_replan(f) for f in files]
    assert [r.model for r in replans] == ["ensemble", "ensemble", "epinet"]
    assert [replan_pairs.gain(r, "kappa=-1") for r in replans] == [5.0, -2.0, 10.0]
    rows = replan_pairs.table(replans).splitlines()[2:]
    assert len(rows) == 3  # ensemble, epinet, both
    ens = rows[0].split(" | ")
    # mean 1.5, sd sqrt(24.5), t(0.975, 1) = 12.706: half-width 12.706 * 4.95 / sqrt(2) = 44.5
    half = 12.7062 * math.sqrt(24.5) / math.sqrt(2)
    assert ens[3] == "+1.5" and ens[4] == f"[{1.5 - half:+.1f}, {1.5 + half:+.1f}]"
    assert ens[5] == "1 of 2" and ens[6] == "1.10 |"
    assert rows[1].split(" | ")[4] == "–"  # one run: no interval
    assert rows[2].split(" | ")[3:6] == ["+4.3", rows[2].split(" | ")[4], "2 of 3"]


def test_files_that_cannot_pair_are_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"run_dir": "x-ensemble", "results": [
        {"planner": "kappa=-1", "returns": [1.0], "ms_per_step": 1.0}]}))
    with pytest.raises(ValueError, match="no results of the run's own planner"):
        replan_pairs.read_replan(bad)
    uneven = _file(tmp_path, "a-ensemble-s0", [1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="different numbers of episodes"):
        replan_pairs.read_replan(uneven)
