"""The figures of the performance targets (issue 24), measured side by side in one run of ``legiq bench``:
the compiled learners on classic 9 at large B beside the bench's speed anchor (plain Q-learning,
:mod:`legiq_torch.backends.bench_anchor`), what recording costs, the paper's 18 cells warm in-process,
``legiq reproduce`` as a process beside ``import torch`` as one, the commands' ``--help`` and a bad flag
as processes, the peak memory of the 2000-run N = 9 experiment, and one run at N = 51 (loop and metrics).

Every row calls the public learner API (``make_learner(...).run(backend="compiled")``,
:func:`~legiq_torch.experiment.run.run_experiment`, :func:`~legiq_torch.experiment.run.run_size`), so a
change of the kernels shows here without a change of the bench.

Examples:
    >>> [row["name"] for row in target_rows({"loops": [], "anchor": [], "record": None})]
    []
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from legiq_torch.agents.compile_cache import warm_up_compiled
from legiq_torch.backends import selection
from legiq_torch.backends.bench_anchor import anchor_q_learning, grid_moves
from legiq_torch.bench.measure import fast_loop_throughput, find_row, reproduce_process_seconds
from legiq_torch.core.config import paper_config
from legiq_torch.core.tasks import paper_task
from legiq_torch.experiment.run import run_experiment, run_size
from legiq_torch.experiment.spec import ExperimentSpec, experiment_jobs

# The commands timed as processes: the dispatcher's help, a subcommand's, a bad flag.
HELP_COMMANDS = (("--help",), ("reproduce", "--help"), ("reproduce", "--bogus"))


def anchor_throughput(task, batch: int, steps: int, threads: int, repeats: int = 1, random_ties: bool = False) -> dict:
    """Agent-steps/s of the bench's anchor (plain Q-learning with the original algorithm's paper config of
    ``task``'s size; greedy ties to the first action, or drawn with ``random_ties``) over ``batch`` runs of
    ``steps`` steps each, the compiled learners' budget: the fastest of ``repeats``; its compile is paid before
    the clock starts."""
    cfg = paper_config("original", task.size)
    moves = grid_moves(task.size, frozenset(task.walls))

    def run(runs: int) -> dict:
        began = time.perf_counter()
        _, taken = anchor_q_learning(moves, tuple(task.goals), task.start, runs, cfg.episodes, cfg.max_steps,
                                     cfg.alpha, cfg.gamma, cfg.epsilon_start, cfg.decay, steps, 0, threads, random_ties)
        seconds = time.perf_counter() - began
        algorithm = "plain Q-learning, random ties" if random_ties else "plain Q-learning"
        return {"backend": f"anchor x{threads}", "algorithm": algorithm, "size": task.size, "batch": runs,
                "agent_steps": int(taken.sum()), "seconds": seconds, "steps_per_second": int(taken.sum()) / seconds}

    run(1)  # numba's compile, or its load from the cache
    return fastest(lambda: run(batch), repeats)


def fastest(measure, repeats: int) -> dict:
    """The row of the fastest (least ``seconds``) of ``repeats`` calls of ``measure``: on a shared machine the
    least disturbed one (the work is the same each time: the runs are deterministic).

    Examples:
        >>> times = iter([2.0, 0.5, 3.0])
        >>> fastest(lambda: {"seconds": next(times)}, 3)
        {'seconds': 0.5}
    """
    return min((measure() for _ in range(repeats)), key=lambda row: row["seconds"])


def fastest_in_turn(measures: dict, repeats: int, seconds: float = 0.0, most: int = 25) -> dict:
    """The fastest row of each of ``measures`` (name: a call returning a row with ``seconds``) over rounds
    that call each once in turn, so that all of them meet the machine's same moments: ``repeats`` rounds,
    and more while the rounds took under ``seconds`` in all (at most ``most`` rounds). A figure of a few
    milliseconds (B = 1,024) then gets as many tries as a disturbed machine needs, its rivals as many.

    Examples:
        >>> times = {"a": iter([2.0, 0.5, 3.0]), "b": iter([1.0, 4.0, 0.25])}
        >>> best = fastest_in_turn({name: lambda name=name: {"seconds": next(times[name])} for name in times}, 3)
        >>> best["a"]["seconds"], best["b"]["seconds"]
        (0.5, 0.25)
    """
    best: dict = {}
    spent, rounds = 0.0, 0
    while rounds < repeats or (spent < seconds and rounds < most):
        began = time.perf_counter()
        for name, measure in measures.items():
            row = measure()
            if name not in best or row["seconds"] < best[name]["seconds"]:
                best[name] = row
        spent, rounds = spent + time.perf_counter() - began, rounds + 1
    return best


def process_seconds(argv: list[str], repeats: int) -> float:
    """The fastest of ``repeats`` wall times of the process ``argv`` (its exit status ignored: a bad flag's
    is 2)."""
    best = float("inf")
    for _ in range(repeats):
        began = time.perf_counter()
        subprocess.run(argv, capture_output=True, check=False)
        best = min(best, time.perf_counter() - began)
    return best


def cells_warm_seconds(runs: int, repeats: int = 1) -> dict:
    """The paper's 18 cells (``runs`` runs each, metrics included, compiled backend in this process): once to
    warm up, then the fastest of ``repeats`` warm runs' wall time, and its loops'."""
    spec = ExperimentSpec(runs=runs, ablation=False, controls=False, backend="compiled", workers=1)

    def measure() -> dict:
        began = time.perf_counter()
        results = run_experiment(spec, progress=False)
        return {"runs": runs, "seconds": time.perf_counter() - began,
                "loop_seconds": sum(loop["wall_seconds"] for loop in results["loops"])}

    measure()
    return fastest(measure, repeats)


# The probe of memory_row, run in a fresh process: the experiment's peak RSS (Linux reports KiB).
_MEMORY_PROBE = """
import json, resource, sys, time
from legiq_torch.experiment.local_engine import NotEnoughMemory
from legiq_torch.experiment.run import run_experiment
from legiq_torch.experiment.spec import ExperimentSpec
began = time.perf_counter()
try:
    run_experiment(ExperimentSpec(runs={runs}, sizes=(9,), ablation=False, controls=False, backend="compiled",
                                  workers=1), progress=False)
    out = {{"seconds": time.perf_counter() - began}}
