"""Records of runs kept in the repository (``runs.record``) and the report written from them
(``runs.report``): which files a record holds, what run.json says, the report's figures against
figures worked out by hand from the CSVs, and the README summary between its markers."""
import base64
import csv
import json
import math
import os
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import pytest

from runs import record, report, rundir
from runs.curate import figures, render, verdict
from runs.curate.records import load_published, load_record, load_records, preset_drift
from runs.launch.launchers import LAUNCHERS
from runs.launch.presets import get_preset
from runs.launch.runner import resolved_settings
from runs.rundir import TRIAL_COLUMNS, differences, write_config
from usage import usage_error

REPO = Path(__file__).resolve().parent.parent
PNG = base64.b64decode(  # a 1x1 PNG: the record copies it, it need not show a curve
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg==")


def _wall(trial: int) -> float:
    return 10.0 * trial + 0.5


def _plan_ms(model: str) -> str:
    return "250" if model == "epinet" else "100"


def fake_run(root: Path, name: str, returns: list[float], *, model: str = "ensemble",
             seed: int = 0, env: str = "cartpole", planned: int = 20,
             extra_argv: tuple[str, ...] = ()) -> Path:
    """A run directory in the launchers' format: config.json as they resolve it today,
    argv.json, trials.csv (trial t ends at wall_s 10 t + 0.5), a plot and a checkpoint. It
    plans in the preset's dtype whatever this machine's CPU would choose (``--dtype auto``),
    and with CEM unless ``extra_argv`` names the optimiser (cartpole's preset plans with iCEM)."""
    run = root / name
    run.mkdir(parents=True)
    launcher = next(l for l in LAUNCHERS.values() if env in l.envs)
    argv = ["--env", env, "--model", model, "--seed", str(seed), "--trials", str(planned),
            *extra_argv]
    if "--dtype" not in extra_argv:
        argv += ["--dtype", get_preset(env, "fast").model_config(model).planning_dtype]
    if "--optimizer" not in extra_argv:
        argv += ["--optimizer", "cem"]
    write_config(run, resolved_settings(launcher, argv))
    (run / "argv.json").write_text(json.dumps(argv))
    with (run / "trials.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TRIAL_COLUMNS)
        for t, ret in enumerate(returns):
            row = {"trial": t, "env_steps": 200 * (t + 1), "return": ret, "wall_s": f"{_wall(t):.2f}",
                   "train_s": f"{0.5 * t:g}", "plan_ms_per_step": "" if t == 0 else _plan_ms(model),
                   "heldout_nll": "" if t == 0 else f"{1 / t:g}",
                   "epistemic": "" if t == 0 else f"{0.1 / t:g}"}
            w.writerow([row.get(c, "") for c in TRIAL_COLUMNS])
    (run / "learning_curve.png").write_bytes(PNG)  # after trials.csv: up to date
    (run / "checkpoint.pt").write_bytes(b"not copied")
    return run


def _head(repo: Path) -> str:
    return subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()


def _cpu_model() -> str:
    lines = Path("/proc/cpuinfo").read_text().splitlines()
    return next(l.split(":", 1)[1].strip() for l in lines if l.startswith("model name"))


def test_the_cpu_is_named_with_its_family_model_and_matmul_extension():
    zen3 = ("processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\n"
            "model name\t: AMD EPYC\nflags\t\t: fpu sse avx avx2 fma\n\nprocessor\t: 1\n"
            "model name\t: other\n")
    assert record.cpu_model(zen3) == "AMD EPYC (family 25 model 1, AVX2)"
    zen4 = zen3.replace("model\t\t: 1", "model\t\t: 17").replace("avx2", "avx2 avx512f avx512_bf16")
    assert record.cpu_model(zen4) == "AMD EPYC (family 25 model 17, AVX-512 BF16)"
    assert record.cpu_model("model name\t: Some CPU\n") == "Some CPU"
    assert record.cpu_model("model name\t: X\nflags\t: avx512f amx_bf16\n") == "X (AMX)"


# runs.record -------------------------------------------------------------------------------

def test_record_holds_exactly_the_results_and_run_json(tmp_path, git_repo):
    run = fake_run(tmp_path / "results", "cartpole-ensemble-tsinf-fast-s3", [-5.0, 40.0, 120.5],
                   seed=3, extra_argv=("--threads", "2"))
    dest = git_repo / "docs" / "results"
    target = record.record_run(run, dest, repo=git_repo)

    assert target == dest / "cartpole" / "cartpole-ensemble-tsinf-fast-s3"
    assert sorted(p.name for p in target.iterdir()) == [
        "config.json", "learning_curve.png", "run.json", "trials.csv"]
    for name in ("config.json", "trials.csv", "learning_curve.png"):
        assert (target / name).read_bytes() == (run / name).read_bytes()
    meta = json.loads((target / "run.json").read_text())
    assert meta["run"] == run.name and meta["task"] == "cartpole"
    assert meta["commit"] == _head(git_repo)
    assert meta["dirty"] is False  # the records just written do not count
    assert meta["wall_s"] == _wall(2) and meta["trials"] == 2
    assert meta["torch_threads"] == 2
    assert meta["resumed"] is False and meta["restarted"] is False
    assert meta["learning_curve"] == "copied"
    assert meta["machine"]["cpu"].startswith(_cpu_model() + " (family ")
    assert meta["machine"]["cores"] == len(os.sched_getaffinity(0))
    import torch

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    assert meta["machine"]["gpu"] == gpu
    date = datetime.fromisoformat(meta["date"])
    assert date.utcoffset().total_seconds() == 0
    assert abs((datetime.now(timezone.utc) - date).total_seconds()) < 60


def test_dirty_ignores_the_records_but_not_the_code(tmp_path, git_repo):
    dest = git_repo / "docs" / "results"
    record.record_run(fake_run(tmp_path, "r", [0.0, 1.0]), dest, repo=git_repo)
    assert rundir.git_commit(git_repo, exclude=dest) == (_head(git_repo), False)
    assert rundir.git_commit(git_repo)[1] is True  # the untracked records, when not excluded
    (git_repo / "code.py").write_text("x = 2\n")
    assert rundir.git_commit(git_repo, exclude=dest) == (_head(git_repo), True)
    plain = tmp_path / "plain"
    plain.mkdir()
    assert rundir.git_commit(plain) == (None, None)


def test_recording_again_replaces_the_record_and_keeps_cut_off_flags(tmp_path, git_repo):
    run = fake_run(tmp_path, "cartpole-ensemble-tsinf-fast-s0", [-5.0, 40.0])
    dest = tmp_path / "records"
    target = record.record_run(run, dest, resumed=True, repo=git_repo)
    (target / "stale.txt").write_text("from an older record")

    # The run went on: one more trial, and (as while running) no up-to-date plot.
    with (run / "trials.csv").open("a", newline="") as f:
        row = {"trial": 2, "env_steps": 600, "return": 99.0, "wall_s": _wall(2)}
        csv.writer(f).writerow([row.get(c, "") for c in TRIAL_COLUMNS])
    (run / "learning_curve.png").unlink()
    assert record.record_run(run, dest, restarted=True, repo=git_repo) == target
    assert json.loads((target / "run.json").read_text())["source"] == run.name

    meta = json.loads((target / "run.json").read_text())
    assert meta["trials"] == 2 and meta["wall_s"] == _wall(2)
    assert meta["resumed"] is True and meta["restarted"] is True
    assert meta["learning_curve"] == "redrawn"
    assert (target / "learning_curve.png").read_bytes()[:8] == PNG[:8]
    assert (target / "learning_curve.png").stat().st_size > 1000
    assert not (target / "stale.txt").exists()
    assert [p.name for p in target.parent.iterdir()] == [target.name]  # no staging left


def test_records_are_named_by_their_settings_not_their_directory(tmp_path, git_repo):
    dest = tmp_path / "records"
    cem = fake_run(tmp_path, "cartpole-ensemble-tsinf-fast-s0-2", [-5.0, 40.0])
    icem = fake_run(tmp_path, "cartpole-ensemble-tsinf-fast-s0", [-5.0, 30.0],
                    extra_argv=("--optimizer", "icem"))
    assert record.record_run(cem, dest, repo=git_repo).name == "cartpole-ensemble-tsinf-fast-s0"
    target = record.record_run(icem, dest, repo=git_repo)
    assert target.name == "cartpole-ensemble-tsinf-icem-fast-s0"
    assert json.loads((target / "run.json").read_text())["run"] == target.name
    assert sorted(p.name for p in (dest / "cartpole").iterdir()) == [
        "cartpole-ensemble-tsinf-fast-s0", "cartpole-ensemble-tsinf-icem-fast-s0"]


def test_a_rerun_planned_otherwise_keeps_the_old_record_unless_told(tmp_path, git_repo, capsys):
    dest = tmp_path / "records"
    old = fake_run(tmp_path, "reacher3d-ensemble-tsinf-fast-s0", [-500.0, -56.0], env="reacher3d",
                   extra_argv=("--population", "200"))
    new = fake_run(tmp_path, "reacher3d-ensemble-tsinf-fast-s0-2", [-500.0, -40.0], env="reacher3d")
    kept = record.record_run(old, dest, repo=git_repo)
    # named by what sets it apart from today's preset (CEM at 400 candidates for reacher3d)
    assert kept.name == "reacher3d-ensemble-tsinf-fast-pop200-s0"
    with pytest.raises(record.RecordError,
                       match=r"population 200 -> 400.*--name reacher3d-ensemble-tsinf-fast-pop200-"
                             r"pop400-s0,"):
        record.record_run(new, dest, repo=git_repo, name=kept.name)
    assert json.loads((kept / "run.json").read_text())["source"] == old.name

    assert "--replace" in usage_error(record.main, [str(new), "--dest", str(dest), "--name",
                                                    kept.name], capsys)

    record.main([str(new), "--dest", str(dest)])
    assert sorted(p.name for p in (dest / "reacher3d").iterdir()) == [
        "reacher3d-ensemble-tsinf-fast-pop200-s0", "reacher3d-ensemble-tsinf-fast-s0"]
    with pytest.raises(SystemExit):
        record.main([str(new), str(old), "--dest", str(dest), "--name", "x"])
    with pytest.raises(record.RecordError, match="plain folder name"):
        record.record_run(new, dest, repo=git_repo, name="../x")

    replaced = record.record_run(new, dest, repo=git_repo, name=kept.name, replace=True)
    assert replaced == kept
    assert json.loads((kept / "run.json").read_text())["source"] == new.name
    assert differences.setting_changes(json.loads((old / "config.json").read_text()),
                               json.loads((new / "config.json").read_text())) == "population 200 -> 400"


def test_a_run_trained_otherwise_keeps_the_old_record_but_another_device_does_not(tmp_path,
                                                                                  git_repo):
    """Every setting of config.json counts, not only the planner's: a short try of the same
    seed and planner (fewer trials, epochs and steps) must not replace a longer run's record;
    the device it ran on says where, not what, it ran."""
    dest = tmp_path / "records"
    longer = fake_run(tmp_path, "longer", [0.0, 10.0, 20.0], planned=2, extra_argv=("--epochs", "3"))
    short = fake_run(tmp_path, "short", [0.0, 5.0], planned=1,
                     extra_argv=("--epochs", "1", "--episode-length", "10"))
    kept = record.record_run(longer, dest, repo=git_repo)
    assert kept.name == "cartpole-ensemble-tsinf-fast-ep3-s0"
    assert record.record_run(short, dest, repo=git_repo).name == (
        "cartpole-ensemble-tsinf-fast-len10-ep1-s0")  # its own name: nothing to refuse
    with pytest.raises(record.RecordError) as refused:
        record.record_run(short, dest, repo=git_repo, name=kept.name)
    assert str(refused.value) == (
        f"{kept} records a run of other settings (episode_length 200 -> 10, trials 2 -> 1, "
        "epochs 3 -> 1); keep both with --name cartpole-ensemble-tsinf-fast-ep3-len10-t1-ep1-s0, "
        "or pass --replace")
    assert json.loads((kept / "run.json").read_text())["source"] == longer.name

    elsewhere = fake_run(tmp_path, "elsewhere", [0.0, 11.0, 21.0], planned=2,
                         extra_argv=("--epochs", "3"))
    config = json.loads((elsewhere / "config.json").read_text())
    (elsewhere / "config.json").write_text(json.dumps({**config, "device": "cuda"}))
    assert differences.config_changes(json.loads((longer / "config.json").read_text()),
                                 json.loads((elsewhere / "config.json").read_text())) == ""
    assert record.record_run(elsewhere, dest, repo=git_repo) == kept
    assert json.loads((kept / "run.json").read_text())["source"] == elsewhere.name


def test_config_changes_name_a_setting_one_config_lacks():
    old = {"task": "cartpole", "model_config": {"epochs": 5}, "planner": {"horizon": 25}}
    new = {"task": "cartpole", "model_config": {"epochs": 5, "hidden": [200, 200]},
           "planner": {"horizon": 30}}
    assert differences.config_changes(old, new) == "horizon 25 -> 30, hidden absent -> 200,200"
    assert differences.distinct_name("mine-s0", new, old) == "mine-h30-hidden200,200-s0"


def test_threads_null_when_not_given_with_the_default_named(tmp_path):
    epinet = fake_run(tmp_path, "e", [0.0], model="epinet")
    threads, note = record.torch_threads(epinet, json.loads((epinet / "config.json").read_text()))
    assert threads is None and "default" in note and "1 for the epinet" in note
    ens = fake_run(tmp_path, "n", [0.0])
    threads, note = record.torch_threads(ens, json.loads((ens / "config.json").read_text()))
    assert threads is None and "all usable cores" in note
    eq = fake_run(tmp_path, "q", [0.0], extra_argv=("--threads=3",))
    assert record.torch_threads(eq, {}) == (3, "--threads")


def test_bad_run_dir_exits_2_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "runs.record", str(tmp_path / "nope"),
                           "--dest", str(tmp_path / "records")],
                          cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"python -m runs.record: error: {tmp_path / 'nope'}: not a directory"]
    assert not (tmp_path / "records").exists()


