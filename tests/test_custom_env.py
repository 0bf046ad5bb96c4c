"""A custom env through ``runs.custom`` and ``runs.api``: the checks before a run, the run
directory and the tools on it, the streamed records, and Pendulum-v1 learnt by both models."""
from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from pets_torch.loop import TrialResult
from pets_torch.tasks.custom_env import task_name
from runs import api, evaluate, video
from runs import custom as custom_command
from runs.examples.pendulum import pendulum_reward
from runs.launch import custom_launcher
from runs.launch.flags import launcher_parser
from runs.launch.launchers import LAUNCHERS
from runs.launch.owners import launcher_for
from runs.launch.presets import derived_preset, derived_width
from runs.launch.settings import resolve

ROOT = Path(__file__).resolve().parents[1]
REWARD = "runs.examples.pendulum:pendulum_reward"
TINY = ["--trials", "2", "--episode-length", "10", "--population", "10", "--particles", "5",
        "--horizon", "3", "--epochs", "1", "--threads", "1", "--no-progress"]
"""A run of seconds: 2 MPC trials of 10 steps, a planner of 10 candidates over 3 steps."""
TINY_API = dict(trials=2, episode_length=10, threads=1,
                planner=dict(population=10, particles=5, horizon=3), training=dict(epochs=1))
"""The same settings through the API."""


# --- functions for the bad-input checks: importable by name from this module ----------------

def reward_column(obs, act, next_obs):
    return pendulum_reward(obs, act, next_obs)[:, None]


def reward_float64(obs, act, next_obs):
    return pendulum_reward(obs, act, next_obs).double()


def reward_on_meta(obs, act, next_obs):
    return torch.zeros(obs.shape[0], device="meta")


def reward_numpy(obs, act, next_obs):
    return pendulum_reward(obs, act, next_obs).numpy()


def reward_raises(obs, act, next_obs):
    raise RuntimeError("the goal is not set yet\nsecond line")


def reward_shifted(obs, act, next_obs):
    return pendulum_reward(obs, act, next_obs) + 0.5


def termination_float(obs, act, next_obs):
    return torch.zeros(obs.shape[0])


def termination_always(obs, act, next_obs):
    return torch.ones(obs.shape[0], dtype=torch.bool)


NOT_A_FUNCTION = 3


class Unbounded(gym.Env):
    """Box spaces, but an action box without bounds."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)


class NoTimeLimit(gym.Env):
    """A bounded Box env made without gymnasium.make, so with no TimeLimit."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


def _one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


def _cli_error(capsys, argv: list[str]) -> str:
    """The one stderr line of ``python -m runs.custom ARGV`` (run in this process), exit 2."""
    with pytest.raises(SystemExit) as exit_info:
        custom_command.main(argv)
    assert exit_info.value.code == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("python -m runs.custom: error: ")
    return line


# --- the reward of the README example --------------------------------------------------------

@pytest.mark.parametrize("dtype,atol", [(torch.float64, 1e-5), (torch.float32, 2e-5)])
def test_pendulum_reward_equals_gymnasium(dtype, atol):
    """On 1000 transitions from random states (angles of several turns, every speed) and
    actions beyond the bound (the env charges the clipped torque, on the pre-step state). The
    env rounds its observations to float32, so its float64 reward is matched to float32's
    rounding of the angle and speed."""
    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(1000):
        env.unwrapped.state = np.array([rng.uniform(-3 * np.pi, 3 * np.pi), rng.uniform(-8, 8)])
        obs = env.unwrapped._get_obs()
        act = rng.uniform(-3, 3, size=1).astype(np.float32)
        next_obs, reward, *_ = env.step(act)
        rows.append((obs, act, next_obs, reward))
    env.close()
    obs, act, next_obs = (torch.as_tensor(np.stack([r[k] for r in rows]), dtype=dtype)
                          for k in range(3))
    expected = torch.tensor([r[3] for r in rows], dtype=torch.float64)
    got = pendulum_reward(obs, act, next_obs)
    assert got.shape == (1000,) and got.dtype == dtype
    assert float((got.double() - expected).abs().max()) < atol
    assert float(expected.min()) < -15  # the sample reaches fast, far-from-upright states


