"""The paper's experiment (DESIGN.md section 4) and its ``results.json``.

Every (size, algorithm) is one batched learner holding all runs of all
selected tasks of that size (``runs * len(tasks)`` runs), so the whole
experiment is ``2 * len(sizes)`` batched loops. Run ``r`` of a task draws its
decisions from the stream ``(seed, run_id(task, size, r))`` under both
algorithms: the same seeds for the same run index.

An ablation reruns the modified algorithm at the largest selected size with
each DESIGN.md option switched to its alternative.

Examples:
    >>> spec = ExperimentSpec(runs=4, tasks=("classic",), sizes=(3,), ablation=False)
    >>> results = run_experiment(spec)
    >>> [(c["task"], c["size"], c["algorithm"]) for c in results["cells"]]
    [('classic', 3, 'original'), ('classic', 3, 'modified')]
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from . import compiled
from .compiled import select_backend
from .config import ALGORITHMS, LearnerConfig, paper_config
from .learners import make_learner, progress_bar
from .metrics import SLICES, mean_ci, run_metrics, welch
from .policy import ShapingOptions
from .tasks import PAPER_SIZES, PAPER_TASKS, paper_task

SCHEMA = 1
LEGIBILITY_METRICS = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility", "mean_step_legibility")
# Each DESIGN.md option's alternative to the default, for the ablation.
ABLATIONS = (
    ("distances", "relaxed"),
    ("normalize", True),
    ("q_squash", "paper"),
    ("unknown_score", "prior_times_q"),
    ("min_goals", 1),
)


@dataclass(frozen=True)
class ExperimentSpec:
    """What to run; the defaults are the paper's whole experiment."""

    runs: int = 150  # learning runs (learning periods) per task, size and algorithm
    tasks: tuple[str, ...] = PAPER_TASKS  # task names, layouts envs/{task}_{size}.txt
    sizes: tuple[int, ...] = PAPER_SIZES  # grid sizes
    seed: int = 0  # experiment seed
    device: str = "cpu"  # torch device of the learners
    options: dict = field(default_factory=dict)  # LearnerConfig overrides for both algorithms (DESIGN options)
    ablation: bool = True  # also run the option ablation at the largest size
    workers: int = 0  # worker processes for the batched loops; 0: one per CPU core (at most 4), 1 for compiled loops
    backend: str = "auto"  # the learners' loop: "torch", "compiled" (numba, CPU) or "auto" (compiled where it runs)

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"runs: expected an integer >= 1, got {self.runs}")
        if not self.tasks or not self.sizes:
            raise ValueError("tasks, sizes: expected at least one of each")
        if self.workers < 0:
            raise ValueError(f"workers: expected an integer >= 0, got {self.workers}")
        for name in self.tasks:
            for size in self.sizes:
                paper_task(name, size)  # raises LayoutError naming the missing layout
        LearnerConfig(**self.options)  # raises ValueError naming a bad option
        select_backend(self.backend, self.device)  # raises ValueError naming a bad backend or device

    def config(self, algorithm: str, size: int, **extra) -> LearnerConfig:
        return paper_config(algorithm, size, **{**self.options, **extra})


def run_id(task_index: int, size: int, run: int) -> int:
    """The stream index of run ``run`` of task ``task_index`` at ``size`` (< 2**32)."""
    return ((size & 0xFF) << 24) | ((task_index & 0xF) << 20) | (run & 0xFFFFF)


Variant = tuple  # (option, value) of an ablation cell, or () for the experiment's own cells


