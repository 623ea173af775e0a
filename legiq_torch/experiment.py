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
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from .config import ALGORITHMS, LearnerConfig, paper_config
from .learners import make_learner
from .metrics import SLICES, mean_ci, run_metrics, welch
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

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"runs: expected an integer >= 1, got {self.runs}")
        if not self.tasks or not self.sizes:
            raise ValueError("tasks, sizes: expected at least one of each")
        for name in self.tasks:
            for size in self.sizes:
                paper_task(name, size)  # raises LayoutError naming the missing layout
        LearnerConfig(**self.options)  # raises ValueError naming a bad option

    def config(self, algorithm: str, size: int, **extra) -> LearnerConfig:
        return paper_config(algorithm, size, **{**self.options, **extra})


def run_id(task_index: int, size: int, run: int) -> int:
    """The stream index of run ``run`` of task ``task_index`` at ``size`` (< 2**32)."""
    return ((size & 0xFF) << 24) | ((task_index & 0xF) << 20) | (run & 0xFFFFF)


def run_size(spec: ExperimentSpec, size: int, config: LearnerConfig, progress: bool | None) -> tuple[list[dict], float]:
    """One batched learner over every selected task at ``size``; one cell dict per task."""
    tasks = [paper_task(name, size) for name in spec.tasks]
    runs = spec.runs
    task_id = torch.arange(len(tasks)).repeat_interleave(runs)
    run_ids = [run_id(PAPER_TASKS.index(name) if name in PAPER_TASKS else i, size, r)
               for i, name in enumerate(spec.tasks) for r in range(runs)]
    learner = make_learner(tasks, config, runs * len(tasks), seed=spec.seed, run_ids=run_ids, task_id=task_id,
                           device=spec.device)
    result = learner.run(progress=progress, label=f"{config.algorithm} N={size}")
    per_run = run_metrics(result.records, learner.params, config.episodes, config.normalize)
    cells = []
    for i, name in enumerate(spec.tasks):
        cols = slice(i * runs, (i + 1) * runs)
        observer, agent, learning = per_run["observer"], per_run["agent"], per_run["learning"]
        found = mean_ci(learning["episode_all_goals_found"][cols])
        found["censored_fraction"] = float(learning["censored"][cols].mean())
        cells.append({
            "task": name,
            "size": size,
            "algorithm": config.algorithm,
            "runs": runs,
            "episodes": config.episodes,
            "max_steps": config.max_steps,
            "decay": config.decay,
            "options": config.options(),
            "config": config.to_dict(),
            "metrics": {
                **{m: mean_ci(observer[m][cols]) for m in LEGIBILITY_METRICS},
                "episode_all_goals_found": found,
                "reward_over_time": [mean_ci(learning["reward_over_time"][cols, j]) for j in range(SLICES)],
            },
            "agent_metrics": {m: mean_ci(agent[m][cols]) for m in LEGIBILITY_METRICS},
            "no_goal_episode_fraction": mean_ci(learning["no_goal_episode_fraction"][cols]),
            "agent_steps": int(learner.state.clock[cols].sum()),
        })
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


def run_experiment(spec: ExperimentSpec, progress: bool | None = None) -> dict:
    """Runs the experiment of ``spec``; returns the ``results.json`` document."""
    began = time.perf_counter()
    cells: list[dict] = []
    loops = []
    for size in spec.sizes:
        for algorithm in ALGORITHMS:
            batch_cells, wall = run_size(spec, size, spec.config(algorithm, size), progress)
            cells.extend(batch_cells)
            loops.append({"size": size, "algorithm": algorithm, "wall_seconds": wall})
    by_key = {(c["task"], c["size"], c["algorithm"]): c for c in cells}
    comparisons = [
        compare(by_key[(t, s, "modified")], by_key[(t, s, "original")]) for s in spec.sizes for t in spec.tasks
    ]
    main_seconds = time.perf_counter() - began
    ablation = []
    if spec.ablation:
        size = max(spec.sizes)
        for option, value in ABLATIONS:
            if spec.options.get(option, getattr(LearnerConfig, option)) == value:
                continue
            variant, _ = run_size(spec, size, spec.config("modified", size, **{option: value}), progress)
            for cell in variant:
                cell["ablation"] = {"option": option, "value": value}
                base = by_key[(cell["task"], size, "modified")]
                cell["versus_default"] = {
                    m: welch(cell["metrics"][m]["values"], base["metrics"][m]["values"]) for m in LEGIBILITY_METRICS
                }
                cell["versus_default"]["episode_all_goals_found"] = welch(
                    cell["metrics"]["episode_all_goals_found"]["values"],
                    base["metrics"]["episode_all_goals_found"]["values"],
                )
                cell["versus_default"]["final_reward"] = welch(
                    cell["metrics"]["reward_over_time"][-1]["values"], base["metrics"]["reward_over_time"][-1]["values"]
                )
            ablation.extend(variant)
    return {
        "schema": SCHEMA,
        "wall_seconds": time.perf_counter() - began,
        "main_wall_seconds": main_seconds,
        "versions": versions(),
        "seed": spec.seed,
        "spec": {**asdict(spec), "tasks": list(spec.tasks), "sizes": list(spec.sizes)},
        "device": spec.device,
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
