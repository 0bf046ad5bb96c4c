"""The one resolver of a run's settings, and the registries it reads: models, presets by task
family, launchers built from the task registry. In-process and quick: nothing runs."""
from dataclasses import fields, replace

import pytest

from epinet_jax import EpinetConfig
from pets_torch import precision
from pets_torch.ensemble import EnsembleConfig
from pets_torch.tasks import TASKS
from runs.launch.launchers import LAUNCHERS
from runs.launch.models import MODELS, default_threads, model_entry
from runs.launch.owners import launcher_for
from runs.launch.presets import PRESET_NAMES, PRESETS, get_preset, with_default_optimizer
from runs.launch.settings import first_difference, resolve
from usage import usage_error

CARTPOLE = LAUNCHERS["cartpole"]


def _exit_line(capsys, launcher, argv) -> str:
    return usage_error(lambda a: resolve(launcher, a), argv, capsys)


def test_every_registered_model_has_a_config_in_every_preset_of_every_task():
    for task in TASKS:
        for name in PRESET_NAMES:
            preset = get_preset(task, name)
            for model in MODELS:
                config = getattr(preset, model_entry(model).preset_field)
                if config is not None:  # a derived config (the epinets') is tested below
                    assert preset.model_config(model) is config
    assert isinstance(get_preset("cartpole", "fast").model_config("ensemble"), EnsembleConfig)
    assert isinstance(get_preset("cartpole", "fast").model_config("epinet"), EpinetConfig)


def test_model_registry_defaults_and_unknown_names():
    assert default_threads("epinet") == 1 and default_threads("ensemble") is None
    with pytest.raises(ValueError, match="model 'mlp' is not one of"):
        model_entry("mlp")


def test_presets_are_keyed_by_family_with_task_overrides():
    assert set(PRESETS) == {entry.family for entry in TASKS.values()}
    for task, entry in TASKS.items():  # a variant needs no entry of its own
        assert get_preset(task, "paper") == PRESETS[entry.family]["paper"]
    assert get_preset("inverted_pendulum", "fast") == replace(get_preset("cartpole", "fast"), trials=10)
    with pytest.raises(ValueError, match="no presets for task 'pong'"):
        get_preset("pong", "fast")


LAUNCHED = {  # family: (prog, default env, each variant's --env help)
    "cartpole": ("python -m runs.cartpole", "cartpole", {
        "cartpole": "the PETS paper's swing-up, MuJoCo model in this repo, 200 steps",
        "inverted_pendulum": "gymnasium InvertedPendulum-v5, balance, terminates, 1000 steps"}),
    "reacher": ("python -m runs.reacher", "reacher3d", {
        "reacher3d": "the PETS paper's 7-DOF arm reaching a 3-D goal, zero gravity, 150 steps",
        "reacher_gym": "gymnasium Reacher-v5, 2-DOF planar arm, 50 steps"}),
    "pusher": ("python -m runs.pusher", "pusher", {
        "pusher": "the PETS paper's pusher: 20-D obs, L1 reward on the pre-step state, 150 steps",
        "pusher_gym": "gymnasium Pusher-v5: 23-D obs, L2 reward after the step, 100 steps"}),
    "halfcheetah": ("python -m runs.halfcheetah", "halfcheetah", {
        "halfcheetah": "the PETS paper's cheetah: velocity-first 18-D obs, 1000 steps",
        "halfcheetah_gym": "gymnasium HalfCheetah-v5 (made with the x position kept in obs so "
                           "the reward is exact), 1000 steps"}),
    "mountain_car": ("python -m runs.mountain_car", "mountain_car", {
        "mountain_car": "gymnasium MountainCarContinuous-v0: sparse +100 at the goal, 999 steps",
        "mountain_car_tv": "mountain car with a noisy TV: a third observation, U(-1, 1) noise "
        "at positions -0.8 to -0.65, 0 elsewhere, 999 steps"}),
}


def test_launchers_are_the_task_registry_grouped_by_family():
    assert set(LAUNCHERS) == {entry.family for entry in TASKS.values()} == set(LAUNCHED)
    for family, (prog, default_env, envs) in LAUNCHED.items():
        launcher = LAUNCHERS[family]
        assert (launcher.prog, launcher.default_env) == (prog, default_env)
        assert launcher.envs == envs
    assert launcher_for("inverted_pendulum") is CARTPOLE
    with pytest.raises(ValueError, match="task 'pong' is not one of"):
        launcher_for("pong")


