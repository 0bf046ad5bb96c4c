"""Run directories come from anyone: no reader of ``checkpoint.pt`` runs what a file holds.

A checkpoint with one extra entry whose unpickling would write a marker file is refused by
every reader (a launcher's ``--resume``, ``runs.video``, ``runs.evaluate`` of the run and of
``--data``, the sweep's resume), with one line naming the file, exit code 2, and no marker.
A checkpoint pickled by an older version (numpy arrays in it) is refused the same way, its line
naming the conversion; ``runs.convert_checkpoint --trust`` turns it into today's format, bit for
bit, and the run resumes from it to the results of an uninterrupted run.
"""
import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pets_torch.loop import Hooks, Streams, run_pets
from runs import convert_checkpoint, evaluate, sweep, video
from runs.drive import plan, ray_runs, reuse
from runs.inspect.run_model import state_arrays
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.launch.presets import make_model
from runs.launch.settings import resolve
from runs.rundir import (
    COMPARE_ARGV,
    RunFileError,
    impurity,
    load_checkpoint,
    read_trials,
    save_checkpoint,
)
from usage import usage_error

TINY = ["--episode-length", "10", "--population", "20", "--particles", "5", "--horizon", "5"]
LAUNCHER = LAUNCHERS["cartpole"]
TIMING = {"train_s", "plan_ms_per_step", "episode_s", "wall_s"}


class WritesMarker:
    """Unpickled, it writes ``path``: what a hostile checkpoint entry could do instead."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return exec, (f"open({str(self.path)!r}, 'w').write('ran')",)


def _launcher(argv):
    return runner.main(LAUNCHER, argv)


@pytest.fixture(scope="module")
def sweep_spec(tmp_path_factory) -> plan.PlannedRun:
    """The sweep's plan of one tiny cartpole ensemble run of 2 trials."""
    out = tmp_path_factory.mktemp("sweep")
    flags = ["--envs", "cartpole", "--models", "ensemble", "--seeds", "0", "--trials", "2",
             "--cpus-per-run", "1", "--out", str(out), "--", *TINY]
    [spec] = plan.plan_runs(sweep.parse_settings(flags).grid, sweep.PROG)
    return spec


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory, sweep_spec) -> Path:
    """That run, finished, as the sweep launches and tags it."""
    runs_dir = tmp_path_factory.mktemp("runs")
    torch.set_num_threads(1)
    run = _launcher([*sweep_spec.argv, "--out", str(runs_dir), "--no-progress"])
    (run / COMPARE_ARGV).write_text(json.dumps(list(sweep_spec.argv)))
    return run


def _copy(run: Path, dest: Path) -> Path:
    return Path(shutil.copytree(run, dest))


def _hostile(finished_run: Path, dest: Path, marker: Path) -> Path:
    """A copy of the finished run whose checkpoint has one more entry, a :class:`WritesMarker`."""
    run = _copy(finished_run, dest)
    checkpoint = load_checkpoint(run / "checkpoint.pt")
    torch.save({**checkpoint, "note": WritesMarker(marker)}, run / "checkpoint.pt")
    return run


