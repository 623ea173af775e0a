"""The DQN 2x2's factor gains: each factor's effect at each level of the other, Welch 95%, Holm across
the family, beside the tabular algorithms at matched decay.

The 2x2 (:func:`~legiq_torch.deep.arms.factorial_arms`) crosses exploitation (greedy / shaped) with
exploration (uniform / least-legible). :data:`FACTOR_GAINS` are its four simple effects:

* exploitation: shaped minus greedy, at uniform and at least-legible exploration;
* exploration: least-legible minus uniform, at greedy and at shaped exploitation.

:func:`factor_comparisons` compares the cells of every task and size (Welch:
:func:`~legiq_torch.results.result_cells.compare_cells`; the arms share their seeds, so the
intervals ignore a positive correlation and are conservative), and :func:`holm_family` adjusts
the p-values of every gain, task, size and metric of :data:`FACTOR_METRICS` together
(``p_holm``, :func:`~legiq_torch.results.statistics.holm`). :func:`section_factors` tables them
beside the tabular comparator: the modified minus the original algorithm at matched decay (both
at the modified's epsilon schedule, the one every arm runs), from
:mod:`legiq_torch.deep.tabular_cells`.

Examples:
    >>> comparisons = [{"kind": "factor", "metrics": {"m": {"p": p}}} for p in (0.01, 0.04, 0.03)]
    >>> holm_family(comparisons, ("m",))
    3
    >>> [round(c["metrics"]["m"]["p_holm"], 2) for c in comparisons]
    [0.03, 0.06, 0.06]
"""

from __future__ import annotations

import math
from typing import Sequence

from legiq_torch.deep.arms import factorial_arms
from legiq_torch.report.markdown_parts import table
from legiq_torch.results.result_cells import compare_cells
from legiq_torch.results.schema import cell_id, find_comparison
from legiq_torch.results.statistics import holm

AGENT = "legible_dqn"  # the builder every arm is a config variant of
KIND = "factor"  # the comparisons' kind
ALPHA = 0.05
# The metrics of the family (key, label, digits): the observer readings and the late reward.
FACTOR_METRICS = (
    ("observer/exploit_legibility_both_minus_one", "exploit legibility, both minus one known", 3),
    ("observer/exploit_minus_explore_legibility", "exploit minus explore legibility", 3),
    ("observer/mean_step_legibility", "mean step legibility", 3),
    ("observer/exploit_legibility", "exploit legibility", 3),
    ("reward_slice_5", "reward, last 20% of episodes", 2),
)
# (name, a, b) of each gain a - b, a and b indices into factorial_arms' order
# (greedy uniform, greedy least-legible, shaped uniform, shaped least-legible).
FACTOR_GAINS = (
    ("exploitation at uniform exploration", 2, 0),
    ("exploitation at least-legible exploration", 3, 1),
    ("exploration at greedy exploitation", 1, 0),
    ("exploration at shaped exploitation", 3, 2),
)


def arm_cell_ids(task: str, size: int, beta: float) -> list[str]:
    """The ids of the 2x2's four cells of ``task`` at ``size``, in :func:`factorial_arms`' order."""
    return [cell_id(task, size, AGENT, arm.variant) for arm in factorial_arms(beta)]


def factor_comparisons(cells: list[dict], tasks: Sequence[str], sizes: Sequence[int], beta: float) -> list[dict]:
    """Every gain of :data:`FACTOR_GAINS` at every task and size whose cells are in ``cells`` (each
    comparison's ``factor`` names its gain)."""
    by_id = {c["id"]: c for c in cells}
    out = []
    for size in sizes:
        for task in tasks:
            ids = arm_cell_ids(task, size, beta)
            for name, a, b in FACTOR_GAINS:
                if ids[a] in by_id and ids[b] in by_id:
                    out.append({**compare_cells(by_id[ids[a]], by_id[ids[b]], KIND, pairs=False), "factor": name})
    return out


def holm_family(comparisons: list[dict], metrics: Sequence[str]) -> int:
    """Sets ``p_holm`` of each metric in ``metrics`` of every comparison of kind :data:`KIND`, Holm over all
    of them together; returns the family's size (tests with a p-value)."""
    items = [c["metrics"][key] for c in comparisons if c["kind"] == KIND for key in metrics if key in c["metrics"]]
    for item, adjusted in zip(items, holm([item["p"] for item in items])):
        item["p_holm"] = adjusted
    return sum(math.isfinite(item["p"]) for item in items)