def run_size(
    spec: ExperimentSpec, size: int, variants: list[tuple[LearnerConfig, Variant]], progress: bool | None
) -> tuple[list[dict], float]:
    """One batched learner over every selected task at ``size`` and every
    configuration of ``variants`` (configurations that differ only in the
    shaping options share a batch); one cell dict per task and configuration.

    Run ``r`` of a task has the same stream under every configuration.
    """
    tasks = [paper_task(name, size) for name in spec.tasks]
    runs, blocks = spec.runs, len(tasks) * len(variants)
    config = variants[0][0]
    task_id = torch.arange(len(tasks)).repeat_interleave(runs).repeat(len(variants))
    run_ids = [run_id(PAPER_TASKS.index(name) if name in PAPER_TASKS else i, size, r)
               for i, name in enumerate(spec.tasks) for r in range(runs)] * len(variants)
    shaping = None
    if len(variants) > 1:
        per_config = [ShapingOptions(c.normalize, c.q_squash, c.unknown_score, c.min_goals) for c, _ in variants]
        shaping = ShapingOptions.per_run([o for o in per_config for _ in range(runs * len(tasks))], spec.device)
    learner = make_learner(tasks, config, runs * blocks, seed=spec.seed, run_ids=run_ids, task_id=task_id,
                           device=spec.device, shaping=shaping)
    result = learner.run(progress=progress, label=f"{config.algorithm} N={size} x{len(variants)}", backend=spec.backend)
    normalize = shaping.normalize if shaping is not None else config.normalize
    per_run = run_metrics(result.records, learner.params, config.episodes, normalize)
    observer, agent, learning = per_run["observer"], per_run["agent"], per_run["learning"]
    cells = []
    for v, (cfg, variant) in enumerate(variants):
        for i, name in enumerate(spec.tasks):
            first = (v * len(tasks) + i) * runs
            cols = slice(first, first + runs)
            found = mean_ci(learning["episode_all_goals_found"][cols])
            found["censored_fraction"] = float(learning["censored"][cols].mean())
            cell = {
                "task": name,
                "size": size,
                "algorithm": cfg.algorithm,
                "runs": runs,
                "episodes": cfg.episodes,
                "max_steps": cfg.max_steps,
                "decay": cfg.decay,
                "options": cfg.options(),
                "config": cfg.to_dict(),
                "metrics": {
                    **{m: mean_ci(observer[m][cols]) for m in LEGIBILITY_METRICS},
                    "episode_all_goals_found": found,
                    "reward_over_time": [mean_ci(learning["reward_over_time"][cols, j]) for j in range(SLICES)],
                },
                "agent_metrics": {m: mean_ci(agent[m][cols]) for m in LEGIBILITY_METRICS},
                "no_goal_episode_fraction": mean_ci(learning["no_goal_episode_fraction"][cols]),
                "agent_steps": int(learner.state.clock[cols].sum()),
            }
            if variant:
                cell["ablation"] = {"option": variant[0], "value": variant[1]}
            cells.append(cell)
    return cells, result.wall_seconds


def compare(modified: dict, original: dict) -> dict:
    """Welch comparisons ``modified - original`` of every metric of one task and size."""
    out = {"task": modified["task"], "size": modified["size"], "observer": {}, "agent": {}}
    for m in LEGIBILITY_METRICS:
        out["observer"][m] = welch(modified["metrics"][m]["values"], original["metrics"][m]["values"])
        out["agent"][m] = welch(modified["agent_metrics"][m]["values"], original["agent_metrics"][m]["values"])
    out["episode_all_goals_found"] = welch(
        modified["metrics"]["episode_all_goals_found"]["values"], original["metrics"]["episode_all_goals_found"]["values"]
    )
    out["reward_over_time"] = [
        welch(a["values"], b["values"])
        for a, b in zip(modified["metrics"]["reward_over_time"], original["metrics"]["reward_over_time"])
    ]
    return out


def versions() -> dict:
    import numpy
    import tensordict
    import torchrl

    from . import __version__

    return {
        "legiq_torch": __version__,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
        "tensordict": tensordict.__version__,
        "numpy": numpy.__version__,
    }


# A job: one batched loop, (size, [(config, variant), ...]).
# Configurations sharing a batch: a larger batch costs less per run, but the
# experiment's loops must also spread evenly over the workers (3 measured best
# on 2 cores for the paper's ablation: 5 modified configurations in 2 loops).
CONFIGS_PER_BATCH = 3
Job = tuple


def _jobs(spec: ExperimentSpec) -> list[Job]:
    """Every batched loop of the experiment, costliest first.

    At the ablation size the modified algorithm's own cells and its variants
    that differ only in shaping options share one batch; ``distances`` changes
    the learner's updates and gets a loop of its own.
    """
    ablation_size = max(spec.sizes) if spec.ablation else None
    jobs = []
    for size in spec.sizes:
        jobs.append((size, [(spec.config("original", size), ())]))
        modified = [(spec.config("modified", size), ())]
        if size == ablation_size:
            for option, value in ABLATIONS:
                if spec.options.get(option, getattr(LearnerConfig, option)) == value:
                    continue
                variant = (spec.config("modified", size, **{option: value}), (option, value))
                if option == "distances":
                    jobs.append((size, [variant]))
                else:
                    modified.append(variant)
        for first in range(0, len(modified), CONFIGS_PER_BATCH):
            jobs.append((size, modified[first : first + CONFIGS_PER_BATCH]))
    # Longest first keeps the workers busy to the end: steps grow with the size,
    # cost with the batch, and the modified algorithm is the slower.
    return sorted(jobs, key=lambda job: (-job[0], -len(job[1]), job[1][0][0].algorithm != "modified"))


