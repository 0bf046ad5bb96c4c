"""``python -m runs.bench``: one MPC action of any planner configuration against its own bound.

The bound is the measured time, in this run, of the planner's own batched matmuls: for every
layer of the MLPs the model says one planning pass runs (``planning_mlps()``), ``[B, N/B, in]
x [B, in, out]`` (the ensemble's shapes; the epinet's are ``B = 1``, its base then its epinet
and prior heads) at every CEM iteration's row count, in each layer's dtype and the planner's
thread count, times the horizon. So ``planner / bound`` says how close planning runs to the
matmuls it cannot avoid, and "outside the network" how much of an action is spent neither in
the matmuls nor in the rest of a bare ``predict`` on member-grouped rows (activations, the
log-variance head, for the epinet its DLPack crossings and JAX dispatch): gathers, noise,
rewards, CEM.

The floor adds to the bound the swish of every hidden layer, timed the same way (torch's
in-place ``silu`` on each ``[B, N/B, out]`` output; the epinet's heads use relu, which at their
width costs the same): the least an exact swish network costs
with this machine's kernels, however the planner around it is written. ``planner / floor``
is how much is left to win without changing the arithmetic.

FLOPs per action = (candidates scored) x particles x horizon x 2 sum(in x out over layers).

``--device cuda`` runs model, planner, bound and floor on the GPU: every timed region starts
and ends with ``torch.cuda.synchronize()`` (the JAX side with ``block_until_ready``), so
queued kernels count where they run. The epinet's JAX side then runs on the GPU too, its
arrays crossing the DLPack bridge; one untimed action is watched (:func:`bridge.dlpack.
watch_crossings`, and JAX's transfer guard set to disallow) to report whether any crossing
went through host memory or copied.

``--profile N`` adds, per model, torch.profiler's op table over N actions of the same planner
(ops by self CPU time): which ops an action's time goes to, where the bound and floor say only
how far it is from its matmuls.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import os
import statistics
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, fields, replace
from typing import Protocol, runtime_checkable

import numpy as np
import torch
import torch.nn.functional as F

from pets_torch.cem import OPTIMIZERS
from pets_torch.dynamics import DynamicsModel
from pets_torch.loop import Streams
from pets_torch.mpc import PROPAGATIONS, MPCPlanner, PlannerConfig
from pets_torch.tasks import TASKS, make_task
from pets_torch.tasks.task import Task
from runs.argtypes import CleanParser, finite_float, nonnegative_int, positive_int, widths
from runs.launch.flags import add_fields, flag
from runs.launch.models import MODELS, model_entry, share_gpu_with_jax
from runs.launch.overrides import override_planner
from runs.launch.presets import PRESET_NAMES, Preset, get_preset, make_model, on_device


def mlp_layers(sizes: Sequence[int]) -> list[tuple[int, int]]:
    """``(in, out)`` of each layer of an MLP with sizes ``[in, h1, ..., out]``."""
    return list(zip(sizes[:-1], sizes[1:]))


def _no_sync() -> None:
    """Nothing is queued on a CPU."""


def synchronizer(device: str) -> Callable[[], None]:
    """What waits for ``device``'s queued work: ``torch.cuda.synchronize`` on a CUDA device,
    nothing on the CPU."""
    if torch.device(device).type == "cuda":
        return lambda: torch.cuda.synchronize(device)
    return _no_sync


def median_seconds(fn: Callable[[], object], warmup: int, repeats: int,
                   sync: Callable[[], None] = _no_sync, inner: int = 1) -> float:
    """Median wall seconds of one ``fn()``: each sample runs ``inner`` calls back to back
    between two ``sync()`` calls and counts a share of it (a GPU overlaps launches with work,
    so one call between two syncs would add a launch and a sync to every kernel)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        sync()
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        sync()
        times.append((time.perf_counter() - t0) / inner)
    return statistics.median(times)


GPU_INNER = 10
"""Back-to-back calls per timed sample of a bound's kernel on a GPU (:func:`median_seconds`)."""


def _inner(device: str) -> int:
    return GPU_INNER if torch.device(device).type == "cuda" else 1


@contextlib.contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """torch's intra-op threads set to ``threads`` (``None``: unchanged) for the block."""
    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@dataclass(frozen=True)
