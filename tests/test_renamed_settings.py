"""A setting renamed or added since a run was made: the run's files still load as they ran.

The models' planning dtype was ``inference_dtype`` in ``config.json``'s ``model_config`` and in
an epinet checkpoint's ``config``; today it is ``planning_dtype``. CEM's elites were a count,
``planner.cem.elites``; today the config holds their share, ``elite_fraction``. The planner's
``init_std_scale`` did not exist before; every earlier run sampled at 1 (nor did the models'
``min_logvar_gap`` and the epinet's ``num_bases``: 0 and 1). An old run directory
resumes to the results of an uninterrupted run, an old checkpoint loads, and an old record
compares as the same experiment as a new one of the same run.
"""
import json

import pytest

from bridge import EpinetDynamics
from epinet_jax import EpinetConfig
from pets_torch.cem import CEMConfig
from runs.curate.records import preset_drift
from runs.inspect.run_model import state_arrays
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.launch.settings import resolve
from runs.rundir import (
    differences,
    load_checkpoint,
    read_config,
    read_trials,
    save_checkpoint,
    upgrade_config,
)

LAUNCHER = LAUNCHERS["cartpole"]
# CEM: before init_std_scale existed every run planned at scale 1, and cartpole's iCEM plans at 0.5
TINY = ["--episode-length", "10", "--population", "20", "--particles", "5", "--horizon", "5",
        "--trials", "2", "--seed", "3", "--no-progress", "--no-tensorboard", "--optimizer", "cem"]
TIMING = {"train_s", "plan_ms_per_step", "episode_s", "wall_s"}


def _renamed_back(fields: dict) -> dict:
    """``fields`` as a file of before the rename held them: ``inference_dtype``, in its place."""
    return {("inference_dtype" if k == "planning_dtype" else k): v for k, v in fields.items()}


def _elites_back(cem: dict) -> dict:
    """``planner.cem`` as a file of before the elite fraction held it: the count, in its place."""
    count = CEMConfig(**cem).elites
    return {("elites" if k == "elite_fraction" else k): (count if k == "elite_fraction" else v)
            for k, v in cem.items()}


def test_upgrade_config_renames_the_old_key_in_its_place():
    old = {"task": "cartpole", "model": "epinet",
           "model_config": {"hidden": [200, 200], "inference_dtype": "bfloat16", "prior_scale": 1.0},
           "seed": 0}
    kept = json.loads(json.dumps(old))
    new = upgrade_config(old)
    # (and the settings added since at the values it ran with)
    assert new == {"task": "cartpole", "model": "epinet",
                   "model_config": {"min_logvar_gap": 0.0, "num_bases": 1, "hidden": [200, 200],
                                    "planning_dtype": "bfloat16", "prior_scale": 1.0},
                   "seed": 0}
    assert list(new) == ["task", "model", "model_config", "seed"]
    assert list(new["model_config"]) == ["min_logvar_gap", "num_bases", "hidden",
                                         "planning_dtype", "prior_scale"]
    assert old == kept  # the argument is not changed
    assert upgrade_config(new) == new
    # a file holding both names keeps both; one without a model_config, or from before the
    # dtype existed, has nothing to rename
    both = {"model_config": {"inference_dtype": "float32", "planning_dtype": "bfloat16"}}
    assert upgrade_config(both) == both
    assert upgrade_config({"task": "cartpole"}) == {"task": "cartpole"}
    assert upgrade_config({"model_config": {"hidden": [8]}}) == {"model_config": {"hidden": [8]}}


def test_upgrade_config_gives_a_file_from_before_the_init_std_scale_its_value_then():
    old = {"task": "pusher", "planner": {"horizon": 25, "cem": {"population": 200, "elites": 20}}}
    kept = json.loads(json.dumps(old))
    new = upgrade_config(old)
    # and the bonus measure, terminal value and index spread added since: the JSD, no value,
    # PETS's mean over particles
    spread = {"index_spread_weight": 0.0, "index_spread_in": "all"}
    assert new["planner"] == {"bonus_kind": None, "terminal_value": None, **spread, "horizon": 25,
                              "cem": {"init_std_scale": 1.0, "population": 200,
                                      "elite_fraction": 0.1}}
    assert old == kept and upgrade_config(new) == new
    half = {"planner": {"cem": {"population": 200, "init_std_scale": 0.5}}}
    assert upgrade_config(half)["planner"]["cem"] == half["planner"]["cem"]
    assert upgrade_config({"planner": {"horizon": 25}}) == {
        "planner": {"bonus_kind": None, "terminal_value": None, **spread, "horizon": 25}}
    given = {"planner": {"bonus_kind": "variance", "terminal_value": {"discount": 0.9},
                         "index_spread_weight": -1.0, "index_spread_in": "eval"}}
    assert upgrade_config(given) == given  # a value a file has is kept


