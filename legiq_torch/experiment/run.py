"""The paper's experiment (docs/algorithms.md section 4), its controls, and ``results.json``.

The design (:func:`_configurations`): at every size, each algorithm runs

* the paper's configuration, ``runs`` runs per task (and ``replicates`` more
  sets of runs on disjoint streams, for verdict stability);
* the 2x2 control: each algorithm at the other algorithm's decay, same seeds;
* ``normalize=True`` for the modified (and at the largest size every specification
  option switched, the ablation);
* a decay sweep (:data:`DECAY_SWEEP`, ``sweep_runs`` runs per task and rate).

Configurations of one algorithm and size that differ only in shaping options
and decay share a batched learner (per-run shaping options and decay rates),
so the experiment is a few batched loops per size. Run ``r`` of a task draws
its decisions from the stream ``(seed, run_id(task, size, r))`` in every
configuration of both algorithms: the same seeds for the same run index.

Examples:
    >>> spec = ExperimentSpec(runs=4, tasks=("classic",), sizes=(3,), ablation=False, controls=False, workers=1)
    >>> results = run_experiment(spec)
    >>> [c["id"] for c in results["cells"]], [c["id"] for c in results["comparisons"]]
    (['classic 3 original', 'classic 3 modified'], ['classic 3 modified - classic 3 original'])
"""

from __future__ import annotations

import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from functools import partial
from importlib import metadata
from typing import Callable

import numpy as np
import torch


from legiq_torch.results.result_cells import cell_values, compare_cells, summarize_cell
from legiq_torch.backends.cpu import select_backend, set_threads
from legiq_torch.core.config import ALGORITHMS, LearnerConfig, paper_config
from legiq_torch.experiment.local_engine import ENGINES, Checkpoints, available_bytes, fit_workers, run_loops
from legiq_torch.agents.learners import RECORD_FIELDS, make_learner
from legiq_torch.results.metrics import run_episodes, run_metrics
from legiq_torch.core.options import ablation_alternatives
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.core.progress import progress_bar
from legiq_torch.core.random_streams import run_key
from legiq_torch.experiment.ray_engine import RayEngine, require_ray
from legiq_torch.results.schema import ROLES as ROLE_ORDER
from legiq_torch.results.schema import SCHEMA, cell_id
from legiq_torch.experiment.claim_a_check import claim_a_check
from legiq_torch.core.tasks import PAPER_SIZES, PAPER_TASKS, layout_task

# Each specification option's alternative to the default, for the ablation at
# the largest size; ``normalize=True`` also runs at every size (a control).
ABLATIONS = ablation_alternatives()
# The decay sweep of both algorithms at every size (fewer runs per rate).
DECAY_SWEEP = (0.0, 0.005, 0.01, 0.025, 0.05, 0.1)


