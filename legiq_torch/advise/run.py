"""The Advise experiment: both algorithms shaped by simulated teachers (consistency ``C``,
likelihood ``L``) on the paper's tasks, against no feedback, into ``results.json`` and ``ADVISE.md``.

One batch per size and algorithm holds every task, arm and run (run ``r`` of arm ``i`` has the run id
``i * runs + r``, so every arm's runs are independent of the others'); the per-run metrics are the
experiment's (:func:`~legiq_torch.results.metrics.run_metrics`), their means with 95% Student-t
intervals (:func:`~legiq_torch.results.statistics.summarize`) and each arm's difference from no
feedback with Welch's interval (:func:`~legiq_torch.results.statistics.welch`), per task and over
the tasks pooled. Every cell runs again on a held-out seed (``AdviseArgs.held_out_seed``), and
:func:`replication` counts the differences that hold there.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from legiq_torch.advise.report import POOLED, render_advise_report
from legiq_torch.advise.settings import AdviseArgs, Arm
from legiq_torch.agents.advised_learners import AdvisedLearner
from legiq_torch.core.config import paper_config
from legiq_torch.core.tasks import layout_task
from legiq_torch.core.version import package_version
from legiq_torch.experiment.json_files import write_json_atomic
from legiq_torch.results.metrics import SLICES, run_metrics, slice_means
from legiq_torch.results.statistics import summarize, welch

# The metrics of each cell: reward and episode length per 20% slice of the episodes (the learning's
# phases), the mean reward, the share of episodes that reached no goal, and the observer legibility of
# exploit and explore steps.
METRICS = (
    *(f"reward_slice_{j}" for j in range(1, SLICES + 1)),
    *(f"steps_slice_{j}" for j in range(1, SLICES + 1)),
    "reward_mean",
    "no_goal_episode_fraction",
    "observer/exploit_legibility",
    "observer/explore_legibility",
    "observer/mean_step_legibility",
    "observer/exploit_minus_explore_legibility",
    "observer/exploit_legibility_both_minus_one",
)
# The metrics each arm is compared with no feedback on.
COMPARED = ("reward_slice_1", "reward_slice_5", "steps_slice_1", "steps_slice_5", "reward_mean",
            "observer/exploit_legibility", "observer/mean_step_legibility")


def batch_layout(tasks: int, arms: list[Arm], runs: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(task_id, run_ids, consistency, likelihood)``, each ``[B]``, ``B = arms * runs * tasks``: column
    ``b`` holds task ``b % tasks`` of run ``(b // tasks) % runs`` of arm ``b // (tasks * runs)``, whose run id
    is ``arm * runs + run``."""
    columns = torch.arange(len(arms) * runs * tasks)
    arm = columns // (tasks * runs)
    consistency = torch.tensor([a.consistency for a in arms], dtype=torch.float64)[arm]
    likelihood = torch.tensor([a.likelihood for a in arms], dtype=torch.float64)[arm]
    return columns % tasks, columns // tasks, consistency, likelihood


def run_batch(args: AdviseArgs, size: int, algorithm: str) -> tuple[list[dict], dict]:
    """The cells of one size and algorithm (every task and arm, and the tasks pooled) and the batch's record."""
    tasks, arms, runs = [layout_task(name, size) for name in args.tasks], args.arms(), args.runs
    config = paper_config(algorithm, size)
    task_id, run_ids, consistency, likelihood = batch_layout(len(tasks), arms, runs)
    learner = AdvisedLearner(tasks, config, len(task_id), consistency, likelihood, seed=args.seed, run_ids=run_ids,
                             task_id=task_id)
    began, began_cpu = time.perf_counter(), time.process_time()
    result = learner.run(progress=False)
    metrics = run_metrics(result.records, learner.params, config.episodes, config.normalize)
    steps = slice_means(torch.as_tensor(metrics["episode_steps"]))
    metrics.update({f"steps_slice_{j}": mean.numpy() for j, mean in enumerate(steps, start=1)})
    wall, cpu = time.perf_counter() - began, time.process_time() - began_cpu
    labels = learner.labels.to(torch.float64).numpy()
    arm_of = np.arange(len(task_id)) // (len(tasks) * runs)
    cells = []
    for task in [*range(len(tasks)), None]:
        in_task = np.ones(len(task_id), dtype=bool) if task is None else task_id.numpy() == task
        baseline = in_task & (arm_of == 0)
        for i, arm in enumerate(arms):
            mine = in_task & (arm_of == i)
            cells.append({
                "task": POOLED if task is None else args.tasks[task], "size": size, "algorithm": algorithm,
                "arm": arm.label, "consistency": arm.consistency, "likelihood": arm.likelihood,
                "metrics": {name: _summary(metrics[name][mine]) for name in METRICS},
                "labels_per_run": _summary(labels[mine]),
                "vs_no_feedback": {name: welch(metrics[name][mine], metrics[name][baseline]) for name in COMPARED},
            })
    record = {"size": size, "algorithm": algorithm, "runs": len(task_id), "episodes": config.episodes,
              "batched_steps": result.steps, "agent_steps": result.agent_steps, "wall_seconds": wall,
              "cpu_seconds": cpu}
    return cells, record