def _init_worker() -> None:
    torch.set_num_threads(1)  # the step is overhead-bound: intra-op threads only contend
    compiled.set_threads(1)  # one process a core


def _run_job(spec: ExperimentSpec, job: Job, progress: bool | None) -> tuple[list[dict], float]:
    size, variants = job
    return run_size(spec, size, variants, progress)


def _worker_count(spec: ExperimentSpec, jobs: int) -> int:
    # The compiled loops are threaded and finish in about the time a worker takes to import
    # torch: by default they run in this process (measured faster, see BENCH.md).
    in_process = select_backend(spec.backend, spec.device) == "compiled"
    wanted = spec.workers or (1 if in_process else min(4, os.cpu_count() or 1))
    return max(1, min(wanted, jobs))


def run_experiment(spec: ExperimentSpec, progress: bool | None = None) -> dict:
    """Runs the experiment of ``spec``; returns the ``results.json`` document.

    The batched loops run in ``spec.workers`` processes (each single-threaded);
    every loop is a deterministic function of its inputs, so the results do
    not depend on the number of workers.
    """
    began = time.perf_counter()
    jobs = _jobs(spec)
    workers = _worker_count(spec, len(jobs))
    if workers == 1:
        outputs = [_run_job(spec, job, progress) for job in jobs]
    else:
        if select_backend(spec.backend, spec.device) == "compiled":
            compiled.warm_up(spec.options.get("dtype", "float32"))  # the workers then load numba's cache
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        show = sys.stderr.isatty() if progress is None else progress
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker) as pool:
            futures = [pool.submit(_run_job, spec, job, False) for job in jobs]
            bar = progress_bar(len(jobs), show, "batched loops", unit="loop", leave=True)
            outputs = []
            for future in futures:
                outputs.append(future.result())
                bar.update(1)
            bar.close()
    cells, ablation, loops = [], [], []
    for (size, variants), (job_cells, wall) in zip(jobs, outputs):
        loops.append({"size": size, "algorithm": variants[0][0].algorithm, "configurations": len(variants),
                      "ablation": [list(v) for _, v in variants if v], "wall_seconds": wall})
        for cell in job_cells:
            (ablation if "ablation" in cell else cells).append(cell)
    ablation.sort(key=lambda c: ([o for o, _ in ABLATIONS].index(c["ablation"]["option"]), spec.tasks.index(c["task"])))
    order = {(t, s, a): i for i, (s, t, a) in enumerate(
        (s, t, a) for s in spec.sizes for t in spec.tasks for a in ALGORITHMS)}
    cells.sort(key=lambda c: order[(c["task"], c["size"], c["algorithm"])])
    by_key = {(c["task"], c["size"], c["algorithm"]): c for c in cells}
    comparisons = [
        compare(by_key[(t, s, "modified")], by_key[(t, s, "original")]) for s in spec.sizes for t in spec.tasks
    ]
    for cell in ablation:
        base = by_key[(cell["task"], cell["size"], "modified")]
        cell["versus_default"] = {
            m: welch(cell["metrics"][m]["values"], base["metrics"][m]["values"]) for m in LEGIBILITY_METRICS
        }
        cell["versus_default"]["episode_all_goals_found"] = welch(
            cell["metrics"]["episode_all_goals_found"]["values"], base["metrics"]["episode_all_goals_found"]["values"]
        )
        cell["versus_default"]["final_reward"] = welch(
            cell["metrics"]["reward_over_time"][-1]["values"], base["metrics"]["reward_over_time"][-1]["values"]
        )
    return {
        "schema": SCHEMA,
        "wall_seconds": time.perf_counter() - began,
        "versions": versions(),
        "seed": spec.seed,
        "spec": {**asdict(spec), "tasks": list(spec.tasks), "sizes": list(spec.sizes)},
        "device": spec.device,
        "workers": workers,
        "loops": loops,
        "cells": cells,
        "comparisons": comparisons,
        "ablation": ablation,
    }


def write_json_atomic(document: dict, path: str | os.PathLike) -> None:
    """Writes ``document`` to ``path`` through a temporary file and a rename.

    NaN is written as JSON ``NaN`` (Python's ``json`` reads it back).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            json.dump(document, handle, indent=1, allow_nan=True)
            handle.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
