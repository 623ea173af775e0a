"""The scaling study's run: what ``legiq scaling`` (:mod:`legiq_torch.cli.scaling_command`) runs.

What it runs is :class:`ScalingArgs` (the command has one flag per field).
:func:`run` runs its four parts in order: the study's loops
(:mod:`legiq_torch.study.scaling`), its differences and costs; the reading
search's loops and ranking; the goals section (layouts with G = 2, 3, 4 and
6 goals at N = 9) and the direction-aware section (the option
``legibility_score`` on classic). It returns the ``scaling.json`` document,
which the command writes with the figures and ``SCALING.md``
(:mod:`legiq_torch.study.scaling_report`).

Runs per cell (the defaults) keep the full run within 15 minutes on 2 cores
shared with other work: a run at N = 51 costs about 2 s on an idle core (its
loop 0.5 s, the metrics of its 780k step records the rest) and scoring one
reading with its three legibility scores about 0.5 s, so N = 51 gets 10 runs
per cell, N = 25 20, N = 15 40 and the paper's sizes 100; the reading search
draws 120 of the 800 readings (seed 0) at 20 runs per configuration. The
direction-aware scores run in the torch loop (the compiled one scores only
the paper's legibility), whose cost is its sequential steps (61k at N = 15,
180k at N = 25), so that section stops at N = 15.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, replace

import torch

from legiq_torch.experiment.run import versions
from legiq_torch.experiment.spec import ExperimentSpec
from legiq_torch.core.options import option
from legiq_torch.study.scaling import (
    GOAL_TASKS,
    GOALS_SIZE,
    READING_DECAYS,
    SCALING_SIZES,
    SCHEDULES,
    SECTION_METRICS,
    STUDY_METRICS,
    numeric_claims,
    option_differences,
    option_jobs,
    rank_readings,
    reading_jobs,
    reading_space,
    run_jobs,
    sample_readings,
    scaled_schedule,
    scaling_costs,
    scaling_differences,
    scaling_jobs,
    schedule_decay,
    slim_cell,
    unreproduced_claims,
)
from legiq_torch.core.tasks import PAPER_SIZES, PAPER_TASKS, layout_task

# Readings kept whole in scaling.json (the rest keep their distance and tally only).
KEPT_READINGS = 20


@dataclass(frozen=True)
class ScalingArgs:
    """What the scaling study and the reading search run."""

    sizes: tuple[int, ...] = SCALING_SIZES  # grid sides N of the study (layouts legiq_torch/core/layouts/{task}_{N}.txt)
    runs: tuple[int, ...] = (100, 100, 100, 40, 20, 10)  # runs per task, algorithm and schedule, one per size
    tasks: tuple[str, ...] = PAPER_TASKS  # the tasks of both the study and the search
    reading_sizes: tuple[int, ...] = PAPER_SIZES  # the sizes the reading search runs (the paper's figures')
    readings: int = 120  # readings drawn from the space (fixed seed); the default reading is always one
    reading_runs: int = 20  # runs per task of each distinct configuration of the readings
    goal_tasks: tuple[str, ...] = GOAL_TASKS  # layouts legiq_torch/core/layouts/{task}_9.txt of the goals section (empty: none)
    goal_runs: int = 100  # runs per layout and algorithm of the goals section
    direction_scores: tuple[str, ...] = ("progress", "posterior_ratio")  # legibility_score values against the paper's
    direction_sizes: tuple[int, ...] = (9, 15)  # classic sizes of the direction section (runs: the study's)
    seed: int = 0  # the learners' streams and the draw of the readings
    engine: str = "local"  # where the batched loops run: "local" (this process) or "ray" (Ray tasks)
    ray_address: str = ""  # with engine "ray": the cluster ("auto", HEAD:6379, ray://HEAD:10001); "": Ray's default
    out: str = "reports"  # folder of scaling.json, SCALING.md and figures/scaling_*.png
    quick: bool = False  # the smoke run: sizes 3 5 9 at 4 runs, 4 readings at 3 and 5, 4 runs (seconds)
    progress: bool = True  # progress bars over the loops and the readings

    def resolved(self) -> "ScalingArgs":
        """The arguments as run (``quick`` replaces the sizes, runs and readings)."""
        if self.quick:
            return replace(self, sizes=(3, 5, 9), runs=(4, 4, 4), reading_sizes=(3, 5), readings=4, reading_runs=4,
                           goal_runs=4, direction_sizes=(5,))
        return self

    def __post_init__(self) -> None:
        if len(self.runs) != len(self.sizes):
            raise ValueError(f"runs: expected one count per size ({len(self.sizes)}), got {len(self.runs)}")
        for name in ("readings", "reading_runs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {getattr(self, name)}")
        for count in self.runs:
            if count < 2:
                raise ValueError(f"runs: expected integers >= 2 (an interval needs two runs), got {count}")
        for size in self.sizes:
            scaled_schedule(size)  # raises naming a bad size
        if self.direction_scores and not set(self.direction_sizes) <= set(self.sizes):
            raise ValueError(f"direction_sizes: expected sizes of the study ({self.sizes}), got {self.direction_sizes}")
        for score in self.direction_scores:
            option("legibility_score").check(score)
        _spec(self, self.sizes + self.reading_sizes)  # raises naming a missing layout, a bad seed or engine
        for task in self.goal_tasks:
            layout_task(task, GOALS_SIZE)  # raises naming a missing layout


def _spec(args: ScalingArgs, sizes: tuple[int, ...], tasks: tuple[str, ...] | None = None) -> ExperimentSpec:
    """The experiment spec of one part's jobs (the engine's: Ray sizes its own workers)."""
    return ExperimentSpec(runs=1, tasks=tasks or args.tasks, sizes=sizes, seed=args.seed, controls=False,
                          ablation=False, workers=0 if args.engine == "ray" else 1, backend="auto",
                          engine=args.engine, ray_address=args.ray_address or None)


def _rule(sizes: tuple[int, ...]) -> dict:
    """The scaling rule and the schedule it gives at each size (what scaling.json records)."""
    return {"episodes": "25 (N - 1)", "max_steps": "ceil(12.5 (N - 1))",
            "decays": "paper: the paper's (size-9 beyond 9); matched: both algorithms at the modified's",
            "sizes": [{"size": n, **scaled_schedule(n),
                       **{f"decay_{a}_{s}": schedule_decay(a, n, s) for s in SCHEDULES
                          for a in ("original", "modified")}} for n in sizes]}


def run(args: ScalingArgs) -> dict:
    """The study and the search; the ``scaling.json`` document."""
    args = args.resolved()
    load_start, began, cpu_began = os.getloadavg(), time.perf_counter(), time.process_time()
    runs = dict(zip(args.sizes, args.runs))
    cells, differences, costs = _study(args, runs)
    study_seconds = time.perf_counter() - began
    readings = _readings(args)
    search_seconds = time.perf_counter() - began - study_seconds
    goals = _goals(args) if args.goal_tasks else None
    direction = _direction(args, runs) if args.direction_scores else None
    sections_seconds = time.perf_counter() - began - study_seconds - search_seconds
    return {
        "schema": 1,
        "versions": versions(),
        "args": {**asdict(args), "out": str(args.out)},
        "rule": _rule(args.sizes),
        "metrics": list(STUDY_METRICS),
        "runs": [{"size": n, "runs": r} for n, r in runs.items()],
        "cells": [slim_cell(c) for c in cells],
        "differences": differences,
        "costs": costs,
        "readings": readings,
        "goals": goals,
        "direction": direction,
        "timing": {"wall_seconds": time.perf_counter() - began, "cpu_seconds": time.process_time() - cpu_began,
                   "study_seconds": study_seconds,
                   "search_seconds": search_seconds, "sections_seconds": sections_seconds, "loadavg_start": list(load_start),
                   "loadavg_end": list(os.getloadavg()), "cpus": os.cpu_count(),
                   "torch_threads": torch.get_num_threads()},
    }


def _study(args: ScalingArgs, runs: dict[int, int]) -> tuple[list[dict], list[dict], list[dict]]:
    """1. The scaling study: every task, size, algorithm and schedule, in batched loops; its cells,
    differences and costs."""
    study = _spec(args, args.sizes)
    cells, loops = run_jobs(study, scaling_jobs(study, runs), args.progress, "scaling loops")
    return cells, scaling_differences(cells, args.tasks, args.sizes), scaling_costs(cells, loops, args.sizes)


def _readings(args: ScalingArgs) -> dict:
    """2. The reading search: the drawn readings' configurations share batched loops, each reading is
    decided against the paper's claims and ranked by its distance to the paper; its section of the document."""
    search = _spec(args, args.reading_sizes)
    readings = sample_readings(args.readings, args.seed)
    reading_cells, reading_loops = run_jobs(search, reading_jobs(search, readings, args.reading_runs),
                                            args.progress, "reading loops")
    ranked = rank_readings(reading_cells, readings, args.tasks, args.reading_sizes, args.progress)
    return {
        "space": len(reading_space()), "drawn": len(readings), "decays": list(READING_DECAYS),
        "sizes": list(args.reading_sizes), "runs": args.reading_runs,
        "loops": len(reading_loops), "cells": len(reading_cells),
        "numeric_claims": [{k: c[k] for k in ("id", "cells", "metric", "value", "margin")} |
                           {"relative": c.get("relative", False)} for c in numeric_claims()],
        "ranked": ranked[:KEPT_READINGS],
        "all": [{"reading": r["reading"], "score": r["score"], "distance": r["distance"], "agrees": r["agrees"]}
                for r in ranked],
        "default": next(r for r in ranked if r["reading"] == readings[0] and r["score"] == "observer"),
        "unreproduced": unreproduced_claims(ranked),
    }