@pytest.mark.parametrize("breakage, message", [
    ("no_trials", "not a run directory (no trials.csv)"),
    ("header_only", "no finished trial yet"),
    ("bad_number", "line 3 is not the row of trial 1 (return is"),
])
def test_unusable_run_dirs_are_refused_before_anything_is_written(tmp_path, capsys, breakage, message):
    good = fake_run(tmp_path, "good", [0.0, 1.0])
    bad = fake_run(tmp_path, "bad", [0.0, 1.0])
    trials = bad / "trials.csv"
    if breakage == "no_trials":
        trials.unlink()
    elif breakage == "header_only":
        trials.write_text(",".join(TRIAL_COLUMNS) + "\n")
    else:
        trials.write_text(trials.read_text().replace("\n1,400,1.0,", "\n1,400,oops,"))
    err = usage_error(record.main, [str(good), str(bad), "--dest", str(tmp_path / "records")], capsys)
    assert message in err
    assert not (tmp_path / "records").exists()  # not even the good run


@pytest.mark.slow
def test_records_a_real_run(tmp_path):
    from runs.launch import runner

    launcher = LAUNCHERS["cartpole"]
    run = runner.main(launcher,
                   ["--trials", "1", "--episode-length", "10", "--population", "20",
                    "--particles", "5", "--horizon", "5", "--epochs", "1", "--threads", "1",
                    "--out", str(tmp_path / "results"), "--no-progress"])
    record.main([str(run), "--dest", str(tmp_path / "records")])
    # the record's name says every setting the command line changed but the trial count
    name = "cartpole-ensemble-tsinf-icem-fast-pop20-h5-len10-ep1-s0"
    assert run.name == name  # the run directory's name has the same tags
    target = tmp_path / "records" / "cartpole" / name
    assert sorted(p.name for p in target.iterdir()) == [
        "config.json", "learning_curve.png", "run.json", "trials.csv"]
    meta = json.loads((target / "run.json").read_text())
    rows = list(csv.DictReader((run / "trials.csv").open()))
    assert meta["trials"] == 1 and meta["wall_s"] == float(rows[-1]["wall_s"])
    assert meta["torch_threads"] == 1 and meta["learning_curve"] == "copied"
    assert load_record(target).returns == tuple(float(r["return"]) for r in rows)


