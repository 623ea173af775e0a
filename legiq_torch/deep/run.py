"""What ``legiq dqn`` runs (:mod:`legiq_torch.cli.dqn_command`): legible DQN's arms on the paper's tasks,
scored beside the tabular algorithms with the paper's metrics.

:func:`run` trains every arm of :func:`~legiq_torch.deep.arms.run_arms` (the 2x2 of exploitation x
exploration, the Pareto sweep of the policy score's beta, the paper's algorithm) at each size: config
variants of legible DQN, every task, seed and arm of a size batched in one training (or a few,
``arms_per_training``) with the same member streams, so the arms share their seeds, network
initialisations and decision streams (:mod:`legiq_torch.deep.training`). It writes ``results.json`` to
the output folder: one cell per arm, task and size in the experiment's cell format
(:mod:`legiq_torch.results.schema`, built by :func:`legiq_torch.results.result_cells.summarize_cell`:
per-seed ``values``, ``metrics`` with 95% intervals over seeds, reward and steps ``curves``), the
tabular cells (:mod:`legiq_torch.deep.tabular_cells`: the comparator at matched decay and the tabular
Pareto sweep), and the comparisons: the 2x2's factor gains with Holm across the family
(:mod:`legiq_torch.deep.factor_gains`), the paper arm minus the modified tabular algorithm, and the
tabular modified minus original. The report (:mod:`legiq_torch.deep.report`) goes to ``DQN.md`` beside it.

``agents`` adds other DQN agents of :data:`~legiq_torch.deep.training.AGENT_BUILDERS` at their own
defaults (the plain ``dqn``, ``potential_dqn``): tabled, not compared, as they run other schedules.

A seed is one independent run: its own network, target network, replay buffer, optimiser state and
tables, on one grid, like a tabular run.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, replace
from pathlib import Path

from legiq_torch.core.config import LearnerConfig
from legiq_torch.core.progress import progress_bar
from legiq_torch.core.tasks import paper_task
from legiq_torch.deep.arms import PAPER_ARM, Arm
from legiq_torch.deep.dqn_sections import AblationSettings, ablation_section
from legiq_torch.deep.large_grids import LargeGridSettings, large_grids
from legiq_torch.deep.factor_gains import FACTOR_METRICS, factor_comparisons, holm_family
from legiq_torch.deep.report import write_bench_section, write_dqn_report
from legiq_torch.deep.tabular_cells import tabular_cells
from legiq_torch.deep.run_memory import training_peaks
from legiq_torch.deep.settings import ARMS_AGENT, DQNConfig, DQNRunArgs
from legiq_torch.deep.training import Training, train
from legiq_torch.experiment.json_files import write_json_atomic
from legiq_torch.experiment.local_engine import available_bytes, fit_workers
from legiq_torch.experiment.run import default_workers, run_one_core_loops, versions
from legiq_torch.results.metrics import run_metrics
from legiq_torch.results.result_cells import cell_values, compare_cells, summarize_cell
from legiq_torch.results.schema import SCHEMA, algorithm_label, cell_id, find_cell
from legiq_torch.results.statistics import summarize


def ablation_settings(args: DQNRunArgs, dqn: DQNConfig) -> AblationSettings:
    """The ablation's settings of a run (``--quick``: classic 3, 3 seeds, 20 episodes)."""
    if args.quick:
        return AblationSettings(size=3, seeds=3, episodes=20, legibility_weight=args.legibility_weight, dqn=dqn)
    return AblationSettings(legibility_weight=args.legibility_weight, dqn=dqn)


def large_grid_settings(args: DQNRunArgs, dqn: DQNConfig) -> LargeGridSettings:
    """The large grids' settings of a run (``--quick``: N = 5, classic, 2 seeds, 200 frames)."""
    dqn = replace(dqn, features="coordinates")
    shaping = (("exploit_score", "policy"), ("legibility_weight", args.legibility_weight))
    if args.quick:
        return LargeGridSettings(sizes=(5,), tasks=("classic",), seeds=2, frames=200, dqn=dqn, shaping=shaping,
                                 workers=1)
    return LargeGridSettings(dqn=dqn, shaping=shaping, workers=args.workers)