# --- bad input: one line, before any trial --------------------------------------------------

@pytest.mark.parametrize("env,reward,termination,message", [
    ("NoSuchEnv-v0", pendulum_reward, None,
     "--env-id NoSuchEnv-v0: gymnasium cannot make it (NameNotFound: Environment `NoSuchEnv` "
     "doesn't exist."),
    ("CartPole-v1", pendulum_reward, None,
     "--env-id CartPole-v1: its action space is Discrete(2), not a gymnasium Box"),
    ("FrozenLake-v1", pendulum_reward, None,
     "--env-id FrozenLake-v1: its observation space is Discrete(16), not a gymnasium Box"),
    (Unbounded(), pendulum_reward, None, "is unbounded; the planner samples actions within finite bounds"),
    ("Pendulum-v1", reward_column, None,
     "--reward test_custom_env:reward_column returned shape [32, 1] on a batch of 32, not [32]"),
    ("Pendulum-v1", reward_float64, None,
     "--reward test_custom_env:reward_float64 returned dtype float64 on float32 inputs, not float32"),
    ("Pendulum-v1", reward_on_meta, None,
     "--reward test_custom_env:reward_on_meta returned a tensor on meta, not on its inputs' "
     "device cpu"),
    ("Pendulum-v1", reward_numpy, None,
     "--reward test_custom_env:reward_numpy returned a ndarray, not a torch tensor [32] of float32"),
    ("Pendulum-v1", reward_raises, None,
     "--reward test_custom_env:reward_raises raised RuntimeError on a probe batch: "
     "the goal is not set yet"),
    ("Pendulum-v1", pendulum_reward, termination_float,
     "--termination test_custom_env:termination_float returned dtype float32, not bool"),
])
def test_api_bad_input_is_one_line(env, reward, termination, message):
    with pytest.raises(ValueError) as err:
        api.run(env, reward, termination_fn=termination, **TINY_API)
    assert message in _one_line(str(err.value))


def test_env_without_time_limit_needs_an_episode_length():
    settings = {k: v for k, v in TINY_API.items() if k != "episode_length"}
    with pytest.raises(ValueError) as err:
        api.run(NoTimeLimit(), pendulum_reward, **settings)
    assert _one_line(str(err.value)) == (
        "--env-id <env instance NoTimeLimit>: the env has no TimeLimit (max_episode_steps); "
        "give the episode length")


def test_api_bad_settings_are_one_line():
    with pytest.raises(ValueError, match="^planner key 'pop' is not one of propagation, "):
        api.run("Pendulum-v1", pendulum_reward, planner={"pop": 10})
    with pytest.raises(ValueError, match="^model 'mlp' is not one of ensemble, epinet, epinets$"):
        api.run("Pendulum-v1", pendulum_reward, model="mlp")
    with pytest.raises(ValueError, match="^population: 0 must be >= 1$"):
        api.run("Pendulum-v1", pendulum_reward, planner={"population": 0})
    with pytest.raises(ValueError, match="^num_particles=7 must be a multiple of num_members=5$"):
        api.run("Pendulum-v1", pendulum_reward, planner={"particles": 7})
    with pytest.raises(ValueError, match="^env must be a gymnasium id or a gymnasium.Env, not a int$"):
        api.run(3, pendulum_reward)