@dataclass(frozen=True)
class ExperimentSpec:
    """What to run; the defaults are the paper's whole experiment and its controls."""

    runs: int = 150  # learning runs (learning periods) per task, size and algorithm
    tasks: tuple[str, ...] = PAPER_TASKS  # task names, layouts legiq_torch/core/layouts/{task}_{size}.txt
    sizes: tuple[int, ...] = PAPER_SIZES  # grid sizes
    seed: int = 0  # experiment seed
    device: str = "cpu"  # torch device of the learners
    options: dict = field(default_factory=dict)  # LearnerConfig overrides for both algorithms (specification options)
    ablation: bool = True  # also run the option ablation at the largest size
    workers: int = 0  # worker processes for the batched loops; 0: one per CPU core (at most 4), 1 for compiled loops
    controls: bool = True  # the 2x2 algorithm x decay design, normalize=True at every size, the decay sweep
    sweep_runs: int = 30  # runs per task of each decay-sweep rate (0: no sweep)
    replicates: int = 0  # extra replicates of the paper's cells on disjoint runs (verdict stability)
    backend: str = "auto"  # the learners' loop: "torch", "compiled" (numba, CPU), "cuda" (numba, GPU) or "auto"
    engine: str = "local"  # where the batched loops run: "local" (worker processes) or "ray" (Ray tasks)
    ray_address: str | None = None  # the Ray cluster of engine="ray": None, "auto" or "ray://host:10001"

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"runs: expected an integer >= 1, got {self.runs}")
        if isinstance(self.tasks, str) or isinstance(self.sizes, int):
            raise ValueError(f"tasks, sizes: expected sequences such as ('classic',) and (3,), got {self.tasks!r}, "
                             f"{self.sizes!r}")
        if not self.tasks or not self.sizes:
            raise ValueError("tasks, sizes: expected at least one of each")
        for name, value in (("workers", self.workers), ("sweep_runs", self.sweep_runs),
                            ("replicates", self.replicates)):
            if value < 0:
                raise ValueError(f"{name}: expected an integer >= 0, got {value}")
        for size in self.sizes:
            goals = {name: layout_task(name, size).num_goals for name in self.tasks}  # LayoutError: a missing layout
            if len(set(goals.values())) > 1:
                raise ValueError(f"tasks: the tasks of one experiment share a batch at each size, so they need the "
                                 f"same number of goals, got {goals} at size {size}")
        LearnerConfig(**self.options)  # raises ValueError naming a bad option
        run_key(self.seed, 0)  # raises ValueError for a seed outside [0, 2**32)
        select_backend(self.backend, self.device)  # raises ValueError naming a bad backend or device
        if self.engine not in ENGINES:
            raise ValueError(f"engine: expected one of {', '.join(map(repr, ENGINES))}, got {self.engine!r}")
        if self.engine == "ray":
            require_ray()  # raises ValueError naming the extra to install
            if self.workers:
                raise ValueError(f"workers: the ray engine runs as many loops at once as the cluster has CPUs; "
                                 f"expected 0 with engine='ray', got {self.workers}")
        elif self.ray_address is not None:
            raise ValueError(f"ray_address: only engine='ray' connects to a cluster, got {self.ray_address!r} "
                             f"with engine={self.engine!r}")

    def config(self, algorithm: str, size: int, **extra) -> LearnerConfig:
        return paper_config(algorithm, size, **{**self.options, **extra})


# The bits of a run id: size (8), task index (4), run (20).
_RUN_ID_FIELDS = (("size", 8), ("task_index", 4), ("run", 20))


def run_id(task_index: int, size: int, run: int) -> int:
    """The stream index of run ``run`` of task ``task_index`` at ``size`` (< 2**32),
    packed as size (8 bits), task index (4 bits) and run (20 bits).

    Raises:
        ValueError: a value does not fit its bits (two runs would share a stream).

    Examples:
        >>> hex(run_id(2, 9, 5))
        '0x9200005'
    """
    values = {"size": size, "task_index": task_index, "run": run}
    for name, bits in _RUN_ID_FIELDS:
        if not 0 <= values[name] < 1 << bits:
            raise ValueError(f"run_id: {name} must be in [0, {1 << bits}) to get a stream of its own, got {values[name]}")
    return (size << 24) | (task_index << 20) | run


@dataclass(frozen=True)
class Configuration:
    """One configuration of a batched loop: its config, what it switches from the
    paper's (``variant``, option -> value), and which runs of each task it holds
    (``first_run`` .. ``first_run + runs - 1``: the same seeds in every configuration)."""

    config: LearnerConfig
    variant: tuple = ()  # ((option, value), ...)
    runs: int = 1
    role: str = "main"
    first_run: int = 0


Job = tuple  # (size, [Configuration, ...]): one batched loop, a picklable work item


