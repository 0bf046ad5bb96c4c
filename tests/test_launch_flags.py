"""The launchers' command line declared once (:class:`runs.launch.flags.LauncherFlags`): the
parser is generated from its fields, a flag is given at most once, flags built in Python are
checked as typed ones are, and a run's config.json rebuilds the configs it was written from."""
import dataclasses
import json

import pytest

from pets_torch.mpc import PlannerConfig
from pets_torch.tasks import TASKS
from runs.launch.custom_launcher import CustomFlags
from runs.launch.flags import LauncherFlags, field_docs, flag_name, launcher_parser
from runs.launch.launchers import LAUNCHERS
from runs.launch.models import MODELS
from runs.launch.presets import PRESET_NAMES, get_preset
from runs.rundir import jsonable
from runs.rundir.config import from_saved
from runs.rundir.errors import RunFileError

PARSER = launcher_parser(LAUNCHERS["cartpole"])


def _parse(argv):
    return LauncherFlags.from_namespace(PARSER.parse_args(argv))


def test_every_field_is_a_flag_whose_help_is_its_docstring():
    docs = field_docs(LauncherFlags)
    by_flag = {a.option_strings[0]: a for a in PARSER._actions if a.option_strings}
    for f in dataclasses.fields(LauncherFlags):
        assert flag_name(f.name) in by_flag, f.name
        if f.name != "env":  # --env's help is the launcher's list of variants
            first_words = docs[f.name].split("{")[0][:40]
            assert by_flag[flag_name(f.name)].help.startswith(first_words), f.name


@pytest.mark.parametrize("argv, shown", [
    (["--seed", "0", "--seed", "3"], "--seed given twice (0 and 3); give it once"),
    (["--terminal-value", "--terminal-value"], "--terminal-value given twice; give it once"),
    (["--population", "20", "--population=40"], "--population given twice (20 and 40)"),
])
def test_a_flag_given_twice_is_refused_in_one_line(argv, shown, capsys):
    with pytest.raises(SystemExit) as stop:
        PARSER.parse_args(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and shown in err and err.count("\n") == 1


def test_the_argv_of_flags_parses_back_to_the_same_flags():
    flags = _parse(["--model", "epinet", "--population", "37", "--epistemic-bonus", "0.125",
                    "--terminal-value", "--epinet-hidden", "20,30", "--no-progress",
                    "--seed", "4", "--index-spread-weight", "-0.3333333333"])
    assert _parse(flags.argv()) == flags
    assert "--seed" in flags.argv() and "--trials" not in flags.argv()


@pytest.mark.parametrize("changes, shown", [
    ({"population": 0}, "population: 0 must be >= 1"),
    ({"model": "gp"}, "model 'gp' is not one of ensemble, epinet, epinets"),
    ({"epistemic_bonus": float("nan")}, "epistemic_bonus:"),
])
def test_flags_built_in_python_are_checked_as_typed_ones(changes, shown):
    with pytest.raises(ValueError, match=shown.replace("(", r"\(").replace(")", r"\)")):
        LauncherFlags(**changes).checked()


def test_a_custom_envs_flags_parse_back_from_their_argv():
    from runs.launch.custom_launcher import LAUNCHER, custom_parser

    flags = CustomFlags(env="custom", env_id="Pendulum-v1", reward="m:f",
                        env_kwargs={"g": 9.5, "max_episode_steps": 50}, seed=2)
    parsed = CustomFlags.from_namespace(custom_parser(LAUNCHER).parse_args(flags.argv()))
    assert parsed == flags and flags.argv()[:2] == ["--env-id", "Pendulum-v1"]


def test_the_api_groups_are_the_flags_it_maps():
    assert "population" in CustomFlags.group("planner")
    assert "epinet_hidden" in CustomFlags.group("training")
    assert not set(CustomFlags.group("planner")) & set(CustomFlags.group("training"))


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_config_json_rebuilds_every_presets_planner_and_model_configs(preset):
    for task in TASKS:
        p = get_preset(task, preset)
        for model in MODELS:
            for config in (p.planner, p.model_config(model)):
                saved = json.loads(json.dumps(jsonable(config)))
                assert from_saved(type(config), saved) == config, (task, model)


def test_config_json_with_an_unknown_setting_is_refused_in_one_line():
    saved = json.loads(json.dumps(jsonable(get_preset("cartpole", "fast").planner)))
    saved["cem"]["temperature"] = 1.0
    with pytest.raises(RunFileError, match="'planner.cem.temperature' is not a setting"):
        from_saved(PlannerConfig, saved, "planner")