def run_cells(args: AdviseArgs) -> tuple[list[dict], list[dict]]:
    """Every batch of ``args`` (each size and algorithm, on ``args.seed``): the cells and the batches' records."""
    cells, batches = [], []
    for size in args.sizes:
        for algorithm in args.algorithms:
            batch_cells, record = run_batch(args, size, algorithm)
            cells += batch_cells
            batches.append({**record, "seed": args.seed})
    return cells, batches


def replication(cells: list[dict], held_out: list[dict]) -> list[dict]:
    """Per size and algorithm: how many per-task differences from no feedback exclude zero on the main
    seed (``found``), how many of those have the same sign on the held-out seed (``same_sign``), and how
    many of those exclude zero there too (``replicated``); the ones whose sign turns are listed
    (``turned``: task, arm, metric, both differences).

    Examples:
        >>> cell = lambda d, out: {"task": "classic", "size": 5, "algorithm": "original", "arm": "C=1 L=1",
        ...                        "likelihood": 1, "vs_no_feedback": {"reward_mean": {"difference": d, "excludes_zero": out}}}
        >>> replication([cell(0.5, True)], [cell(0.1, False)])[0]["same_sign"]
        1
    """
    by_key = {(c["task"], c["size"], c["algorithm"], c["arm"]): c for c in held_out}
    groups: dict[tuple[int, str], dict] = {}
    for cell in cells:
        if cell["task"] == POOLED or cell["likelihood"] == 0.0:  # the pooled cells; no feedback against itself
            continue
        row = groups.setdefault((cell["size"], cell["algorithm"]), {"size": cell["size"], "algorithm": cell["algorithm"],
                                                                     "found": 0, "same_sign": 0, "replicated": 0,
                                                                     "turned": []})
        other = by_key[cell["task"], cell["size"], cell["algorithm"], cell["arm"]]["vs_no_feedback"]
        for metric, main in cell["vs_no_feedback"].items():
            if not main["excludes_zero"]:
                continue
            again = other[metric]
            row["found"] += 1
            if (main["difference"] > 0) == (again["difference"] > 0):
                row["same_sign"] += 1
                row["replicated"] += again["excludes_zero"]
            else:
                row["turned"].append({"task": cell["task"], "arm": cell["arm"], "metric": metric,
                                      "difference": main["difference"], "held_out_difference": again["difference"]})
    return list(groups.values())


def _summary(values: np.ndarray) -> dict:
    """:func:`~legiq_torch.results.statistics.summarize` without the per-run values (the document stays small)."""
    summary = summarize(values)
    del summary["values"]
    return summary


def run(args: AdviseArgs) -> dict:
    """Runs the experiment of ``args`` (its ``quick`` resolved) and, unless ``args.out`` is ``""``, writes
    ``results.json`` and ``ADVISE.md`` into it; returns the document."""
    resolved = args.resolved()
    began, began_cpu = time.perf_counter(), time.process_time()
    cells, batches = run_cells(resolved)
    held_out = None
    if resolved.held_out_seed >= 0:
        held_cells, held_batches = run_cells(replace(resolved, seed=resolved.held_out_seed, held_out_seed=-1))
        batches += held_batches
        held_out = {"seed": resolved.held_out_seed, "cells": held_cells, "replication": replication(cells, held_cells)}
    document = {
        "kind": "advise",
        "args": resolved.to_dict(),
        "arms": [{"label": a.label, "consistency": a.consistency, "likelihood": a.likelihood}
                 for a in resolved.arms()],
        "metrics": list(METRICS),
        "compared": list(COMPARED),
        "cells": cells,
        "held_out": held_out,
        "batches": batches,
        "wall_seconds": time.perf_counter() - began,
        "cpu_seconds": time.process_time() - began_cpu,  # this process's CPU time: the cost, whatever else ran
        "load_average": list(os.getloadavg()),  # the machine's 1, 5 and 15 minute load at the end
        "threads": torch.get_num_threads(),
        "machine": {"python": platform.python_version(), "torch": torch.__version__, "legiq_torch": package_version(),
                    "processor": platform.machine()},
    }
    if resolved.out:
        out = Path(resolved.out)
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(document, out / "results.json")
        (out / "ADVISE.md").write_text(render_advise_report(document))
    return document