def test_upgrade_config_reads_an_old_elite_count_as_the_share_that_keeps_it():
    old = {"planner": {"cem": {"population": 200, "elites": 20, "iterations": 5,
                               "init_std_scale": 0.5}}}
    new = upgrade_config(old)["planner"]["cem"]
    assert list(new.items()) == [("population", 200), ("elite_fraction", 0.1), ("iterations", 5),
                                 ("init_std_scale", 0.5)]  # in its place
    assert old["planner"]["cem"]["elites"] == 20 and upgrade_config(upgrade_config(old)) == \
        upgrade_config(old)
    # Every count the launchers set (a tenth, at least one) reads as the share 0.1 they set
    # today, any other as the share that gives the count back.
    for population in range(1, 201):
        for elites in range(1, population + 1):
            cem = upgrade_config({"planner": {"cem": {"population": population, "elites": elites,
                                                      "init_std_scale": 1.0}}})["planner"]["cem"]
            fraction = cem.pop("elite_fraction")
            assert "elites" not in cem
            assert CEMConfig(population=population, elite_fraction=fraction).elites == elites
            assert (fraction == 0.1) is (elites == max(1, population // 10))
    # nothing to rename: a today's file, or one whose count is not a run's
    for cem in ({"population": 20, "elite_fraction": 0.25}, {"population": 20, "elites": "2"},
                {"population": 0, "elites": 1}, {"elites": 2}):
        assert upgrade_config({"planner": {"cem": {**cem, "init_std_scale": 1.0}}})[
            "planner"]["cem"] == {**cem, "init_std_scale": 1.0}


def test_a_config_from_before_the_elite_fraction_is_the_same_experiment():
    for argv in (["--optimizer", "cem"], ["--population", "15"], ["--optimizer", "cem",
                                                                  "--population", "7"]):
        new = runner.resolved_settings(LAUNCHER, [*argv, "--dtype", "bfloat16"])
        old = json.loads(json.dumps(new))
        old["planner"]["cem"] = _elites_back(old["planner"]["cem"])
        assert "elite_fraction" not in old["planner"]["cem"]
        assert upgrade_config(old) == new
        name = "cartpole-ensemble-tsinf-fast-s0"
        assert differences.distinct_name(name, old, new) == name
        assert differences.config_changes(old, new) == differences.config_changes(new, old) == ""
        assert preset_drift(old) == preset_drift(new)
    # another share is another experiment, under its own name
    other = {**new, "planner": {**new["planner"],
                                "cem": {**new["planner"]["cem"], "elite_fraction": 0.2}}}
    assert differences.config_changes(old, other) == "elite_fraction 0.1 -> 0.2"
    assert differences.distinct_name(name, other, old) == "cartpole-ensemble-tsinf-fast-elitefraction0.2-s0"


def test_a_config_from_before_the_init_std_scale_is_the_same_experiment():
    new = runner.resolved_settings(LAUNCHER,
                                   ["--optimizer", "cem", "--dtype", "bfloat16"])  # scale 1
    old = json.loads(json.dumps(new))
    del old["planner"]["cem"]["init_std_scale"]
    name = "cartpole-ensemble-tsinf-fast-s0"
    assert differences.distinct_name(name, old, new) == name
    assert differences.config_changes(old, new) == "" and preset_drift(old) == ""
    half = runner.resolved_settings(LAUNCHER,
                                    ["--optimizer", "cem", "--init-std-scale", "0.5",
                                     "--dtype", "bfloat16"])
    assert differences.distinct_name(name, half, old) == "cartpole-ensemble-tsinf-fast-std0.5-s0"
    assert preset_drift(half) == "std scale 0.5"


@pytest.mark.parametrize("model, added", [("ensemble", {"min_logvar_gap": 0.0}),
                                          ("epinet", {"min_logvar_gap": 0.0, "num_bases": 1})])
def test_a_config_from_before_the_bound_floor_and_the_bases_is_the_same_experiment(model, added):
    # the preset's dtype: auto would plan in float32 on a CPU without bfloat16 matmuls
    new = runner.resolved_settings(LAUNCHER,
                                   ["--model", model, "--dtype", "bfloat16"])
    assert {k: new["model_config"][k] for k in added} == added
    old = json.loads(json.dumps(new))
    for key in added:
        del old["model_config"][key]
    assert upgrade_config(old)["model_config"] == new["model_config"]
    name = f"cartpole-{model}-tsinf-fast-s0"
    assert differences.distinct_name(name, old, new) == name
    assert differences.config_changes(old, new) == "" and preset_drift(old) == ""
    if model == "epinet":
        three = runner.resolved_settings(LAUNCHER,
                                         ["--model", model, "--bases", "3", "--particles", "21"])
        assert three["model_config"]["num_bases"] == 3
        assert differences.distinct_name(name, three, old).endswith("-bases3-s0")


def test_read_config_gives_an_old_file_in_todays_names(tmp_path):
    path = tmp_path / "config.json"
    path.write_text(json.dumps({"task": "cartpole", "env_id": "PetsCartpole-v0",
                                "model_config": {"inference_dtype": "float32"}}))
    assert read_config(path) == {"task": "cartpole", "env_id": "PetsCartpole-v0",
                                 "model_config": {"planning_dtype": "float32"}}


def test_an_old_and_a_new_config_of_one_run_are_the_same_experiment():
    new = runner.resolved_settings(LAUNCHER,
                                   ["--model", "epinet", "--dtype", "bfloat16"])
    old = {**new, "model_config": _renamed_back(new["model_config"])}
    assert "inference_dtype" in old["model_config"] and "planning_dtype" not in old["model_config"]
    name = "cartpole-epinet-tsinf-fast-s0"
    assert differences.distinct_name(name, old, new) == name
    assert differences.distinct_name(name, new, old) == name
    assert differences.config_changes(old, new) == "" and differences.config_changes(new, old) == ""
    assert differences.planner_settings(old)["dtype"] == "bfloat16"
    assert preset_drift(old) == preset_drift(new) == ""
    # the old name still tells another dtype apart
    f32 = {**old, "model_config": {**old["model_config"], "inference_dtype": "float32"}}
    assert differences.distinct_name(name, f32, new) == "cartpole-epinet-tsinf-fast-float32-s0"


def test_an_epinet_checkpoint_with_the_old_config_key_loads():
    config = EpinetConfig(hidden=(8, 8, 8), epinet_hidden=(4,), index_dim=2)
    state = EpinetDynamics(3, 2, config, seed=1).get_state()
    old = {**state, "config": _renamed_back(state["config"])}
    assert "inference_dtype" in old["config"] and "planning_dtype" not in old["config"]
    other = EpinetDynamics(3, 2, config, seed=2)
    other.set_state(old)
    for a, b in zip(state_arrays(other.get_state()), state_arrays(state), strict=True):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    # another planning dtype loads (a resume may change it); another setting does not
    half = {**old, "config": {**old["config"], "inference_dtype": "bfloat16"}}
    other.set_state(half)
    assert other.config.planning_dtype == "float32"
    wider = {**old, "config": {**old["config"], "index_dim": 3}}
    with pytest.raises(ValueError, match=r"differs from this model's: index_dim=3 "
                                         r"\(this model: 2\)$"):
        other.set_state(wider)


@pytest.mark.slow
def test_a_run_directory_with_the_old_key_resumes_to_the_uninterrupted_results(tmp_path):
    """An epinet run stopped after its checkpoint of trial 1, its config.json and checkpoint
    edited back to ``inference_dtype`` (and the config to an elite count and to before
    ``init_std_scale``), resumes and ends with the rows of a run never stopped."""
    def launch(argv):
        return runner.main(LAUNCHER, argv)

    argv = ["--model", "epinet", *TINY]
    full = launch([*argv, "--out", str(tmp_path / "full")])

    def stop_in_trial_2(result):  # logged, but not yet checkpointed: the checkpoint is trial 1's
        if result.trial == 2:
            raise KeyboardInterrupt

    with pytest.raises(SystemExit) as stopped:
        runner.run(resolve(LAUNCHER, [*argv, "--out", str(tmp_path / "old")]),
                   on_trial=stop_in_trial_2)
    assert stopped.value.code == 130
    [run] = (tmp_path / "old").iterdir()
    config = json.loads((run / "config.json").read_text())
    config["model_config"] = _renamed_back(config["model_config"])
    config["planner"]["cem"] = _elites_back(config["planner"]["cem"])
    del config["planner"]["cem"]["init_std_scale"]
    (run / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    checkpoint = load_checkpoint(run / "checkpoint.pt")
    assert checkpoint["trial"] == 1
    checkpoint["model"]["config"] = _renamed_back(checkpoint["model"]["config"])
    save_checkpoint(checkpoint, run / "checkpoint.pt")

    assert launch(["--resume", str(run), "--no-progress"]) == run
    rows, reference = read_trials(run / "trials.csv"), read_trials(full / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1", "2"]
    assert ([{k: v for k, v in r.items() if k not in TIMING} for r in rows]
            == [{k: v for k, v in r.items() if k not in TIMING} for r in reference])
    assert "inference_dtype" in json.loads((run / "config.json").read_text())["model_config"]