class NetworkShape:
    """The matmuls of one network pass: ``groups`` independent products per layer (the
    ensemble's members) over ``rows / groups`` rows each."""

    groups: int
    """B: members batched in one matmul (1 for the epinet)."""
    layers: tuple[tuple[int, int], ...]
    """``(in, out)`` per layer, in order (the epinet's heads follow its base)."""
    swish: tuple[bool, ...] = ()
    """Per layer, whether an activation follows it, timed as swish (empty: every layer but
    the last)."""
    dtypes: tuple[str, ...] = ()
    """Per layer, the torch dtype name it multiplies in (empty: every layer float32)."""

    def layer_dtype(self, index: int) -> torch.dtype:
        """The dtype layer ``index`` multiplies in."""
        return getattr(torch, self.dtypes[index]) if self.dtypes else torch.float32

    def swished(self) -> list[tuple[int, int, int]]:
        """``(index, in, out)`` of the layers a swish follows."""
        flags = self.swish or (True,) * (len(self.layers) - 1) + (False,)
        return [(k, i, o) for k, ((i, o), f) in enumerate(zip(self.layers, flags)) if f]

    def flops(self, rows: int) -> int:
        """Multiply-adds x 2 of one pass over ``rows`` particles."""
        return 2 * rows * sum(i * o for i, o in self.layers)


@runtime_checkable
class Described(Protocol):
    """A model that says which MLPs one planning pass runs (both registered models do)."""

    def planning_mlps(self) -> list[tuple[int, tuple[int, ...], str]]:
        """``(groups, sizes [in, h1, ..., out], dtype name)`` of each MLP, in order."""
        ...


def network_shape(model: Described) -> NetworkShape:
    """The planner's matmul shapes for ``model``, from its :meth:`Described.planning_mlps`:
    an activation after every layer of an MLP but its last."""
    mlps = model.planning_mlps()
    groups = {g for g, _, _ in mlps}
    if len(groups) != 1:
        raise ValueError(f"the bench times one member count per pass, got {sorted(groups)}")
    layers: list[tuple[int, int]] = []
    swish: list[bool] = []
    dtypes: list[str] = []
    for _, sizes, dtype in mlps:
        mlp = mlp_layers(sizes)
        layers += mlp
        swish += [k < len(mlp) - 1 for k in range(len(mlp))]
        dtypes += [dtype] * len(mlp)
    return NetworkShape(groups.pop(), tuple(layers), tuple(swish), tuple(dtypes))


def matmul_bound_seconds(shape: NetworkShape, rows: int, repeats: int = 20,
                         device: str = "cpu") -> float:
    """Measured seconds of the pass's batched matmuls alone, ``[B, rows/B, in] x [B, in, out]``
    per layer, each in its :attr:`NetworkShape.dtypes` entry, on ``device`` with this
    process's torch threads."""
    per = rows // shape.groups
    g = torch.Generator().manual_seed(0)
    sync, inner = synchronizer(device), _inner(device)
    total = 0.0
    for k, (i, o) in enumerate(shape.layers):
        dt = shape.layer_dtype(k)
        a = torch.randn(shape.groups, per, i, generator=g).to(device=device, dtype=dt)
        w = torch.randn(shape.groups, i, o, generator=g).to(device=device, dtype=dt)
        out = torch.empty(shape.groups, per, o, dtype=dt, device=device)
        total += median_seconds(functools.partial(torch.bmm, a, w, out=out), 3, repeats, sync,
                                inner)
    return total


def swish_seconds(shape: NetworkShape, rows: int, repeats: int = 20, device: str = "cpu") -> float:
    """Measured seconds of the pass's swish alone: in-place ``silu`` on every swished layer's
    output ``[B, rows/B, out]``, in that layer's dtype, on ``device`` with this process's torch
    threads."""
    per = rows // shape.groups
    g = torch.Generator().manual_seed(0)
    sync, inner = synchronizer(device), _inner(device)
    total = 0.0
    for k, _, o in shape.swished():
        h = torch.randn(shape.groups, per, o, generator=g).to(
            device=device, dtype=shape.layer_dtype(k))
        total += median_seconds(functools.partial(F.silu, h, inplace=True), 3, repeats, sync,
                                inner)
    return total