def _files(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


def _refusal(line: str, prog: str, run: Path, held: str) -> None:
    path = run / "checkpoint.pt"
    assert line.startswith(f"{prog}: error: {path}: refused: it holds an object of {held}"), line
    assert line.endswith(f"convert it: python -m runs.convert_checkpoint {run} --trust"), line


@pytest.mark.slow
def test_the_hostile_entry_runs_under_full_pickle(finished_run, tmp_path):
    """The checkpoint the readers below refuse really would run code if unpickled."""
    marker = tmp_path / "marker"
    run = _hostile(finished_run, tmp_path / "run", marker)
    torch.load(run / "checkpoint.pt", weights_only=False)
    assert marker.read_text() == "ran"


@pytest.mark.slow
@pytest.mark.parametrize("reader", ["resume", "video", "evaluate", "evaluate --data"])
def test_every_reader_refuses_a_checkpoint_that_would_run_code(finished_run, tmp_path, capsys,
                                                                reader):
    marker = tmp_path / "marker"
    run = _hostile(finished_run, tmp_path / "hostile", marker)
    before = _files(run)
    if reader == "resume":
        line = usage_error(_launcher, ["--resume", str(run)], capsys)
        prog = LAUNCHER.prog
    elif reader == "video":
        line = usage_error(video.main, [str(run), "--out", str(tmp_path / "x.gif")], capsys)
        prog = "python -m runs.video"
    elif reader == "evaluate":
        line = usage_error(evaluate.main, [str(run), "--episodes", "1"], capsys)
        prog = "python -m runs.evaluate"
    else:  # the model of a clean run, fitted on the hostile run's transitions
        clean = _copy(finished_run, tmp_path / "clean")
        line = usage_error(evaluate.main, [str(clean), "--data", str(run), "--episodes", "1"],
                           capsys)
        prog = "python -m runs.evaluate"
    _refusal(line, prog, run, "exec")
    assert not marker.exists()
    assert _files(run) == before  # nothing was started
    assert not (tmp_path / "x.gif").exists()


@pytest.mark.slow
def test_the_sweep_refuses_to_resume_a_checkpoint_that_would_run_code(finished_run, sweep_spec,
                                                                      tmp_path):
    marker = tmp_path / "marker"
    runs_dir = tmp_path / "runs"
    runs_dir.mkdir()
    run = _hostile(finished_run, runs_dir / finished_run.name, marker)
    # the last trial's row gone: the run looks cut off, so the sweep resumes it
    rows = read_trials(run / "trials.csv")[:-1]
    with (run / "trials.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    assert reuse.find_resumable_run(runs_dir, sweep_spec.config) == run
    with pytest.raises(ray_runs.RunFailed) as failed:
        ray_runs.execute_run(sweep_spec, str(runs_dir), 1)
    _refusal(str(failed.value), LAUNCHER.prog, run, "exec")
    assert not marker.exists()


@pytest.mark.slow
def test_todays_checkpoint_is_plain_and_loads_safely(finished_run):
    checkpoint = load_checkpoint(finished_run / "checkpoint.pt")
    assert impurity(checkpoint) is None
    assert checkpoint["trial"] == 2
    assert [t.dtype for t in checkpoint["buffer"].values()] == [torch.float32] * 3
    # the env's PCG64 state: 128-bit Python ints, which torch's weights-only unpickler takes
    rng = checkpoint["env_rng"]
    assert rng["bit_generator"] == "PCG64" and isinstance(rng["state"]["state"], int)
    assert set(checkpoint["generators"]) == set(Streams.names())
    assert all(g.dtype == torch.uint8 for g in checkpoint["generators"].values())


def test_a_checkpoint_is_written_plain_or_not_at_all(tmp_path):
    path = tmp_path / "checkpoint.pt"
    with pytest.raises(TypeError, match=r"holds buffer\.obs: numpy\.ndarray"):
        save_checkpoint({"trial": 0, "buffer": {"obs": np.zeros(2)}}, path)
    assert not path.exists()
    state = {"trial": 3, "rng": {"state": 2**127 + 5, "name": "PCG64"}, "t": (1.5, None, True),
             "x": torch.arange(4, dtype=torch.int32)}
    save_checkpoint(state, path)
    loaded = load_checkpoint(path)
    assert convert_checkpoint.same(state, loaded) and loaded["rng"]["state"] == 2**127 + 5


@pytest.mark.parametrize("cut", [0, 9, -1])
def test_a_damaged_checkpoint_is_one_line(tmp_path, cut):
    """Empty, a few bytes (``cut short``: a pickle GLOBAL opcode to a plain unpickler), or a
    real checkpoint less its last byte: not unpickled, and one line saying so."""
    path = tmp_path / "checkpoint.pt"
    save_checkpoint({"trial": 0, "x": torch.zeros(3)}, path)
    path.write_bytes(b"cut short"[:cut] if cut >= 0 else path.read_bytes()[:cut])
    with pytest.raises(RunFileError) as err:
        load_checkpoint(path)
    assert str(err.value) == (f"{path}: not a readable checkpoint (not the zip archive "
                              "torch.save writes: cut short, or another file)")


def _old_style(state: dict, model_too: bool) -> dict:
    """``state`` as the older version wrote it: the buffer (and the epinet's state) as numpy."""
    def numpy(tree):
        if isinstance(tree, dict):
            return {k: numpy(v) for k, v in tree.items()}
        if isinstance(tree, list):
            return [numpy(v) for v in tree]
        return tree.numpy() if isinstance(tree, torch.Tensor) else tree

    return {**state, "buffer": numpy(state["buffer"]),
            "model": numpy(state["model"]) if model_too else state["model"]}


@pytest.mark.slow
def test_an_old_checkpoint_converts_with_trust_and_resumes_to_the_same_results(
        finished_run, tmp_path, capsys):
    # The run's checkpoint after trial 1, made again (the same seed, settings and thread count)
    # and written as the older version pickled it.
    run = _copy(finished_run, tmp_path / "old")
    settings = resolve(LAUNCHER, ["--resume", str(run)])
    torch.set_num_threads(settings.threads)
    streams = Streams.from_seed(settings.seed, settings.device)
    model = make_model(settings.model, settings.task, settings.preset, streams, settings.device)
    saved: list[dict] = []
    run_pets(settings.task, model, settings.preset.planner, 1, streams, settings.device,
             hooks=Hooks(save_checkpoint=saved.append), eval_every=settings.eval_every)
    after_trial_1 = saved[-1]
    torch.save(_old_style(after_trial_1, model_too=False), run / "checkpoint.pt")
    old_bytes = (run / "checkpoint.pt").read_bytes()

    line = usage_error(_launcher, ["--resume", str(run)], capsys)
    _refusal(line, LAUNCHER.prog, run, "numpy.")
    line = usage_error(convert_checkpoint.main, [str(run)], capsys)
    assert line.startswith(f"python -m runs.convert_checkpoint: error: {run / 'checkpoint.pt'}: ")
    assert line.endswith("pass --trust if you made it or got it from someone you trust")
    assert (run / "checkpoint.pt").read_bytes() == old_bytes  # untouched without --trust

    assert convert_checkpoint.main([str(run), "--trust"]) is True
    converted = load_checkpoint(run / "checkpoint.pt")
    assert convert_checkpoint.same(after_trial_1, converted)
    assert convert_checkpoint.main([str(run), "--trust"]) is False  # already today's format
    assert "already in today's format" in capsys.readouterr().out

    _launcher(["--resume", str(run), "--no-progress"])
    rows = read_trials(run / "trials.csv")
    reference = read_trials(finished_run / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1", "2"]
    assert ([{k: v for k, v in r.items() if k not in TIMING} for r in rows]
            == [{k: v for k, v in r.items() if k not in TIMING} for r in reference])


def test_an_old_epinet_state_converts_bit_for_bit(tmp_path):
    """The older epinet checkpoint held numpy params, prior, normaliser and adam leaves."""
    from bridge.epinet_dynamics import EpinetDynamics
    from epinet_jax import EpinetConfig

    config = EpinetConfig(hidden=(8, 8, 8), epinet_hidden=(4,), index_dim=2)
    model = EpinetDynamics(3, 2, config, seed=1)
    state = model.get_state()
    assert impurity(state) is None
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"trial": 1, "model": _old_style({"buffer": {}, "model": state}, True)["model"]},
               run / "checkpoint.pt")
    with pytest.raises(RunFileError, match="refused: it holds an object of numpy"):
        load_checkpoint(run / "checkpoint.pt")
    assert convert_checkpoint.convert(run / "checkpoint.pt")
    other = EpinetDynamics(3, 2, config, seed=2)
    assert any(a.tobytes() != b.tobytes()
               for a, b in zip(state_arrays(other.get_state()), state_arrays(state)))
    other.set_state(load_checkpoint(run / "checkpoint.pt")["model"])
    for a, b in zip(state_arrays(other.get_state()), state_arrays(state), strict=True):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_convert_refuses_without_trust_before_reading_anything(tmp_path, capsys):
    line = usage_error(convert_checkpoint.main, [str(tmp_path)], capsys)
    assert "--trust" in line and line.count("\n") == 0


@pytest.mark.slow
@pytest.mark.parametrize("reader", ["resume", "evaluate"])
def test_a_malformed_config_json_is_one_line_naming_it(finished_run, tmp_path, capsys, reader):
    run = _copy(finished_run, tmp_path / "run")
    (run / "config.json").write_text('{"task": "cartpole",')
    if reader == "resume":
        line = usage_error(_launcher, ["--resume", str(run)], capsys)
    else:
        line = usage_error(evaluate.main, [str(run), "--episodes", "1"], capsys)
    assert line.endswith(f"error: {run / 'config.json'}: not valid JSON (Expecting property "
                         "name enclosed in double quotes at line 1 column 21)"), line
    (run / "config.json").write_text("[]")
    line = usage_error(_launcher if reader == "resume" else evaluate.main,
                       ["--resume", str(run)] if reader == "resume" else [str(run)], capsys)
    assert line.endswith(f"error: {run / 'config.json'}: holds a JSON list where a JSON object belongs"), line


@pytest.mark.slow
def test_a_malformed_argv_json_is_one_line_naming_it(finished_run, tmp_path, capsys):
    run = _copy(finished_run, tmp_path / "run")
    (run / "argv.json").write_text('["--seed", 1]')
    line = usage_error(video.main, [str(run), "--out", str(tmp_path / "x.gif")], capsys)
    assert line == (f"python -m runs.video: error: {run / 'argv.json'}: not a command line "
                    "(a JSON list of strings)")