# runs.report -------------------------------------------------------------------------------

# Hand-worked figures. Cartpole's published figure is 180 within 15 trials, tolerance 10.
# ensemble s0: return 8 t, except 165 at trial 12 and 190 at trial 20; trial 0 (random) is 500
#   and must not count. Best 190 (trial 20); best within 15 trials 165; return at 10: 80.
# ensemble s1: return 14 t to trial 12. Best 168 (trial 12); at 10: 140.
# Over both: best 179.0 (168-190); within 15 trials 166.5 < 170, so not reached (the best over
#   all trials, 179, would pass: the check must use the published trial budget).
# epinet s0: best 181 (trial 2) within 3 trials: reached. inverted_pendulum: no published figure.
S0 = [500.0] + [8.0 * t for t in range(1, 21)]
S0[12], S0[20] = 165.0, 190.0
S1 = [-5.0] + [14.0 * t for t in range(1, 13)]
EPINET = [-5.0, 20.0, 181.0, 150.0]
PENDULUM = [3.0, 9.0, 50.0]


@pytest.fixture
def records(tmp_path, git_repo) -> Path:
    runs, dest = tmp_path / "results", tmp_path / "docs" / "results"
    for name, rets, kw in [
        ("cartpole-ensemble-tsinf-fast-s0", S0, {}),
        ("cartpole-ensemble-tsinf-fast-s1", S1, {"seed": 1, "planned": 15}),
        ("cartpole-epinet-tsinf-fast-s0", EPINET, {"model": "epinet"}),
        ("inverted_pendulum-ensemble-tsinf-fast-s0", PENDULUM, {"env": "inverted_pendulum"}),
    ]:
        record.record_run(fake_run(runs, name, rets, **kw), dest,
                          resumed=name.endswith("s1"), repo=git_repo)
    return dest


