"""Every registered task against its env (reward, termination, spaces, episode ends, seeding,
devices), so a newly registered task is checked without a test of its own; then the specifics of
the PETS reacher3d / pusher / halfcheetah and gymnasium's Reacher, Pusher, HalfCheetah and
MountainCarContinuous (kinematics, contacts, goals).

Rollouts step the env with float64 copies of the sampled actions, so the env computes its
reward entirely in float64 and the float64 check is exact to 1e-10. (Given float32 actions,
gymnasium's MuJoCo envs compute ``np.square(action).sum()`` in float32; that rounding is
covered separately.) The float32 check is what the model pipeline sees: atol 1e-5, except
``halfcheetah_gym`` whose forward reward differences absolute x positions (see there).
"""
from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

from pets_torch.envs.params import PUSHER, REACHER3D
from pets_torch.tasks import TASKS, Task, make_task
from pets_torch.tasks.halfcheetah import GYM_DT
from pets_torch.tasks.reacher import reacher3d_ee_pos
from rollouts import Rollout, collect

REGISTERED = tuple(TASKS)
CARTPOLE_FAMILY = ("cartpole", "inverted_pendulum")
"""The tasks whose metadata and specifics tests/test_tasks.py checks."""
MIN_TRANSITIONS = 1000

# name -> (env id, obs dim, act dim, action bound, episode length, model in, model out)
EXPECTED = {
    "reacher3d": ("PETSReacher3D-v0", 17, 7, 20.0, 150, 24, 17),
    "reacher_gym": ("Reacher-v5", 10, 2, 1.0, 50, 12, 10),
    "pusher": ("PETSPusher-v0", 20, 7, 2.0, 150, 27, 20),
    "pusher_gym": ("Pusher-v5", 23, 7, 2.0, 100, 30, 23),
    "halfcheetah": ("PETSHalfCheetah-v0", 18, 6, 1.0, 1000, 24, 18),
    "halfcheetah_gym": ("HalfCheetah-v5", 18, 6, 1.0, 1000, 24, 18),
    "mountain_car": ("MountainCarContinuous-v0", 2, 1, 1.0, 999, 3, 2),
    "mountain_car_tv": ("PETSMountainCarTV-v0", 3, 1, 1.0, 999, 3, 3),
}


@pytest.fixture(scope="module", params=REGISTERED)
def task_and_rollout(request: pytest.FixtureRequest) -> tuple[Task, Rollout]:
    task = make_task(request.param)
    return task, collect(task, seed=200, min_steps=MIN_TRANSITIONS, float64_actions=True)


