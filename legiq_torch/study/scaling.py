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

**The readings** (:func:`reading_space`, :func:`reading_jobs`,
:func:`rank_readings`): every combination of the specification options, the
two algorithms' decay rates and the min-goals threshold is a *reading*. The
modified's configurations of all readings share its batched learners (the
shaping options and decays are per run); the original ignores the shaping
options but ``normalize`` (its agent score), so its cells are shared by the
readings that differ only in those. Each reading's cells are decided against
``claims.json`` (:func:`legiq_torch.report.claims.evaluate_claims`) and ranked by
:func:`paper_distance`: the root mean square, over the paper's numeric
section VI figures (the tallied ``magnitude`` claims), of the distance from
our mean to the paper's value in units of the paper's margin.

Examples:
    >>> scaled_schedule(9), scaled_schedule(51)
    ({'episodes': 200, 'max_steps': 100}, {'episodes': 1250, 'max_steps': 625})
    >>> paper_distance({"B1": (0.15, 0.12, 0.03), "B2": (0.13, 0.13, 0.03)})  # sqrt((1**2 + 0**2) / 2)
    0.7071067811865476
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import replace
from functools import partial

import numpy as np

from legiq_torch.results.result_cells import FOUND, compare_cells, merge_cells
from legiq_torch.report.claims import evaluate_claims, load_claims
from legiq_torch.core.config import ALGORITHMS, LearnerConfig, paper_config
from legiq_torch.experiment.local_engine import run_loops
from legiq_torch.experiment.run import loop_engine, loop_label, loop_peak_bytes, run_size
from legiq_torch.experiment.spec import Configuration, ExperimentSpec, Job
from legiq_torch.results.metrics import LEGIBILITY_METRICS, SLICES
from legiq_torch.core.options import option
from legiq_torch.core.progress import progress_bar
from legiq_torch.results.schema import SCHEMA, cell_id
from legiq_torch.report.verdicts import AGREES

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
# The legibility scores a reading can read its legibility claims with (docs/metrics.md).
SCORES = ("observer", "target", "agent")
# The per-run metrics the claims read (every score's legibility objectives).
CLAIM_METRICS = tuple(f"{score}/{m}" for score in SCORES for m in LEGIBILITY_METRICS) + \
    tuple(f"reward_slice_{i}" for i in range(1, SLICES + 1)) + (FOUND, "reward_mean")
# The decay rates a reading gives each algorithm: "paper" is the paper's table.
READING_DECAYS = ("paper", 0.0, 0.01, 0.025, 0.05)
# The options that shape only the modified's action choice: the original's cells ignore them.
MODIFIED_ONLY = ("q_squash", "unknown_score", "min_goals")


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


# -- the readings --------------------------------------------------------------------------------


def reading_space() -> list[dict]:
    """Every reading: each specification option's values (``options.OPTIONS``; ``min_goals`` 1 or 2),
    and each algorithm's decay from :data:`READING_DECAYS`, as one dict per reading.

    Examples:
        >>> space = reading_space()
        >>> len(space), space[0]
        (800, {'distances': 'paper', 'normalize': False, 'q_squash': 'logistic', 'unknown_score': 'prior', \
'min_goals': 1, 'decay_original': 'paper', 'decay_modified': 'paper'})
    """
    choices = {name: option(name).choices or (1, 2) for name in ("distances", "normalize", "q_squash",
                                                                 "unknown_score", "min_goals")}
    choices["decay_original"] = choices["decay_modified"] = READING_DECAYS
    return [dict(zip(choices, values)) for values in itertools.product(*choices.values())]


def sample_readings(count: int, seed: int = 0) -> list[dict]:
    """``count`` readings of :func:`reading_space` drawn without replacement (numpy, ``seed``),
    always with the defaults' reading (the one the reproduction runs) first; all of them when
    ``count`` is at least the space."""
    space = reading_space()
    default = {**{n: getattr(LearnerConfig, n) for n in ("distances", "normalize", "q_squash", "unknown_score",
                                                       "min_goals")}, "decay_original": "paper",
               "decay_modified": "paper"}
    rest = [r for r in space if r != default]
    if count >= len(space):
        return [default] + rest
    picks = np.random.default_rng(seed).choice(len(rest), size=max(count - 1, 0), replace=False)
    return [default] + [rest[i] for i in sorted(picks)]


def reading_variant(reading: dict, algorithm: str, size: int) -> dict:
    """The options ``reading`` gives ``algorithm`` at ``size`` (a cell variant: option -> value)."""
    decay = reading[f"decay_{algorithm}"]
    variant = {k: v for k, v in reading.items() if not k.startswith("decay_")
               and (algorithm == "modified" or k not in MODIFIED_ONLY)}
    variant["decay"] = paper_config(algorithm, size).decay if decay == "paper" else decay
    return variant


