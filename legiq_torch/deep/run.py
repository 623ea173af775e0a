"""What ``legiq dqn`` runs (:mod:`legiq_torch.cli.dqn_command`): the DQN agents on the paper's tasks, scored
beside the tabular algorithms with the paper's metrics.

:func:`run` trains each agent of :data:`~legiq_torch.deep.training.AGENT_BUILDERS` at
each size, every task and seed in one batched training
(:mod:`legiq_torch.deep.training`), and writes ``results.json`` to the output folder:
one cell per agent, task and size in the experiment's cell format
(:mod:`legiq_torch.results.schema`, built by
:func:`legiq_torch.results.result_cells.summarize_cell`: per-seed ``values``, ``metrics``
with 95% intervals over seeds, reward and steps ``curves`` with 95% bands),
the tabular algorithms' cells on the same tasks (read from the experiment's
``results.json`` where it ran the same episodes, else run here with the
compiled learners), and Welch comparisons: each agent minus the DQN
baseline, legible DQN minus the modified tabular algorithm, and the tabular
modified minus original. The report (:mod:`legiq_torch.deep.report`) goes to
``DQN.md`` beside it, with the learning-curve figure.

A seed is one independent run: its own network, target network, replay
buffer, optimiser state and tables, on one grid, like a tabular run.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from legiq_torch.results.result_cells import cell_values, compare_cells, summarize_cell
from legiq_torch.core.config import LearnerConfig, paper_config
from legiq_torch.deep.training import AGENTS, DQNConfig, Training, train
from legiq_torch.deep.report import write_bench_section, write_dqn_report
from legiq_torch.experiment.local_engine import run_loops
from legiq_torch.experiment.run import init_one_core_worker, run_experiment, versions
from legiq_torch.experiment.spec import ExperimentSpec
from legiq_torch.results.metrics import run_metrics
from legiq_torch.core.options import check_integer
from legiq_torch.experiment.json_files import write_json_atomic
from legiq_torch.core.progress import progress_bar
from legiq_torch.results.schema import SCHEMA, algorithm_label, cell_id, find_cell
from legiq_torch.results.statistics import summarize
from legiq_torch.core.tasks import paper_task

TABULAR = ("original", "modified")


@dataclass(frozen=True)
class DQNRunArgs:
    """What the DQN run covers (the agents' hyperparameters are a :class:`~legiq_torch.deep.training.DQNConfig`)."""

    tasks: tuple[str, ...] = ("classic", "behind", "between")  # the paper's tasks to train on
    sizes: tuple[int, ...] = (9, 15)  # grid sides N; step limits (and episodes, unless set) from paper_config
    seeds: int = 20  # independent runs per agent and task (seeds 0 .. seeds-1), trained as one batch
    episodes: tuple[int, ...] = (200, 100)  # episodes per run at each size (one value: every size); 0: paper_config's
    max_frames: int = 0  # env steps per run at most (0: no limit beyond the episodes' step limits)
    legibility_weight: float = 1.0  # beta of legible DQN's shaped score beta * log L + log sigma(Q / tau)
    q_temperature: float = 1.0  # tau of legible DQN's shaped score
    agents: tuple[str, ...] = AGENTS  # the agents to train (the first is the baseline of the comparisons)
    sweep_weights: tuple[float, ...] = (0.25, 4.0)  # more betas of legible DQN (tau 1), at the first size; (): none
    sweep_temperatures: tuple[float, ...] = (0.1,)  # more taus of legible DQN (beta 1), at the first size; (): none
    tabular_runs: int = 150  # runs of each tabular algorithm where they are run here (0: no tabular cells)
    tabular_reference: str = "reports/results.json"  # the experiment's results, read where its episodes match
    out: str = "reports/dqn"  # output folder of results.json, DQN.md and the figure
    bench: str = "reports/BENCH.md"  # where the run's frames/s section goes ("": nowhere; --quick: nowhere)
    quick: bool = False  # the smoke run: classic 3 only, 3 seeds, 20 episodes, 20 tabular runs (seconds)
    progress: bool = True  # show a progress bar over the cells
    workers: int = 0  # trainings at once, each in a single-threaded worker process; 0: one per core (at most 4); 1: here

    def __post_init__(self) -> None:
        unknown = sorted(set(self.agents) - set(AGENTS))
        if unknown or not self.agents:
            raise ValueError(f"agents: expected some of {', '.join(AGENTS)}, got {', '.join(self.agents) or 'none'}")
        check_integer("seeds", self.seeds, minimum=2)
        for name in ("max_frames", "tabular_runs", "workers"):
            check_integer(name, getattr(self, name), minimum=0)
        if len(self.episodes) not in (1, len(self.sizes)):
            raise ValueError(f"episodes: expected one value or one per size ({len(self.sizes)}), got {self.episodes}")
        for value in self.episodes:
            check_integer("episodes", value, minimum=0)
        LearnerConfig(legibility_weight=self.legibility_weight, q_temperature=self.q_temperature)  # checks both
        for beta, tau in self.sweep():
            LearnerConfig(legibility_weight=beta, q_temperature=tau)
        own = (self.legibility_weight, self.q_temperature)
        if own in self.sweep() or len(set(self.sweep())) < len(self.sweep()):
            raise ValueError(f"sweep_weights, sweep_temperatures: expected settings other than the run's own "
                             f"(beta, tau) = {own} and each once, got {self.sweep()}")

    def resolved(self) -> "DQNRunArgs":
        """The args with ``quick``'s overrides applied."""
        if not self.quick:
            return self
        return replace(self, tasks=("classic",), sizes=(3,), seeds=3, episodes=(20,), tabular_runs=min(self.tabular_runs, 20),
                       bench="", sweep_weights=self.sweep_weights[:1], sweep_temperatures=())

    def sweep(self) -> list[tuple[float, float]]:
        """The sweep's ``(beta, tau)`` settings of legible DQN beside the run's own: each weight at
        ``tau = 1``, each temperature at ``beta = 1`` (one factor at a time)."""
        return [(beta, 1.0) for beta in self.sweep_weights] + [(1.0, tau) for tau in self.sweep_temperatures]

    def config(self, size: int, algorithm: str = "modified") -> LearnerConfig:
        """The learner config at ``size``: ``algorithm``'s schedule (legible DQN's epsilon is the modified
        algorithm's), the run's episodes and shaping weights."""
        episodes = self.episodes[0] if len(self.episodes) == 1 else self.episodes[self.sizes.index(size)]
        config = paper_config(algorithm, size)
        return config.replace(episodes=episodes or config.episodes, legibility_weight=self.legibility_weight,
                              q_temperature=self.q_temperature)


def make_cell(training: Training, task_index: int, name: str, dqn: DQNConfig, variant: dict | None = None) -> dict:
    """The results cell of one agent on task ``name``, the ``task_index``-th of its training: every seed a run
    (``variant``: what the training changed from the run's defaults, part of the cell's id)."""
    tabular, parts = training.agent.tabular, training.agent
    params = parts.env.base_env.params
    config, seeds = tabular.config, tabular.runs // len(params.tasks)
    cols = slice(task_index * seeds, (task_index + 1) * seeds)  # one grid per seed, task-major
    metrics = run_metrics(training.records[:, cols], params, config.episodes, config.normalize)
    values, sums = cell_values(metrics, slice(0, seeds))
    size = params.tasks[task_index].size
    final = training.losses[-20:, cols].mean(0).tolist() if len(training.losses) else []
    cell = {
        "id": cell_id(name, size, parts.name, variant), "task": name, "size": size,
        "algorithm": parts.name, "variant": variant or {}, "role": "sweep" if variant else "main", "runs": seeds, "first_run": 0,
        "episodes": config.episodes, "max_steps": config.max_steps, "decay": config.decay,
        "options": config.options(), "config": config.to_dict(), "dqn": dqn.to_dict(), "values": values,
        "sums": sums, "agent_steps": training.frames * seeds,
        # the training's (all tasks of the size at once)
        "wall_seconds": training.wall_seconds, "frames_per_second": training.frames * tabular.runs / training.wall_seconds,
        "final_loss": {k: v for k, v in summarize(final).items() if k != "values"},
    }
    return summarize_cell(cell)


def tabular_cells(args: DQNRunArgs, progress: bool) -> tuple[list[dict], list[dict], dict]:
    """The tabular algorithms' cells and modified - original comparisons on the run's tasks, and where
    each size's came from: the reference results where they ran the same episodes, else run here."""
    reference = json.loads(Path(args.tabular_reference).read_text()) if os.path.exists(args.tabular_reference) else None
    cells, comparisons, sources = [], [], {}
    for size in args.sizes:
        episodes = args.config(size).episodes
        found = [find_cell(reference, t, size, a) for t in args.tasks for a in TABULAR] if reference else [None]
        if all(c is not None and c["episodes"] == episodes for c in found):
            ids = {c["id"] for c in found}
            cells += found
            comparisons += [c for c in reference["comparisons"] if c["kind"] == "main" and c["a"] in ids]
            sources[str(size)] = args.tabular_reference
            continue
        spec = ExperimentSpec(runs=args.tabular_runs, tasks=args.tasks, sizes=(size,), ablation=False,
                              controls=False, sweep_runs=0, workers=1, options={"episodes": episodes})
        document = run_experiment(spec, progress=progress)
        cells += document["cells"]
        comparisons += [c for c in document["comparisons"] if c["kind"] == "main"]
        sources[str(size)] = f"run here: {args.tabular_runs} runs, compiled backend"
    return cells, comparisons, sources


def train_cells(job: tuple[DQNRunArgs, DQNConfig, int, str, dict, bool]) -> list[dict]:
    """One training (``agent`` at ``size``, every task and seed batched, its learner config changed by
    ``variant``) and its cells: the job of a worker."""
    args, dqn, size, agent, variant, progress = job
    tasks = [paper_task(task, size) for task in args.tasks]
    training = train(tasks, args.config(size).replace(**variant), dqn, agent=agent, seeds=range(args.seeds),
                     envs=1, max_frames=args.max_frames or None, progress=progress)
    return [make_cell(training, i, name, dqn, variant) for i, name in enumerate(args.tasks)]


def run(args: DQNRunArgs, dqn: DQNConfig = DQNConfig()) -> dict:
    """Trains every agent of ``args`` on every task and size (the seeds of a cell batched), adds the
    tabular cells, and writes ``results.json``, ``DQN.md`` and the figure to ``args.out``; returns the document.

    The trainings run in ``args.workers`` processes, the largest size first; each training owns its
    random streams (:class:`~legiq_torch.deep.training.SeedBatchedTrainer`), so the results do not depend
    on the workers."""
    args = args.resolved()
    start, load_start = time.perf_counter(), list(os.getloadavg())
    cells, workers = train_all(args, dqn)
    dqn_wall = time.perf_counter() - start
    baseline = args.agents[0]
    comparisons = [compare_cells(cell, find_cell({"cells": cells}, cell["task"], cell["size"], baseline), "dqn",
                                 pairs=False) for cell in cells if cell["algorithm"] != baseline]
    tabular, tabular_comparisons, sources = tabular_cells(args, args.progress) if args.tabular_runs else ([], [], {})
    for cell in cells:
        modified = find_cell({"cells": tabular}, cell["task"], cell["size"], "modified")
        if cell["algorithm"] != baseline and modified is not None:
            comparisons.append(compare_cells(cell, modified, "dqn - tabular", pairs=False))
    frames = sum(c["agent_steps"] for c in cells)  # every member's
    document = {
        "schema": SCHEMA,
        "kind": "dqn",
        "args": asdict(args),
        "dqn": dqn.to_dict(),
        "cells": cells + tabular,
        "comparisons": comparisons + tabular_comparisons,
        "tabular_source": sources,
        "dqn_frames": frames,
        "dqn_wall_seconds": dqn_wall,
        "dqn_frames_per_second": frames / dqn_wall,
        "wall_seconds": time.perf_counter() - start,
        "load_average": {"start": load_start, "end": list(os.getloadavg())},
        "workers": workers,
        "versions": versions(),
    }
    write_json_atomic(document, Path(args.out) / "results.json")
    write_dqn_report(document, Path(args.out))
    if args.bench:
        write_bench_section(document, Path(args.bench))
    return document


def train_all(args: DQNRunArgs, dqn: DQNConfig) -> tuple[list[dict], int]:
    """Every training of ``args`` (each agent at each size, the largest first, and legible DQN's sweep at
    the first size) in ``args.workers`` processes; their cells in the report's order, and the workers used."""
    trainings = [(size, agent, {}) for size in sorted(args.sizes, reverse=True) for agent in args.agents]
    if "legible_dqn" in args.agents:
        trainings += [(args.sizes[0], "legible_dqn", {"legibility_weight": beta, "q_temperature": tau})
                      for beta, tau in args.sweep()]
    workers = min(args.workers or min(4, os.cpu_count() or 1), len(trainings))
    bar = progress_bar(len(trainings), show=None if args.progress else False, label="dqn", unit="training")
    # one training in this process shows its own bar over frames; workers show the bar over trainings
    inner = None if args.progress and workers == 1 else False
    jobs = [(args, dqn, size, agent, variant, inner) for size, agent, variant in trainings]
    labels = [f"{size} {algorithm_label(agent, variant)}" for size, agent, variant in trainings]
    # workers share the cores; one training here keeps the process's threads
    outputs, workers = run_loops(train_cells, jobs, workers, initializer=init_one_core_worker if workers > 1 else None,
                                 labels=labels, on_done=lambda _: bar.update(1))
    bar.close()
    cells = [cell for output in outputs for cell in output]
    cells.sort(key=lambda c: (args.sizes.index(c["size"]), args.tasks.index(c["task"]), bool(c["variant"]),
                              args.agents.index(c["algorithm"]) if c["algorithm"] in args.agents else len(args.agents)))
    return cells, workers
