"""What a claim is decided on: its *items* (one per comparison it names, a cell or a
reward slice of a cell, read from the results document) and the :class:`ClaimRow`
that shows them with the verdict.

An item is the comparison's entry of the claim's metric (``difference``, ``ci95``,
``p``, ...) with a ``label`` (``"classic 9"``, ``"classic 3 s2"``) and a ``key``
(the two cell ids and the metric) naming its test; "no difference" claims add the
TOST of their margin (``equivalence_p``, ``equivalence_key``, ``margin``). The
Holm-adjusted ``p_holm`` and ``equivalence_p_holm`` are set by
:func:`holm_in_place`.

Examples:
    >>> main = [{"role": "main", "task": "classic", "size": 3}, {"role": "main", "task": "behind", "size": 5}]
    >>> every_cell({"cells": main})
    [('classic', 3), ('classic', 5), ('behind', 3), ('behind', 5)]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from legiq_torch.report.formatting import fmt, fmt_p
from legiq_torch.report.rule_sets import DECLARED, RuleSet, claim_margin
from legiq_torch.report.verdicts import finite
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import cell_id, find_cell, find_comparison, tasks_and_sizes
from legiq_torch.results.statistics import equivalence, holm

LEGIBILITY_OBJECTIVES = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility")
# The rules that read the difference tests' p, and those that read the equivalence tests'.
P_RULES = ("no-diff", "direction", "magnitude", "most-direction")
TOST_RULES = ("no-diff", "most-equivalent")
# The rules whose rows show their items' p: those above and ``trend`` (its own one-sample tests).
P_SHOWN = P_RULES + ("trend",)


@dataclass
class ClaimRow:
    """One claim of the paper, our numbers and the verdict."""

    id: str
    section: str
    group: str
    claim: str
    paper: str
    ours: str
    verdict: str
    rule: str
    p_raw: str = ""
    p_holm: str = ""
    equivalence: str = ""
    tally: bool = True
    sensitivity: str = ""
    items: list = field(default_factory=list)


def every_cell(results: dict) -> list[tuple[str, int]]:
    """Every ``(task, size)`` of the results, tasks outer."""
    tasks, sizes = tasks_and_sizes(results)
    return [(t, s) for t in tasks for s in sizes]


def claim_cells(claim: dict, results: dict) -> list[tuple[str, int]]:
    """The ``(task, size)`` cells a claim names (every cell of the results where it names none)."""
    named = [(c.split()[0], int(c.split()[1])) for c in claim["cells"]]
    return named or every_cell(results)


class Evaluation:
    """One evaluation of the claims: the results, the reading, the cell pair (``pair``: the variants of the
    two cells compared), the significance level and the rule set (its margins); gives each claim's items
    under them."""

    def __init__(self, results: dict, reading: str, pair: tuple[dict, dict], alpha: float,
                 rules: RuleSet = DECLARED) -> None:
        self.results, self.reading, self.pair, self.alpha, self.rules = results, reading, pair, alpha, rules

    def ids(self, task: str, size: int) -> tuple[str, str]:
        return (cell_id(task, size, "modified", self.pair[0]), cell_id(task, size, "original", self.pair[1]))

    def item(self, task: str, size: int, metric: str, label: str, margin: float | None = None,
             relative: bool = False) -> dict | None:
        a, b = self.ids(task, size)
        comparison = find_comparison(self.results, a, b)
        if comparison is None or metric not in comparison["metrics"]:
            return None
        item = {**comparison["metrics"][metric], "label": label, "key": (a, b, metric)}
        if metric == FOUND:  # a right-censored time: the log-rank test decides significance
            item["p"] = comparison["survival"]["logrank_p"]
            item["medians"] = [find_cell(self.results, task, size, alg, var)["survival"]["median"]
                               for alg, var in zip(("modified", "original"), self.pair)]
        if margin is not None:
            cell_a, cell_b = (next(c for c in self.results["cells"] if c["id"] == i) for i in (a, b))
            base = cell_b["metrics"][metric]["mean"]
            absolute = margin * abs(base) if relative else margin
            item["equivalence_key"] = (a, b, metric, absolute)
            item["equivalence_p"] = equivalence(cell_a["values"][metric], cell_b["values"][metric], absolute)["p"] \
                if absolute > 0 else math.nan
            item["margin"] = absolute
        return item

    def items(self, claim: dict, cells: list[tuple[str, int]]) -> list[dict]:
        """The claim's items in ``cells`` (its metric under this reading, each slice it names)."""
        metric = claim["metric"].replace("{reading}", self.reading)
        margin = claim_margin(claim, self.rules) if claim["rule"] in TOST_RULES else None
        out = []
        for task, size in cells:
            for s in claim.get("slices", [None]):
                key = metric.replace("{slice}", str(s)) if s else metric
                label = f"{task} {size}" + (f" s{s}" if s else "")
                item = self.item(task, size, key, label, margin, claim.get("relative", False))
                if item is not None:
                    out.append(item)
        return out

    def everywhere(self, claim: dict) -> list[dict]:
        """The claim's items in every cell of the results, whatever cells it names."""
        return self.items(claim, every_cell(self.results))


def by_cell(items: list[dict]) -> dict[tuple[str, int], dict]:
    """``items`` by their ``(task, size)``."""
    return {(i["label"].split()[0], int(i["label"].split()[1])): i for i in items}


def holm_in_place(items: list[dict], p_key: str, out_key: str, id_key: str, done: dict) -> int:
    """Holm-adjusts the tests of ``items`` not in ``done`` (each distinct ``id_key`` once),
    adds them to ``done`` and sets ``out_key`` of every item from it; returns the family size."""
    unique = {}
    for i in items:
        if id_key in i and i[id_key] not in done:
            unique.setdefault(i[id_key], i.get(p_key, math.nan))
    done.update(zip(unique, holm(list(unique.values()))))
    for i in items:
        if id_key in i:
            i[out_key] = done[i[id_key]]
    return sum(finite(p) for p in unique.values())


def claim_row(claim: dict, ours: str, verdict: str, items: list[dict]) -> ClaimRow:
    """The row; p-values are shown where the rule reads them."""
    eq = [f"{i['label']}: p {fmt_p(i.get('equivalence_p'))} (Holm {fmt_p(i.get('equivalence_p_holm'))}), "
          f"margin {fmt(i['margin'], 3)}" for i in items if "equivalence_p" in i]
    shown = items if claim["rule"] in P_SHOWN else []
    return ClaimRow(claim["id"], claim["section"], claim["group"], claim["claim"], claim["paper"], ours, verdict,
                    claim["rule"], "; ".join(fmt_p(i.get("p")) for i in shown),
                    "; ".join(fmt_p(i.get("p_holm")) for i in shown), "; ".join(eq), claim["tally"],
                    claim.get("sensitivity", ""), items)
