"""A sweep across the nodes of a Ray cluster survives the loss of one: a multi-node cluster on
this machine (``ray.cluster_utils.Cluster``), a sweep spread over its two worker nodes, one of
them killed mid-sweep with every process on it. Ray reruns the lost run's task on the other node
(``max_retries``), the rerun resumes the run from its checkpoint, and every run ends as in the
same sweep run without the loss."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from runs.convert_checkpoint import same
from runs.rundir import COMPARE_ARGV, load_checkpoint, read_trials

TIMING = {"train_s", "plan_ms_per_step", "episode_s", "wall_s"}
"""Columns that measure time, not results; every other column must match exactly."""
TRIALS = 3
SWEEP = [sys.executable, "-m", "runs.sweep", "--envs", "cartpole", "--models", "ensemble",
         "--seeds", "0,1", "--trials", str(TRIALS), "--cpus-per-run", "1", "--refresh", "2",
         # 30-step episodes: time to find both runs midway
         "--", "--episode-length", "30", "--population", "20", "--particles", "5", "--horizon", "5"]


def _descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (a raylet's workers), from /proc."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _lose(cluster, node) -> None:
    """Kill every process of ``node`` at once, as a machine that dies takes them, then let the
    cluster forget it."""
    raylet = node.all_processes["raylet"][0].process.pid
    for pid in [raylet, *_descendants(raylet)]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    cluster.remove_node(node, allow_graceful=False)


def _runs(out: Path) -> dict[str, Path]:
    """The sweep's run directories by seed."""
    runs = {}
    for run in (out / "runs").iterdir():
        argv = json.loads((run / COMPARE_ARGV).read_text())
        runs[argv[argv.index("--seed") + 1]] = run
    return runs


def _results(run: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in read_trials(run / "trials.csv")]


def _midway(out: Path) -> Path | None:
    """A run that has checkpointed a trial and not finished, if there is one."""
    for ckpt in sorted(out.glob("runs/*/checkpoint.pt")):
        try:
            if 2 <= len(read_trials(ckpt.parent / "trials.csv")) <= TRIALS:
                return ckpt.parent
        except OSError:  # being replaced this instant
            continue
    return None


def _node_of(nodes: list, run: Path):
    """The node whose worker runs ``run``: the process that ``code.json`` names for its start
    (or latest resume) is below that node's raylet. None while code.json is being replaced."""
    try:
        code = json.loads((run / "code.json").read_text())
    except (OSError, ValueError):
        return None
    pid = (code["resumed"][-1] if code["resumed"] else code)["pid"]
    for node in nodes:
        if pid in _descendants(node.all_processes["raylet"][0].process.pid):
            return node
    return None


@pytest.mark.slow
def test_a_sweep_survives_the_loss_of_a_worker_node(tmp_path):
    from ray.cluster_utils import Cluster

    # A head that runs no task (the driver attaches to it) and two worker nodes of one CPU each,
    # so each of the sweep's two runs goes to a node of its own; the node of the first run found
    # midway is lost. Token authentication off: the cluster lives for the test, on this
    # machine, and no token is written to the home directory.
    small = {"object_store_memory": 80 * 1024 * 1024}
    cluster = Cluster(initialize_head=True, enable_token_auth=False,
                      head_node_args={"num_cpus": 0, "include_dashboard": False, **small})
    proc = None
    try:
        workers = [cluster.add_node(num_cpus=1, **small) for _ in range(2)]
        cluster.wait_for_nodes()
        address = ["--address", cluster.address]

        plain = subprocess.run([*SWEEP[:3], *address, "--out", str(tmp_path / "plain"), *SWEEP[3:]],
                               capture_output=True, text=True, timeout=600)
        assert plain.returncode == 0, plain.stderr
        assert "2 runs, 2 done (0 reused), 0 running, 0 queued, 0 failed" in plain.stdout

        lost = tmp_path / "lost"
        out, err = tmp_path / "stdout", tmp_path / "stderr"  # files: a pipe nobody reads fills
        with out.open("w") as stdout, err.open("w") as stderr:
            proc = subprocess.Popen([*SWEEP[:3], *address, "--out", str(lost), *SWEEP[3:]],
                                    stdout=stdout, stderr=stderr, start_new_session=True)
        deadline, node, midway = time.time() + 300, None, None
        while node is None and time.time() < deadline and proc.poll() is None:
            midway = _midway(lost)
            node = _node_of(workers, midway) if midway is not None else None
            time.sleep(0.1)
        assert node is not None and midway is not None, "no run was found midway on its node"
        _lose(cluster, node)
        proc.wait(timeout=600)
        assert proc.returncode == 0, err.read_text()
        assert "2 runs, 2 done (0 reused), 0 running, 0 queued, 0 failed" in out.read_text()
    finally:
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        cluster.shutdown()

    runs, reference = _runs(lost), _runs(tmp_path / "plain")
    assert sorted(runs) == sorted(reference) == ["0", "1"]  # each run once: none started afresh
    for seed, run in runs.items():
        assert [r["trial"] for r in read_trials(run / "trials.csv")] == ["0", "1", "2", "3"]
        assert _results(run) == _results(reference[seed]), seed
        assert same(load_checkpoint(run / "checkpoint.pt"),
                    load_checkpoint(reference[seed] / "checkpoint.pt")), seed
    # the run of the lost node was resumed from its checkpoint by Ray's rerun; the other ran on
    resumed = {run: [r["after_trial"] for r in json.loads((run / "code.json").read_text())["resumed"]]
               for run in runs.values()}
    [after] = resumed.pop(midway)
    assert 0 <= after < TRIALS and list(resumed.values()) == [[]], (after, resumed)