def network_seconds(model: DynamicsModel, rows: int, device: str = "cpu") -> float:
    """Median seconds of one bare ``model.predict`` on ``rows`` particles of one candidate, in
    the row order :meth:`~pets_torch.dynamics.DynamicsModel.group` gives (no planner around it)."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(rows, model.in_dim, generator=g).to(device)
    _, index = model.group(model.sample_index(1, rows, g))
    with torch.inference_mode():  # as the planner calls it
        return median_seconds(lambda: model.predict(x, index), 5, 30, synchronizer(device))


@dataclass(frozen=True)
class BridgeCheck:
    """What crossed the DLPack bridge during one watched action of the epinet."""

    crossings: int
    """Conversions, both ways."""
    shared: int
    """Those whose output has the input's data pointer (no copy at all)."""
    host: int
    """Those with an end in host memory while the model lives on a GPU, or whose two ends are
    on different devices: a copy through the host."""
    devices: tuple[str, ...]
    """The devices seen at either end, sorted."""
    transfer_error: str = ""
    """JAX's complaint when the action made an implicit host <-> device transfer (empty: none)."""

    @property
    def clean(self) -> bool:
        """Every crossing zero-copy on the model's device, and no implicit transfer."""
        return self.host == 0 and self.shared == self.crossings and not self.transfer_error

    def summary(self) -> str:
        """One line for the report."""
        text = (f"{self.crossings} crossings per action on {', '.join(self.devices) or '-'}: "
                f"{self.shared} zero-copy, {self.host} through host memory")
        if self.transfer_error:
            text += f"; implicit transfer: {self.transfer_error}"
        return text


def check_bridge(act: Callable[[], object], device: str) -> BridgeCheck:
    """Run ``act()`` once with the bridge watched and JAX's implicit transfers disallowed."""
    import jax

    from bridge.dlpack import watch_crossings

    error = ""
    with watch_crossings() as seen:
        try:
            with jax.transfer_guard("disallow"):
                act()
        except Exception as err:  # JAX raises its runtime error type (re-raised unless a transfer)
            if "transfer" not in str(err).lower():
                raise
            error = str(err).splitlines()[0][:160]
    on_gpu = torch.device(device).type == "cuda"
    host = sum(c.source != c.target or (on_gpu and "cpu" in (c.source, c.target)) for c in seen)
    devices = tuple(sorted({c.source for c in seen} | {c.target for c in seen}))
    return BridgeCheck(len(seen), sum(c.shared for c in seen), host, devices, error)


@dataclass(frozen=True)
class Overrides:
    """Planner and model sizes that replace the preset's (``None`` keeps it). Each field is the
    bench's flag ``--field`` and its docstring the flag's help (:func:`runs.launch.flags.add_fields`)."""

    members: int | None = flag(type=positive_int)
    """ensemble members B (default: the preset's)"""
    hidden: tuple[int, ...] | None = flag(type=widths)
    """hidden widths of one member and of the epinet's base, e.g. 200,200,200,200 (default: the
    preset's)"""
    population: int | None = flag(type=positive_int)
    """CEM candidates of the first iteration; the elites keep the optimiser's share of them
    (default: the preset's)"""
    particles: int | None = flag(type=positive_int)
    """particles per candidate (default: the preset's)"""
    horizon: int | None = flag(type=positive_int)
    """planning horizon in steps (default: the preset's)"""
    iterations: int | None = flag(type=positive_int)
    """CEM iterations per plan, all of them run: the bench turns the early stop off (default:
    the preset's)"""
    propagation: str | None = flag(choices=PROPAGATIONS)
    """trajectory sampling (default: the preset's)"""
    dtype: str | None = flag(choices=("float32", "bfloat16"))
    """planning dtype of both models' matmuls (the epinet's base network; its heads stay
    float32) (default: the launchers' --dtype auto on this device)"""
    optimizer: str | None = flag(choices=OPTIMIZERS)
    """cem, or icem with the preset's iCEM settings (default: the preset's)"""