except NotEnoughMemory as error:
    out = {{"refused": str(error)}}
out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps(out))
"""


def memory_row(runs: int) -> dict:
    """The experiment of ``runs`` runs per task at N = 9 (3 tasks x 2 algorithms, no ablation, no
    controls, compiled, in one fresh process): its peak RSS and wall time, or why it was refused."""
    done = subprocess.run([sys.executable, "-c", _MEMORY_PROBE.format(runs=runs)], capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        return {"runs": runs, "refused": (done.stderr.strip().splitlines() or [f"status {done.returncode}"])[-1]}
    return {"runs": runs, **json.loads(done.stdout.strip().splitlines()[-1])}


def one_large_run(size: int, repeats: int = 1, seconds: float = 0.0) -> list[dict]:
    """One run of classic ``size`` per algorithm through :func:`~legiq_torch.experiment.run.run_size` (the
    learning loop, its metrics and the cell's summary): the fastest wall time, and its loop's, of the two
    measured in turn (:func:`fastest_in_turn`: ``repeats`` rounds, more while they took under ``seconds``)."""
    spec = ExperimentSpec(runs=1, tasks=("classic",), sizes=(size,), ablation=False, controls=False,
                          backend="compiled", workers=1)

    def measure(job_size: int, configurations) -> dict:
        began = time.perf_counter()
        _, loop_seconds = run_size(spec, job_size, configurations, progress=False)
        return {"algorithm": configurations[0].config.algorithm, "size": job_size,
                "seconds": time.perf_counter() - began, "loop_seconds": loop_seconds}

    jobs = experiment_jobs(spec)
    best = fastest_in_turn({i: lambda job=job: measure(*job) for i, job in enumerate(jobs)}, repeats, seconds)
    return [best[i] for i in range(len(jobs))]


def _beside_the_anchor(spec, task, batch: int, count: int) -> dict:
    """The anchor's rows (ties first, random ties) and the two learners' (``record=False``) on ``task`` at ``batch``
    runs and ``count`` threads, measured in turn (:func:`fastest_in_turn`)."""
    measures = {"anchor": lambda: anchor_throughput(task, batch, spec.steps, count),
                "anchor_random_ties": lambda: anchor_throughput(task, batch, spec.steps, count, random_ties=True)}
    for algorithm in ("original", "modified"):
        measures[algorithm] = lambda algorithm=algorithm: fast_loop_throughput(algorithm, task, batch, spec.steps,
                                                                               spec.device, "compiled", count)
    return fastest_in_turn(measures, spec.target_repeats, spec.target_seconds)


def measure_targets(spec, log=print) -> dict:
    """Every figure of the targets for the bench spec ``spec`` (its ``target_*`` fields, ``steps``, ``device``,
    ``reproduction_runs``); ``log`` gets a line per figure."""
    warm_up_compiled()  # the rows below are warm: numba's compile (or its cache load) is paid here
    classic9, count = paper_task("classic", 9), selection.threads()
    for algorithm, record, tally in (("original", False, False), ("modified", False, False), ("modified", True, False),
                                     ("original", False, True)):
        # each variant's first call, on 2 runs: a kernel variant the warm-up did not load loads here
        fast_loop_throughput(algorithm, classic9, 2, 2, spec.device, "compiled", count, record=record, tally=tally)
    out: dict = {"threads": count, "loops": [], "anchor": [], "anchor_random_ties": []}
    for batch in spec.target_batches:
        rows = _beside_the_anchor(spec, classic9, batch, count)
        anchor, drawn = rows["anchor"], rows["anchor_random_ties"]
        out["anchor"].append(anchor)
        out["anchor_random_ties"].append(drawn)
        log(f"anchor x{count} plain Q-learning N=9 B={batch:6d}: {anchor['steps_per_second'] / 1e6:8.2f} M steps/s; "
            f"with random ties {drawn['steps_per_second'] / 1e6:8.2f} M")
        for algorithm in ("original", "modified"):
            row = rows[algorithm]
            out["loops"].append(row)
            log(f"compiled x{count} {algorithm:8s} N=9 B={batch:6d}: {row['steps_per_second'] / 1e6:8.2f} M steps/s "
                f"({row['steps_per_second'] / anchor['steps_per_second']:.2f}x the anchor)")
    batch = spec.target_batches[0]
    out["record"] = fastest(lambda: fast_loop_throughput("modified", classic9, batch, spec.steps, spec.device,
                                                         "compiled", count, record=True), spec.target_repeats)
    log(f"compiled x{count} modified N=9 B={batch:6d} record=True: "
        f"{out['record']['steps_per_second'] / 1e6:8.2f} M steps/s")
    # the original as the experiment runs it: its model of the grid tracked, the metrics' tally streamed
    out["tally"] = fastest(lambda: fast_loop_throughput("original", classic9, batch, spec.steps, spec.device,
                                                        "compiled", count, tally=True), spec.target_repeats)
    log(f"compiled x{count} original N=9 B={batch:6d} tally=True: "
        f"{out['tally']['steps_per_second'] / 1e6:8.2f} M steps/s")
    out["cells"] = cells_warm_seconds(spec.reproduction_runs, spec.target_repeats)
    log(f"18 cells x {spec.reproduction_runs} runs in-process, warm: {out['cells']['seconds']:.2f} s "
        f"(loops {out['cells']['loop_seconds']:.2f} s)")
    python = [sys.executable]
    out["import_torch_process_seconds"] = process_seconds([*python, "-c", "import torch"], spec.target_repeats)
    out["reproduce_process_seconds"] = min(reproduce_process_seconds(spec.reproduction_runs, "compiled")
                                           for _ in range(spec.target_repeats))
    log(f"legiq reproduce --no-ablation --no-controls --no-figures as a process: "
        f"{out['reproduce_process_seconds']:.2f} s; python -c 'import torch': {out['import_torch_process_seconds']:.2f} s")
    out["help_seconds"] = {" ".join(argv): process_seconds([*python, "-m", "legiq_torch.cli", *argv], spec.target_repeats)
                           for argv in HELP_COMMANDS}
    for command, seconds in out["help_seconds"].items():
        log(f"legiq {command} as a process: {seconds:.2f} s")
    out["memory"] = memory_row(spec.target_memory_runs)
    log(f"{spec.target_memory_runs}-run N=9 experiment, fresh process: peak RSS "
        f"{out['memory']['peak_rss_bytes'] / 2**30:.2f} GiB" if "peak_rss_bytes" in out["memory"]
        else f"{spec.target_memory_runs}-run N=9 experiment: {out['memory']['refused']}")
    out["large"] = one_large_run(spec.target_large_size, spec.target_repeats, spec.target_seconds)
    for row in out["large"]:
        log(f"one run N={row['size']} {row['algorithm']:8s}, loop + metrics: {row['seconds']:.3f} s "
            f"(loop {row['loop_seconds']:.3f} s)")
    out["environment"] = {"cpus": os.cpu_count(), "loadavg": os.getloadavg()[0]}
    return out


def target_rows(targets: dict) -> list[dict]:
    """One row per target of issue 24: ``name``, ``target``, ``value`` (this run's figure, as text) and ``met``
    (``None`` where this run has no figure for it)."""
    rows = []

    def add(name: str, target: str, value: str, met: bool | None) -> None:
        rows.append({"name": name, "target": target, "value": value, "met": met})

    anchors = {r["batch"]: r["steps_per_second"] for r in targets["anchor"]}
    drawn = {r["batch"]: r["steps_per_second"] for r in targets.get("anchor_random_ties", [])}
    for row in (r for r in targets["loops"] if r["algorithm"] == "original"):
        ratio = row["steps_per_second"] / anchors[row["batch"]]
        beside = f" ({row['steps_per_second'] / drawn[row['batch']]:.2f}x with random ties)" if drawn else ""
        add(f"original classic 9, B = {row['batch']:,}, {row['backend']}", ">= 60 M agent-steps/s and >= 0.5x the anchor",
            f"{row['steps_per_second'] / 1e6:.1f} M, {ratio:.2f}x{beside}",
            row["steps_per_second"] >= 60e6 and ratio >= 0.5)
    for row in (r for r in targets["loops"] if r["algorithm"] == "modified" and r["batch"] <= 16384):
        add(f"modified classic 9, B = {row['batch']:,}, {row['backend']}", ">= 20 M agent-steps/s",
            f"{row['steps_per_second'] / 1e6:.1f} M", row["steps_per_second"] >= 20e6)
    if "cells" in targets:
        add(f"the 18 paper cells x {targets['cells']['runs']} runs in-process, metrics included, warm", "<= 0.8 s",
            f"{targets['cells']['seconds']:.2f} s", targets["cells"]["seconds"] <= 0.8)
        limit = targets["import_torch_process_seconds"] + 1.5
        add("`legiq reproduce --no-ablation --no-controls --no-figures` as a process", "<= `import torch` + 1.5 s",
            f"{targets['reproduce_process_seconds']:.2f} s (import torch {targets['import_torch_process_seconds']:.2f} s)",
            targets["reproduce_process_seconds"] <= limit)
        for command, seconds in targets["help_seconds"].items():
            add(f"`legiq {command}` as a process", "<= 0.5 s", f"{seconds:.2f} s", seconds <= 0.5)
        memory = targets["memory"]
        if "refused" in memory:
            add(f"the {memory['runs']}-run N = 9 case", "peak RSS <= 1.5 GB", f"refused: {memory['refused']}", False)
        else:
            add(f"the {memory['runs']}-run N = 9 case", "peak RSS <= 1.5 GB",
                f"{memory['peak_rss_bytes'] / 1e9:.2f} GB ({memory['seconds']:.1f} s)", memory["peak_rss_bytes"] <= 1.5e9)
        for row in targets["large"]:
            add(f"N = {row['size']}, one run ({row['algorithm']}), loop + metrics", "<= 1/4 of 0.33-0.38 s (<= 0.083 s)",
                f"{row['seconds']:.3f} s (loop {row['loop_seconds']:.3f} s)", row["seconds"] <= 0.33 / 4)
    return rows


def anchor_ratios(targets: dict) -> list[tuple[str, float]]:
    """Each compiled learner's agent-steps/s over the anchor's at the same B (and the anchor's with random
    ties, where measured), and what recording and the tally cost."""
    rows = []
    for row in targets["loops"]:
        anchor = find_row(targets["anchor"], batch=row["batch"])
        rows.append((f"{row['algorithm']} {row['backend']} / the anchor (plain Q-learning), classic 9, B={row['batch']}",
                     row["steps_per_second"] / anchor["steps_per_second"]))
        if targets.get("anchor_random_ties"):
            drawn = find_row(targets["anchor_random_ties"], batch=row["batch"])
            rows.append((f"{row['algorithm']} {row['backend']} / the anchor with random ties, classic 9, "
                         f"B={row['batch']}", row["steps_per_second"] / drawn["steps_per_second"]))
    unrecorded = find_row(targets["loops"], algorithm="modified", batch=targets["record"]["batch"]) \
        if targets["record"] else None
    if unrecorded:
        rows.append((f"modified record=True / record=False, B={unrecorded['batch']}",
                     targets["record"]["steps_per_second"] / unrecorded["steps_per_second"]))
    untallied = find_row(targets["loops"], algorithm="original", batch=targets["tally"]["batch"]) \
        if targets.get("tally") else None
    if untallied:
        rows.append((f"original tally=True (its model tracked) / without, B={untallied['batch']}",
                     targets["tally"]["steps_per_second"] / untallied["steps_per_second"]))
    return rows