def reading_jobs(spec: ExperimentSpec, readings: list[dict], runs: int) -> list[Job]:
    """The loops of the reading search at the spec's sizes: one configuration per distinct
    ``(algorithm, variant)``, ``runs`` runs per task, batched per algorithm, size and distances."""
    jobs = []
    for size in spec.sizes:
        for algorithm in ALGORITHMS:
            variants = {tuple(reading_variant(r, algorithm, size).items()): None for r in readings}
            configurations = [Configuration(paper_config(algorithm, size, **dict(v)), v, runs, "variant")
                              for v in variants]
            jobs += pack_jobs(spec, size, configurations)
    return jobs


def paper_distance(deviations: dict[str, tuple[float, float, float]]) -> float:
    """Root mean square of ``(ours - paper) / margin`` over ``{claim: (ours, paper, margin)}``
    (``nan`` values are left out; ``nan`` when none is left)."""
    z = [(ours - paper) / margin for ours, paper, margin in deviations.values() if math.isfinite(ours)]
    return math.sqrt(sum(x * x for x in z) / len(z)) if z else math.nan


def numeric_claims() -> list[dict]:
    """The paper's numeric section VI figures: the tallied ``magnitude`` claims of ``claims.json``."""
    return [c for c in load_claims()["claims"] if c["rule"] == "magnitude" and c["tally"]]


def reading_document(cells_by_id: dict[str, dict], reading: dict, tasks: tuple[str, ...],
                     sizes: tuple[int, ...]) -> dict:
    """A results document of one reading: its cells renamed as the paper's (variant ``{}``,
    role main) and their mod - orig comparisons, for :func:`~legiq_torch.report.claims.evaluate_claims`."""
    cells, comparisons = [], []
    for task in tasks:
        for size in sizes:
            pair = []
            for algorithm in ALGORITHMS:
                source = cells_by_id[cell_id(task, size, algorithm, reading_variant(reading, algorithm, size))]
                pair.append({**source, "id": cell_id(task, size, algorithm), "variant": {}, "role": "main"})
            cells += pair
            comparisons.append(compare_cells(*(restricted(c, CLAIM_METRICS) for c in pair[::-1]), "main", False))
    return {"schema": SCHEMA, "spec": {"tasks": list(tasks), "sizes": list(sizes)}, "cells": cells,
            "comparisons": comparisons}


def _deviation(document: dict, claim: dict, score: str) -> tuple[float, float, float]:
    """``(ours, paper, margin)`` of a magnitude claim on ``document`` (``nan`` where not run)."""
    task, size = claim["cells"][0].split()
    metric = claim["metric"].replace("{reading}", score)
    wanted = (cell_id(task, int(size), "modified"), cell_id(task, int(size), "original"))
    item = next((c["metrics"].get(metric) for c in document["comparisons"] if (c["a"], c["b"]) == wanted), None)
    ours = math.nan if item is None else item["relative" if claim.get("relative") else "difference"]
    return ours, claim["value"], claim["margin"]


def score_reading(document: dict, score: str, observer_verdicts: dict[str, str]) -> dict:
    """The distance of one reading (``score``: the legibility score its legibility claims read)
    and its verdicts on the tallied claims (``observer_verdicts``: those of the observer score,
    which the other scores' legibility verdicts replace)."""
    deviations = {c["id"]: _deviation(document, c, score) for c in numeric_claims()}
    verdicts = dict(observer_verdicts)
    if score != "observer":
        verdicts.update({row.id: row.verdict for row in evaluate_claims(document, reading=score) if row.tally})
    return {"distance": paper_distance(deviations),
            "deviations": {k: {"ours": o, "paper": p, "margin": m} for k, (o, p, m) in deviations.items()},
            "agrees": sum(v == AGREES for v in verdicts.values()), "verdicts": verdicts}


def rank_readings(cells: list[dict], readings: list[dict], tasks: tuple[str, ...], sizes: tuple[int, ...],
                  progress: bool | None = None) -> list[dict]:
    """Every reading with every legibility score (:data:`SCORES`), scored and ranked by
    :func:`paper_distance` (then by the claims agreed, more first)."""
    by_id = {c["id"]: c for c in cells}
    bar = progress_bar(len(readings), progress, "readings", unit="reading", leave=True)
    ranked = []
    for reading in readings:
        document = reading_document(by_id, reading, tasks, sizes)
        observer = {row.id: row.verdict for row in evaluate_claims(document) if row.tally}
        ranked += [{"reading": reading, "score": score, **score_reading(document, score, observer)}
                   for score in SCORES]
        bar.update(1)
    bar.close()
    return sorted(ranked, key=lambda r: (r["distance"] if math.isfinite(r["distance"]) else math.inf, -r["agrees"]))


def unreproduced_claims(ranked: list[dict]) -> list[str]:
    """The tallied claims that no reading's verdict agrees with."""
    ids = [c["id"] for c in load_claims()["claims"] if c["tally"]]
    return [i for i in ids if not any(r["verdicts"].get(i) == AGREES for r in ranked)]