def run_size(spec: ExperimentSpec, size: int, configurations: list[Configuration],
             progress: bool | None) -> tuple[list[dict], float]:
    """One batched learner over every selected task at ``size`` and every
    configuration (configurations that differ only in the shaping options and
    the decay share a batch); one summarised cell per task and configuration.

    Run ``r`` of a task has the same stream under every configuration.
    """
    tasks = [layout_task(name, size) for name in spec.tasks]
    config = configurations[0].config
    blocks = [(c, i) for c in configurations for i in range(len(tasks))]
    # The paper's tasks keep their streams in any spec; other layouts take the indices after them.
    task_index = [PAPER_TASKS.index(name) if name in PAPER_TASKS else len(PAPER_TASKS) + i
                  for i, name in enumerate(spec.tasks)]
    task_id = torch.tensor([i for c, i in blocks for _ in range(c.runs)])
    run_ids = [run_id(task_index[i], size, c.first_run + r) for c, i in blocks for r in range(c.runs)]
    per_run = [c for c, _ in blocks for _ in range(c.runs)]
    shaping = ShapingOptions.per_run([ShapingOptions(**c.config.shaping()) for c in per_run], spec.device)
    learner = make_learner(tasks, config, len(per_run), seed=spec.seed, run_ids=run_ids, task_id=task_id,
                           device=spec.device, shaping=shaping, decays=[c.config.decay for c in per_run])
    result = learner.run(progress=progress, label=f"{config.algorithm} N={size} x{len(configurations)}",
                         backend=spec.backend)
    state_bytes = sum(getattr(learner.state, f.name).nbytes for f in fields(learner.state)
                      if isinstance(getattr(learner.state, f.name), torch.Tensor)) / len(per_run)
    cells, first = [], 0
    for c in configurations:  # the metrics of one configuration at a time bound the memory
        width = c.runs * len(tasks)
        metrics = run_metrics(result.records[:, first : first + width], learner.params, config.episodes,
                              shaping.normalize)
        cells += _cells_of(spec, size, c, metrics, first, learner, result.records, state_bytes)
        first += width
    return cells, result.wall_seconds


def _cells_of(spec: ExperimentSpec, size: int, c: Configuration, metrics: dict, first: int, learner,
              records, state_bytes: float) -> list[dict]:
    """The summarised cell of each task of configuration ``c`` (batch columns from ``first``)."""
    cells = []
    for i, name in enumerate(spec.tasks):
        local = slice(i * c.runs, (i + 1) * c.runs)
        cols = slice(first + local.start, first + local.stop)
        values, sums = cell_values(metrics, local)
        variant = dict(c.variant)
        cell = {
            "id": cell_id(name, size, c.config.algorithm, variant),
            "task": name, "size": size, "algorithm": c.config.algorithm, "variant": variant,
            "role": c.role, "runs": c.runs, "first_run": c.first_run, "episodes": c.config.episodes,
            "max_steps": c.config.max_steps, "decay": c.config.decay, "options": c.config.options(),
            "config": c.config.to_dict(), "values": values, "sums": sums,
            "state_bytes_per_run": state_bytes, "agent_steps": int(learner.state.clock[cols].sum()),
        }
        if c.role == "main":
            cell["sums"]["q"] = learner.state.q[cols].to(torch.float64).sum(dim=0).tolist()
            cell["trajectory"] = _early_and_late(run_episodes(records, cols.start))
        cells.append(summarize_cell(cell))
    return cells


def _early_and_late(episodes: list[dict], shown: int = 3) -> list[dict]:
    """The first and the last ``shown`` episodes that ended in a goal."""
    ended = [e for e in episodes if e["goal"] >= 0]
    return ended[:shown] + ended[shown:][-shown:]


def _configurations(spec: ExperimentSpec, size: int, algorithm: str) -> list[Configuration]:
    """Every configuration of ``algorithm`` at ``size``: the paper's, its
    replicates, the controls (the other algorithm's decay; ``normalize=True``
    for the modified), the ablation at the largest size, and the decay sweep."""
    own = spec.config(algorithm, size)
    out = [Configuration(own, runs=spec.runs)]
    out += [Configuration(own, (("replicate", k),), spec.runs, "replicate", k * spec.runs)
            for k in range(1, spec.replicates + 1)]
    other = spec.config("original" if algorithm == "modified" else "modified", size).decay
    rates = {own.decay}
    if spec.controls and other != own.decay:
        out.append(Configuration(spec.config(algorithm, size, decay=other), (("decay", other),), spec.runs, "variant"))
        rates.add(other)
    if algorithm == "modified":
        switched = ABLATIONS if spec.ablation and size == max(spec.sizes) else \
            (("normalize", True),) if spec.controls else ()
        for option, value in switched:
            if spec.options.get(option, getattr(LearnerConfig, option)) != value:
                out.append(Configuration(spec.config(algorithm, size, **{option: value}), ((option, value),),
                                         spec.runs, "variant"))
    if spec.controls and spec.sweep_runs:
        out += [Configuration(spec.config(algorithm, size, decay=d), (("decay", d),), spec.sweep_runs, "sweep")
                for d in DECAY_SWEEP if d not in rates]
    return out


