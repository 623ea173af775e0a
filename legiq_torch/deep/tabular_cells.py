"""The tabular algorithms beside the DQN arms: the matched-decay comparator and the tabular Pareto sweep.

:func:`tabular_cells` gives, at each size of the DQN run and with its episodes:

* the **comparator** of the DQN 2x2: the modified and the original algorithm *at matched decay*,
  both at the modified algorithm's epsilon schedule (the one every DQN arm runs), modified minus
  original (kind ``"matched decay"``), beside the paper's design (kind ``"main"``, each at its own
  decay). Read from the experiment's ``results.json`` where it ran these cells with the same
  episodes (its 2x2 control, :mod:`legiq_torch.experiment.comparisons`), else run here;
* the **Pareto sweep**: the modified algorithm with the policy score
  (``exploit_score="policy"``) and least-legible exploration at each ``beta`` of the sweep, the same
  options as the DQN's Pareto arms (:func:`~legiq_torch.deep.arms.pareto_arms`); the modified
  algorithm's own cell (the paper's score, ``beta = 1``) is its paper point.

Every cell run here is a batched loop of the experiment (:func:`~legiq_torch.experiment.run.run_size`,
the compiled backend where it runs the options, else the torch loop): run ``r`` of a task has the
same decision stream in every configuration and in the reference's cells (common random numbers).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Sequence

from legiq_torch.deep.arms import pareto_arms
from legiq_torch.experiment.run import run_size
from legiq_torch.experiment.spec import MAX_BATCH_RUNS, Configuration, ExperimentSpec
from legiq_torch.results.result_cells import compare_cells
from legiq_torch.results.schema import cell_id

TABULAR = ("original", "modified")


def comparator_ids(task: str, size: int, decay: float) -> tuple[str, str, str]:
    """The ids of the comparator's cells: the modified, the original, and the original at the modified's
    ``decay`` (the original's own cell where its decay is ``decay`` already)."""
    return (cell_id(task, size, "modified"), cell_id(task, size, "original"),
            cell_id(task, size, "original", {"decay": decay}))


def tabular_cells(tasks: Sequence[str], sizes: Sequence[int], episodes: Sequence[int], runs: int,
                  pareto_weights: Sequence[float], pareto_runs: int, reference: str,
                  progress: bool | None) -> tuple[list[dict], list[dict], dict]:
    """The tabular cells and comparisons at each size (``episodes[i]`` at ``sizes[i]``) and where each
    size's comparator came from; ``runs`` runs per task of a comparator cell run here, ``pareto_runs``
    of each ``beta`` of ``pareto_weights`` (0: no sweep)."""
    document = json.loads(Path(reference).read_text()) if os.path.exists(reference) else None
    cells, comparisons, sources = [], [], {}
    for size, count in zip(sizes, episodes):
        spec = ExperimentSpec(runs=runs, tasks=tuple(tasks), sizes=(size,), ablation=False, controls=False,
                              sweep_runs=0, workers=1, options={"episodes": count})
        found = _reference_comparator(document, spec, size) if document else None
        if found is not None:
            cells += found[0]
            comparisons += found[1]
            sources[str(size)] = reference
        else:
            mine = _run_comparator(spec, size, progress)
            cells += mine
            comparisons += _comparator_comparisons(mine, spec, size)
            sources[str(size)] = f"run here: {runs} runs, {count} episodes"
        if pareto_runs:
            cells += _run_pareto(spec, size, pareto_weights, pareto_runs, progress)
    return cells, comparisons, sources


def _decays(spec: ExperimentSpec, size: int) -> tuple[float, float]:
    return spec.config("original", size).decay, spec.config("modified", size).decay


def _reference_comparator(document: dict, spec: ExperimentSpec, size: int) -> tuple[list[dict], list[dict]] | None:
    """The comparator's cells and comparisons in the reference, ``None`` unless it has every one with
    the spec's episodes."""
    d_orig, d_mod = _decays(spec, size)
    by_id = {c["id"]: c for c in document["cells"]}
    ids = [i for task in spec.tasks for i in comparator_ids(task, size, d_mod)[: 3 if d_orig != d_mod else 2]]
    found = [by_id.get(i) for i in ids]
    if not all(c is not None and c["episodes"] == spec.options["episodes"] for c in found):
        return None
    wanted = {(a, b) for task in spec.tasks for a, b in _comparator_pairs(task, size, d_orig, d_mod)}
    return found, [c for c in document["comparisons"] if (c["a"], c["b"]) in wanted and c["kind"] in
                   ("main", "matched decay")]


def _comparator_pairs(task: str, size: int, d_orig: float, d_mod: float) -> list[tuple[str, str]]:
    """``(a, b)`` of the comparator's comparisons: the paper's design, and at matched decay where the
    decays differ."""
    mod, orig, orig_at_mod = comparator_ids(task, size, d_mod)
    return [(mod, orig)] + ([(mod, orig_at_mod)] if d_orig != d_mod else [])


def _run_comparator(spec: ExperimentSpec, size: int, progress: bool | None) -> list[dict]:
    """The comparator's cells run here: the modified; the original at its own and at the modified's decay."""
    d_orig, d_mod = _decays(spec, size)
    original = [Configuration(spec.config("original", size), runs=spec.runs)]
    if d_orig != d_mod:
        original.append(Configuration(spec.config("original", size, decay=d_mod), (("decay", d_mod),), spec.runs,
                                      "variant"))
    cells = run_size(spec, size, [Configuration(spec.config("modified", size), runs=spec.runs)], progress)[0]
    return cells + run_size(spec, size, original, progress)[0]


def _comparator_comparisons(cells: list[dict], spec: ExperimentSpec, size: int) -> list[dict]:
    by_id = {c["id"]: c for c in cells}
    d_orig, d_mod = _decays(spec, size)
    out = []
    for task in spec.tasks:
        for k, (a, b) in enumerate(_comparator_pairs(task, size, d_orig, d_mod)):  # the paper's design first
            out.append(compare_cells(by_id[a], by_id[b], "matched decay" if k else "main", pairs=False))
    return out


def _run_pareto(spec: ExperimentSpec, size: int, weights: Sequence[float], runs: int,
                progress: bool | None) -> list[dict]:
    """The modified algorithm under each Pareto arm's options, ``runs`` runs per task, in batches of at
    most :data:`~legiq_torch.experiment.spec.MAX_BATCH_RUNS` runs."""
    configurations = [Configuration(arm.config(spec.config("modified", size)), tuple(arm.variant.items()), runs,
                                    "sweep") for arm in pareto_arms(weights)]
    per_batch = max(MAX_BATCH_RUNS // (runs * len(spec.tasks)), 1)
    cells = []
    for first in range(0, len(configurations), per_batch):
        cells += run_size(spec, size, configurations[first : first + per_batch], progress)[0]
    return cells