def test_summaries_match_the_hand_worked_figures(records):
    recs = load_records(records)
    assert [(r.task, r.label, r.seed) for r in recs] == [
        ("cartpole", "ensemble", 0), ("cartpole", "ensemble", 1), ("cartpole", "epinet", 0),
        ("inverted_pendulum", "ensemble", 0)]
    s0, s1 = figures.run_summary(recs[0]), figures.run_summary(recs[1])
    assert (s0.best, s0.best_trial, s0.trials, s0.wall_s) == (190.0, 20, 20, 200.5)
    assert s0.at == {10: 80.0, 25: None, 50: None, 100: None}
    assert (s1.best, s1.best_trial, s1.at[10], s1.trials) == (168.0, 12, 140.0, 12)
    assert figures.best_so_far(recs[1])[1][-1] == 168.0

    published = load_published()
    groups = {(g.task, g.model): g for g in figures.summary_rows(recs, published)}
    ens = groups["cartpole", "ensemble"]
    assert ens.seeds == (0, 1) and ens.trials == (20, 12) and ens.best == (190.0, 168.0)
    assert ens.best_mean == 179.0
    assert ens.best_within_published == (165.0, 168.0)
    assert ens.published.target == 170.0 and ens.reached is False
    assert groups["cartpole", "epinet"].reached is True
    assert groups["inverted_pendulum", "ensemble"].published is None
    assert groups["inverted_pendulum", "ensemble"].reached is None


def test_report_tables_plots_and_provenance(records, tmp_path, git_repo):
    out = tmp_path / "docs" / "results.md"
    written = report.write_report(records, out, readme=None)
    md = out.read_text()
    assert ("| cartpole | ensemble | fast | 2 (0, 1) | 12–20 | 179.0 (168.0–190.0) "
            "| 180 in 15 trials | 166.5 vs 170: not reached |") in md
    assert ("| cartpole | epinet | fast | 1 (0) | 3 | 181.0 | 180 in 15 trials "
            "| 181.0 vs 170: reached |") in md
    assert "| inverted_pendulum | ensemble | fast | 1 (0) | 2 | 50.0 | – | – |" in md
    assert ("| ensemble | fast | 0 | 190.0 (trial 20) | 180 | 80.0 | – | – | – | 20 | 15 "
            "| 200 s (3.3 min) |") in md
    assert ("| ensemble | fast | 1 | 168.0 (trial 12) | 180 | 140.0 | – | – | – | 12 | 15 "
            "| 120 s (2.0 min) |") in md
    assert "](results/cartpole/cartpole-ensemble-tsinf-fast-s0/)" in md
    assert "![cartpole: best return so far per trial](results/cartpole.png)" in md
    commit = f"`{_head(git_repo)[:10]}`"
    machine = f"{record.cpu_model()}, {len(os.sched_getaffinity(0))} cores"
    provenance = [l for part in md.split("Provenance:")[1:]
                  for l in part.strip().split("\n\n")[0].splitlines()
                  if l.startswith(("| cartpole-", "| inverted_pendulum-"))]
    assert len(provenance) == 4 and all(commit in l and machine in l for l in provenance)
    s1 = next(l for l in provenance if "-s1 |" in l)
    assert "cut off and resumed" in s1 and "12 of 15 planned trials" in s1
    assert "| – |" in next(l for l in provenance if "ensemble-tsinf-fast-s0 |" in l)  # no notes
    assert set(written.plots) == {"cartpole", "inverted_pendulum"}
    for task, path in written.plots.items():
        assert path == records / f"{task}.png" and path.read_bytes()[:8] == PNG[:8]


def test_a_run_short_of_the_published_trials_is_projected_along_its_best_so_far_line(
        records, tmp_path, git_repo):
    log_line = [0.0] + [10 + 5 * math.log(t) for t in range(1, 9)]  # best so far = 10 + 5 ln t
    dest = tmp_path / "more"
    rec = load_record(record.record_run(
        fake_run(tmp_path / "r2", "cartpole-ensemble-tsinf-fast-s3", log_line, seed=3), dest,
        repo=git_repo))
    p = figures.projection(rec, 15)
    assert p.from_trial == 5  # the last half of trials 1..8
    assert p.per_doubling == pytest.approx(5 * math.log(2))
    assert p.projected == pytest.approx(10 + 5 * math.log(15))

    recs = load_records(records)
    s1 = recs[1]  # 14 t up to trial 12, published at 15: the line through trials 7..12
    got = figures.projection(s1, 15)
    # least squares of 14 t on ln t over t = 7..12 (numpy.polyfit), carried to ln 15
    assert (got.from_trial, got.at) == (7, 15)
    assert got.per_doubling == pytest.approx(89.8765256)
    assert got.projected == pytest.approx(194.3817938)
    assert figures.projection(recs[0], 15) is None  # ran 20 trials: already there
    assert figures.projection(recs[2], 15) is None  # 3 trials: too few to fit

    out = tmp_path / "docs" / "results.md"
    report.write_report(records, out, readme=None)
    row = next(l for l in out.read_text().splitlines()
               if l.startswith("| cartpole-ensemble-tsinf-fast-s1 | 12 |"))
    assert row == "| cartpole-ensemble-tsinf-fast-s1 | 12 | 168.0 | 7 | +89.9 | 194.4 | 180 |"