def test_the_command_that_continues_a_run_of_each_task():
    from runs.launch.launchers import prog_for

    assert prog_for("inverted_pendulum") == "python -m runs.cartpole"
    assert prog_for("pusher_gym") == "python -m runs.pusher"
    assert prog_for("custom_pendulum_v1") == "python -m runs.custom"
    with pytest.raises(ValueError, match="task 'pong' is not one of"):
        prog_for("pong")


def test_resolve_gives_the_chosen_models_config_and_threads():
    for model in MODELS:
        s = resolve(CARTPOLE, ["--model", model, "--epochs", "3", "--index-dim", "4"])
        assert s.model == model and s.threads == {"ensemble": None, "epinet": 1, "epinets": 1}[model]
        config = s.config()
        assert config["model"] == model
        assert config["model_config"]["epochs"] == 3
        expected = s.preset.model_config(model)
        assert set(config["model_config"]) == {f.name for f in fields(expected)}
    epinet = resolve(CARTPOLE, ["--model", "epinet", "--index-dim", "4"]).model_config
    assert epinet.index_dim == 4
    assert resolve(CARTPOLE, ["--threads", "2"]).threads == 2


def test_max_train_steps_zero_lifts_the_presets_cap():
    for model in MODELS:
        fast = resolve(CARTPOLE, ["--model", model]).model_config
        assert fast.max_train_steps == 2500
        assert resolve(CARTPOLE, ["--model", model, "--max-train-steps", "7"]).model_config.max_train_steps == 7
        assert resolve(CARTPOLE, ["--model", model, "--max-train-steps", "0"]).model_config.max_train_steps is None


def test_noise_beta_sets_icems_exponent_and_only_icems(capsys):
    icem = resolve(CARTPOLE, ["--optimizer", "icem", "--noise-beta", "0"]).preset.planner.cem
    shipped = resolve(CARTPOLE, ["--optimizer", "icem"]).preset.planner.cem
    assert shipped.noise_beta == 2.0 and icem.noise_beta == 0.0
    assert icem.optimizer == "icem"  # still decays and keeps elites
    assert replace(icem, noise_beta=2.0) == shipped
    line = _exit_line(capsys, CARTPOLE, ["--optimizer", "cem", "--noise-beta", "1.5"])
    assert "--noise-beta 1.5 needs --optimizer icem (got --optimizer cem" in line
    assert "must be >= 0" in _exit_line(capsys, CARTPOLE, ["--optimizer", "icem", "--noise-beta", "-1"])


def test_fast_cartpole_plans_with_icem_and_cem_stays_one_flag_away(capsys):
    preset = get_preset("cartpole", "fast")
    default = resolve(CARTPOLE, [])
    icem = default.preset.planner.cem
    assert icem == preset.optimizer("icem") and icem.optimizer == "icem"
    assert (icem.population, icem.noise_beta, icem.init_std_scale) == (100, 2.0, 0.5)
    assert default.run_name.startswith("cartpole-ensemble-tsinf-icem-fast")
    cem = resolve(CARTPOLE, ["--optimizer", "cem"]).preset.planner.cem
    assert cem.optimizer == "cem" and (cem.population, cem.init_std_scale) == (200, 1.0)
    assert with_default_optimizer(preset, "cem").planner.cem == cem
    assert resolve(CARTPOLE, ["--noise-beta", "1"]).preset.planner.cem.noise_beta == 1.0
    line = _exit_line(capsys, CARTPOLE, ["--optimizer", "cem", "--noise-beta", "1"])
    assert "--noise-beta 1 needs --optimizer icem (got --optimizer cem" in line
    assert get_preset("pusher", "fast").default_optimizer == "cem"


