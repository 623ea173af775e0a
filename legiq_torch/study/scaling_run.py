"""The scaling study's run: what ``legiq scaling`` (:mod:`legiq_torch.cli.scaling_command`) runs.

What it runs is :class:`~legiq_torch.study.scaling_args.ScalingArgs` (the command has one flag per
field). :func:`check_plan` builds and checks every part's loops before any work (their specs, and
that each loop fits in memory); :func:`run` runs its four parts in order: the study's loops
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
scores all 32 readings at 150 runs per configuration in each of its two seed sets
(:mod:`legiq_torch.study.readings`), as the paper's experiment runs 150. The
direction-aware scores run in the torch loop (the compiled one scores only
the paper's legibility), whose cost is its sequential steps (61k at N = 15,
180k at N = 25), so that section stops at N = 15.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict

import torch

from legiq_torch.experiment.local_engine import available_bytes, fit_workers
from legiq_torch.experiment.run import loop_label, loop_peak_bytes, versions
from legiq_torch.experiment.spec import ExperimentSpec, Job
from legiq_torch.study.readings import PAPER_DECAYS, SEED_SETS, reading_jobs, search_readings, search_section, \
    search_settings
from legiq_torch.study.scaling import (
    SCHEDULES,
    SECTION_METRICS,
    STUDY_METRICS,
    option_differences,
    option_jobs,
    run_jobs,
    scaling_costs,
    scaling_differences,
    scaling_jobs,
    scaled_schedule,
    schedule_decay,
    slim_cell,
)
from legiq_torch.core.tasks import layout_task
from legiq_torch.study.scaling_args import GOALS_SIZE, ScalingArgs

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


Plan = dict[str, list[tuple[ExperimentSpec, list[Job]]]]


def check_plan(args: ScalingArgs) -> Plan:
    """Each part's experiment specs and batched loops, as :func:`run` runs them (``"study"``,
    ``"readings"``, ``"goals"`` (one spec per goal count), ``"direction"``), checked before any
    work: the specs (the tasks' goal counts at each size) and, on the local engine, that each
    part's largest loop fits in the memory available now.

    Raises:
        ValueError: a spec that cannot run; ``NotEnoughMemory`` (a ``ValueError``) a loop that cannot fit.
    """
    args = args.resolved()
    runs = dict(zip(args.sizes, args.runs))
    study, search = _spec(args, args.sizes), _spec(args, args.reading_sizes)
    readings = search_readings(args.readings or None)
    plan: Plan = {"study": [(study, scaling_jobs(study, runs))],
                  "readings": [(search, reading_jobs(search, search_settings(readings) if k else
                                                     [(r, PAPER_DECAYS) for r in readings],
                                                     args.reading_runs, k * args.reading_runs))
                               for _, k in SEED_SETS],
                  "goals": [], "direction": []}
    counts = {t: layout_task(t, GOALS_SIZE).num_goals for t in args.goal_tasks}
    for count in sorted(set(counts.values())):
        spec = _spec(args, (GOALS_SIZE,), tuple(t for t in args.goal_tasks if counts[t] == count))
        plan["goals"].append((spec, scaling_jobs(spec, {GOALS_SIZE: args.goal_runs}, ("paper",))))
    if args.direction_scores:
        spec = _spec(args, args.direction_sizes, ("classic",))
        plan["direction"].append((spec, option_jobs(spec, {n: runs[n] for n in args.direction_sizes},
                                                    "legibility_score", args.direction_scores)))
    if args.engine == "local":
        for spec, jobs in (part for parts in plan.values() for part in parts):
            fit_workers([loop_peak_bytes(spec, job) for job in jobs], 1, available_bytes(), list(map(loop_label, jobs)))
    return plan


def run(args: ScalingArgs, plan: Plan | None = None) -> dict:
    """The study and the search (the loops of ``plan``, by default :func:`check_plan`'s); the
    ``scaling.json`` document."""
    args = args.resolved()
    plan = check_plan(args) if plan is None else plan
    load_start, began, cpu_began = os.getloadavg(), time.perf_counter(), time.process_time()
    runs = dict(zip(args.sizes, args.runs))
    cells, differences, costs = _study(args, *plan["study"][0])
    study_seconds = time.perf_counter() - began
    readings = _readings(args, plan["readings"])
    search_seconds = time.perf_counter() - began - study_seconds
    goals = _goals(args, plan["goals"]) if args.goal_tasks else None
    direction = _direction(args, runs, *plan["direction"][0]) if args.direction_scores else None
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


def _study(args: ScalingArgs, study: ExperimentSpec, jobs: list[Job]) -> tuple[list[dict], list[dict], list[dict]]:
    """1. The scaling study: every task, size, algorithm and schedule, in batched loops; its cells,
    differences and costs."""
    cells, loops = run_jobs(study, jobs, args.progress, "scaling loops")
    return cells, scaling_differences(cells, args.tasks, args.sizes), scaling_costs(cells, loops, args.sizes)


def _readings(args: ScalingArgs, parts: list[tuple[ExperimentSpec, list[Job]]]) -> dict:
    """2. The reading search: each seed set's loops (:data:`~legiq_torch.study.readings.SEED_SETS`: the
    selection runs, then the held-out runs with the decay axis), every reading scored on both sets;
    its section of the document (:func:`~legiq_torch.study.readings.search_section`)."""
    cells = []
    for (name, _), (search, jobs) in zip(SEED_SETS, parts):
        cells.append(run_jobs(search, jobs, args.progress, f"reading loops ({name.replace('_', ' ')})")[0])
    section = search_section(*cells, search_readings(args.readings or None), args.tasks, args.reading_sizes,
                             args.noise_resamples, args.seed, args.progress)
    return {**section, "loops": sum(len(jobs) for _, jobs in parts), "cells": sum(map(len, cells))}


def _goals(args: ScalingArgs, parts: list[tuple[ExperimentSpec, list[Job]]]) -> dict:
    """3. More goals: each layout's original and modified at N = 9 (the paper's schedule); its section.
    The layouts of one goal count share a batch (an experiment's tasks must agree on it): one of ``parts`` each."""
    counts = {t: layout_task(t, GOALS_SIZE).num_goals for t in args.goal_tasks}
    goal_cells, differences_by_goals = [], []
    for spec, jobs in parts:
        cells_of_count, _ = run_jobs(spec, jobs, args.progress, f"loops with {counts[spec.tasks[0]]} goals")
        goal_cells += cells_of_count
        differences_by_goals += scaling_differences(cells_of_count, spec.tasks, (GOALS_SIZE,), ("paper",),
                                                    SECTION_METRICS)
    return {"size": GOALS_SIZE, "runs": args.goal_runs,
            "layouts": [{"task": t, "goals": counts[t]} for t in args.goal_tasks],
            "cells": [slim_cell(c) for c in goal_cells], "differences": differences_by_goals}


def _direction(args: ScalingArgs, runs: dict[int, int], spec: ExperimentSpec, jobs: list[Job]) -> dict:
    """4. Direction-aware legibility: the modified with each score against the original and the paper's
    score, on classic; its section."""
    direction_cells, _ = run_jobs(spec, jobs, args.progress, "direction loops")
    return {"sizes": list(args.direction_sizes), "scores": list(args.direction_scores),
            "runs": [{"size": n, "runs": runs[n]} for n in args.direction_sizes],
            "differences": option_differences(direction_cells, ("classic",), args.direction_sizes,
                                              "legibility_score", args.direction_scores, SECTION_METRICS)}