@pytest.mark.parametrize("flags,message", [
    (["--reward", "no_such_module:reward"],
     "--reward no_such_module:reward: cannot import module 'no_such_module' "
     "(ModuleNotFoundError: No module named 'no_such_module')"),
    (["--reward", "runs.examples.pendulum:no_such_reward"],
     "--reward runs.examples.pendulum:no_such_reward: module 'runs.examples.pendulum' has no "
     "'no_such_reward'"),
    (["--reward", "pendulum_reward"], "--reward 'pendulum_reward': not module:function"),
    (["--reward", "test_custom_env:NOT_A_FUNCTION"],
     "--reward test_custom_env:NOT_A_FUNCTION: test_custom_env.NOT_A_FUNCTION is a int, not a "
     "function"),
    (["--reward", REWARD, "--termination", "no_such_module:done"],
     "--termination no_such_module:done: cannot import module 'no_such_module'"),
    (["--reward", "test_custom_env:reward_column"], "returned shape [32, 1] on a batch of 32"),
    (["--reward", REWARD, "--env-kwargs", "[1]"], "argument --env-kwargs: '[1]' is not a JSON object"),
    (["--reward", REWARD, "--env-kwargs", '{"gravity": "strong"}'],
     "--env-id Pendulum-v1: gymnasium cannot make it (TypeError:"),
    ([], "--reward is required (or --resume RUN_DIR)"),
])
def test_cli_bad_input_is_one_line_and_exit_2(capsys, tmp_path, flags, message):
    line = _cli_error(capsys, ["--env-id", "Pendulum-v1", *flags, *TINY, "--out", str(tmp_path)])
    assert message in line
    assert not any(tmp_path.iterdir())  # nothing ran, no run directory


def test_cli_unknown_env_and_non_box_space(capsys, tmp_path):
    line = _cli_error(capsys, ["--env-id", "NoSuchEnv-v0", "--reward", REWARD, *TINY])
    assert "--env-id NoSuchEnv-v0: gymnasium cannot make it (NameNotFound" in line
    line = _cli_error(capsys, ["--env-id", "CartPole-v1", "--reward", REWARD, *TINY])
    assert line.endswith("its action space is Discrete(2), not a gymnasium Box; PETS models and "
                         "plans real vectors")


def test_reward_that_differs_from_the_env_warns_with_how_much(capsys, tmp_path):
    """Shifted by 0.5 everywhere: the warning gives that as the largest difference."""
    with pytest.warns(UserWarning) as caught:
        api.run("Pendulum-v1", reward_shifted, **TINY_API)
    (warning,) = [str(w.message) for w in caught if "own reward" in str(w.message)]
    assert warning.startswith("the reward function differs from Pendulum-v1's own reward on 32 "
                              "random transitions: max abs difference 0.5 at transition ")
    env, fn = (float(x) for x in
               warning.split("(env ")[1].split(")")[0].replace(" function", "").split(","))
    assert math.isclose(fn - env, 0.5, abs_tol=1e-4)
    with pytest.warns(UserWarning, match=r"^the termination function disagrees with "
                      r"Pendulum-v1's terminated on 32 of 32 random transitions \(first at "
                      r"transition 0\)$"):
        api.run("Pendulum-v1", pendulum_reward, termination_fn=termination_always, **TINY_API)
    # the matching reward is silent
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api.run("Pendulum-v1", pendulum_reward, **TINY_API)
    assert not [w for w in caught if "random transitions" in str(w.message)]
    # on the command line: one line on stderr, and the run goes on
    settings = resolve(custom_launcher.LAUNCHER, ["--env-id", "Pendulum-v1", "--reward",
                                                "test_custom_env:reward_shifted", *TINY])
    (line,) = settings.probe_warnings
    assert "max abs difference 0.5" in line


# --- the run directory and the tools on it ---------------------------------------------------