# Runs (over all tasks) per batched loop: a larger batch costs less per run
# (an N = 9 loop is bound by its ~20k sequential steps), but the loops must
# also spread evenly over the workers and a batch's step records must fit in
# memory (about 3 GB per worker at 1600 runs of N = 9).
MAX_BATCH_RUNS = 1600


def _jobs(spec: ExperimentSpec) -> list[Job]:
    """Every batched loop of the experiment, costliest first.

    Configurations of one algorithm and size that differ only in shaping
    options and decay share batches of at most :data:`MAX_BATCH_RUNS` runs
    (first fit, so the small sweep configurations fill the batches' room);
    ``distances`` changes the learner's updates and gets a loop of its own.
    """
    jobs = []
    for size in spec.sizes:
        for algorithm in ALGORITHMS:
            batches: list[list[Configuration]] = []
            for c in _configurations(spec, size, algorithm):
                if dict(c.variant).get("distances") is not None:
                    jobs.append((size, [c]))
                    continue
                room = [b for b in batches if (sum(x.runs for x in b) + c.runs) * len(spec.tasks) <= MAX_BATCH_RUNS]
                (room[0] if room else batches.append([]) or batches[-1]).append(c)
            jobs += [(size, batch) for batch in batches]
    # Longest first keeps the workers busy to the end: steps grow with the size,
    # cost with the batch, and the modified algorithm is the slower.
    return sorted(jobs, key=lambda job: (-job[0], job[1][0].config.algorithm != "modified",
                                         -sum(c.runs for c in job[1])))


def compare_all(cells: list[dict], spec: ExperimentSpec) -> list[dict]:
    """The comparisons of the report: modified - original of the paper's cells
    (and of each replicate), at matched decays (2x2 design), the decay effect
    within each algorithm, and every variant against its own algorithm's cell
    (paired: the runs share their seeds)."""
    by_id = {c["id"]: c for c in cells}
    out = []

    def add(a: str, b: str, kind: str, pairs: bool) -> None:
        if a in by_id and b in by_id:
            out.append(compare_cells(by_id[a], by_id[b], kind, pairs))

    for size in spec.sizes:
        for task in spec.tasks:
            mod, orig = cell_id(task, size, "modified"), cell_id(task, size, "original")
            add(mod, orig, "main", False)
            for k in range(1, spec.replicates + 1):
                rep = {"replicate": k}
                add(cell_id(task, size, "modified", rep), cell_id(task, size, "original", rep), "replicate", False)
            d_orig, d_mod = (spec.config(a, size).decay for a in ("original", "modified"))
            add(cell_id(task, size, "modified", {"decay": d_orig}), orig, "matched decay", False)
            add(mod, cell_id(task, size, "original", {"decay": d_mod}), "matched decay", False)
            add(cell_id(task, size, "original", {"decay": d_mod}), orig, "decay effect", True)
            add(mod, cell_id(task, size, "modified", {"decay": d_orig}), "decay effect", True)
            add(cell_id(task, size, "modified", {"normalize": True}), orig, "normalize", False)
            for c in cells:
                if c["task"] == task and c["size"] == size and c["role"] == "variant" and \
                        "decay" not in c["variant"]:
                    add(c["id"], cell_id(task, size, c["algorithm"]), "variant", True)
    return out


def versions() -> dict:
    """The versions of the package and the libraries it ran on."""
    return {
        "legiq_torch": metadata.version("legiq-torch"),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torchrl": metadata.version("torchrl"),  # read, not imported: the reproduction does not load TorchRL
        "tensordict": metadata.version("tensordict"),
        "numpy": np.__version__,
    }


