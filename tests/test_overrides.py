"""The one override resolver that the launchers, runs.bench and runs.evaluate share: its rules
on fixed presets, and the same planner from each command's spelling of one override."""
import argparse
import math
from dataclasses import replace

import pytest

from pets_torch.tasks import TASKS
from runs import bench, evaluate
from runs.launch.flags import launcher_parser
from runs.launch.launchers import LAUNCHERS
from runs.launch.overrides import PLANNER_PATHS, as_flag, override_planner, with_paths
from runs.launch.presets import get_preset
from runs.launch.settings import resolve_preset

FAST = get_preset("cartpole", "fast")  # iCEM, population 100 (10 elites), horizon 25, replan 1
CAR = get_preset("mountain_car", "fast")  # replans every 5 steps of a 30-step horizon


def test_population_keeps_the_optimisers_elite_fraction():
    counts = [replace(FAST.planner.cem, population=n).elites for n in (5, 9, 10, 99, 350, 400)]
    assert counts == [1, 1, 1, 9, 35, 40]  # a tenth, rounded down, at least one
    planner = override_planner(FAST.planner, FAST, {"population": 350})
    assert planner.cem == replace(FAST.planner.cem, population=350)
    assert (planner.cem.population, planner.cem.elites) == (350, 35)


# (candidates, elites) of each task's CEM and iCEM in its fast preset, and of both in its paper
# preset: the counts the presets spelled out before the CEM config held the share.
PRESET_ELITES = {
    "cartpole": ((200, 20), (100, 10), (400, 40)),
    "inverted_pendulum": ((200, 20), (100, 10), (400, 40)),
    "reacher3d": ((400, 40), (100, 10), (400, 40)),
    "reacher_gym": ((200, 20), (100, 10), (400, 40)),
    "pusher": ((200, 20), (100, 10), (500, 50)),
    "pusher_gym": ((200, 20), (100, 10), (500, 50)),
    "halfcheetah": ((200, 20), (100, 10), (500, 50)),
    "halfcheetah_gym": ((200, 20), (100, 10), (500, 50)),
    "mountain_car": ((100, 10), (100, 10), (400, 40)),
    "mountain_car_tv": ((100, 10), (100, 10), (400, 40)),
}
ICEM_POPULATIONS = {100: [100, 76, 59, 45, 35], 400: [400, 307, 236, 182, 140],
                    500: [500, 384, 295, 227, 175]}
"""iCEM's candidates per iteration (decay 1.3) from a first population, never under 2K."""


@pytest.mark.parametrize("task", TASKS)
def test_every_preset_keeps_the_elites_it_always_had(task):
    fast, fast_icem, paper = PRESET_ELITES[task]
    for name, optimizer, expected in (("fast", "cem", fast), ("fast", "icem", fast_icem),
                                      ("paper", "cem", paper), ("paper", "icem", paper)):
        cem = get_preset(task, name).optimizer(optimizer)
        assert (cem.population, cem.elites) == expected, (name, optimizer)
        if optimizer == "icem":
            assert [cem.population_at(i) for i in range(cem.iterations)] == \
                ICEM_POPULATIONS[cem.population]
            assert cem.kept_count() == math.ceil(0.3 * cem.elites)


def test_optimizer_is_the_presets_then_the_other_fields():
    planner = override_planner(FAST.planner, FAST, {"optimizer": "cem", "population": 40})
    assert planner.cem.optimizer == "cem" and planner.cem.noise_beta == 0.0
    assert (planner.cem.population, planner.cem.elites) == (40, 4)
    assert planner.cem.iterations == FAST.optimizer("cem").iterations
    icem = override_planner(planner, FAST, {"optimizer": "icem", "noise_beta": 1.5})
    assert icem.cem == replace(FAST.optimizer("icem"), noise_beta=1.5)


def test_a_shorter_horizon_shrinks_the_replan_interval_and_an_explicit_one_must_fit():
    assert CAR.planner.replan_every == 5
    assert override_planner(CAR.planner, CAR, {"horizon": 3}).replan_every == 3
    assert override_planner(CAR.planner, CAR, {"horizon": 10}).replan_every == 5
    assert override_planner(CAR.planner, CAR, {"replan_every": 2}).replan_every == 2
    with pytest.raises(ValueError, match=r"replan_every=9 must be in \[1, horizon=8\]"):
        override_planner(CAR.planner, CAR, {"horizon": 8, "replan_every": 9})


def test_noise_beta_without_icem_is_refused_in_each_commands_spelling():
    cem = override_planner(FAST.planner, FAST, {"optimizer": "cem"})
    with pytest.raises(ValueError) as flag:
        override_planner(cem, FAST, {"noise_beta": 1.0})
    assert str(flag.value) == ("--noise-beta 1 needs --optimizer icem (got --optimizer cem, "
                               "which samples white noise)")
    assert as_flag("population", 400) == "--population 400"
    with pytest.raises(ValueError, match="noise_beta=0.5 needs optimizer=icem"):
        evaluate.planner_variant(cem, "noise_beta=0.5", FAST)


def test_the_launcher_the_bench_and_evaluate_make_one_planner_of_one_override():
    """``--population 300 --particles 10 --horizon 12`` to a launcher, to the bench and as an
    evaluate variant: one CEM (300 candidates, 30 elites) and one planner shape everywhere."""
    parser = launcher_parser(LAUNCHERS["cartpole"])
    args = parser.parse_args(["--population", "300", "--particles", "10", "--horizon", "12"])
    assert isinstance(args, argparse.Namespace)
    launched = resolve_preset(args, FAST).planner
    benched = bench.apply_overrides(FAST, bench.Overrides(population=300, particles=10,
                                                          horizon=12)).planner
    variant = evaluate.planner_variant(FAST.planner, "population=300,particles=10,horizon=12", FAST)
    for planner in (launched, benched, variant):
        assert (planner.cem.population, planner.cem.elites) == (300, 30)
        assert (planner.num_particles, planner.horizon) == (10, 12)
        assert planner.cem.optimizer == "icem"
    # the bench alone replans every step and runs every iteration (no early stop)
    assert benched.replan_every == 1 and benched.cem.min_variance == 0.0
    assert launched.cem == variant.cem and launched.replan_every == variant.replan_every


def test_with_paths_rebuilds_each_config_once_with_all_its_changes():
    planner = with_paths(CAR.planner, {"cem.population": 50, "horizon": 3, "replan_every": 3})
    assert (planner.cem.population, planner.cem.elites, planner.horizon) == (50, 5, 3)
    assert planner.cem.iterations == CAR.planner.cem.iterations  # the rest of the tree kept
    # one at a time, the horizon below the replan interval (5) would be refused on its own
    with pytest.raises(ValueError, match=r"replan_every=5 must be in \[1, horizon=3\]"):
        with_paths(CAR.planner, {"horizon": 3})
    assert all(with_paths(FAST.planner, {path: getattr(FAST.planner.cem, path[4:]) if
                                         path.startswith("cem.") else getattr(FAST.planner, path)})
               == FAST.planner for path in PLANNER_PATHS.values())
    with pytest.raises(ValueError, match="not a planner override: elites"):
        override_planner(FAST.planner, FAST, {"elites": 3})
