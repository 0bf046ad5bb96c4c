"""Task bundles: the torch reward/termination equal the envs', seeding, sign conventions.

Each rollout is checked twice: in float64 (the env's own precision, to 1e-10) and after casting
obs, act and next_obs to float32 (what the model pipeline uses, to atol 1e-5).
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pets_torch.envs.params import CARTPOLE_SWINGUP
from pets_torch.tasks import TASKS, Task, make_task
from pets_torch.tasks.cartpole import cartpole_swingup_task
from pets_torch.tasks.inverted_pendulum import inverted_pendulum_task
from rollouts import Rollout, collect

MIN_TRANSITIONS = 1000
ORIGINAL_TASKS = ("cartpole", "inverted_pendulum")  # the others: tests/test_task_registry.py


@pytest.fixture(scope="module", params=ORIGINAL_TASKS)
def task_and_rollout(request: pytest.FixtureRequest) -> tuple[Task, Rollout]:
    task = make_task(request.param)
    return task, collect(task, seed=100, min_steps=MIN_TRANSITIONS)


def _as(x: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    return torch.as_tensor(x).to(dtype)


@pytest.mark.parametrize("dtype,atol", [(torch.float64, 1e-10), (torch.float32, 1e-5)])
def test_reward_and_termination_match_env(
    task_and_rollout: tuple[Task, Rollout], dtype: torch.dtype, atol: float
) -> None:
    task, ro = task_and_rollout
    obs, act, nxt = _as(ro.obs, dtype), _as(ro.act, dtype), _as(ro.next_obs, dtype)
    reward = task.reward_fn(obs, act, nxt)
    assert reward.shape == (len(ro.reward),) and reward.dtype == dtype
    np.testing.assert_allclose(reward.double().numpy(), ro.reward, rtol=0, atol=atol)
    done = task.termination_fn(obs, act, nxt)
    assert done.shape == (len(ro.terminated),) and done.dtype == torch.bool
    np.testing.assert_array_equal(done.numpy(), ro.terminated)


def test_rollouts_cover_episode_ends(task_and_rollout: tuple[Task, Rollout]) -> None:
    task, ro = task_and_rollout
    assert len(ro.reward) >= MIN_TRANSITIONS
    assert ro.obs.shape[1] == ro.next_obs.shape[1] == task.obs_dim
    assert ro.act.shape[1] == task.act_dim
    if task.name == "cartpole":
        # Never terminates; gymnasium's TimeLimit cuts every episode at exactly 200 steps.
        assert not ro.terminated.any()
        ends = np.flatnonzero(ro.truncated)
        np.testing.assert_array_equal(ends, np.arange(1, len(ends) + 1) * task.episode_length - 1)
    else:
        # Random actions topple the pendulum fast: many terminations, each paid 0.
        assert ro.terminated.sum() >= 10
        np.testing.assert_array_equal(ro.reward, (~ro.terminated).astype(np.float64))


def test_task_metadata() -> None:
    cp = make_task("cartpole")
    assert (cp.name, cp.env_id, cp.obs_dim, cp.act_dim, cp.episode_length) == (
        "cartpole", "PETSCartpoleSwingUp-v0", 4, 1, 200,
    )
    assert (cp.action_low, cp.action_high) == ((-3.0,), (3.0,))
    assert cp.model_in_dim == 6 and cp.model_out_dim == 4
    ip = make_task("inverted_pendulum")
    assert (ip.env_id, ip.obs_dim, ip.act_dim, ip.episode_length) == ("InvertedPendulum-v5", 4, 1, 1000)
    assert ip.model_in_dim == 5 and ip.model_out_dim == 4
    for task in (cp, ip):
        env = task.make_env()
        assert env.observation_space.shape == (4,) and env.observation_space.dtype == np.float64
        assert env.action_space.shape == (1,) and env.action_space.dtype == np.float32
        np.testing.assert_array_equal(env.action_space.low, task.action_low)
        np.testing.assert_array_equal(env.action_space.high, task.action_high)
        assert env.spec is not None and env.spec.max_episode_steps == task.episode_length
        env.close()
    env = cp.make_env()
    assert env.unwrapped.dt == pytest.approx(0.04)
    assert env.unwrapped.frame_skip == 2 and env.unwrapped.model.opt.timestep == pytest.approx(0.02)
    env.close()


def test_make_task_unknown_name() -> None:
    prefix = "unknown task 'nope'; choose from: "
    with pytest.raises(ValueError, match=prefix) as error:
        make_task("nope")
    assert set(str(error.value).removeprefix(prefix).split(", ")) == set(TASKS)
    assert make_task("cartpole") == cartpole_swingup_task()
    assert make_task("inverted_pendulum") == inverted_pendulum_task()


@pytest.mark.parametrize("name", ORIGINAL_TASKS)
def test_seeded_reset_is_reproducible(name: str) -> None:
    task = make_task(name)
    env_a, env_b = task.make_env(), task.make_env()
    obs_a, _ = env_a.reset(seed=7)
    obs_b, _ = env_b.reset(seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    actions = np.random.default_rng(0).uniform(-3, 3, size=(20, 1)).astype(np.float32)
    for act in actions:
        step_a, step_b = env_a.step(act), env_b.step(act)
        np.testing.assert_array_equal(step_a[0], step_b[0])
        assert step_a[1:3] == step_b[1:3]
        if step_a[2]:
            break
    obs_c, _ = env_b.reset(seed=8)
    assert not np.array_equal(obs_a, obs_c)
    # Reset noise std 0.1 (cartpole) is visible; InvertedPendulum-v5 uses uniform 0.01.
    if name == "cartpole":
        assert 0.01 < np.abs(obs_a).max() < 0.5
    env_a.close()
    env_b.close()


def test_cartpole_tip_sign_convention() -> None:
    """qpos [x, theta] puts the tip at (x - L sin theta, -L cos theta); theta 0 hangs down."""
    length = CARTPOLE_SWINGUP.pole_length
    env = make_task("cartpole").make_env()
    sim = env.unwrapped
    tip = sim.model.site("tip").id
    for x in (-1.5, 0.0, 0.7):
        for theta in (0.0, 0.3, np.pi / 2, -1.0, np.pi, 4.0):
            sim.set_state(np.array([x, theta]), np.zeros(2))
            pos = sim.data.site_xpos[tip]
            np.testing.assert_allclose(
                pos, [x - length * np.sin(theta), 0.0, -length * np.cos(theta)], atol=1e-12
            )
    env.close()


def test_cartpole_xml_draws_the_rewarded_pole() -> None:
    """The XML's pole, tip and ctrlrange are the numbers the reward and the clipping use."""
    env = make_task("cartpole").make_env()
    model = env.unwrapped.model
    length, bound = CARTPOLE_SWINGUP.pole_length, CARTPOLE_SWINGUP.action_bound
    np.testing.assert_array_equal(model.site("tip").pos, [0.0, 0.0, -length])
    pole = model.geom("cpole")
    np.testing.assert_allclose(pole.pos, [0.0, 0.0, -length / 2], atol=1e-15)
    assert pole.size[1] == pytest.approx(length / 2, abs=1e-15)  # the capsule's half-length
    np.testing.assert_array_equal(model.actuator("slide").ctrlrange, [-bound, bound])
    env.close()