def init_worker() -> None:
    """A worker process of batched loops: torch on one thread."""
    torch.set_num_threads(1)  # the step is overhead-bound: intra-op threads only contend


def init_one_core_worker() -> None:
    """A worker given one core (a Ray task asks for one CPU; a DQN training among several): torch and
    the compiled loop (and the metrics' walk) on one thread each."""
    init_worker()
    set_threads(1)


def loop_engine(spec: ExperimentSpec, peaks: list[int], labels: list[str]) -> tuple[RayEngine | None, int, Callable]:
    """Where the loops of ``spec`` run, as :func:`~legiq_torch.experiment.local_engine.run_loops` takes it:
    ``(engine, workers, initializer)``. Ray: the cluster decides how many run at once (workers 0:
    not one, no per-loop bars). Local: ``spec.workers`` processes (by default this process for the
    compiled loops, which are threaded (or on the GPU) and finish in about the time a worker takes to import torch,
    see reports/BENCH.md), fewer when the loops' estimated ``peaks`` would not fit in memory."""
    if spec.engine == "ray":
        return RayEngine(spec.ray_address, peaks, spec.device), 0, init_one_core_worker
    in_process = select_backend(spec.backend, spec.device) in ("compiled", "cuda")
    wanted = spec.workers or (1 if in_process else min(4, os.cpu_count() or 1))
    return None, fit_workers(peaks, wanted, available_bytes(), labels), init_worker


def _run_job(spec: ExperimentSpec, job: Job, progress: bool | None = False) -> tuple[list[dict], float]:
    size, configurations = job
    return run_size(spec, size, configurations, progress)


# A loop's peak memory over its record buffer (records, then the metrics'
# working copies). Measured at N = 9 with the vectorised tally (the metrics
# without numba): 2.8 to 2.9 (classic, 300 runs); 2.8 for the modified loop of
# 2000 runs x 3 tasks (8.8 GiB over the worker's base against a 3.1 GiB
# buffer: 1.5 MiB per run). The compiled walk copies no steps, so with numba
# this is an upper bound.
METRICS_PEAK = 3.0


def loop_peak_bytes(spec: ExperimentSpec, job: Job) -> int:
    """The estimated peak memory of one batched loop (records and metrics; the tables are small)."""
    size, configurations = job
    config = configurations[0].config
    steps = config.episodes * config.max_steps  # the record buffer's rows
    itemsize = 2 if max(size * size, config.episodes, config.max_steps) < 1 << 15 else 4  # as the learner packs them
    per_step = sum(len(RECORD_FIELDS) * itemsize + 4 * layout_task(name, size).num_goals for name in spec.tasks)
    return int(METRICS_PEAK * steps * per_step * sum(c.runs for c in configurations))


def loop_label(job: Job) -> str:
    """How errors and progress name a loop."""
    size, configurations = job
    return f"the {configurations[0].config.algorithm} loop at N={size} (x{len(configurations)} configurations)"


# The spec's fields that say where the loops run, not what they compute.
WHERE_IT_RAN = ("workers", "engine", "ray_address")


def what_ran(results: dict) -> dict:
    """The results document less where and how fast it ran (the timings, the engine and
    its workers): equal for equal specs whichever engine and worker count ran them.

    Examples:
        >>> what_ran({"wall_seconds": 2.0, "engine": "ray", "workers": 2, "spec": {"runs": 4, "engine": "ray"},
        ...           "loops": [{"runs": 8, "wall_seconds": 1.5}], "cells": []})
        {'spec': {'runs': 4}, 'loops': [{'runs': 8}], 'cells': []}
    """
    kept = {k: v for k, v in results.items() if k not in ("wall_seconds", "engine", "workers")}
    kept["spec"] = {k: v for k, v in results["spec"].items() if k not in WHERE_IT_RAN}
    kept["loops"] = [{k: v for k, v in loop.items() if k != "wall_seconds"} for loop in results["loops"]]
    return kept


def checkpoint_spec(spec: ExperimentSpec) -> dict:
    """What identifies the experiment's work: the spec (but where it runs: workers, engine) and the layouts read."""
    document = {**asdict(spec), "tasks": list(spec.tasks), "sizes": list(spec.sizes)}
    for name in WHERE_IT_RAN:
        del document[name]
    document["layouts"] = [repr(layout_task(name, size)) for name in spec.tasks for size in spec.sizes]
    return document


