"""tools/plot_noisy_tv.py: the planning reward named from a config, the shares read from a
record, and a record without them refused."""
from __future__ import annotations

import json

import pytest

from tools.plot_noisy_tv import main, read, reward_of


def test_the_planning_reward_of_a_config():
    assert reward_of({"planner": {"epistemic_bonus": 0.0}}) == "none"
    assert reward_of({"planner": {"epistemic_bonus": 1.0, "bonus_kind": None}}) == "epistemic β=1"
    assert reward_of({"planner": {"epistemic_bonus": 10.0, "bonus_kind": "variance"}}) == \
        "variance β=10"


def _record(path, shares, rets):
    path.mkdir()
    (path / "config.json").write_text(json.dumps(
        {"model": "epinet", "seed": 3, "planner": {"epistemic_bonus": 1.0}}))
    lines = ["trial,env_steps,return,region_share"] + [
        f"{t},{999 * (t + 1)},{r},{s}" for t, (s, r) in enumerate(zip(shares, rets))]
    (path / "trials.csv").write_text("\n".join(lines) + "\n")
    return path


def test_a_record_s_shares_in_percent(tmp_path):
    rec = _record(tmp_path / "r", ["0.139", "0.05", ""], [-30.0, 95.0, -1.0])
    with pytest.raises(ValueError, match="no region_share in every row"):
        read(rec)
    rec = _record(tmp_path / "s", ["0.139", "0.05", "0"], [-30.0, 95.0, -1.0])
    model, reward, seed, shares, rets = read(rec)
    assert (model, reward, seed) == ("epinet", "epistemic β=1", 3)
    assert shares == pytest.approx([13.9, 5.0, 0.0]) and rets == [-30.0, 95.0, -1.0]
    out = main([str(tmp_path), "--match", "s", "--out", str(tmp_path / "f.png")])
    assert out.stat().st_size > 10_000