def make_cell(training: Training, block: int, seeds: int, name: str, config: LearnerConfig, dqn: DQNConfig,
              variant: dict, role: str, label: str) -> dict:
    """The results cell of block ``block`` of a training named ``label`` (``arm * T + task``: the ``seeds``
    members of one arm on task ``name``, one grid each), run under ``config`` (``variant``: what it changed,
    part of the cell's id)."""
    parts = training.agent
    params = parts.env.base_env.params
    cols = slice(block * seeds, (block + 1) * seeds)  # arm-, then task-major members, one grid each
    metrics = run_metrics(training.records[:, cols], params, config.episodes, config.normalize)
    values, sums = cell_values(metrics, slice(0, seeds))
    size = params.tasks[0].size
    final = training.losses[-20:, cols].mean(0).tolist() if len(training.losses) else []
    networks = len(parts.members)
    cell = {
        "id": cell_id(name, size, parts.name, variant), "task": name, "size": size,
        "algorithm": parts.name, "variant": variant, "role": role, "runs": seeds, "first_run": 0,
        "episodes": config.episodes, "max_steps": config.max_steps, "decay": config.decay,
        "options": config.options(), "config": config.to_dict(), "dqn": dqn.to_dict(), "values": values,
        "sums": sums, "agent_steps": training.frames * seeds,
        # the training's (every member of it at once)
        "training": label, "networks": networks,
        "wall_seconds": training.wall_seconds, "frames_per_second": training.frames * networks / training.wall_seconds,
        "final_loss": {k: v for k, v in summarize(final).items() if k != "values"},
    }
    return summarize_cell(cell)


# A training job: (args, dqn, size, agent, arms (none: the agent's own config), progress)
Job = tuple[DQNRunArgs, DQNConfig, int, str, tuple[Arm, ...], bool | None]


def train_cells(job: Job) -> list[dict]:
    """One training (``agent`` at ``size``: every task and seed, under each of ``arms``, batched) and its
    cells: the job of a worker."""
    args, dqn, size, agent, arms, progress = job
    tasks = [paper_task(task, size) for task in args.tasks]
    base = args.config(size)
    configs = [arm.config(base) for arm in arms] or [base]
    training = train(tasks, configs[0], dqn, agent=agent, seeds=range(args.seeds), envs=1,
                     max_frames=args.max_frames or None, progress=progress, arms=configs)
    label = f"{agent} N={size}" + (f", {len(arms)} arms from {arms[0].label}" if arms else "")
    cells = []
    for a, config in enumerate(configs):
        arm = arms[a] if arms else None
        role = "main" if arm is None or arm.exploitation or arm == PAPER_ARM else "sweep"
        for t, name in enumerate(args.tasks):
            cells.append(make_cell(training, a * len(tasks) + t, args.seeds, name, config, dqn,
                                   arm.variant if arm else {}, role, label))
    return cells


def training_jobs(args: DQNRunArgs, dqn: DQNConfig, progress: bool | None) -> list[Job]:
    """Every training of ``args`` (:meth:`~legiq_torch.deep.settings.DQNRunArgs.trainings`) as a job."""
    return [(args, dqn, size, agent, arms, progress) for size, agent, arms in args.trainings()]