def run_experiment(
    spec: ExperimentSpec,
    progress: bool | None = None,
    checkpoints: Checkpoints | None = None,
    resume: bool = False,
    notice=None,
) -> dict:
    """Runs the experiment of ``spec``; returns the ``results.json`` document.

    With ``spec.engine="local"`` the batched loops run in ``spec.workers``
    processes (each single-threaded), fewer when their estimated memory would
    not fit; with ``"ray"`` each loop is a Ray task (:mod:`legiq_torch.experiment.ray_engine`).
    Every loop is a deterministic function of its inputs, so the results do
    not depend on the engine or the number of workers (only ``wall_seconds``,
    the loops' ``wall_seconds``, ``engine``, ``workers`` and the spec's
    ``engine``, ``ray_address`` and ``workers`` differ: see :func:`what_ran`).

    Args:
        spec: what to run.
        progress: progress bars; by default only on a terminal.
        checkpoints: where finished loops are saved, made with
            ``Checkpoints(folder, checkpoint_spec(spec))``; none by default.
        resume: reuse the loops already in ``checkpoints``.
        notice: called with one line for the terminal (what was resumed).

    Raises:
        NotEnoughMemory: one loop alone would exceed the available memory.
        WorkerDied: a worker process died (or Ray lost a loop); finished loops stay checkpointed.
    """
    began = time.perf_counter()
    jobs = _jobs(spec)
    labels = [loop_label(job) for job in jobs]
    engine, workers, initializer = loop_engine(spec, [loop_peak_bytes(spec, job) for job in jobs], labels)
    if checkpoints is not None and notice is not None:
        found = len(checkpoints.finished(len(jobs)))
        if found and resume:
            notice(f"resuming: {found} of {len(jobs)} loops finished earlier, read from {checkpoints.folder}")
        elif resume:
            notice(f"resuming: no loop of this spec finished earlier ({checkpoints.folder}); running all {len(jobs)}")
        elif found:
            notice(f"{found} of {len(jobs)} loops of this spec finished earlier ({checkpoints.folder}); "
                   "--resume reuses them")
    show = sys.stderr.isatty() if progress is None else progress
    bar = progress_bar(len(jobs), show and workers != 1, "batched loops", unit="loop", leave=True)
    outputs, workers = run_loops(partial(_run_job, spec, progress=progress if workers == 1 else False), jobs,
                                 workers, initializer=initializer, checkpoints=checkpoints, resume=resume,
                                 labels=labels, on_done=lambda index: bar.update(1), engine=engine)
    bar.close()
    cells, loops = [], []
    for (size, configurations), (job_cells, wall) in zip(jobs, outputs):
        loops.append({"size": size, "algorithm": configurations[0].config.algorithm,
                      "configurations": [", ".join(f"{k}={v}" for k, v in c.variant) or "paper"
                                         for c in configurations],
                      "runs": sum(c.runs for c in configurations) * len(spec.tasks), "wall_seconds": wall})
        cells += job_cells
    cells.sort(key=lambda c: _cell_order(spec, c))
    return {
        "schema": SCHEMA,
        "wall_seconds": time.perf_counter() - began,
        "versions": versions(),
        "seed": spec.seed,
        "spec": {**asdict(spec), "tasks": list(spec.tasks), "sizes": list(spec.sizes)},
        "device": spec.device,
        "engine": spec.engine,
        "workers": workers,
        "loops": loops,
        "cells": cells,
        "comparisons": compare_all(cells, spec),
        "checks": {"claim_a": claim_a_check(spec.seed)},
    }


def _cell_order(spec: ExperimentSpec, cell: dict) -> tuple:
    return (spec.sizes.index(cell["size"]), spec.tasks.index(cell["task"]), ALGORITHMS.index(cell["algorithm"]),
            ROLE_ORDER.index(cell["role"]), sorted((k, str(v)) for k, v in cell["variant"].items()))
