"""Running the paper's experiment (:mod:`legiq_torch.experiment.spec`) into ``results.json``.

Each batched loop (:func:`run_size`) runs one learner over every task and
configuration of its job and summarises one cell per task and
configuration; :func:`run_experiment` runs the loops on an engine (local
worker processes or Ray), orders the cells, compares them
(:func:`~legiq_torch.experiment.comparisons.compare_all`) and returns the document.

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
from dataclasses import asdict, fields
from functools import partial
from importlib import metadata
from typing import Callable

import numpy as np
import torch

from legiq_torch.agents.learners import make_learner
from legiq_torch.agents.record_buffers import RECORD_FIELDS
from legiq_torch.backends.selection import select_backend, set_threads
from legiq_torch.core.config import ALGORITHMS
from legiq_torch.core.progress import progress_bar
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.core.tasks import layout_task
from legiq_torch.core.version import package_version
from legiq_torch.experiment.checkpoints import Checkpoints
from legiq_torch.experiment.claim_a_check import claim_a_check
from legiq_torch.experiment.comparisons import compare_all
from legiq_torch.experiment.local_engine import available_bytes, fit_workers, run_loops
from legiq_torch.experiment.ray_engine import RayEngine
from legiq_torch.experiment.run_ids import run_id, task_indices
from legiq_torch.experiment.spec import WHERE_IT_RAN, Configuration, ExperimentSpec, Job, experiment_jobs
from legiq_torch.results.metrics import TRAJECTORY_EPISODES, metrics_of_tally, run_episodes
from legiq_torch.results.result_cells import cell_values, summarize_cell
from legiq_torch.results.schema import ROLES as ROLE_ORDER
from legiq_torch.results.schema import SCHEMA, cell_id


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
    task_id = torch.tensor([i for c, i in blocks for _ in range(c.runs)])
    run_ids = loop_run_ids(spec, size, configurations)
    per_run = [c for c, _ in blocks for _ in range(c.runs)]
    shaping = ShapingOptions.per_run([ShapingOptions(**c.config.shaping()) for c in per_run], spec.device)
    learner = make_learner(tasks, config, len(per_run), seed=spec.seed, run_ids=run_ids, task_id=task_id,
                           device=spec.device, shaping=shaping, decays=[c.config.decay for c in per_run])
    shown = trajectory_runs(configurations, len(tasks))
    result = learner.run(record=shown, tally=True, progress=progress, backend=spec.backend,
                         label=f"{config.algorithm} N={size} x{len(configurations)}")
    state_bytes = sum(getattr(learner.state, f.name).nbytes for f in fields(learner.state)
                      if isinstance(getattr(learner.state, f.name), torch.Tensor)) / len(per_run)
    cells, first = [], 0
    for c in configurations:
        width = c.runs * len(tasks)
        metrics = metrics_of_tally(result.tally.columns(first, first + width), learner.params, config.episodes)
        cells += _cells_of(spec, size, c, metrics, first, learner, result.records, state_bytes)
        first += width
    return cells, result.wall_seconds


def trajectory_runs(configurations: list[Configuration], tasks: int) -> list[int]:
    """The batch indices of the runs whose trajectories the cells show (the first run of each task of
    each main configuration), the only runs whose step records a loop keeps.

    Examples:
        >>> from legiq_torch.core.config import paper_config
        >>> main, other = (Configuration(paper_config("original", 3), runs=4, role=r) for r in ("main", "control"))
        >>> trajectory_runs([other, main], 2)
        [8, 12]
    """
    shown, first = [], 0
    for c in configurations:
        if c.role == "main":
            shown += [first + i * c.runs for i in range(tasks)]
        first += c.runs * tasks
    return shown


def loop_run_ids(spec: ExperimentSpec, size: int, configurations: list[Configuration]) -> list[int]:
    """The stream id of each run of the batched loop of ``configurations`` at ``size``, in batch order
    (each configuration's runs of each task in turn).

    Examples:
        >>> spec = ExperimentSpec(runs=2, tasks=("behind",), sizes=(3,), controls=False, ablation=False)
        >>> [hex(i) for i in loop_run_ids(spec, 3, experiment_jobs(spec)[0][1])]
        ['0x3100000', '0x3100001']
    """
    task_index = task_indices(spec.tasks)
    return [run_id(task_index[i], size, c.first_run + r) for c in configurations for i in range(len(spec.tasks))
            for r in range(c.runs)]


def loop_identity(spec: ExperimentSpec, index: int, job: Job) -> dict:
    """What the checkpoint of loop ``index`` (``job``) of ``spec`` must hold: its place, seed, size and
    algorithm, each configuration's variant, role and runs, the ids of the cells it summarises (in order)
    and the stream ids of its runs."""
    size, configurations = job
    return {"index": index, "seed": spec.seed, "size": size, "algorithm": configurations[0].config.algorithm,
            "tasks": list(spec.tasks),
            "configurations": [{"variant": [list(v) for v in c.variant], "role": c.role, "first_run": c.first_run,
                                "runs": c.runs} for c in configurations],
            "cells": [cell_id(name, size, c.config.algorithm, dict(c.variant)) for c in configurations
                      for name in spec.tasks],
            "run_ids": loop_run_ids(spec, size, configurations)}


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
            column = records["run"][0].tolist().index(cols.start)  # the run's column among the recorded ones
            cell["trajectory"] = run_episodes(records, column, shown=TRAJECTORY_EPISODES)
        cells.append(summarize_cell(cell))
    return cells



def versions() -> dict:
    """The versions of the package and the libraries it ran on."""
    return {
        "legiq_torch": package_version(),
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


def default_workers(requested: int = 0) -> int:
    """``requested`` workers, or for ``0`` one per core, at most 4."""
    return requested or min(4, os.cpu_count() or 1)


def run_one_core_loops(function: Callable, jobs, workers: int, **options) -> tuple[list, int]:
    """:func:`~legiq_torch.experiment.local_engine.run_loops` of ``jobs`` in ``workers`` processes of one
    core each (:func:`init_one_core_worker`), or here, with the process's threads, for one worker."""
    return run_loops(function, jobs, workers, initializer=init_one_core_worker if workers > 1 else None, **options)


def loop_engine(spec: ExperimentSpec, peaks: list[int], labels: list[str]) -> tuple[RayEngine | None, int, Callable]:
    """Where the loops of ``spec`` run, as :func:`~legiq_torch.experiment.local_engine.run_loops` takes it:
    ``(engine, workers, initializer)``. Ray: the cluster decides how many run at once (workers 0:
    not one, no per-loop bars). Local: ``spec.workers`` processes (by default this process for the
    compiled loops, which are threaded (or on the GPU) and finish in about the time a worker takes to import torch,
    see reports/BENCH.md), fewer when the loops' estimated ``peaks`` would not fit in memory."""
    if spec.engine == "ray":
        return RayEngine(spec.ray_address, peaks, spec.device), 0, init_one_core_worker
    in_process = select_backend(spec.backend, spec.device) in ("compiled", "cuda")
    wanted = spec.workers or (1 if in_process else default_workers())
    return None, fit_workers(peaks, wanted, available_bytes(), labels), init_worker


def _run_job(spec: ExperimentSpec, job: Job, progress: bool | None = False) -> tuple[list[dict], float]:
    size, configurations = job
    return run_size(spec, size, configurations, progress)


# A loop's peak memory over its record buffer (records, then the metrics'
# working copies). Measured at N = 9 with the vectorised tally (the metrics
# without numba): 2.8 to 2.9 (classic, 300 runs); 2.8 for the modified loop of
# 2000 runs x 3 tasks (8.8 GiB over the worker's base against a 3.1 GiB
# buffer: 1.5 MiB per run). The torch loop keeps every run's records for the
# tally; the compiled loops stream it and keep a few runs' records only.
METRICS_PEAK = 3.0


def loop_peak_bytes(spec: ExperimentSpec, job: Job) -> int:
    """The estimated peak memory of one batched loop (records and metrics; the tables are small)."""
    size, configurations = job
    config = configurations[0].config
    steps = config.episodes * config.max_steps  # the record buffer's rows
    itemsize = 2 if max(size * size, config.episodes, config.max_steps) < 1 << 15 else 4  # as the learner packs them
    per_step = sum(len(RECORD_FIELDS) * itemsize + 4 * layout_task(name, size).num_goals for name in spec.tasks)
    runs = sum(c.runs for c in configurations)
    if loop_backend(spec, job) == "torch":
        return int(METRICS_PEAK * steps * per_step * runs)
    tally = 8 * (30 + 4 * config.episodes + 6 * size * size)  # a run's StepTally: sums, episodes, grids
    shown = len(trajectory_runs(configurations, 1))  # the recorded runs per task
    return int(METRICS_PEAK * steps * per_step * shown + tally * runs * len(spec.tasks))


def loop_backend(spec: ExperimentSpec, job: Job) -> str:
    """The learning loop that runs ``job``: ``spec.backend`` as its learner resolves it for the job's
    options on ``spec.device`` (``"auto"``: ``"compiled"``, ``"cuda"`` or ``"torch"``), what ``results.json``
    records of each loop."""
    shaping = ShapingOptions.per_run([ShapingOptions(**c.config.shaping()) for c in job[1]], "cpu")
    return select_backend(spec.backend, spec.device, shaping)


def loop_label(job: Job) -> str:
    """How errors and progress name a loop."""
    size, configurations = job
    return f"the {configurations[0].config.algorithm} loop at N={size} (x{len(configurations)} configurations)"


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
        resume: reuse the loops already in ``checkpoints`` whose records verify
            (:meth:`~legiq_torch.experiment.checkpoints.Checkpoints.load`); the others run again.
        notice: called with one line for the terminal at a time (each checkpoint rejected, naming
            its loop and why; what was resumed).

    Raises:
        NotEnoughMemory: one loop alone would exceed the available memory.
        WorkerDied: a worker process died (or Ray lost a loop); finished loops stay checkpointed.
    """
    began = time.perf_counter()
    jobs = experiment_jobs(spec)
    labels = [loop_label(job) for job in jobs]
    engine, workers, initializer = loop_engine(spec, [loop_peak_bytes(spec, job) for job in jobs], labels)
    loops = [loop_identity(spec, index, job) for index, job in enumerate(jobs)]
    if checkpoints is not None and notice is not None and not resume:
        _notice_checkpoints(checkpoints, loops, notice)
    show = sys.stderr.isatty() if progress is None else progress
    bar = progress_bar(len(jobs), show and workers != 1, "batched loops", unit="loop", leave=True)
    outputs, workers = run_loops(partial(_run_job, spec, progress=progress if workers == 1 else False), jobs,
                                 workers, initializer=initializer, checkpoints=checkpoints, resume=resume,
                                 labels=labels, on_done=lambda index: bar.update(1), engine=engine, loops=loops,
                                 notice=notice)
    bar.close()
    cells, loops = _cells_and_loops(spec, jobs, outputs)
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


def _notice_checkpoints(checkpoints: Checkpoints, loops: list[dict], notice: Callable[[str], None]) -> None:
    """One line to ``notice`` when ``checkpoints`` hold verified loops of this experiment (``loops``) that
    this run, not resuming, does not reuse (resuming says so itself, loop by loop)."""
    found = len(checkpoints.finished(loops))
    if found:
        notice(f"{found} of {len(loops)} loops of this spec finished earlier ({checkpoints.folder}); "
               "--resume reuses them")


def _cells_and_loops(spec: ExperimentSpec, jobs: list[Job], outputs: list) -> tuple[list[dict], list[dict]]:
    """The cells of every loop's ``(cells, wall seconds)`` output, in the report's order, and one
    entry per loop (what it ran and its wall time)."""
    cells, loops = [], []
    for (size, configurations), (job_cells, wall) in zip(jobs, outputs):
        loops.append({"size": size, "algorithm": configurations[0].config.algorithm,
                      "configurations": [", ".join(f"{k}={v}" for k, v in c.variant) or "paper"
                                         for c in configurations],
                      "runs": sum(c.runs for c in configurations) * len(spec.tasks),
                      "backend": loop_backend(spec, (size, configurations)), "wall_seconds": wall})
        cells += job_cells
    cells.sort(key=lambda c: _cell_order(spec, c))
    return cells, loops


def _cell_order(spec: ExperimentSpec, cell: dict) -> tuple:
    return (spec.sizes.index(cell["size"]), spec.tasks.index(cell["task"]), ALGORITHMS.index(cell["algorithm"]),
            ROLE_ORDER.index(cell["role"]), sorted((k, str(v)) for k, v in cell["variant"].items()))
