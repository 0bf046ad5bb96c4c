"""The MuJoCo simulator as a dynamics model: its one-step predictions are the envs' own steps,
and planning with it solves cartpole (so a planner that fails with a learned model is failed by
the model, not by the search)."""
import numpy as np
import pytest
import torch

from pets_torch.cem import CEMConfig
from pets_torch.dynamics import DynamicsModel
from pets_torch.mpc import MPCPlanner, PlannerConfig
from pets_torch.simulator_model import SIMULATED_TASKS, SimulatorModel
from pets_torch.tasks import TASKS, make_task


def test_every_mujoco_task_is_simulated():
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

    mujoco_tasks = set()
    for name in TASKS:
        env = make_task(name).make_env()
        if isinstance(env.unwrapped, MujocoEnv):
            mujoco_tasks.add(name)
        env.close()
    assert mujoco_tasks == set(SIMULATED_TASKS)


@pytest.mark.parametrize("name", SIMULATED_TASKS)
def test_one_step_prediction_is_the_envs_step(name):
    task = make_task(name)
    model = SimulatorModel(task)
    assert isinstance(model, DynamicsModel)
    assert (model.in_dim, model.out_dim) == (task.model_in_dim, task.model_out_dim)
    env = task.make_env()
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    low, high = np.array(task.action_low), np.array(task.action_high)
    inputs, nexts, prevs = [], [], []
    for _ in range(20):  # random actions: the state moves away from the reset one
        # 1.5x the box: the env's own clipping must be what the model applies too
        act = rng.uniform(1.5 * low, 1.5 * high)
        nxt, *_ = env.step(act)
        o = torch.from_numpy(obs)[None]
        inputs.append(torch.cat([task.obs_preproc(o), torch.from_numpy(act)[None]], dim=-1))
        prevs.append(o)
        nexts.append(nxt)
        obs = nxt
    env.close()
    x, prev = torch.cat(inputs), torch.cat(prevs)
    # Reversed: each row's prediction must depend on its input alone.
    mean, logvar = model.predict(x.flip(0), None)
    mean = mean.flip(0)
    assert mean.shape == (20, task.model_out_dim) and mean.dtype == torch.float64
    assert bool((logvar == model.config.logvar).all())
    predicted = task.obs_postproc(prev, mean)
    np.testing.assert_allclose(predicted.numpy(), np.stack(nexts), rtol=0, atol=1e-9)
    # float32, as the planner calls it
    mean32, _ = model.predict(x.float(), None)
    predicted32 = task.obs_postproc(prev.float(), mean32)
    np.testing.assert_allclose(predicted32.numpy(), np.stack(nexts), rtol=1e-5, atol=1e-4)
    model.close()


def test_protocol_extras_have_the_asked_shapes():
    task = make_task("cartpole")
    model = SimulatorModel(task)
    x = torch.zeros(3, task.model_in_dim)
    x[:, 1] = 1.0  # cos theta
    g = torch.Generator().manual_seed(0)
    assert model.sample_index(3, 1, g) is None and model.group(None) == (None, None)
    all_mean, all_lv = model.predict_all(x, 4, g)
    assert all_mean.shape == all_lv.shape == (4, 3, task.model_out_dim)
    mean, _, k_mean, _ = model.predict_with_all(x, None, 2, g)
    torch.testing.assert_close(k_mean[1], mean)
    assert model.fit(x, torch.zeros(3, 4), g).epochs == 0 and model.get_state() == {}


def test_unknown_task_is_refused():
    with pytest.raises(ValueError, match="mountain_car"):
        SimulatorModel(make_task("mountain_car"))


@pytest.mark.slow
def test_planning_with_exact_rollouts_swings_the_cartpole_up():
    """CEM with the true dynamics at the paper's horizon and a small population: well above
    random actions within 100 steps (4 s). Reaching the top pays about 1 per step."""
    task = make_task("cartpole")
    cfg = PlannerConfig(horizon=25, num_particles=1, propagation="expectation", replan_every=5,
                        cem=CEMConfig(population=50, iterations=3))
    planner = MPCPlanner(task, SimulatorModel(task), cfg, torch.Generator().manual_seed(0))
    env = task.make_env()
    obs, _ = env.reset(seed=0)
    planned, rewards = 0.0, []
    for _ in range(100):
        obs, r, *_ = env.step(planner.act(obs))
        rewards.append(r)
    planned = sum(rewards)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    random = sum(env.step(rng.uniform(-3, 3, 1))[1] for _ in range(100))
    env.close()
    assert random < 5.0
    assert planned > 30.0 and planned > random + 25.0
    assert min(rewards[-10:]) > 0.8  # the pole is up at the end
