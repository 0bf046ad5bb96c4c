"""tools/gpu_check.py: the GPU day's one command. Its table's layout and targets are checked
on fakes; its CPU path runs end to end at toy sizes (slow tier), so the day a GPU is lent the
only untried thing is the device."""
import re
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from tools import gpu_check

ROOT = Path(__file__).resolve().parents[1]


def test_markdown_table_round_trips_through_parse_table():
    rows = [gpu_check.Row("bench", "cartpole", "paper", "float32", "ensemble",
                          {"ms/action": "9.5", "bound ms": "7.0", "planner/bound": "1.36"}),
            gpu_check.Row("run", "cartpole", "paper", "auto", "epinet",
                          {"s/trial": "12.0", "return": "170.2 (178.9)"})]
    text = gpu_check.markdown(rows, "header", ["a note"])
    assert text.splitlines()[0] == "header" and text.endswith("- a note\n")
    parsed = gpu_check.parse_table(text)
    assert [list(p.values()) for p in parsed] == [r.values() for r in rows]
    assert parsed[0]["epinet/ensemble"] == "-" and parsed[1]["return"] == "170.2 (178.9)"
    assert len(parsed[0]) == len(gpu_check.COLUMNS)


def test_launcher_command_passes_the_device_and_the_size_flags_given():
    args = gpu_check.build_parser().parse_args(
        ["--device", "cpu", "--trials", "2", "--population", "8", "--episode-length", "5"])
    assert gpu_check.launcher_command("epinet", Path("/tmp/x"), args) == [
        sys.executable, "-m", "runs.cartpole", "--model", "epinet", "--device", "cpu",
        "--preset", "paper", "--trials", "2", "--seed", "0", "--out", "/tmp/x", "--no-progress",
        "--no-tensorboard", "--population", "8", "--episode-length", "5"]


def test_targets_are_judged_on_the_cartpole_paper_rows(tmp_path):
    def r(ms, over, dtype):
        return SimpleNamespace(ms_per_action=ms, over_bound=over, dtype=dtype)

    results = {("cartpole", "paper", "float32", "ensemble"): r(8.0, 1.5, "float32"),
               ("cartpole", "paper", "float32", "epinet"): r(10.0, 1.9, "float32"),
               ("cartpole", "paper", "bfloat16", "ensemble"): r(5.0, 1.25, "bfloat16"),
               ("cartpole", "paper", "bfloat16", "epinet"): r(6.0, 1.31, "bfloat16"),
               ("pusher", "paper", "float32", "ensemble"): r(99.0, 9.0, "float32")}
    report = gpu_check.Report(tmp_path / "t.md", "h")
    gpu_check.check_targets(report, results)
    assert report.notes == [
        "target ensemble <= 10 ms/action (cartpole paper float32): 8.0 ms, met",
        "target epinet <= 1.15x the ensemble (cartpole paper float32): 1.25x, missed",
        "target ensemble bfloat16 <= 1.3x its bound (cartpole paper): 1.25x, met",
        "target epinet bfloat16 <= 1.3x its bound (cartpole paper): 1.31x, missed"]
    assert (tmp_path / "t.md").read_text().endswith("1.31x, missed\n")


@pytest.mark.parametrize("args, needle", [(["--tasks", "cartpole,pong"], "task 'pong' is not one of"),
                                          (["--dtypes", "float16"], "dtype 'float16' is not one of"),
                                          (["--parts", "tests,plots"], "part 'plots' is not one of"),
                                          (["--device", "tpu"], "invalid choice: 'tpu'"),
                                          (["--hidden", "16,0"], "'16,0' must list widths >= 1")])
def test_bad_input_is_one_line_and_exit_2(args, needle, capsys):
    with pytest.raises(SystemExit) as exit_:
        gpu_check.main(args)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and needle in err and len(err.splitlines()) == 1


NUMBER = re.compile(r"^-?[\d,]+\.\d+$")


def _number(cell: str) -> float:
    assert NUMBER.match(cell), cell
    return float(cell.replace(",", ""))


@pytest.mark.slow
def test_cpu_path_end_to_end_at_toy_sizes(tmp_path, monkeypatch, capsys):
    """In this process (``python -m tools.gpu_check`` only adds ``sys.exit(main())``): its
    bridge tests and launcher runs are subprocesses of their own either way."""
    out = tmp_path / "gpu_check.md"
    monkeypatch.chdir(ROOT)  # the bridge tests are named by their path in the checkout
    code = gpu_check.main(
        ["--device", "cpu", "--out", str(out),
         "--presets", "paper", "--population", "8", "--particles", "5", "--horizon", "2",
         "--iterations", "1", "--hidden", "16,16", "--repeats", "1", "--warmup", "1",
         "--trials", "1", "--episode-length", "5", "--epochs", "1"])
    assert code == 0, capsys.readouterr().err[-2000:]
    text = out.read_text()
    assert text.startswith("gpu_check on cpu (")
    rows = gpu_check.parse_table(text)
    bench = [r for r in rows if r["part"] == "bench"]
    assert [(r["task"], r["dtype"], r["model"]) for r in bench] == [
        (t, d, m) for t in ("cartpole", "pusher") for d in ("float32", "bfloat16")
        for m in ("ensemble", "epinet")]
    for r in bench:
        assert r["preset"] == "paper"
        ms, bound, ratio = (_number(r[c]) for c in ("ms/action", "bound ms", "planner/bound"))
        assert ms > 0 and bound >= 0 and ratio > 0
        if r["model"] == "epinet":
            assert _number(r["epinet/ensemble"]) > 0
            m = re.fullmatch(r"(\d+)/(\d+) zero-copy, 0 host", r["bridge"])
            assert m and m.group(1) == m.group(2) and int(m.group(1)) % 2 == 0  # per step
        else:
            assert r["epinet/ensemble"] == r["bridge"] == "-"
        assert r["s/trial"] == r["return"] == "-"
    runs = [r for r in rows if r["part"] == "run"]
    assert [(r["task"], r["preset"], r["model"]) for r in runs] == [
        ("cartpole", "paper", m) for m in ("ensemble", "epinet")]
    for r in runs:
        assert _number(r["s/trial"]) > 0 and _number(r["ms/action"]) > 0
        last, best = re.fullmatch(r"(-?[\d.]+) \((-?[\d.]+)\)", r["return"]).groups()
        assert float(best) >= float(last)
    assert "CUDA bridge tests (pytest tests/test_bridge.py -k cuda): " in text
    assert "- cartpole paper epinet run: 1 trials after the random one, " in text
    assert "- targets (GPU only) not evaluated on cpu" in text