def _as(x: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    return torch.as_tensor(x).to(dtype)


def _check(task: Task, ro: Rollout, dtype: torch.dtype, atol: float | np.ndarray) -> None:
    obs, act, nxt = _as(ro.obs, dtype), _as(ro.act, dtype), _as(ro.next_obs, dtype)
    reward = task.reward_fn(obs, act, nxt)
    assert reward.shape == (len(ro.reward),) and reward.dtype == dtype
    err = np.abs(reward.double().numpy() - ro.reward)
    assert np.all(err <= atol), f"max error {err.max():.3g}"
    done = task.termination_fn(obs, act, nxt)
    assert done.shape == (len(ro.terminated),) and done.dtype == torch.bool
    np.testing.assert_array_equal(done.numpy(), ro.terminated)


def test_reward_and_termination_match_env_float64(task_and_rollout: tuple[Task, Rollout]) -> None:
    task, ro = task_and_rollout
    _check(task, ro, torch.float64, 1e-10)


def test_reward_and_termination_match_env_float32(task_and_rollout: tuple[Task, Rollout]) -> None:
    task, ro = task_and_rollout
    if task.name == "halfcheetah_gym":
        # (x' - x) / dt from float32 x: each x is rounded by <= 2^-24 |x|, so the forward
        # reward is off by <= 2 * 2^-24 * max|x| / 0.05 ~ 2.4e-6 |x| (grows as the cheetah runs).
        x_max = np.maximum(np.abs(ro.obs[:, 0]), np.abs(ro.next_obs[:, 0]))
        atol = 1e-6 + 2 * 2.0**-24 * x_max / GYM_DT
    else:
        atol = 1e-5
    _check(task, ro, torch.float32, atol)


def test_rollouts_cover_episode_ends(task_and_rollout: tuple[Task, Rollout]) -> None:
    task, ro = task_and_rollout
    assert len(ro.reward) >= MIN_TRANSITIONS
    assert ro.obs.shape[1] == ro.next_obs.shape[1] == task.obs_dim
    assert ro.act.shape[1] == task.act_dim
    # TimeLimit cuts an episode at exactly episode_length steps; a termination (compared with
    # the task's in the reward tests) can only end it earlier.
    ends = np.flatnonzero(ro.terminated | ro.truncated)
    lengths = np.diff(ends, prepend=-1)
    assert ends[-1] == len(ro.reward) - 1
    np.testing.assert_array_equal(ro.truncated[ends], lengths == task.episode_length)
    assert np.all(lengths <= task.episode_length)
    if task.name not in CARTPOLE_FAMILY:
        # Random actions never end these early (mountain car's goal is out of random reach).
        assert not ro.terminated.any()


@pytest.mark.parametrize("name", ["reacher_gym", "pusher_gym", "halfcheetah_gym"])
def test_gym_envs_with_float32_actions(name: str) -> None:
    """Given float32 actions the env's control cost is a float32 sum: agreement to 1e-6."""
    task = make_task(name)
    ro = collect(task, seed=300, min_steps=100)
    _check(task, ro, torch.float64, 1e-6)


@pytest.mark.parametrize("name", tuple(EXPECTED))
def test_task_metadata(name: str) -> None:
    env_id, obs_dim, act_dim, bound, length, model_in, model_out = EXPECTED[name]
    task = make_task(name)
    assert (task.name, task.env_id, task.obs_dim, task.act_dim, task.episode_length) == (
        name, env_id, obs_dim, act_dim, length,
    )
    assert task.action_low == (-bound,) * act_dim and task.action_high == (bound,) * act_dim
    assert (task.model_in_dim, task.model_out_dim) == (model_in, model_out)


@pytest.mark.parametrize("name", REGISTERED)
def test_task_agrees_with_its_env(name: str) -> None:
    """Spaces and episode length: the task's are its env's, registered and as made."""
    task = make_task(name)
    # The registered TimeLimit is the task's T: gym.make(env_id) runs the same episodes.
    assert gym.spec(task.env_id).max_episode_steps == task.episode_length
    env = task.make_env()
    assert env.observation_space.shape == (task.obs_dim,)
    assert env.action_space.shape == (task.act_dim,) and env.action_space.dtype == np.float32
    np.testing.assert_array_equal(env.action_space.low, task.action_low)
    np.testing.assert_array_equal(env.action_space.high, task.action_high)
    assert env.spec is not None and env.spec.max_episode_steps == task.episode_length
    obs, _ = env.reset(seed=0)
    assert obs.shape == (task.obs_dim,)
    env.close()


def test_registry() -> None:
    assert set(TASKS) == set(EXPECTED) | set(CARTPOLE_FAMILY)
    for name, entry in TASKS.items():
        assert make_task(name) == entry.factory() and make_task(name).name == name
        assert entry.summary and "\n" not in entry.summary
    # Every family has exactly one default variant.
    families = {entry.family for entry in TASKS.values()}
    defaults = [entry.family for entry in TASKS.values() if entry.family_default]
    assert sorted(defaults) == sorted(families)
    prefix = "unknown task 'reacher'; choose from: "
    with pytest.raises(ValueError, match=prefix) as error:
        make_task("reacher")
    assert set(str(error.value).removeprefix(prefix).split(", ")) == set(TASKS)


def test_registry_refuses_a_name_twice() -> None:
    """Two entries building tasks of one name would otherwise shadow each other silently."""
    from pets_torch.tasks import _by_name

    with pytest.raises(ValueError, match="'cartpole' is registered twice"):
        _by_name((TASKS["cartpole"], TASKS["pusher"], TASKS["cartpole"]))


@pytest.mark.parametrize(
    "name,timestep,frame_skip,integrator",
    [
        ("reacher3d", 0.01, 2, mujoco.mjtIntegrator.mjINT_RK4),
        ("pusher", 0.01, 4, mujoco.mjtIntegrator.mjINT_EULER),
        ("halfcheetah", 0.01, 5, mujoco.mjtIntegrator.mjINT_EULER),
    ],
)
def test_pets_env_physics_settings(
    name: str, timestep: float, frame_skip: int, integrator: int
) -> None:
    env = make_task(name).make_env()
    sim = env.unwrapped
    assert sim.model.opt.timestep == pytest.approx(timestep) and sim.frame_skip == frame_skip
    assert sim.model.opt.integrator == integrator
    if name != "halfcheetah":
        np.testing.assert_array_equal(sim.model.opt.gravity, [0.0, 0.0, 0.0])
    env.close()


@pytest.mark.parametrize("name", REGISTERED)
def test_seeded_reset_is_reproducible(name: str) -> None:
    """Same seed, same episode, whatever the global numpy RNG does; another seed differs."""
    task = make_task(name)
    env_a, env_b = task.make_env(), task.make_env()
    np.random.seed(1)
    obs_a, _ = env_a.reset(seed=7)
    np.random.seed(2)
    obs_b, _ = env_b.reset(seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    low, high = task.action_low, task.action_high
    rng = np.random.default_rng(0)
    actions = rng.uniform(low, high, size=(20, task.act_dim)).astype(np.float32)
    for act in actions:
        step_a, step_b = env_a.step(act), env_b.step(act)
        np.testing.assert_array_equal(step_a[0], step_b[0])
        assert step_a[1:3] == step_b[1:3]
    obs_c, _ = env_b.reset(seed=8)
    assert not np.array_equal(obs_a, obs_c)
    env_a.close()
    env_b.close()


# --- reacher3d -------------------------------------------------------------------------------


def test_reacher3d_fk_matches_mujoco_site() -> None:
    """The torch FK equals the model's ``ee`` site for arbitrary angles (limits ignored)."""
    env = make_task("reacher3d").make_env()
    sim = env.unwrapped
    env.reset(seed=0)
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, size=(200, 7))
    q[:3] = 0.0  # include the rest pose and two single-joint poses
    q[1, 3], q[2, 5] = -1.0, -0.7
    site = np.empty((len(q), 3))
    for i, qi in enumerate(q):
        sim.data.qpos[:7] = qi
        mujoco.mj_kinematics(sim.model, sim.data)
        site[i] = sim.data.site("ee").xpos
    ee64 = reacher3d_ee_pos(torch.as_tensor(q)).numpy()
    np.testing.assert_allclose(ee64, site, rtol=0, atol=1e-12)
    ee32 = reacher3d_ee_pos(torch.as_tensor(q, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(ee32, site, rtol=0, atol=1e-5)
    # Rest pose: the arm stretched along +x from the shoulder.
    arm = REACHER3D
    reach = arm.shoulder_lift_offset + arm.upper_arm_length + arm.forearm_length + arm.ee_offset
    np.testing.assert_allclose(site[0], np.add(arm.shoulder_pos, [reach, 0.0, 0.0]), atol=1e-12)
    # Below the shoulder the links sit where pusher.xml's PR2 arm has them (the pusher env keeps
    # that arm as gymnasium ships it).
    pusher_env = make_task("pusher").make_env()
    pusher_model = pusher_env.unwrapped.model
    for link in ("r_shoulder_lift_link", "r_upper_arm_roll_link", "r_elbow_flex_link",
                 "r_forearm_roll_link", "r_wrist_flex_link", "r_wrist_roll_link"):
        np.testing.assert_array_equal(sim.model.body(link).pos, pusher_model.body(link).pos)
        np.testing.assert_array_equal(sim.model.body(link).quat, pusher_model.body(link).quat)
    pusher_env.close()
    env.close()


def test_reacher3d_goal_is_qpos_and_stays() -> None:
    env = make_task("reacher3d").make_env()
    sim = env.unwrapped
    goals = []
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[7:10], sim.goal)
        np.testing.assert_allclose(sim.data.body("goal").xpos, obs[7:10], atol=1e-15)
        goals.append(obs[7:10])
        np.testing.assert_array_equal(obs[:7], 0.0)  # arm at rest
        np.testing.assert_array_equal(obs[10:], 0.0)
    goals = np.asarray(goals)
    assert np.all(np.abs(goals.mean(0) - [0.0, 0.25, 0.0]) < 0.06)
    assert np.all((goals.std(0) > 0.05) & (goals.std(0) < 0.16))
    for _ in range(30):
        obs, *_ = env.step(env.action_space.sample())
    np.testing.assert_array_equal(obs[7:10], sim.goal)
    assert sim.model.ngeom > 0 and not np.any(sim.model.geom_contype | sim.model.geom_conaffinity)
    env.close()


# --- pusher ----------------------------------------------------------------------------------


def test_pusher_reward_is_on_the_pre_step_state() -> None:
    task = make_task("pusher")
    env = task.make_env()
    sim = env.unwrapped
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(sim.data.body("goal").xpos, PUSHER.goal_pos, rtol=0, atol=1e-15)
    # Reset: the cylinder near (0.45 + 0.15, -0.05 - 0.25, -0.275); tip = the tips_arm body.
    np.testing.assert_allclose(obs[17:20], [0.6, -0.3, -0.275], atol=0.1)
    np.testing.assert_array_equal(obs[14:17], sim.data.body("tips_arm").xpos)
    act = np.full(7, 1.5, dtype=np.float32)
    nxt, reward, *_ = env.step(act)
    o, a, n = (torch.as_tensor(x, dtype=torch.float64)[None] for x in (obs, act, nxt))
    assert task.reward_fn(o, a, n).item() == pytest.approx(reward, abs=1e-12)
    assert task.reward_fn(o, a, torch.full_like(n, 1e3)).item() == pytest.approx(reward, abs=1e-12)
    assert task.reward_fn(n, a, n).item() != pytest.approx(reward, abs=1e-6)
    for _ in range(30):
        env.step(env.action_space.sample())
    np.testing.assert_allclose(sim.data.body("goal").xpos, PUSHER.goal_pos, rtol=0, atol=1e-15)
    env.close()


def test_pusher_goal_is_pusher_xmls() -> None:
    """The goal the reward is measured to is where gymnasium's pusher.xml puts its goal body."""
    from pets_torch.envs.pets_pusher import gymnasium_asset

    spec = mujoco.MjSpec.from_file(gymnasium_asset("pusher.xml"))
    np.testing.assert_array_equal(spec.body("goal").pos, PUSHER.goal_pos)


def test_pusher_fork_pushes_the_object() -> None:
    """Sweep the fork (kinematically, by shoulder pan) through the object: it is carried along
    without sinking in. (With pusher.xml's 1.3e-8 kg object MuJoCo >= 3 lets the fork pass.)"""
    env = make_task("pusher").make_env()
    sim = env.unwrapped
    model, data = sim.model, sim.data
    env.reset(seed=0)
    qpos = np.zeros(model.nq)
    qpos[:2] = -0.3, 0.34  # pan, and lift the wrist down to the object's height
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    tip = data.body("tips_arm").xpos.copy()
    rest = model.body("object").pos[:2]
    qpos[7:9] = tip[1] + 0.25 - rest[1], tip[0] + 0.05 - rest[0]  # slide y, slide x
    sim.set_state(qpos, np.zeros(model.nv))
    start = data.body("object").xpos.copy()
    obj_geom = model.body("object").id
    deepest = 0.0
    for i in range(100):
        data.qpos[0] = -0.3 + 0.5 * model.opt.timestep * i
        data.qvel[:7] = 0.0
        data.qvel[0] = 0.5
        mujoco.mj_step(model, data)
        for c in data.contact[: data.ncon]:
            bodies = {model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]}
            if obj_geom in bodies and 0 not in bodies:  # object vs arm, not vs table
                deepest = min(deepest, c.dist)
    moved = data.body("object").xpos - start
    assert moved[1] > 0.2 and abs(moved[2]) < 1e-9
    assert deepest > -0.005
    env.close()


# --- halfcheetah -----------------------------------------------------------------------------


def test_pets_halfcheetah_model_is_gymnasiums() -> None:
    """Total mass applied after compiling (not by the deprecated attribute): same model."""
    pets = make_task("halfcheetah").make_env()
    gym_env = make_task("halfcheetah_gym").make_env()
    a, b = pets.unwrapped.model, gym_env.unwrapped.model
    assert a.body_mass.sum() == pytest.approx(14.0)
    for field in ("body_mass", "body_inertia", "body_invweight0", "dof_invweight0", "geom_size",
                  "actuator_gear", "dof_damping", "jnt_stiffness"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    pets.close()
    gym_env.close()


def test_halfcheetah_velocity_observations() -> None:
    env = make_task("halfcheetah").make_env()
    assert env.unwrapped.dt == pytest.approx(0.05)  # the PETS cheetah steps as HalfCheetah-v5
    obs, _ = env.reset(seed=0)
    assert obs[0] == 0.0
    x = env.unwrapped.data.qpos[0]
    for _ in range(5):
        obs, *_, info = env.step(env.action_space.sample())
        assert obs[0] == pytest.approx((info["x_position"] - x) / env.unwrapped.dt, abs=1e-12)
        x = info["x_position"]
    env.close()
    env = make_task("halfcheetah_gym").make_env()
    assert env.unwrapped.dt == GYM_DT  # exactly: the task's reward divides by it
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        prev = obs
        obs, _, _, _, info = env.step(env.action_space.sample())
        assert obs[0] == info["x_position"]
        assert info["x_velocity"] == pytest.approx((obs[0] - prev[0]) / GYM_DT, abs=1e-12)
    env.close()


@pytest.mark.parametrize("name", ["halfcheetah", "halfcheetah_gym"])
def test_halfcheetah_model_transforms(name: str) -> None:
    task = make_task(name)
    obs = torch.randn(5, 18, dtype=torch.float64)
    nxt = torch.randn(5, 18, dtype=torch.float64)
    pre = task.obs_preproc(obs)
    assert pre.shape == (5, 18)
    torch.testing.assert_close(pre[:, 0], obs[:, 1])
    torch.testing.assert_close(pre[:, 1:3], torch.stack([obs[:, 2].sin(), obs[:, 2].cos()], -1))
    torch.testing.assert_close(pre[:, 3:], obs[:, 3:])
    targ = task.targ_proc(obs, nxt)
    torch.testing.assert_close(task.obs_postproc(obs, targ), nxt)
    if name == "halfcheetah":
        torch.testing.assert_close(targ[:, 0], nxt[:, 0])  # velocity predicted absolutely
    else:
        torch.testing.assert_close(targ[:, 0], nxt[:, 0] - obs[:, 0])
    torch.testing.assert_close(targ[:, 1:], nxt[:, 1:] - obs[:, 1:])


# --- mountain car ----------------------------------------------------------------------------


def test_mountain_car_goal_bonus_and_termination() -> None:
    """Start states around the goal: terminations pay +100 minus the raw-action cost."""
    task = make_task("mountain_car")
    env = task.make_env()
    sim = env.unwrapped
    rng = np.random.default_rng(0)
    rows = []
    env.reset(seed=0)
    for pos in np.linspace(0.40, 0.50, 41):
        for vel in (-0.02, -0.001, 0.0, 0.005, 0.03):
            sim.state = np.array([pos, vel])
            obs = sim.state.astype(np.float32)
            act = rng.uniform(-1.5, 1.5, size=1)  # beyond the bounds: the cost is on the raw action
            nxt, reward, term, _, _ = env.step(act)
            rows.append((obs, act, nxt, reward, term))
    obs, act, nxt, reward, term = (np.asarray(x) for x in zip(*rows))
    assert 20 < term.sum() < len(term) - 20
    np.testing.assert_array_equal(reward[term] > 90, True)
    for dtype, atol in ((torch.float64, 1e-10), (torch.float32, 1e-5)):
        o, a, n = (torch.as_tensor(x).to(dtype) for x in (obs, act, nxt))
        got = task.reward_fn(o, a, n).double().numpy()
        np.testing.assert_allclose(got, reward, rtol=0, atol=atol)
        np.testing.assert_array_equal(task.termination_fn(o, a, n).numpy(), term)
    # Exactly at the threshold: float64 0.45 terminates; float32's 0.45 (just below) does not.
    at = torch.tensor([[0.45, 0.0]], dtype=torch.float64)
    assert task.termination_fn(at, at[:, :1], at).item()
    assert not task.termination_fn(at.float(), at[:, :1].float(), at.float()).item()
    env.close()


# --- PETS envs clip actions ------------------------------------------------------------------


@pytest.mark.parametrize("name", ["reacher3d", "pusher", "halfcheetah"])
def test_pets_envs_clip_and_charge_clipped_actions(name: str) -> None:
    task = make_task(name)
    env = task.make_env()
    high = np.asarray(task.action_high, dtype=np.float32)
    obs, _ = env.reset(seed=0)
    out_big = env.step(5 * high)
    env.reset(seed=0)
    out_max = env.step(high)
    np.testing.assert_array_equal(out_big[0], out_max[0])
    assert out_big[1] == out_max[1]
    o, n = (torch.as_tensor(x)[None] for x in (obs, out_big[0]))
    big = torch.as_tensor(5 * high, dtype=torch.float64)[None]
    assert task.reward_fn(o, big, n).item() == pytest.approx(out_big[1], abs=1e-10)
    env.close()


_DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.mark.parametrize("device", _DEVICES)
@pytest.mark.parametrize("name", REGISTERED)
def test_task_fns_stay_on_device(name: str, device: str) -> None:
    task = make_task(name)
    obs = torch.randn(8, task.obs_dim, device=device) * 0.1
    act = torch.rand(8, task.act_dim, device=device) * 2 - 1
    reward = task.reward_fn(obs, act, obs)
    assert reward.device.type == device and reward.shape == (8,)
    assert task.termination_fn(obs, act, obs).device.type == device
    assert task.obs_preproc(obs).device.type == device
    pred = task.targ_proc(obs, obs)
    assert task.obs_postproc(obs, pred).device.type == device


def test_importing_tasks_defers_new_envs() -> None:
    """``import pets_torch.tasks`` registers the new ids but loads no MuJoCo env class."""
    code = (
        "import sys, pets_torch.tasks, gymnasium as gym;"
        "ids = ('PETSHalfCheetah-v0', 'PETSReacher3D-v0', 'PETSPusher-v0');"
        "assert all(i in gym.registry for i in ids);"
        "mods = ('pets_torch.envs.pets_halfcheetah', 'pets_torch.envs.reacher3d',"
        " 'pets_torch.envs.pets_pusher');"
        "assert not any(m in sys.modules for m in mods);"
        "assert 'mujoco' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_gym_make_directly() -> None:
    import pets_torch.envs  # noqa: F401

    ids_and_dims = (("PETSHalfCheetah-v0", 18), ("PETSReacher3D-v0", 17), ("PETSPusher-v0", 20))
    for env_id, dim in ids_and_dims:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=0)
        assert obs.shape == (dim,) and obs.dtype == np.float64
        env.close()