def apply_overrides(preset: Preset, o: Overrides) -> Preset:
    """``preset`` resized by ``o``; every iteration runs (``min_variance = 0``)."""
    planner = override_planner(preset.planner, preset, {
        "optimizer": o.optimizer or preset.default_optimizer, "population": o.population,
        "iterations": o.iterations, "particles": o.particles, "horizon": o.horizon,
        "propagation": o.propagation, "replan_every": 1})
    planner = replace(planner, cem=replace(planner.cem, min_variance=0.0))
    ens, epi = preset.ensemble, preset.epinet
    if o.hidden is not None:
        decays = (ens.weight_decays[0],) * len(o.hidden) + (ens.weight_decays[-1],)
        ens = replace(ens, hidden=o.hidden, weight_decays=decays)
        epi = replace(epi, hidden=o.hidden, weight_decays=decays)
    ens = replace(ens, num_members=o.members or ens.num_members,
                  planning_dtype=o.dtype or ens.planning_dtype)
    epi = replace(epi, planning_dtype=o.dtype or epi.planning_dtype)
    return replace(preset, planner=planner, ensemble=ens, epinet=epi)


@dataclass(frozen=True)
class BenchResult:
    """One configuration's timings, all from the same run."""

    ms_per_action: float
    network_ms: float
    """The bare network passes of one action (same row counts), timed alone."""
    bound_ms: float
    """The batched matmuls of one action, timed alone."""
    swish_ms: float
    """The hidden layers' swish of one action, timed alone (bound + swish = the floor)."""
    gflop_per_action: float
    dtype: str
    """The planning dtype: that of the pass's first matmul."""
    device: str = "cpu"
    bridge: BridgeCheck | None = None
    """The epinet's watched action (None for a model that does not cross the bridge)."""

    @property
    def over_bound(self) -> float:
        """planner / bound."""
        return self.ms_per_action / self.bound_ms

    @property
    def floor_ms(self) -> float:
        """Matmuls plus swish: the exact network's least cost with these kernels."""
        return self.bound_ms + self.swish_ms

    @property
    def over_floor(self) -> float:
        """planner / floor."""
        return self.ms_per_action / self.floor_ms

    @property
    def outside_network(self) -> float:
        """Share of the action not spent in the bare network passes."""
        return max(0.0, 1 - self.network_ms / self.ms_per_action)


def fitted_planner(model_name: str, task_name: str, preset: Preset, cfg: PlannerConfig,
                   device: str) -> tuple[Task, DynamicsModel, MPCPlanner, np.ndarray]:
    """The task, ``model_name`` fit once on 256 random transitions (real weights, so the
    planner's work is that of a trained model), its planner under ``cfg``, and the
    all-zeros observation every timed action plans from."""
    task = make_task(task_name)
    model = make_model(model_name, task, preset, Streams.from_seed(0, device), device)
    g = torch.Generator(device=device).manual_seed(0)
    x = torch.randn(256, task.model_in_dim, generator=g, device=device)
    y = 0.1 * torch.randn(256, task.model_out_dim, generator=g, device=device)
    model.fit(x, y, g)
    planner = MPCPlanner(task, model, cfg, Streams.from_seed(0, device).plan, device)
    return task, model, planner, np.zeros(task.obs_dim, dtype=np.float32)


def profile_actions(model_name: str, task_name: str, preset: Preset, actions: int,
                    warmup: int = 1, device: str = "cpu", rows: int = 30) -> str:
    """torch.profiler's op table (``rows`` ops by self CPU time) over ``actions`` actions of
    the bench's planner after ``warmup`` untimed ones: where an action's time goes, op by op.
    The epinet's JAX work shows only as the bridge's calls, not as XLA's ops."""
    from torch.profiler import ProfilerActivity, profile

    _, _, planner, obs = fitted_planner(model_name, task_name, preset, preset.planner, device)
    for _ in range(warmup):
        planner.act(obs)
    activities = [ProfilerActivity.CPU]
    if torch.device(device).type == "cuda":
        activities.append(ProfilerActivity.CUDA)
    with profile(activities=activities) as prof:
        for _ in range(actions):
            planner.act(obs)
        synchronizer(device)()
    return str(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows))