def _goals(args: ScalingArgs) -> dict:
    """3. More goals: each layout's original and modified at N = 9 (the paper's schedule); its section.
    The layouts of one goal count share a batch (an experiment's tasks must agree on it)."""
    counts = {t: layout_task(t, GOALS_SIZE).num_goals for t in args.goal_tasks}
    goal_cells, differences_by_goals = [], []
    for count in sorted(set(counts.values())):
        tasks = tuple(t for t in args.goal_tasks if counts[t] == count)
        spec = _spec(args, (GOALS_SIZE,), tasks)
        cells_of_count, _ = run_jobs(spec, scaling_jobs(spec, {GOALS_SIZE: args.goal_runs}, ("paper",)),
                                     args.progress, f"loops with {count} goals")
        goal_cells += cells_of_count
        differences_by_goals += scaling_differences(cells_of_count, tasks, (GOALS_SIZE,), ("paper",),
                                                    SECTION_METRICS)
    return {"size": GOALS_SIZE, "runs": args.goal_runs,
            "layouts": [{"task": t, "goals": counts[t]} for t in args.goal_tasks],
            "cells": [slim_cell(c) for c in goal_cells], "differences": differences_by_goals}


def _direction(args: ScalingArgs, runs: dict[int, int]) -> dict:
    """4. Direction-aware legibility: the modified with each score against the original and the paper's
    score, on classic; its section."""
    spec = _spec(args, args.direction_sizes, ("classic",))
    direction_cells, _ = run_jobs(spec, option_jobs(spec, {n: runs[n] for n in args.direction_sizes},
                                                    "legibility_score", args.direction_scores),
                                  args.progress, "direction loops")
    return {"sizes": list(args.direction_sizes), "scores": list(args.direction_scores),
            "runs": [{"size": n, "runs": runs[n]} for n in args.direction_sizes],
            "differences": option_differences(direction_cells, ("classic",), args.direction_sizes,
                                              "legibility_score", args.direction_scores, SECTION_METRICS)}
