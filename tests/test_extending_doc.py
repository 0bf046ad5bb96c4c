"""docs/extending.md against the code: its example runs (on tiny settings) and its tables and
names are the code's, so the guide cannot drift from what it describes."""
from __future__ import annotations

import dataclasses
import math
import re
import warnings
from pathlib import Path

import pytest
import torch

from pets_torch.dynamics import DynamicsModel
from pets_torch.tasks import TaskEntry
from runs import api
from runs.examples.pendulum import pendulum_reward
from runs.launch.models import ModelEntry

ROOT = Path(__file__).resolve().parent.parent
DOC = (ROOT / "docs" / "extending.md").read_text()


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC, flags=re.S)


def _section(heading: str) -> str:
    """The text under ``heading`` up to the next heading of the same or a higher level."""
    level = heading.split(" ", 1)[0]
    start = DOC.index(heading + "\n")
    rest = DOC[start + len(heading):]
    ends = [m.start() for m in re.finditer(rf"^#{{1,{len(level)}}} ", rest, flags=re.M)]
    return rest[:ends[0]] if ends else rest


def _table_keys(text: str) -> list[str]:
    """The first column of every table row in ``text`` (header and rule rows left out), its
    backticked name up to any ``(``."""
    rows = [line.split("|")[1].strip() for line in text.splitlines() if line.startswith("| `")]
    return [re.match(r"`([a-z_]+)", row).group(1) for row in rows]  # type: ignore[union-attr]


TINY = dict(trials=2, episode_length=10, threads=1)
TINY_PLANNER = dict(population=10, particles=5, horizon=3)


def test_the_own_env_example_runs_as_written(monkeypatch, capsys):
    reward_block, run_block = _python_blocks()[:2]
    scope: dict = {}
    exec(reward_block, scope)  # the guide's own text
    gen = torch.Generator().manual_seed(0)
    th = torch.rand(300, generator=gen) * 2 * math.pi - math.pi
    obs = torch.stack([th.cos(), th.sin(), torch.randn(300, generator=gen) * 4], 1)
    act = torch.randn(300, 1, generator=gen) * 3
    assert torch.equal(scope["reward"](obs, act, obs), pendulum_reward(obs, act, obs))
    done = scope["termination"](obs, act, obs)
    assert done.dtype == torch.bool and done.shape == (300,) and not done.any()

    real_run = api.run

    def tiny_run(env, reward_fn, **kwargs):
        """The guide's call with its sizes cut down: its keys still go through the checks."""
        kwargs.update(TINY)
        kwargs["planner"] = {**kwargs.get("planner", {}), **TINY_PLANNER}
        kwargs["training"] = {**kwargs.get("training", {}), "epochs": 1}
        return real_run(env, reward_fn, **kwargs)

    monkeypatch.setattr(api, "run", tiny_run)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        exec(run_block, scope)
    assert not [w for w in seen if "reward" in str(w.message)]  # it is the env's reward
    lines = [line.split() for line in capsys.readouterr().out.splitlines()]
    assert [(int(t), int(steps)) for t, steps, _ in lines] == [(0, 10), (1, 20), (2, 30)]
    # a step costs at most pi^2 + 0.1 * 8^2 + 0.001 * 2^2 = 16.27
    assert all(-162.8 <= float(ret) <= 0 for *_, ret in lines)


def test_the_api_keys_the_guide_lists_are_the_api_s():
    text = _section("## Your own env: no code in this repository")
    listed = text[text.index("`planner` and `training` keys"):].split("\n\n", 1)[0]
    planner, training = listed.split(": ", 1)[1].split(";", 1)
    assert set(re.findall(r"`([a-z_]+)`", planner)) == set(api.PLANNER_KEYS)
    assert set(re.findall(r"`([a-z_]+)`", training.split(".", 1)[0])) == set(api.TRAINING_KEYS)


def test_the_registry_tables_name_every_field():
    task_table = _table_keys(
        _section("### 3. One entry in the task registry: `pets_torch/tasks/__init__.py`"))
    assert task_table == [f.name for f in dataclasses.fields(TaskEntry)]
    model_table = _table_keys(
        _section("### 2. One entry in the model registry (`runs/launch/models.py`)"))
    assert model_table == [f.name for f in dataclasses.fields(ModelEntry)]  # after the key row


def test_the_protocol_table_names_every_member():
    text = _section("### 1. Implement the `DynamicsModel` protocol (`pets_torch/dynamics.py`)")
    cells = [line.split("|")[1] for line in text.splitlines() if line.startswith("| `")]
    named = {name for cell in cells for name in re.findall(r"`([a-z_]+)", cell)}
    members = {name for name in vars(DynamicsModel) if not name.startswith("_")}
    assert named == members | set(DynamicsModel.__annotations__)


@pytest.mark.parametrize("name", sorted(set(re.findall(r"`(test_[a-z0-9_]+)`", DOC))))
def test_every_test_the_guide_names_exists(name: str):
    defined = "".join(p.read_text() for p in (ROOT / "tests").glob("test_*.py"))
    assert f"def {name}(" in defined


FILES = r"`((?:runs|pets_torch|bridge|epinet_jax|tests)/[\w/.<>]+\.py)`"


@pytest.mark.parametrize("path", sorted(set(re.findall(FILES, DOC))))
def test_every_file_the_guide_names_exists(path: str):
    if "<" in path:  # a pattern such as pets_torch/tasks/<name>.py
        assert (ROOT / path.split("<", 1)[0]).is_dir()
    else:
        assert (ROOT / path).is_file()