def test_fast_reacher3d_plans_with_icem_at_beta_1_and_cem_stays_one_flag_away():
    reacher = LAUNCHERS["reacher"]
    default = resolve(reacher, [])
    assert default.task.name == "reacher3d" and default.run_name.startswith("reacher3d-ensemble-tsinf-icem-fast")
    icem = default.preset.planner.cem
    assert (icem.optimizer, icem.population, icem.noise_beta, icem.init_std_scale) == ("icem", 100, 1.0, 0.5)
    # what the measured run was started with, before the default changed
    given = resolve(reacher, ["--optimizer", "icem", "--noise-beta", "1", "--init-std-scale", "0.5"])
    assert given.config() == default.config()
    cem = resolve(reacher, ["--optimizer", "cem"]).preset.planner.cem
    assert (cem.optimizer, cem.population, cem.elites, cem.init_std_scale) == ("cem", 400, 40, 1.0)
    gym = resolve(reacher, ["--env", "reacher_gym"]).preset.planner.cem  # not measured: CEM
    assert (gym.optimizer, gym.population) == ("cem", 200)


def test_a_resolved_preset_keeps_the_presets_own_optimizers():
    pusher = LAUNCHERS["pusher"]
    shipped = get_preset("pusher", "fast")
    for argv in ([], ["--optimizer", "icem", "--population", "30", "--noise-beta", "1"]):
        preset = resolve(pusher, argv).preset
        assert preset.optimizer("cem") == shipped.optimizer("cem")
        assert preset.optimizer("icem") == shipped.optimizer("icem")
    assert shipped.optimizer("cem").population == 200  # not iCEM's 100 renamed CEM


def test_init_std_scale_sets_the_chosen_optimizers_scale(capsys):
    for optimizer, scale in (("cem", 1.0), ("icem", 0.5)):
        shipped = resolve(CARTPOLE, ["--optimizer", optimizer]).preset.planner.cem
        half = resolve(CARTPOLE, ["--optimizer", optimizer, "--init-std-scale", "0.25"])
        assert shipped.init_std_scale == scale
        assert half.preset.planner.cem == replace(shipped, init_std_scale=0.25)
        assert half.config()["planner"]["cem"]["init_std_scale"] == 0.25
    assert "--init-std-scale: 0 must be > 0" in _exit_line(capsys, CARTPOLE, ["--init-std-scale", "0"])


def test_resolve_checks_the_model_against_the_planner(capsys):
    line = _exit_line(capsys, CARTPOLE, ["--particles", "7"])
    assert "num_particles=7 must be a multiple of num_members=5" in line
    assert resolve(CARTPOLE, ["--model", "epinet", "--particles", "7"]).preset.planner.num_particles == 7
    assert resolve(CARTPOLE, ["--particles", "7", "--propagation", "expectation"])
    line = _exit_line(capsys, CARTPOLE, ["--model", "epinet", "--bases", "3", "--particles", "20"])
    assert "num_particles=20 must be a multiple of num_bases=3" in line
    three = resolve(CARTPOLE, ["--model", "epinet", "--bases", "3", "--particles", "21"])
    assert three.preset.epinet.num_bases == 3


def test_first_difference_names_the_dotted_key():
    saved = {"task": "cartpole", "planner": {"horizon": 25, "cem": {"population": 200}}}
    assert first_difference(saved, saved) is None
    today = {"task": "cartpole", "planner": {"horizon": 25, "cem": {"population": 100}}}
    assert first_difference(saved, today) == "planner.cem.population"
    assert first_difference(saved, {**saved, "new": 1}) == "new"
    assert first_difference({**saved, "old": 1}, saved) == "old"


@pytest.mark.parametrize("model", ["ensemble", "epinet"])
def test_auto_dtype_plans_in_float32_where_bfloat16_is_not_in_hardware(monkeypatch, model):
    launcher = LAUNCHERS["reacher"]
    assert get_preset("reacher3d", "fast").model_config(model).planning_dtype == "bfloat16"
    monkeypatch.setattr(precision, "native_bfloat16", lambda device: False)
    s = resolve(launcher, ["--model", model])
    assert (s.model_config.planning_dtype, s.dtype_fallback) == ("float32", True)
    assert s.config()["model_config"]["planning_dtype"] == "float32"
    s = resolve(launcher, ["--model", model, "--dtype", "bfloat16"])  # insisting is allowed
    assert (s.model_config.planning_dtype, s.dtype_fallback) == ("bfloat16", False)
    monkeypatch.setattr(precision, "native_bfloat16", lambda device: True)
    s = resolve(launcher, ["--model", model])
    assert (s.model_config.planning_dtype, s.dtype_fallback) == ("bfloat16", False)
    s = resolve(launcher, ["--model", model, "--dtype", "float32"])
    assert (s.model_config.planning_dtype, s.dtype_fallback) == ("float32", False)
    # a preset in float32 is left alone: auto never raises the dtype to bfloat16
    mountain = resolve(LAUNCHERS["mountain_car"], ["--model", model])
    assert get_preset("mountain_car", "fast").model_config(model).planning_dtype == "float32"
    assert (mountain.model_config.planning_dtype, mountain.dtype_fallback) == ("float32", False)