START, END = "<!-- results-summary:start -->", "<!-- results-summary:end -->"


def test_readme_summary_replaces_only_what_lies_between_the_markers(records, tmp_path, capsys):
    readme = tmp_path / "README.md"
    head, tail = "# Project\n\nIntro text.\n\n", "\n\n## Later\n\nKept as is.\n"
    readme.write_text(f"{head}{START}\nold numbers 1 2 3\n{END}{tail}")
    report.main(["--records", str(records), "--out", str(tmp_path / "docs" / "results.md"),
                 "--readme", str(readme), "--verdict", str(tmp_path / "hybrid.md")])
    text = readme.read_text()
    assert text.startswith(head + START + "\n") and text.endswith(END + tail)
    block = text[len(head) + len(START): -len(END + tail)]
    assert "old numbers" not in block
    # these CEM runs are not today's cartpole preset (iCEM): the headline has none of them
    assert "| cartpole | ensemble | – | – | – | 15 | 180 in 15 trials | no runs |" in block
    assert "[docs/results.md](docs/results.md)" in block
    assert "results summary updated" in capsys.readouterr().out
    report.main(["--records", str(records), "--out", str(tmp_path / "docs" / "results.md"),
                 "--readme", str(readme), "--verdict", str(tmp_path / "hybrid.md")])
    assert readme.read_text() == text  # a second report changes nothing


