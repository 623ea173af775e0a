"""Beyond the paper's sizes: the scaling study and the search for the reading that reproduces the paper.

**The scaling rule** (:func:`scaled_schedule`). The paper's table (3, 5, 9:
50/100/200 episodes, step limits 25/50/100) lies exactly on two lines through
``N = 1``: ``episodes = 25 (N - 1)`` and ``step limit = ⌈12.5 (N - 1)⌉``, so
the rule keeps the paper's three sizes and extends them linearly
(N = 15: 350 and 175; N = 25: 600 and 300; N = 51: 1250 and 625).

**The schedules** (:data:`SCHEDULES`): ``"paper"`` gives each algorithm the
paper's decay (sizes beyond 9 keep the size-9 decays); ``"matched"`` gives
both algorithms the modified's paper decay (the experiment's 2x2 control:
the original rerun at the modified's decay, same seeds), so a difference
that remains is not the exploration schedule's.

**The study** (:func:`scaling_jobs`, :func:`run_jobs`, :func:`scaling_differences`)
runs every task at every size as jobs of the experiment's kind (a size and a
list of :class:`~legiq_torch.experiment.spec.Configuration`, one batched learner
each, split into run chunks that fit :data:`MAX_LOOP_BYTES` and merged back
with :func:`~legiq_torch.results.result_cells.merge_cells`), and reports each of the paper's
four metrics (:data:`STUDY_METRICS`) as mod - orig with its Welch 95%
interval against N, and the cost per run (seconds, state and record bytes).

**The readings** of the paper and the search for the one that reproduces it are
:mod:`legiq_torch.study.readings`'s; they run their loops with :func:`pack_jobs` and :func:`run_jobs`.

Examples:
    >>> scaled_schedule(9), scaled_schedule(51)
    ({'episodes': 200, 'max_steps': 100}, {'episodes': 1250, 'max_steps': 625})
"""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial

from legiq_torch.results.result_cells import FOUND, compare_cells, merge_cells
from legiq_torch.core.config import ALGORITHMS, LearnerConfig, paper_config
from legiq_torch.experiment.local_engine import run_loops
from legiq_torch.experiment.run import loop_engine, loop_label, loop_peak_bytes, run_size
from legiq_torch.experiment.spec import Configuration, ExperimentSpec, Job
from legiq_torch.core.progress import progress_bar
from legiq_torch.results.schema import cell_id

SCHEDULES = ("paper", "matched")
# The paper's four metrics (docs/metrics.md): the two legibility objectives (observer score),
# the episode by which every goal was found, and the mean reward over the learning phase.
STUDY_METRICS = ("observer/exploit_legibility_both_minus_one", "observer/exploit_minus_explore_legibility",
                 FOUND, "reward_mean")
# The goals and direction sections add the per-step mean legibility (the paper's alternative reading).
SECTION_METRICS = STUDY_METRICS[:2] + ("observer/mean_step_legibility",) + STUDY_METRICS[2:]
# The most a batched loop's step records and metrics may take (the machine is shared);
# larger configurations are split into run chunks.
MAX_LOOP_BYTES = 2 * 2**30