def bench(model_name: str, task_name: str, preset: Preset, repeats: int, warmup: int = 2,
          bonus: float = 0.0, device: str = "cpu") -> BenchResult:
    """Time one plan of ``model_name`` on ``task_name`` under ``preset`` (every iteration run)
    on torch device ``device``."""
    entry = model_entry(model_name)
    cfg = replace(preset.planner, epistemic_bonus=bonus)
    task, model, planner, obs = fitted_planner(model_name, task_name, preset, cfg, device)
    sync = synchronizer(device)
    seconds = median_seconds(lambda: planner.act(obs), warmup, repeats, sync)
    bridge = check_bridge(lambda: planner.act(obs), device) if entry.uses_xla else None
    if not isinstance(model, Described):
        raise ValueError(f"model '{model_name}' does not say what it computes (planning_mlps)")
    shape = network_shape(model)
    particles = 1 if cfg.propagation == "expectation" else cfg.num_particles
    if cfg.propagation == "expectation":
        particles *= shape.groups  # the ensemble evaluates every member at every candidate
    rows_per_iter = [cfg.cem.population_at(i) * particles for i in range(cfg.cem.iterations)]
    net_s = bound_s = swish_s = flops = 0.0
    for rows in sorted(set(rows_per_iter)):
        count = rows_per_iter.count(rows) * cfg.horizon
        rows -= rows % shape.groups
        net_s += count * network_seconds(model, rows, device)
        bound_s += count * matmul_bound_seconds(shape, rows, device=device)
        swish_s += count * swish_seconds(shape, rows, device=device)
        flops += count * shape.flops(rows)
    return BenchResult(1000 * seconds, 1000 * net_s, 1000 * bound_s, 1000 * swish_s, flops / 1e9,
                       shape.dtypes[0], str(device), bridge)


def bench_training(model_name: str, task_name: str, preset: Preset, rows: int,
                   device: str = "cpu") -> float:
    """Seconds of one ``fit`` call (the preset's epochs and step cap) on ``rows`` transitions."""
    task = make_task(task_name)
    model = make_model(model_name, task, preset, Streams.from_seed(0, device), device)
    g = torch.Generator(device=device).manual_seed(0)
    x = torch.randn(rows, task.model_in_dim, generator=g, device=device)
    y = 0.1 * torch.randn(rows, task.model_out_dim, generator=g, device=device)
    model.fit(x[:64], y[:64], g)  # compile / warm up
    return model.fit(x, y, g).seconds


DEVICES = ("cpu", "cuda")
"""The ``--device`` values."""


def default_device() -> str:
    """``cuda`` when torch sees a CUDA device, else ``cpu``."""
    return "cuda" if torch.cuda.is_available() else "cpu"


def check_device(device: str) -> None:
    """ValueError (one line) unless ``device`` is one of :data:`DEVICES` and present here."""
    if device not in DEVICES:
        raise ValueError(f"--device {device!r} is not one of {', '.join(DEVICES)}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device cuda: torch {torch.__version__} sees no CUDA device here; "
                         "use --device cpu")


def device_name(device: str) -> str:
    """The hardware behind ``device``, for the report's first line."""
    if device == "cuda":
        return f"cuda ({torch.cuda.get_device_name()})"
    return f"cpu ({len(os.sched_getaffinity(0))} cores)"


def bench_preset(task: str, preset_name: str, o: Overrides, device: str) -> Preset:
    """The preset the bench times: ``preset_name`` of ``task`` as ``--dtype auto`` plans with it
    on ``device`` (when ``o`` names no dtype), resized by ``o``; ValueError for a bad size."""
    return apply_overrides(on_device(get_preset(task, preset_name), device), o)


def build_parser() -> CleanParser:
    p = CleanParser(prog="python -m runs.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="cartpole", choices=tuple(TASKS),
                   help="task whose shapes and preset are timed (default: %(default)s)")
    p.add_argument("--device", default=None, choices=DEVICES,
                   help="torch device of model, planner and bound; the epinet's JAX side runs "
                        "on its twin (default: cuda when torch sees one, else cpu)")
    p.add_argument("--preset", default="fast", choices=PRESET_NAMES,
                   help="the task's preset, before the size flags below (default: %(default)s)")
    p.add_argument("--models", default="ensemble,epinet", help="comma-separated (default: %(default)s)")
    add_fields(p, Overrides)
    p.add_argument("--threads", type=positive_int, default=None,
                   help="torch threads (default: the launchers' choice per model)")
    p.add_argument("--repeats", type=positive_int, default=5,
                   help="timed actions per setting (default: %(default)s)")
    p.add_argument("--warmup", type=nonnegative_int, default=2,
                   help="untimed actions first, for compilation and caches (default: %(default)s)")
    p.add_argument("--bonus", type=finite_float, default=0.0,
                   help="also time planning with this epistemic bonus beta and print the cost ratio")
    p.add_argument("--train-rows", type=nonnegative_int, default=0,
                   help="also time one fit on this many transitions (default: off)")
    p.add_argument("--profile", type=nonnegative_int, default=0, metavar="N",
                   help="also print torch.profiler's op table over N actions (default: off)")
    return p