def train_all(args: DQNRunArgs, dqn: DQNConfig) -> tuple[list[dict], int]:
    """Every training of ``args`` in ``args.workers`` processes (fewer where their estimated memory,
    :mod:`~legiq_torch.deep.run_memory`, would not fit); their cells in the report's order, and the workers used."""
    peaks = training_peaks(args, dqn)
    # as many at once as fit in memory (the command refused a run where one alone does not)
    workers = fit_workers([peak for _, peak in peaks], default_workers(args.workers), available_bytes(),
                          [label for label, _ in peaks], fewer="--seeds")
    bar = progress_bar(len(peaks), show=None if args.progress else False, label="dqn", unit="training")
    # one training in this process shows its own bar over frames; workers show the bar over trainings
    jobs = training_jobs(args, dqn, None if args.progress and workers == 1 else False)
    labels = [f"{size} {agent} x{len(arms) or 1}" for _, _, size, agent, arms, _ in jobs]
    # workers share the cores; one training here keeps the process's threads
    outputs, workers = run_one_core_loops(train_cells, jobs, workers, labels=labels, on_done=lambda _: bar.update(1))
    bar.close()
    order = [algorithm_label(ARMS_AGENT, arm.variant) for arm in args.arms()] + list(args.agents)
    cells = [cell for output in outputs for cell in output]
    cells.sort(key=lambda c: (args.sizes.index(c["size"]), args.tasks.index(c["task"]),
                              order.index(algorithm_label(c["algorithm"], c["variant"]))))
    return cells, workers


def paper_versus_tabular(cells: list[dict], tabular: list[dict]) -> list[dict]:
    """The paper arm minus the modified tabular algorithm on each task and size both ran (Welch)."""
    found = {"cells": tabular}
    out = []
    for cell in cells:
        modified = find_cell(found, cell["task"], cell["size"], "modified")
        if cell["algorithm"] == ARMS_AGENT and cell["variant"] == PAPER_ARM.variant and modified is not None:
            out.append(compare_cells(cell, modified, "dqn - tabular", pairs=False))
    return out


def run(args: DQNRunArgs, dqn: DQNConfig = DQNConfig()) -> dict:
    """Trains every arm (and other agent) of ``args`` on every task and size, adds the tabular cells, and
    writes ``results.json``, ``DQN.md`` and the figures to ``args.out``; returns the document.

    The trainings run in ``args.workers`` processes, the largest size first; each training owns its
    random streams (:class:`~legiq_torch.deep.training.SeedBatchedTrainer`), so the results do not depend
    on the workers."""
    args = args.resolved()
    start, load_start = time.perf_counter(), list(os.getloadavg())
    cells, workers = train_all(args, dqn)
    dqn_wall = time.perf_counter() - start
    comparisons = factor_comparisons(cells, args.tasks, args.sizes, args.legibility_weight)
    family = holm_family(comparisons, [key for key, _, _ in FACTOR_METRICS])
    tabular, tabular_comparisons, sources = [], [], {}
    if args.tabular_runs:
        tabular, tabular_comparisons, sources = tabular_cells(
            args.tasks, args.sizes, [args.episodes_at(s) for s in args.sizes], args.tabular_runs,
            args.pareto_weights, args.pareto_runs, args.tabular_reference, args.progress)
    tabular_wall = time.perf_counter() - start - dqn_wall
    frames = sum(c["agent_steps"] for c in cells)  # every member's
    document = {
        "schema": SCHEMA, "kind": "dqn", "args": asdict(args), "dqn": dqn.to_dict(),
        "arms": [{"label": arm.label, "variant": arm.variant, "exploitation": arm.exploitation} for arm in args.arms()],
        "episodes": {str(s): args.episodes_at(s) for s in args.sizes},
        "cells": cells + tabular,
        "comparisons": comparisons + paper_versus_tabular(cells, tabular) + tabular_comparisons,
        "factor_family": family, "tabular_source": sources,
        "dqn_frames": frames, "dqn_wall_seconds": dqn_wall, "dqn_frames_per_second": frames / dqn_wall,
        "tabular_wall_seconds": tabular_wall,
    }
    if args.ablation:
        document["ablation"] = ablation_section(ablation_settings(args, dqn), workers=1 if args.quick else args.workers)
    if args.large_grids:
        document["large_grids"] = large_grids(large_grid_settings(args, dqn))
    document.update({"wall_seconds": time.perf_counter() - start, "cores": os.cpu_count(),
                     "load_average": {"start": load_start, "end": list(os.getloadavg())}, "workers": workers,
                     "versions": versions()})
    write_json_atomic(document, Path(args.out) / "results.json")
    write_dqn_report(document, Path(args.out))
    if args.bench:
        write_bench_section(document, Path(args.bench))
    return document