def scaled_schedule(size: int) -> dict:
    """Episodes and step limit at grid side ``size``: ``25 (N - 1)`` and ``⌈12.5 (N - 1)⌉``.

    Raises:
        ValueError: ``size`` is not an integer >= 2.
    """
    if isinstance(size, bool) or not isinstance(size, int) or size < 2:
        raise ValueError(f"size: expected an integer >= 2, got {size!r}")
    return {"episodes": 25 * (size - 1), "max_steps": -(-25 * (size - 1) // 2)}


def schedule_decay(algorithm: str, size: int, schedule: str) -> float:
    """The decay of ``algorithm`` at ``size`` under ``schedule`` (:data:`SCHEDULES`).

    Examples:
        >>> schedule_decay("original", 9, "paper"), schedule_decay("original", 9, "matched")
        (0.0, 0.01)
    """
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule: expected one of {', '.join(SCHEDULES)}, got {schedule!r}")
    return paper_config("modified" if schedule == "matched" else algorithm, size).decay


def scaling_config(algorithm: str, size: int, schedule: str = "paper", **overrides) -> LearnerConfig:
    """The study's configuration: the paper's, with :func:`scaled_schedule` and the schedule's decay."""
    return paper_config(algorithm, size, **{**scaled_schedule(size), "decay": schedule_decay(algorithm, size, schedule),
                                            **overrides})


def scaling_configurations(size: int, algorithm: str, runs: int,
                           schedules: tuple[str, ...] = SCHEDULES) -> list[Configuration]:
    """The study's configurations of ``algorithm`` at ``size``: its paper schedule (role main) and,
    where the matched decay differs from it, the matched one (variant ``decay``)."""
    own = scaling_config(algorithm, size)
    out = [Configuration(own, runs=runs)]
    matched = schedule_decay(algorithm, size, "matched")
    if "matched" in schedules and matched != own.decay:
        out.append(Configuration(own.replace(decay=matched), (("decay", matched),), runs, "variant"))
    return out


def pack_jobs(spec: ExperimentSpec, size: int, configurations: list[Configuration],
              max_bytes: int = MAX_LOOP_BYTES) -> list[Job]:
    """Jobs of the experiment's kind for ``configurations`` (one algorithm, one size): each
    configuration is cut into run chunks (``first_run`` ... keeps its seeds) and the chunks fill
    batched loops of at most ``max_bytes`` estimated peak (:func:`~legiq_torch.experiment.run.loop_peak_bytes`).

    Configurations that change the learner's updates (``distances``) need loops of their own.
    """
    if not configurations:
        return []
    per_run = loop_peak_bytes(spec, (size, [replace(configurations[0], runs=1)]))
    room = max(1, max_bytes // max(per_run, 1))
    jobs = []
    for distances in dict.fromkeys(c.config.distances for c in configurations):
        batch, used = [], 0
        for c in (c for c in configurations if c.config.distances == distances):
            first = c.first_run
            while first < c.first_run + c.runs:
                take = min(room - used, c.first_run + c.runs - first)
                batch.append(replace(c, runs=take, first_run=first))
                first, used = first + take, used + take
                if used == room:
                    jobs.append((size, batch))
                    batch, used = [], 0
        if batch:
            jobs.append((size, batch))
    return jobs


def _timed_loop(spec: ExperimentSpec, job: Job) -> tuple[list[dict], float, float]:
    """One job: its cells, the learning loop's seconds and the whole job's (loop and metrics)."""
    began = time.perf_counter()
    cells, loop_seconds = run_size(spec, *job, progress=False)
    return cells, loop_seconds, time.perf_counter() - began


def run_jobs(spec: ExperimentSpec, jobs: list[Job], progress: bool | None = None,
             label: str = "batched loops") -> tuple[list[dict], list[dict]]:
    """Runs ``jobs`` through :func:`legiq_torch.experiment.local_engine.run_loops` on the spec's engine
    (:func:`~legiq_torch.experiment.run.loop_engine`: local, by default in this process, or Ray); returns the cells, run chunks merged, and one
    cost row per loop (size, algorithm, runs over all tasks, seconds)."""
    labels = [loop_label(job) for job in jobs]
    engine, workers, initializer = loop_engine(spec, [loop_peak_bytes(spec, job) for job in jobs], labels)
    bar = progress_bar(len(jobs), progress, label, unit="loop", leave=True)
    outputs, _ = run_loops(partial(_timed_loop, spec), jobs, workers, initializer=initializer, labels=labels,
                           on_done=lambda index: bar.update(1), engine=engine)
    bar.close()
    chunks: dict[str, list[dict]] = {}
    loops = []
    for (size, configurations), (cells, loop_seconds, seconds) in zip(jobs, outputs):
        for cell in cells:
            chunks.setdefault(cell["id"], []).append(cell)
        loops.append({"size": size, "algorithm": configurations[0].config.algorithm,
                      "runs": sum(c.runs for c in configurations) * len(spec.tasks),
                      "loop_seconds": loop_seconds, "seconds": seconds,
                      "peak_bytes": loop_peak_bytes(spec, (size, configurations))})
    merged = [merge_cells(sorted(parts, key=lambda c: c["first_run"])) for parts in chunks.values()]
    return merged, loops


def scaling_jobs(spec: ExperimentSpec, runs: dict[int, int], schedules: tuple[str, ...] = SCHEDULES) -> list[Job]:
    """Every loop of the study: ``runs[N]`` runs per task, algorithm and schedule at each size."""
    return [job for size in runs for algorithm in ALGORITHMS
            for job in pack_jobs(spec, size, scaling_configurations(size, algorithm, runs[size], schedules))]


def option_jobs(spec: ExperimentSpec, runs: dict[int, int], name: str, values: tuple) -> list[Job]:
    """The loops of an option comparison: at each size the original and the modified at their paper
    schedule (scaled), and the modified with option ``name`` at each of ``values`` (variant
    ``name=value``, the same seeds), ``runs[N]`` runs per task and configuration."""
    jobs = scaling_jobs(spec, runs, ("paper",))
    for size, count in runs.items():
        jobs += pack_jobs(spec, size, [Configuration(scaling_config("modified", size, **{name: v}), ((name, v),),
                                                     count, "variant") for v in values])
    return jobs


def option_differences(cells: list[dict], tasks: tuple[str, ...], sizes: tuple[int, ...], name: str,
                       values: tuple, metrics: tuple[str, ...] = STUDY_METRICS) -> list[dict]:
    """For each value of option ``name``: the modified with it minus the original (Welch) and minus
    the modified at the option's default (paired: the runs share their seeds)."""
    by_id = {c["id"]: c for c in cells}
    out = []
    for task in tasks:
        for size in sizes:
            orig, default = by_id[cell_id(task, size, "original")], by_id[cell_id(task, size, "modified")]
            for value in values:
                mine = by_id[cell_id(task, size, "modified", {name: value})]
                out += difference_rows(mine, orig, metrics, task=task, size=size, value=value, versus="original")
                out += difference_rows(mine, default, metrics, True, task=task, size=size, value=value,
                                       versus=f"{name}={getattr(LearnerConfig, name)}")
    return out


def slim_cell(cell: dict) -> dict:
    """A cell without its per-run values and per-cell grids (what scaling.json keeps)."""
    keep = ("id", "task", "size", "algorithm", "variant", "runs", "episodes", "max_steps", "decay",
            "state_bytes_per_run", "agent_steps")
    out = {k: cell[k] for k in keep}
    out["metrics"] = {k: cell["metrics"][k] for k in SECTION_METRICS + ("no_goal_episode_fraction",)}
    out["survival"] = {k: cell["survival"][k] for k in ("median", "censored_fraction") if k in cell["survival"]}
    return out


def restricted(cell: dict, metrics: tuple[str, ...]) -> dict:
    """``cell`` with the per-run values of ``metrics`` only (and ``censored``): what a comparison of them needs."""
    return {**cell, "values": {k: cell["values"][k] for k in metrics + ("censored",)}}


def difference_rows(a: dict, b: dict, metrics: tuple[str, ...], pairs: bool = False, **labels) -> list[dict]:
    """``a - b`` of each of ``metrics`` (Welch, or paired when the runs share their seeds; 95%;
    ``relative``: the ratio of means minus 1), one row each with ``labels``."""
    comparison = compare_cells(restricted(a, metrics), restricted(b, metrics), "scaling", pairs)
    keys = ("difference", "ci95", "p", "relative", "relative_ci95", "n")
    return [{**labels, "metric": metric, "a": a["id"], "b": b["id"], **{k: comparison["metrics"][metric][k]
                                                                          for k in keys}} for metric in metrics]


def scaling_differences(cells: list[dict], tasks: tuple[str, ...], sizes: tuple[int, ...],
                        schedules: tuple[str, ...] = SCHEDULES, metrics: tuple[str, ...] = STUDY_METRICS) -> list[dict]:
    """mod - orig of each of ``metrics``, per schedule, task and size (Welch, 95%)."""
    by_id = {c["id"]: c for c in cells}
    out = []
    for schedule in schedules:
        for task in tasks:
            for size in sizes:
                matched = schedule_decay("original", size, "matched")
                variant = {"decay": matched} if schedule == "matched" and \
                    matched != schedule_decay("original", size, "paper") else {}
                mod, orig = by_id[cell_id(task, size, "modified")], by_id[cell_id(task, size, "original", variant)]
                out += difference_rows(mod, orig, metrics, schedule=schedule, task=task, size=size)
    return out


def scaling_costs(cells: list[dict], loops: list[dict], sizes: tuple[int, ...]) -> list[dict]:
    """Per size and algorithm: seconds per run (learning loop, and loop with metrics, amortised
    over the batch), the agent's state bytes per run, the record-and-metrics peak bytes per run,
    and the agent steps per run."""
    out = []
    for size in sizes:
        for algorithm in ALGORITHMS:
            mine = [x for x in loops if x["size"] == size and x["algorithm"] == algorithm]
            runs = sum(x["runs"] for x in mine)
            group = [c for c in cells if c["size"] == size and c["algorithm"] == algorithm]
            out.append({"size": size, "algorithm": algorithm, "runs": runs,
                        "loop_seconds_per_run": sum(x["loop_seconds"] for x in mine) / runs,
                        "seconds_per_run": sum(x["seconds"] for x in mine) / runs,
                        "state_bytes_per_run": group[0]["state_bytes_per_run"],
                        "peak_bytes_per_run": sum(x["peak_bytes"] for x in mine) / runs,
                        "agent_steps_per_run": sum(c["agent_steps"] for c in group) / sum(c["runs"] for c in group)})
    return out