def _trials(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "trials.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_launcher_run_resume_and_evaluate(tmp_path, capsys):
    """``python -m runs.custom`` writes the launchers' run directory; an API run of the same
    settings stopped after trial 1 and continued with ``--resume`` ends where the
    uninterrupted run does; ``runs.evaluate`` replans the run's model."""
    out = tmp_path / "cli"
    proc = subprocess.run(
        [sys.executable, "-m", "runs.custom", "--env-id", "Pendulum-v1", "--reward", REWARD,
         *TINY, "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    (run_dir,) = out.iterdir()
    # --episode-length 10 is tagged, as for a registered task
    assert run_dir.name == "custom_pendulum_v1-ensemble-tsinf-fast-pop10-h3-len10-ep1-s0"
    for name in ("argv.json", "config.json", "code.json", "trials.csv", "checkpoint.pt",
                 "learning_curve.png"):
        assert (run_dir / name).is_file(), name
    assert any((run_dir / "tensorboard").iterdir())
    config = json.loads((run_dir / "config.json").read_text())
    assert (config["task"], config["env_id"], config["episode_length"]) == (
        "custom_pendulum_v1", "Pendulum-v1", 10)
    assert (config["reward"], config["termination"], config["env_kwargs"]) == (REWARD, None, {})
    assert config["preset_source"].startswith("derived from sizes (obs 3, act 1)")
    assert config["model_config"]["hidden"] == [64, 64, 64]
    full = _trials(run_dir)
    assert [int(r["trial"]) for r in full] == [0, 1, 2]
    assert torch.load(run_dir / "checkpoint.pt", weights_only=True)["trial"] == 2

    # the same run through the API, stopped once trial 1 is out
    cut = api.run("Pendulum-v1", pendulum_reward, out=tmp_path / "api", **TINY_API)
    assert cut.settings.config() == config
    for result in cut:
        if result.trial == 1:
            cut.close()
    assert [r.trial for r in cut.results] == [0, 1]
    assert torch.load(cut.run_dir / "checkpoint.pt", weights_only=True)["trial"] == 1
    capsys.readouterr()
    custom_command.main(["--resume", str(cut.run_dir)])
    resumed = _trials(cut.run_dir)
    assert [r["return"] for r in resumed] == [r["return"] for r in full]
    assert [r["model_loss"] for r in resumed] == [r["model_loss"] for r in full]

    (result,) = evaluate.main([str(run_dir), "--episodes", "1", "--threads", "1"])[:1]
    assert len(result.returns) == 1 and -10 * 17 < result.returns[0] < 0  # 10 steps, >= -16.3 each


def test_a_run_directory_naming_an_unimportable_reward_is_refused_in_the_tools_own_name(
        tmp_path, capsys):
    """A run directory whose reward has no importable name (as ``api.run`` wrote one before
    it refused them): ``--resume``, ``runs.evaluate`` and ``runs.video`` each say in one line
    why they cannot rebuild it, each under its own name."""
    run = api.run("Pendulum-v1", pendulum_reward, out=tmp_path, **{**TINY_API, "trials": 1})
    assert [r.trial for r in run] == [0, 1]
    unnamed = "<lambda of test_custom_env>"
    argv = json.loads((run.run_dir / "argv.json").read_text())
    argv[argv.index("--reward") + 1] = unnamed
    (run.run_dir / "argv.json").write_text(json.dumps(argv))
    config = json.loads((run.run_dir / "config.json").read_text())
    (run.run_dir / "config.json").write_text(json.dumps({**config, "reward": unnamed}))
    capsys.readouterr()
    why = (f"--reward {unnamed}: the run was given a Python function without an importable "
           "name (a lambda, a closure or one defined in __main__), so it cannot be rebuilt "
           "from its run directory; name it as module:function")
    assert _cli_error(capsys, ["--resume", str(run.run_dir)]) == (
        f"python -m runs.custom: error: {why}")
    for tool, argv in [(evaluate, [str(run.run_dir), "--episodes", "1"]),
                       (video, [str(run.run_dir), "--out", str(tmp_path / "episode.gif")])]:
        with pytest.raises(SystemExit) as exit_info:
            tool.main(argv)
        assert exit_info.value.code == 2
        name = tool.__name__.rsplit(".", 1)[1]
        assert _one_line(capsys.readouterr().err) == f"python -m runs.{name}: error: {why}"
    assert not (tmp_path / "episode.gif").exists()


def test_env_instance_is_copied_and_named_by_its_id(tmp_path):
    """An instance made by gymnasium.make is run on copies (the caller's env is not stepped)
    and recorded by its id, so its run directory rebuilds it."""
    env = gym.make("Pendulum-v1")
    env.reset(seed=3)
    state = env.unwrapped.state.copy()
    run = api.run(env, pendulum_reward, **TINY_API)
    assert [r.trial for r in run] == [0, 1, 2]
    assert np.array_equal(env.unwrapped.state, state)
    assert run.settings.config()["env_id"] == "Pendulum-v1"
    assert run.settings.argv[:2] == ("--env-id", "Pendulum-v1")


def test_api_yields_each_trial_as_it_ends():
    """Records come while the run goes on: after the first one arrives, the run still spends
    at least the later trials' measured training and episode time."""
    run = api.run("Pendulum-v1", pendulum_reward, **{**TINY_API, "trials": 3})
    assert run.results == [] and run.run_dir is None  # nothing runs before iterating
    stamps = []
    for result in run:
        stamps.append(time.perf_counter())
        assert isinstance(result, TrialResult) and result.trial == len(stamps) - 1
    end = time.perf_counter()
    assert [r.trial for r in run.results] == [0, 1, 2, 3]
    later = sum(r.train_s + r.episode_s for r in run.results[1:])
    assert end - stamps[0] >= 0.9 * later > 0
    assert all(r.epistemic is not None and r.epistemic >= 0 for r in run.results[1:])
    assert run.results[0].model_loss is None and run.results[1].model_loss is not None


# --- the command line and the derived preset -------------------------------------------------

def test_custom_launcher_takes_every_task_launcher_flag():
    theirs = {o for a in launcher_parser(LAUNCHERS["cartpole"])._actions for o in a.option_strings}
    parser = custom_launcher.custom_parser(custom_launcher.LAUNCHER)
    ours = {o for a in parser._actions for o in a.option_strings}
    assert theirs <= ours
    assert ours - theirs == {"--env-id", "--reward", "--termination", "--env-kwargs"}
    assert launcher_for(task_name("Pendulum-v1")) is custom_launcher.LAUNCHER
    with pytest.raises(ValueError, match="task 'pendulum' is not one of"):
        launcher_for("pendulum")


def test_derived_preset_rule():
    assert [derived_width(o, a) for o, a in [(3, 1), (5, 3), (17, 7), (1, 1)]] == [64, 128, 200, 64]
    fast, source = derived_preset(5, 3, "fast")
    assert fast.ensemble.hidden == fast.epinet.hidden == (128, 128, 128)
    assert (fast.planner.horizon, fast.planner.num_particles, fast.planner.cem.population) == (25, 5, 200)
    assert source == ("derived from sizes (obs 5, act 3): the cartpole fast preset with 3 x 128 "
                      "hidden (16 per input, 64 to 200)")
    paper, source = derived_preset(5, 3, "paper")
    assert paper.ensemble.hidden == (500, 500, 500) and source.startswith("derived: ")
    assert task_name("Pendulum-v1") == "custom_pendulum_v1"
    assert task_name("my_pkg.envs:Arm-v0") == "custom_my_pkg_envs_arm_v0"


# --- learning: a task nobody tuned ----------------------------------------------------------

PENDULUM_PLANNER = dict(horizon=20, population=100, particles=5, replan_every=2)
"""Cheap enough for one core: 100 candidates x 5 particles over 1 s (20 steps), replanned
every other step; the derived preset's 3 x 64 networks."""


@pytest.mark.slow
@pytest.mark.parametrize("model", ["ensemble", "epinet"])
def test_pendulum_swings_up_and_holds(model):
    """Pendulum-v1 through the API with the README's reward: the last 3 of 7 trials average at
    least -250 (random actions score about -1200; upright from the start, about -120).

    Seed 0 (2-core AMD EPYC, Zen 3, float32 planning): ensemble -1287.4, -540.5, -251.5, -0.6,
    -116.9, -0.7, -116.4 in trials 1-7, epinet -1049.5, -689.7, -382.9, -2.2, -117.6, -0.9,
    -117.2: both swing up from trial 4, and trials 5-7 average -78. Later trials change what
    the start state asks (trials 8-10: -263, -129, -265 for both), not the verdict, and cost
    the most (the most data to fit)."""
    run = api.run("Pendulum-v1", pendulum_reward, model=model, trials=7, seed=0, threads=1,
                  planner=PENDULUM_PLANNER, tensorboard=False)
    returns = [r.ret for r in run]
    assert len(returns) == 8
    assert returns[0] < -600  # the random-action episode
    assert sum(returns[-3:]) / 3 >= -250, returns


def _usage_python_blocks() -> list[str]:
    guide = (Path(__file__).resolve().parent.parent / "docs" / "usage.md").read_text()
    return [part.split("```", 1)[0] for part in guide.split("```python\n")[1:]]


def test_the_usage_guides_example_reward_is_the_shipped_one():
    module, script = _usage_python_blocks()[:2]
    source = module[module.index("def pendulum_reward"):].split("\n\n", 1)[0]
    scope: dict = {"torch": torch}
    exec(source, scope)  # the guide's own text, so the example cannot drift from the module
    gen = torch.Generator().manual_seed(0)
    th = torch.rand(500, generator=gen) * 2 * math.pi - math.pi
    obs = torch.stack([th.cos(), th.sin(), torch.randn(500, generator=gen) * 4], 1)
    act = torch.randn(500, 1, generator=gen) * 3
    assert torch.equal(scope["pendulum_reward"](obs, act, obs), pendulum_reward(obs, act, obs))
    assert 'api.run("Pendulum-v1", pendulum_reward, model="epinet"' in script


def test_the_usage_guides_example_names_its_reward_for_the_tools(tmp_path, monkeypatch):
    """The guide's reward module, saved as it says (``my_rewards.py`` beside the script), gives
    the script a reward its run directory names ``my_rewards:pendulum_reward``: accepted with
    ``out``, and importable again by the tools typed in that folder."""
    module, script = _usage_python_blocks()[:2]
    (tmp_path / "my_rewards.py").write_text(module)
    assert script.startswith("from my_rewards import pendulum_reward\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # the script's folder, as python puts it first
    from my_rewards import pendulum_reward as theirs

    run = api.run("Pendulum-v1", theirs, out=tmp_path / "results", **TINY_API)
    assert run.settings.config()["reward"] == "my_rewards:pendulum_reward"
    assert custom_launcher.load_function("my_rewards:pendulum_reward", "--reward") is theirs


def test_a_reward_no_tool_can_import_again_is_refused_before_the_first_trial(tmp_path):
    """The usage guide's reward defined in a script (``__main__``), a lambda or a local
    function: a run directory could not name it again, so ``api.run`` with ``out`` refuses it,
    saying how to name it, before anything is written; without ``out`` it runs."""
    def local_reward(obs, act, next_obs):  # a closure: no module:function names it
        return pendulum_reward(obs, act, next_obs)

    def script_reward(obs, act, next_obs):
        return pendulum_reward(obs, act, next_obs)

    script_reward.__module__ = "__main__"  # as a script run with python defines it
    for fn, name in [(local_reward, "<local_reward of test_custom_env>"),
                     (script_reward, "<script_reward of __main__>"),
                     (lambda o, a, n: pendulum_reward(o, a, n), "<lambda of test_custom_env>")]:
        with pytest.raises(ValueError) as refused:
            api.run("Pendulum-v1", fn, out=tmp_path / "out", **TINY_API)
        assert str(refused.value) == (
            f"reward_fn {name} has no importable name, so runs.evaluate, runs.video and "
            "runs.custom --resume could not rebuild the run from its directory: define it at "
            "the top level of a module and import it from there (the run directory then names "
            "it module:function), or pass out=None to run without one")
    assert not (tmp_path / "out").exists()  # refused before anything was written
    assert api.run("Pendulum-v1", local_reward, **TINY_API).run_dir is None  # no out: it runs
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        api.run("Pendulum-v1", pendulum_reward, out=tmp_path, **TINY_API)  # named: no warning
