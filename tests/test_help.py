"""Every flag of every command line says what it does in ``--help``, and the launchers' help
gives the presets' own values as the defaults."""
import pytest

from runs import bench, compare, evaluate, sweep
from runs.launch.flags import launcher_parser, preset_values
from runs.launch.launchers import LAUNCHERS


@pytest.mark.parametrize("tool", [bench, compare, evaluate, sweep], ids=lambda m: m.__name__)
def test_every_flag_has_help(tool):
    parser = tool.build_parser()
    bare = [a.option_strings[0] for a in parser._actions if a.option_strings and not a.help]
    assert bare == []


def _help(flag: str) -> str:
    parser = launcher_parser(LAUNCHERS["cartpole"])
    (action,) = [a for a in parser._actions if flag in a.option_strings]
    return " ".join(parser._get_formatter()._expand_help(action).split())


@pytest.mark.parametrize("flag, shown", [
    ("--propagation", "(default: the preset's, tsinf)"),
    ("--noise-beta", "(default: the preset's iCEM, fast 2 (reacher3d 1); paper 2)"),
    ("--init-std-scale", "(default: the preset's, CEM 1; iCEM fast 1 (cartpole, "
                         "inverted_pendulum and reacher3d 0.5); paper 1)"),
    ("--optimizer", "(default: the preset's, fast cem (cartpole, inverted_pendulum and "
                    "reacher3d icem); paper cem)"),
    ("--population", "of which the optimiser's elite fraction (0.1) are its elites"),
    ("--replan-every", "(default: the preset's: fast 1 (mountain_car and mountain_car_tv 5); paper 1)"),
    ("--max-train-steps", "(default: the preset's: fast 2500; paper none)"),
    ("--index-dim", "(default: the preset's, 8)"),
    ("--prior-scale", "fast 1 (halfcheetah and halfcheetah_gym 0.1); paper 1)"),
    ("--epinet-hidden", "fast 15,15 (pusher and pusher_gym 50,50); paper 15,15)"),
    ("--dtype", "auto = the preset's (fast bfloat16 (mountain_car and mountain_car_tv float32); "
     "paper float32)"),
    ("--threads", "all cores for the ensemble, 1 for the epinet"),
])
def test_launcher_help_shows_the_presets_values(flag, shown):
    assert shown in _help(flag)


def test_preset_values_name_the_tasks_away_from_the_common_value():
    assert preset_values(lambda p: p.planner.horizon) == (
        "fast 25 (halfcheetah, halfcheetah_gym, mountain_car and mountain_car_tv 30); "
        "paper 25 (halfcheetah and halfcheetah_gym 30)")
    assert preset_values(lambda p: p.planner.num_particles) == "fast 5; paper 20"