def test_readme_without_markers_is_left_untouched(records, tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# Project\n\nNo summary here.\n")
    before = readme.read_bytes()
    report.main(["--records", str(records), "--out", str(tmp_path / "results.md"),
                 "--readme", str(readme), "--verdict", str(tmp_path / "hybrid.md")])
    assert readme.read_bytes() == before
    lines = capsys.readouterr().out.splitlines()
    assert sum("markers; left untouched" in l for l in lines) == 1
    assert render.replace_between_markers(f"{END}\n{START}\n", "x") is None  # out of order


def test_a_distinct_name_tags_the_settings_that_differ():
    old = {"planner": {"horizon": 25, "cem": {"population": 200, "noise_beta": 0.0}}}
    new = {"planner": {"horizon": 30, "cem": {"population": 200, "noise_beta": 2.0}}}
    assert differences.distinct_name("pusher-ensemble-tsinf-fast-s1", new, old) == (
        "pusher-ensemble-tsinf-fast-h30-beta2-s1")
    assert differences.distinct_name("mine", new, old) == "mine-h30-beta2"
    assert differences.distinct_name("mine", new, new) == "mine"


def test_report_without_records_exits_2_with_one_line(tmp_path, capsys):
    err = usage_error(report.main, ["--records", str(tmp_path / "none"), "--out", str(tmp_path / "r.md")],
                      capsys)
    assert err == f"python -m runs.report: error: {tmp_path / 'none'}: no such directory of records"
    assert not (tmp_path / "r.md").exists()


@pytest.mark.parametrize("name, content, message", [
    ("run.json", '{"run": ', "not valid JSON (Expecting value at line 1 column 9)"),
    ("run.json", '["not", "a", "record"]', "holds a JSON list where a JSON object belongs"),
    ("run.json", '{"run": "x"}', "not a run record (KeyError: 'machine')"),
    ("config.json", b'{"task": "\x80"}', "not valid JSON (not UTF-8 text)"),
])
def test_a_malformed_record_is_one_line_naming_its_file(records, tmp_path, capsys, name, content,
                                                          message):
    """Records are committed by anyone: a broken file is named, not a traceback."""
    broken = records / "cartpole" / "cartpole-epinet-tsinf-fast-s0" / name
    if isinstance(content, bytes):
        broken.write_bytes(content)
    else:
        broken.write_text(content)
    out = tmp_path / "r.md"
    err = usage_error(report.main, ["--records", str(records), "--out", str(out),
                                    "--readme", str(tmp_path / "README.md"),
                                    "--verdict", str(tmp_path / "hybrid.md")], capsys)
    assert err == f"python -m runs.report: error: {broken}: {message}"
    assert not out.exists()


def test_a_malformed_config_json_is_refused_by_record_naming_it(tmp_path, capsys):
    run = fake_run(tmp_path, "run", [0.0, 1.0])
    (run / "config.json").write_text("{'task': 'cartpole'}")
    err = usage_error(record.main, [str(run), "--dest", str(tmp_path / "records")], capsys)
    assert err == (f"python -m runs.record: error: {run / 'config.json'}: not valid JSON "
                   "(Expecting property name enclosed in double quotes at line 1 column 2)")
    assert not (tmp_path / "records").exists()


def test_hybrid_section_compares_over_the_trials_every_run_reached(records):
    recs = load_records(records)
    lines = verdict.hybrid_section(recs, load_published())
    text = "\n".join(lines)
    assert "### cartpole, fast preset, cem" in text
    assert "inverted_pendulum" not in text  # no epinet record there
    # 3 trials common to all: ensemble best within them 24 (s0) and 42 (s1), epinet 181
    assert "Over the first 3 trials" in text and "is **ahead** of the ensemble" in text
    assert "mean best return 181.0 against 33.0" in text
    assert "plans at 2.50x" in text and "trains at" in text
    nll_row = next(l for l in lines if l.startswith("| epinet | held-out NLL"))
    assert nll_row.split(" | ")[2:5] == ["1", "–", "–"]  # the epinet run ends at trial 3
    ens_row = next(l for l in lines if l.startswith("| ensemble | epistemic JSD"))
    assert ens_row.split(" | ")[2:6] == ["0.1", "0.02", "0.01", "–"]  # 0.1 / t; 25 not reached


def test_the_ensemble_is_compared_with_every_other_registered_model():
    assert verdict.BASELINE == "ensemble" and verdict.compared_models() == ("epinet", "epinets")


@pytest.mark.parametrize("epinet, ensemble, word", [(-100.0, -100.0, "level"), (-109.0, -100.0, "level"),
                                                     (-111.0, -100.0, "behind"), (-89.0, -100.0, "ahead"),
                                                     (171.0, 150.0, "ahead"), (140.0, 150.0, "level")])
def test_verdict_uses_a_tenth_of_the_ensembles_absolute_value(epinet, ensemble, word):
    assert verdict.verdict(epinet, ensemble) == word


def test_the_commit_is_the_code_that_ran_the_run(tmp_path, git_repo):
    run = fake_run(tmp_path, "cartpole-ensemble-tsinf-fast-s0", [-5.0, 40.0, 50.0])
    rundir.note_code(run, None, repo=git_repo)  # as the launcher does at the start
    start = json.loads((run / rundir.CODE_JSON).read_text())
    assert start == {"commit": _head(git_repo), "dirty": False, "resumed": [],
                     "cpu": record.cpu_model(), "host": platform.node(), "pid": os.getpid()}
    (git_repo / "code.py").write_text("x = 3\n")  # the code changes, then the run is resumed
    git = ["git", "-C", str(git_repo), "-c", "user.name=t", "-c", "user.email=t@example.com"]
    subprocess.run([*git, "commit", "-qam", "two"], check=True)
    rundir.note_code(run, 1, repo=git_repo)
    first = start["commit"]
    (git_repo / "code.py").write_text("x = 4\n")  # recorded from a checkout that moved on, dirty
    meta = json.loads((record.record_run(run, tmp_path / "records", repo=git_repo) / "run.json").read_text())
    assert meta["commit"] == first and meta["dirty"] is False
    assert meta["resumed_with"] == [_head(git_repo)] and meta["resumed"] is True
    # a run from before code.json: the recording checkout's HEAD, as before
    old = fake_run(tmp_path, "cartpole-ensemble-tsinf-fast-s1", [-5.0, 40.0], seed=1)
    meta = json.loads((record.record_run(old, tmp_path / "records", repo=git_repo) / "run.json").read_text())
    assert meta["commit"] == _head(git_repo) and meta["dirty"] is True
    assert meta["resumed_with"] == [] and meta["resumed"] is False


def test_records_planned_unlike_todays_preset_are_labelled_and_kept_apart(tmp_path):
    today = fake_run(tmp_path, "a", [-500.0, -60.0], env="reacher3d")
    older = fake_run(tmp_path, "b", [-500.0, -50.0], env="reacher3d", seed=1,
                     extra_argv=("--population", "200", "--particles", "10"))
    config = json.loads((older / "config.json").read_text())
    assert preset_drift(json.loads((today / "config.json").read_text())) == ""
    assert preset_drift(config) == "population 200, particles 10"
    assert preset_drift({**config, "task": "pong"}) == ""  # no preset today: nothing to say
    white = fake_run(tmp_path, "c", [-500.0, -45.0], env="reacher3d",
                     extra_argv=("--optimizer", "icem", "--noise-beta", "0"))
    assert preset_drift(json.loads((white / "config.json").read_text())) == "beta 0"
    dest = tmp_path / "records"
    for run in (today, older):
        record.record_run(run, dest)
    records = [load_record(p) for p in sorted((dest / "reacher3d").iterdir())]
    assert sorted(r.label for r in records) == ["ensemble", "ensemble, population 200, particles 10"]


def test_an_epinet_recorded_before_bf16_planning_is_labelled_but_still_compared(tmp_path, git_repo):
    """A config.json without the epinet's planning_dtype ran in float32: the tables say so,
    and the hybrid comparison still pairs it with the ensemble, naming each run's dtype."""
    runs, dest = tmp_path / "results", tmp_path / "records"
    ens = fake_run(runs, "cartpole-ensemble-tsinf-fast-s0", S1)
    old = fake_run(runs, "cartpole-epinet-tsinf-fast-s0", EPINET, model="epinet")
    config = json.loads((old / "config.json").read_text())
    assert config["model_config"].pop("planning_dtype") == "bfloat16"  # today's preset
    (old / "config.json").write_text(json.dumps(config))
    assert preset_drift(config) == "dtype float32"
    for run in (ens, old):
        record.record_run(run, dest, repo=git_repo)
    recs = load_records(dest)
    assert [(r.label, r.dtype, r.planner_drift) for r in recs] == [
        ("ensemble", "bfloat16", ""), ("epinet, dtype float32", "float32", "")]
    text = "\n".join(verdict.hybrid_section(recs, load_published()))
    assert "### cartpole, fast preset, cem\n" in text
    assert "Planning dtype: ensemble seed 0 bfloat16; epinet seed 0 float32." in text
    refused = fake_run(runs, "cartpole-epinet-tsinf-fast-s0-2", EPINET, model="epinet")
    with pytest.raises(record.RecordError, match=r"dtype float32 -> bfloat16.*--name "
                                                 r"cartpole-epinet-tsinf-fast-bfloat16-s0,"):
        record.record_run(refused, dest, repo=git_repo)


def test_an_epinet_at_another_prior_scale_is_kept_apart_from_the_presets(tmp_path, git_repo):
    """The epinet's prior scale makes another experiment: its record is labelled and compared
    with the ensemble apart from today's preset's runs; an ensemble has no prior to name."""
    runs, dest = tmp_path / "results", tmp_path / "records"
    ens = fake_run(runs, "cartpole-ensemble-tsinf-fast-s0", S1)
    today = fake_run(runs, "cartpole-epinet-tsinf-fast-s0", EPINET, model="epinet")
    other = fake_run(runs, "cartpole-epinet-tsinf-fast-s0-2", EPINET, model="epinet",
                     extra_argv=("--prior-scale", "0.3"))
    configs = [json.loads((r / "config.json").read_text()) for r in (ens, today, other)]
    assert "prior" not in differences.planner_settings(configs[0])
    assert differences.planner_settings(configs[1])["prior"] == "1"
    assert [preset_drift(c) for c in configs] == ["", "", "prior 0.3"]
    assert differences.distinct_name("cartpole-epinet-tsinf-fast-s0", configs[2], configs[1]) == (
        "cartpole-epinet-tsinf-fast-prior0.3-s0")
    for run in (ens, today):
        record.record_run(run, dest, repo=git_repo)
    with pytest.raises(record.RecordError, match=r"prior 1 -> 0.3.*--name "
                                                 r"cartpole-epinet-tsinf-fast-prior0.3-s0,"):
        record.record_run(other, dest, repo=git_repo, name="cartpole-epinet-tsinf-fast-s0")
    assert record.record_run(other, dest, repo=git_repo).name == (
        "cartpole-epinet-tsinf-fast-prior0.3-s0")
    recs = load_records(dest)
    assert [(r.label, r.planner_drift) for r in recs] == [
        ("ensemble", ""), ("epinet", ""), ("epinet, prior 0.3", "prior 0.3")]
    text = "\n".join(verdict.hybrid_section(recs, load_published()))
    assert text.count("### cartpole, fast preset, cem") == 1  # only today's epinet is paired


def test_the_fast_presets_prior_scales():
    """Halfcheetah fits its data only with a small prior; pusher's prior was chosen by held-out
    NLL and spread (docs/hybrid.md)."""
    from runs.launch.presets import get_preset

    fast = {t: get_preset(t, "fast").epinet.prior_scale
            for t in ("cartpole", "reacher3d", "pusher", "halfcheetah", "halfcheetah_gym")}
    assert fast == {"cartpole": 1.0, "reacher3d": 1.0, "pusher": 1.0, "halfcheetah": 0.1,
                    "halfcheetah_gym": 0.1}
    assert get_preset("halfcheetah", "paper").epinet.prior_scale == 1.0


def test_hybrid_verdict_spans_the_trials_both_models_reached(tmp_path, git_repo):
    """A short ensemble run does not cut the comparison short: the verdict spans the most
    trials both models reached and names the run it leaves out."""
    runs, dest = tmp_path / "results", tmp_path / "records"
    epinet = [-5.0] + [10.0 * t for t in range(1, 16)]  # 15 trials, best 150
    for name, rets, kw in [("cartpole-ensemble-tsinf-fast-s0", S0, {}),
                           ("cartpole-ensemble-tsinf-fast-s1", S1, {"seed": 1}),
                           ("cartpole-epinet-tsinf-fast-s0", epinet, {"model": "epinet"})]:
        record.record_run(fake_run(runs, name, rets, **kw), dest, repo=git_repo)
    text = "\n".join(verdict.hybrid_section(load_records(dest), load_published()))
    # ensemble seed 0 within 15 trials: 165 (trial 12); seed 1 (12 trials) is left out
    assert ("Over the first 15 trials (runs short of them left out: ensemble seed 1 at 12 "
            "trials) the epinet is **level** with the ensemble (mean best return 150.0 against "
            "165.0;") in text


def test_runs_on_other_cpus_are_compared_apart(tmp_path, git_repo):
    """The hybrid comparison pairs runs of one CPU: their times and float kernels differ, and
    a seed rerun on another CPU must not count twice."""
    runs, dest = tmp_path / "results", tmp_path / "records"
    made = [fake_run(runs, "cartpole-ensemble-tsinf-fast-s0", S1),
            fake_run(runs, "cartpole-epinet-tsinf-fast-s0", EPINET, model="epinet"),
            fake_run(runs, "cartpole-epinet-tsinf-fast-s1", [EPINET[0] - 1.0, *EPINET[1:]],
                     model="epinet", seed=1)]  # another seed: another random rollout
    for run in made:
        record.record_run(run, dest, repo=git_repo)
    recs = load_records(dest)
    text = "\n".join(verdict.hybrid_section(recs, load_published()))
    assert "### cartpole, fast preset, cem\n" in text  # one CPU: not named
    assert "epinet seed 0 bfloat16, seed 1 bfloat16." in text
    moved = dest / "cartpole" / "cartpole-epinet-tsinf-fast-s1" / "run.json"
    meta = json.loads(moved.read_text())
    meta["machine"]["cpu"] = "Other CPU"
    moved.write_text(json.dumps(meta))
    recs = load_records(dest)
    text = "\n".join(verdict.hybrid_section(recs, load_published()))
    assert f"### cartpole, fast preset, cem, on {record.cpu_model()}\n" in text
    assert "Other CPU" not in text  # no ensemble ran there: nothing to pair it with
    assert "epinet seed 0 bfloat16." in text and "| epinet | 1 |" in text


def test_a_record_names_a_run_inside_the_repository_relative_to_it(tmp_path):
    repo = tmp_path / "repo"
    (repo / "results").mkdir(parents=True)
    inside, outside = repo / "results" / "run-s0", tmp_path / "elsewhere" / "run-s0"
    assert record.source_of(inside, repo) == "results/run-s0"
    # outside it: no folder of the machine, from the last results folder on, else the name
    assert record.source_of(outside, repo) == "run-s0"
    snapshot = tmp_path / "snap" / "results" / "old" / "results" / "cmp" / "run-s1"
    assert record.source_of(snapshot, repo) == "results/cmp/run-s1"


def test_run_json_names_its_run_relative_to_the_repository(git_repo, tmp_path):
    dest = tmp_path / "records"
    inside = fake_run(git_repo / "results" / "cmp", "cartpole-ensemble-tsinf-fast-s0", [-5.0, 40.0])
    target = record.record_run(inside, dest, repo=git_repo)
    assert json.loads((target / "run.json").read_text())["source"] == (
        "results/cmp/cartpole-ensemble-tsinf-fast-s0")
    outside = fake_run(tmp_path / "scratch" / "results" / "tv", "cartpole-epinet-tsinf-fast-s1",
                       [-5.0, 30.0], model="epinet", seed=1)
    target = record.record_run(outside, dest, repo=git_repo)
    assert json.loads((target / "run.json").read_text())["source"] == (
        "results/tv/cartpole-epinet-tsinf-fast-s1")


MACHINE_PREFIXES = ("/work", "/home", "/tmp")
"""Where the machines that made the records keep their folders: no record names one."""


def _strings(value):
    """Every string in a JSON value, its keys included."""
    if isinstance(value, str):
        yield value
    elif isinstance(value, dict):
        for k, v in value.items():
            yield k
            yield from _strings(v)
    elif isinstance(value, list):
        for v in value:
            yield from _strings(v)


def test_no_record_names_a_folder_of_the_machine_that_made_it():
    runs = sorted((REPO / rundir.RECORDS).rglob(rundir.RUN_JSON))
    assert runs
    absolute = [f"{p.relative_to(REPO)}: {json.loads(p.read_text())['source']}" for p in runs
                if Path(json.loads(p.read_text())["source"]).is_absolute()]
    assert not absolute, absolute
    machine = [f"{p.relative_to(REPO)}: {text}"
               for p in sorted((REPO / rundir.RECORDS).rglob("*.json"))
               for text in _strings(json.loads(p.read_text()))
               if text.startswith(MACHINE_PREFIXES)]
    assert not machine, machine



def test_a_change_of_planning_dtype_at_a_resume_is_in_the_record_and_the_report(tmp_path,
                                                                               git_repo):
    run = fake_run(tmp_path, "cartpole-ensemble-tsinf-fast-s0", [-5.0, 40.0, 50.0])
    rundir.note_code(run, None, repo=git_repo, planning_dtype="bfloat16")
    rundir.note_code(run, 1, repo=git_repo, planning_dtype="float32", planned_before="bfloat16")
    target = record.record_run(run, tmp_path / "records", repo=git_repo)
    meta = json.loads((target / "run.json").read_text())
    assert meta["planning_dtype_changes"] == ["float32 after trial 1"]
    assert "planned in float32 after trial 1" in render._notes_cell(load_record(target))
    loaded = load_record(target)
    assert loaded.label.endswith(", dtype float32 after trial 1")  # not "float32" throughout
    assert loaded.dtype == "float32 after trial 1"
    assert meta["cpu_changes"] == []  # the same CPU throughout
    code = json.loads((run / rundir.CODE_JSON).read_text())
    code["cpu"] = "Other CPU (family 6 model 143, AMX)"  # as if it had started elsewhere
    (run / rundir.CODE_JSON).write_text(json.dumps(code))
    target = record.record_run(run, tmp_path / "records", repo=git_repo)
    here = record.cpu_model()
    assert json.loads((target / "run.json").read_text())["cpu_changes"] == [f"{here} after trial 1"]
    assert f"continued on {here} after trial 1" in render._notes_cell(load_record(target))
    plain = fake_run(tmp_path, "cartpole-ensemble-tsinf-fast-s1", [-5.0, 40.0], seed=1)
    rundir.note_code(plain, None, repo=git_repo, planning_dtype="float32")
    rundir.note_code(plain, 1, repo=git_repo, planning_dtype="float32", planned_before="float32")
    meta = json.loads((record.record_run(plain, tmp_path / "records", repo=git_repo)
                       / "run.json").read_text())
    assert meta["planning_dtype_changes"] == []


def test_a_quick_try_on_shorter_episodes_is_not_scored_against_the_published_figure(
        tmp_path, git_repo):
    """A 20-step pusher run's return is over 20 of the published figure's 150 steps: its row
    says so instead of "reached", and its label keeps it apart from full-length runs."""
    dest = tmp_path / "records"
    quick = fake_run(tmp_path, "quick", [-50.0, -10.0, -9.0], env="pusher",
                     extra_argv=("--episode-length", "20"))
    record.record_run(quick, dest, repo=git_repo)
    [rec] = load_records(dest)
    assert rec.label == "ensemble, episode length 20"
    [group] = figures.summary_rows([rec], load_published())
    assert group.other_length == 20 and group.reached is None
    out = tmp_path / "docs" / "results.md"
    report.write_report(dest, out, readme=None)
    row = next(l for l in out.read_text().splitlines()
               if l.startswith("| pusher | ensemble, episode length 20 |"))
    assert row.endswith("| -67 in 100 trials | not comparable (20-step episodes) |")