@pytest.mark.parametrize("amx, avx512_bf16, native", [
    (False, False, False), (True, False, True), (False, True, True), (True, True, True)])
def test_planning_dtype_follows_the_hardware_probe(monkeypatch, amx, avx512_bf16, native):
    import torch

    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx, raising=False)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16, raising=False)
    assert precision.native_bfloat16("cpu") is native
    assert precision.planning_dtype("bfloat16", "cpu") == ("bfloat16" if native else "float32")
    assert precision.planning_dtype("float32", "cpu") == "float32"


def test_planning_dtype_names_the_allowed_dtypes():
    with pytest.raises(ValueError, match="planning dtype 'float16' is not one of float32, bfloat16"):
        precision.planning_dtype("float16", "cpu")


def test_bad_dtype_is_a_one_line_error(capsys):
    line = _exit_line(capsys, LAUNCHERS["reacher"], ["--dtype", "half"])
    assert "invalid choice: 'half' (choose from 'auto', 'float32', 'bfloat16')" in line


def test_epinets_are_the_tasks_epinet_with_the_ensembles_count_of_bases():
    """``--model epinets`` follows every change to the task's epinet (pusher's prior 1 and
    50 x 50 heads) and to its flags, with one base per ensemble member unless ``--bases``."""
    for task in TASKS:
        preset = get_preset(task, "fast")
        expected = replace(preset.epinet, num_bases=preset.ensemble.num_members)
        assert preset.model_config("epinets") == expected
    pusher = resolve(LAUNCHERS["pusher"], ["--model", "epinets", "--prior-scale", "0.3"])
    config = pusher.model_config
    assert (config.num_bases, config.prior_scale, config.epinet_hidden) == (5, 0.3, (50, 50))
    assert config.planning_dtype == resolve(LAUNCHERS["pusher"], ["--model", "epinet"]
                                            ).model_config.planning_dtype
    assert pusher.run_name.startswith("pusher-epinets-") and pusher.threads == 1
    assert resolve(CARTPOLE, ["--model", "epinets", "--bases", "2", "--particles", "4"]
                   ).model_config.num_bases == 2
    assert resolve(CARTPOLE, ["--model", "epinet"]).model_config.num_bases == 1


def test_epinets_need_particles_in_multiples_of_their_bases(capsys):
    line = _exit_line(capsys, CARTPOLE, ["--model", "epinets", "--particles", "6"])
    assert "num_particles=6 must be a multiple of num_bases=5" in line


@pytest.mark.parametrize("argv, name", [
    ([], "cartpole-ensemble-tsinf-icem-fast-s0"),
    (["--trials", "2", "--seed", "3"], "cartpole-ensemble-tsinf-icem-fast-s3"),
    (["--population", "20", "--horizon", "5", "--episode-length", "10", "--epochs", "1"],
     "cartpole-ensemble-tsinf-icem-fast-pop20-h5-len10-ep1-s0"),
    (["--optimizer", "cem", "--population", "400"], "cartpole-ensemble-tsinf-fast-pop400-s0"),
    (["--model", "epinet", "--prior-scale", "2"], "cartpole-epinet-tsinf-icem-fast-prior2-s0"),
    (["--epistemic-bonus", "1", "--eval-every", "3"],
     "cartpole-ensemble-tsinf-icem-bonus1-fast-eval3-s0"),
])
def test_a_run_is_named_by_every_override_but_its_trials(argv, name):
    """A quick try and the run of the preset get names of their own (not ``...-s0-2``): a tag
    for each setting the command line changed, as a record's name has them."""
    assert resolve(LAUNCHERS["cartpole"], argv).run_name == name