def effect_text(item: dict | None, digits: int) -> str:
    """``+d [lo, hi]`` of a comparison's metric, ``*`` after it where its Holm p is below :data:`ALPHA`."""
    if item is None or not all(map(math.isfinite, [item["difference"], *item["ci95"]])):
        return "n/a"
    mark = " *" if item.get("p_holm", math.nan) < ALPHA else ""
    return f"{item['difference']:+.{digits}f} [{item['ci95'][0]:+.{digits}f}, {item['ci95'][1]:+.{digits}f}]{mark}"


def matched_comparator(document: dict, task: str, size: int) -> dict | None:
    """The tabular modified minus original at matched decay (the paper's design where their decays agree)."""
    mod, orig = cell_id(task, size, "modified"), cell_id(task, size, "original")
    return next((c for c in document["comparisons"] if c["kind"] == "matched decay" and c["a"] == mod),
                find_comparison(document, mod, orig) if _same_decay(document, task, size) else None)


def _same_decay(document: dict, task: str, size: int) -> bool:
    decays = {c["decay"] for c in document["cells"] if c["task"] == task and c["size"] == size and
              c["algorithm"] in ("original", "modified") and not c["variant"]}
    return len(decays) == 1


def factor_gain(document: dict, task: str, size: int, beta: float, a: int, b: int) -> dict | None:
    """The comparison ``a - b`` of the 2x2's arms ``a`` and ``b`` (indices in :func:`factorial_arms`' order)
    on ``task`` at ``size``, ``None`` where not made."""
    ids = arm_cell_ids(task, size, beta)
    return find_comparison(document, ids[a], ids[b])


def section_factors(document: dict) -> list[str]:
    """The lines of the 2x2 section: each factor's gain per task, size and metric, the tabular
    comparator, and how many gains Holm keeps."""
    args = document["args"]
    beta, tasks, sizes = args["legibility_weight"], args["tasks"], args["sizes"]
    family = document.get("factor_family", 0)
    labels = [arm.label for arm in factorial_arms(beta)]
    lines = ["## Exploitation x exploration: the 2x2", "",
             f"Four arms of legible DQN on one goal-conditioned network, the all-goals loss, the modified algorithm's "
             f"epsilon schedule per episode and the same seeds: {'; '.join(labels)} (greedy: the policy score at "
             f"beta = 0, argmax of the target goal's Q; shaped: the policy score `log softmax(Q_E / tau) + beta * log L` "
             f"at beta = {beta:g}, tau = {args['q_temperature']:g}). Each factor's gain at each level of the other, "
             f"Welch 95% (the arms share seeds, so these intervals are conservative); `*`: Holm-adjusted p < {ALPHA} "
             f"over the family of {family} tests (every gain, task, size and metric below). The tabular comparator is "
             "the modified minus the original algorithm at matched decay (both at the modified's schedule), Welch 95%.",
             ""]
    rows, kept = [], {name: [0, 0, 0] for name, _, _ in FACTOR_GAINS}  # significant up, down, rows
    for size in sizes:
        for task in tasks:
            gains = [(name, factor_gain(document, task, size, beta, a, b)) for name, a, b in FACTOR_GAINS]
            if not any(g for _, g in gains):
                continue
            tabular = matched_comparator(document, task, size)
            for key, label, digits in FACTOR_METRICS:
                items = [(name, g["metrics"].get(key) if g else None) for name, g in gains]
                for name, item in items:
                    _tally(kept[name], item)
                rows.append([task, str(size), label] + [effect_text(item, digits) for _, item in items]
                            + [effect_text(tabular["metrics"].get(key) if tabular else None, digits)])
    lines += table(["task", "N", "metric"] + [name for name, _, _ in FACTOR_GAINS]
                   + ["tabular, mod - orig at matched decay"], rows) + [""]
    lines += [f"* {name}: Holm-significant in {up + down} of {n} task-size-metric rows ({up} up, {down} down)."
              for name, (up, down, n) in kept.items()] + [""]
    return lines


def _tally(counts: list[int], item: dict | None) -> None:
    """Adds ``item`` to ``[significant up, significant down, rows]`` (an item without a difference: none)."""
    if item is None or not math.isfinite(item["difference"]):
        return
    counts[2] += 1
    if item.get("p_holm", math.nan) < ALPHA:
        counts[0 if item["difference"] > 0 else 1] += 1