def _extras(name: str, args: argparse.Namespace, preset: Preset, r: BenchResult,
            device: str) -> None:
    """What ``runs.bench`` prints of ``name`` beyond its timing: the bridge's watched action,
    and where asked the bonus's cost, a fit's time and torch.profiler's table."""
    if r.bridge is not None:
        print(f"  {name:8s} bridge: {r.bridge.summary()}")
    if args.bonus:
        rb = bench(name, args.task, preset, args.repeats, args.warmup, args.bonus, device)
        print(f"  {name:8s} with bonus {args.bonus:g}: {rb.ms_per_action:.1f} ms/action "
              f"= {rb.ms_per_action / r.ms_per_action:.2f}x without")
    if args.train_rows:
        seconds = bench_training(name, args.task, preset, args.train_rows, device)
        print(f"  {name:8s} training: {seconds:.2f} s per fit on {args.train_rows} transitions")
    if args.profile:
        print(f"  {name:8s} profile of {args.profile} actions:")
        print(profile_actions(name, args.task, preset, args.profile, args.warmup, device))


def result_lines(name: str, threads: int, r: BenchResult) -> str:
    """A model's timing in three lines of at most 90 characters: the time per action, then
    against the bound and the floor, then the network's share."""
    pad = " " * (len(name) + 3)
    return (f"  {name}: {r.ms_per_action:.1f} ms per action, {r.gflop_per_action:.2f} GFLOP, "
            f"{threads} thread{'s' if threads != 1 else ''}, {r.dtype}\n"
            f"{pad}bound {r.bound_ms:.1f} ms (the planner takes {r.over_bound:.2f}x it), "
            f"floor {r.floor_ms:.1f} ms ({r.over_floor:.2f}x)\n"
            f"{pad}network {r.network_ms:.1f} ms; {100 * r.outside_network:.0f}% of the time "
            "outside it")


def main(argv: Sequence[str] | None = None) -> None:
    p = build_parser()
    args = p.parse_args(argv)
    models = [m for m in args.models.split(",") if m]
    for name in models:
        if name not in MODELS:
            p.error(f"model '{name}' is not one of {', '.join(MODELS)}")
    device = args.device or default_device()
    o = Overrides(**{f.name: getattr(args, f.name) for f in fields(Overrides)})
    try:
        check_device(device)
        preset = bench_preset(args.task, args.preset, o, device)
    except ValueError as err:
        p.error(str(err))
    share_gpu_with_jax(device)
    c = preset.planner
    print(f"torch {torch.__version__}, {device_name(device)}; task {args.task}, "
          f"preset {args.preset}: B={preset.ensemble.num_members} hidden={preset.ensemble.hidden} "
          f"pop={c.cem.population} ({c.cem.optimizer}, {c.cem.samples_per_plan()} candidates "
          f"per plan) P={c.num_particles} H={c.horizon} iters={c.cem.iterations} {c.propagation}")
    results = {}
    for name in models:
        threads = model_entry(name).threads(args.threads)
        with torch_threads(threads):
            try:
                r = results[name] = bench(name, args.task, preset, args.repeats, args.warmup,
                                          device=device)
            except ValueError as err:  # a size the model rejects (particles vs members)
                p.error(str(err))
            except RuntimeError as err:  # jax without a GPU backend for --device cuda
                if "jax" not in str(err):
                    raise
                p.error(str(err).splitlines()[0])
            print(result_lines(name, torch.get_num_threads(), r))
            _extras(name, args, preset, r, device)
    if {"epinet", "ensemble"} <= results.keys():
        ratio = results["epinet"].ms_per_action / results["ensemble"].ms_per_action
        print(f"  epinet / ensemble planning time: {ratio:.2f}x")


if __name__ == "__main__":
    main()