def test_cartpole_reward_extremes_and_action_clipping() -> None:
    task = make_task("cartpole")
    zero = torch.zeros(1, 1)
    up = torch.tensor([[0.0, np.pi, 0.0, 0.0]])
    down = torch.zeros(1, 4)
    assert task.reward_fn(up, zero, up).item() == pytest.approx(1.0)
    assert task.reward_fn(down, zero, down).item() == pytest.approx(np.exp(-4.0))
    # The env clips actions to [-3, 3] before simulating and charges the clipped action.
    env = task.make_env()
    env.reset(seed=0)
    out_big = env.step(np.array([10.0], dtype=np.float32))
    env.reset(seed=0)
    out_max = env.step(np.array([3.0], dtype=np.float32))
    np.testing.assert_array_equal(out_big[0], out_max[0])
    assert out_big[1] == out_max[1]
    nxt = torch.as_tensor(out_big[0]).unsqueeze(0)
    assert task.reward_fn(nxt, torch.tensor([[10.0]], dtype=torch.float64), nxt).item() == pytest.approx(
        out_big[1], abs=1e-12
    )
    env.close()


def test_cartpole_obs_preproc() -> None:
    task = make_task("cartpole")
    obs = torch.tensor([[0.5, np.pi / 2, -1.0, 2.0], [-0.2, 0.0, 0.3, -0.4]], dtype=torch.float32)
    out = task.obs_preproc(obs)
    assert out.shape == (2, 5) and out.dtype == torch.float32
    expected = torch.tensor([[1.0, 0.0, 0.5, -1.0, 2.0], [0.0, 1.0, -0.2, 0.3, -0.4]])
    torch.testing.assert_close(out, expected, atol=1e-6, rtol=0)
    # Delta targets and additive postproc invert each other.
    nxt = obs + 0.25
    torch.testing.assert_close(task.obs_postproc(obs, task.targ_proc(obs, nxt)), nxt)
    assert torch.equal(make_task("inverted_pendulum").obs_preproc(obs), obs)


def test_importing_tasks_defers_mujoco() -> None:
    """``import pets_torch.tasks`` registers ids but loads no MuJoCo env class."""
    import subprocess
    import sys

    code = (
        "import sys, pets_torch.tasks, gymnasium as gym;"
        "assert 'PETSCartpoleSwingUp-v0' in gym.registry;"
        "assert 'pets_torch.envs.cartpole_swingup' not in sys.modules;"
        "assert 'mujoco' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
