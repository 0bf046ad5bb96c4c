"""The noisy-TV mountain car (docs/design.md section 11.3): gymnasium's checker, seeding, where
the TV shows noise, and the task that counts the steps spent there."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from pets_torch.envs.mountain_car_tv import ENV_ID, TV_BAND, MountainCarTVEnv
from pets_torch.tasks import TASKS, make_task
from pets_torch.tasks.mountain_car import in_tv_band


def test_passes_the_gymnasium_env_checker() -> None:
    # its only render mode draws with pygame, which the project does not install
    check_env(MountainCarTVEnv(), skip_render_check=True)


def _episode(seed: int, steps: int) -> np.ndarray:
    env = make_task("mountain_car_tv").make_env()
    obs, _ = env.reset(seed=seed)
    # pumping: push with the velocity, which swings the car through the band and back
    seen = [obs]
    for _ in range(steps):
        obs, *_ = env.step(np.array([1.0 if obs[1] >= 0 else -1.0], dtype=np.float32))
        seen.append(obs)
    env.close()
    return np.stack(seen)


def test_seeded_episodes_repeat_and_seeds_differ() -> None:
    a, b, other = _episode(3, 120), _episode(3, 120), _episode(4, 120)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:, 2], other[:, 2])


def test_tv_is_noise_in_its_band_and_zero_elsewhere() -> None:
    obs = _episode(3, 120)
    band = (obs[:, 0] >= TV_BAND[0]) & (obs[:, 0] <= TV_BAND[1])
    assert 5 <= band.sum() < len(obs)  # the swing passes through it
    assert np.all(obs[~band, 2] == 0.0)
    tv = obs[band, 2]
    assert np.all(np.abs(tv) <= 1.0) and len(np.unique(tv)) == len(tv)  # a fresh draw each step
    # the task's band is the env's
    np.testing.assert_array_equal(in_tv_band(torch.as_tensor(obs)).numpy(), band)


def test_dynamics_are_mountain_cars() -> None:
    tv, plain = make_task("mountain_car_tv").make_env(), gym.make("MountainCarContinuous-v0")
    obs_tv, _ = tv.reset(seed=7)
    obs, _ = plain.reset(seed=7)
    for t in range(150):
        act = np.array([np.sin(0.1 * t)], dtype=np.float32)
        np.testing.assert_array_equal(obs_tv[:2], obs)
        obs_tv, r_tv, term_tv, _, _ = tv.step(act)
        obs, r, term, _, _ = plain.step(act)
        assert (r_tv, term_tv) == (r, term)


def test_registered_as_a_mountain_car_variant() -> None:
    entry = TASKS["mountain_car_tv"]
    task = make_task("mountain_car_tv")
    assert (entry.family, entry.family_default, task.env_id, task.obs_dim) == (
        "mountain_car", False, ENV_ID, 3)
    assert gym.spec(ENV_ID).max_episode_steps == task.episode_length == 999
    assert make_task("mountain_car").region_fn is None and task.region_fn is in_tv_band


def test_model_sees_the_car_and_predicts_the_next_frame() -> None:
    task = make_task("mountain_car_tv")
    obs = torch.tensor([[-0.75, 0.015625, 0.5]])  # binary fractions: exact in float32
    nxt = torch.tensor([[-0.734375, 0.0234375, -0.25]])
    assert task.obs_preproc(obs).tolist() == [[-0.75, 0.015625]]
    target = task.targ_proc(obs, nxt)
    assert target.tolist() == [[0.015625, 0.0078125, -0.25]]
    assert task.obs_postproc(obs, target).tolist() == nxt.tolist()


@pytest.mark.parametrize("position, inside", [(-0.8, True), (-0.65, True), (-0.7, True),
                                              (-0.81, False), (-0.64, False), (-0.5, False)])
def test_band_edges(position: float, inside: bool) -> None:
    obs = torch.tensor([[position, 0.0, 0.0]], dtype=torch.float64)
    assert in_tv_band(obs).tolist() == [inside]


def test_trials_csv_holds_the_share_of_steps_in_the_band(tmp_path) -> None:
    """The launcher's trial log has ``region_share``: the share of each trial's steps whose
    state is in the band, as counted from the run's own transitions; blank on a task without
    a region (and ``value_mse`` blank without a terminal value)."""
    from pets_torch.buffer import ReplayBuffer
    from runs.drive import summary
    from runs.launch import runner
    from runs.launch.launchers import LAUNCHERS
    from runs.rundir import load_checkpoint, read_trials

    tiny = ["--trials", "1", "--episode-length", "40", "--population", "20", "--particles", "5",
            "--horizon", "5", "--epochs", "1", "--threads", "1", "--no-progress",
            "--no-tensorboard", "--out", str(tmp_path)]
    run = runner.main(LAUNCHERS["mountain_car"], ["--env", "mountain_car_tv", *tiny])
    rows = read_trials(run / "trials.csv")
    obs, _, _ = ReplayBuffer.from_state(load_checkpoint(run / "checkpoint.pt")["buffer"]).tensors()
    start = 0
    for row in rows:
        end = int(row["env_steps"])
        share = float(in_tv_band(obs[start:end]).to(torch.float64).mean())
        assert float(row["region_share"]) == pytest.approx(share, abs=1e-4), row["trial"]
        assert row["value_mse"] == ""
        start = end
    plain = runner.main(LAUNCHERS["mountain_car"], tiny)
    assert {r["region_share"] for r in read_trials(plain / "trials.csv")} == {""}
    # compare's table: the percent of the MPC trials' steps in the band, for the TV task only
    mpc = int(rows[-1]["env_steps"]) - int(rows[0]["env_steps"])
    in_band = int(in_tv_band(obs[int(rows[0]["env_steps"]):]).sum())
    [pct] = summary.summary_values("ensemble", [run], float("inf")).metrics["region_pct"]
    assert pct == pytest.approx(100 * in_band / mpc, abs=0.01)
    assert "region_pct" not in summary.summary_values("ensemble", [plain], 0.0).metrics
