"""The paper's claims (``claims.json``, shipped with the package) decided on a
results document by the rules of :mod:`legiq_torch.report.verdicts`.

:func:`evaluate_claims` gives one :class:`ClaimRow` per claim: our numbers,
the raw and Holm-adjusted p-values of the comparisons it names, the TOST of
"no difference" claims, the verdict and its rule. The Holm family is every
comparison the claims name (each counted once); the equivalence tests are a
family of their own.

The same rows are evaluated for another *reading* (the legibility score
``"target"`` or ``"agent"``) or another pair of cells (e.g. the modified with
``normalize=True``, or at the original's decay, against the original), and on
replicates, for the sensitivity and stability tables.

Examples:
    >>> [c["id"] for c in load_claims()["claims"]][:4]
    ['A1', 'A2', 'A3', 'A4']
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources

from legiq_torch.report import verdicts as v
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import cell_id, find_cell, find_comparison, tasks_and_sizes
from legiq_torch.results.statistics import equivalence, holm

LEGIBILITY_OBJECTIVES = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility")
# The rules that read the difference tests' p, and those that read the equivalence tests'.
P_RULES = ("no-diff", "direction", "magnitude", "most-direction")
TOST_RULES = ("no-diff", "most-equivalent")


@lru_cache(maxsize=1)
def load_claims() -> dict:
    """The claims data file: ``{"about", "alpha", "claims": [...]}``."""
    return json.loads(resources.files(__package__).joinpath("claims.json").read_text())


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


def fmt(x, digits: int = 3, signed: bool = False) -> str:
    """``x`` with ``digits`` decimals (``+`` kept when ``signed``); ``n/a`` for NaN/None.

    A value that rounds to zero keeps its sign (``-0.00`` for -0.0014), so an
    interval's printed bound never crosses zero; an exact zero prints unsigned
    or ``+``.

    Examples:
        >>> fmt(-0.0014, 2, True), fmt(0.0, 2, True), fmt(-0.0, 2), fmt(3.14159)
        ('-0.00', '+0.00', '0.00', '3.142')
    """
    if not v._finite(x):
        return "n/a"
    if abs(x) >= 1e4:
        return f"{x:+.2e}" if signed else f"{x:.2e}"
    if x == 0.0:
        x = 0.0  # no "-0.00" for a negative zero
    return f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"


def fmt_p(p) -> str:
    """A p-value: three significant digits, ``<1e-4`` below."""
    if not v._finite(p):
        return "n/a"
    return "<1e-4" if p < 1e-4 else f"{p:.3g}"


def fmt_effect(item: dict, digits: int = 3, relative: bool = False) -> str:
    """``+d [lo, hi]`` (percentages when ``relative``)."""
    if relative:
        m, (lo, hi) = item.get("relative", math.nan), item.get("relative_ci95", [math.nan, math.nan])
        if not v._finite(m):
            return "n/a"
        return f"{fmt(100 * m, 0, True)}% [{fmt(100 * lo, 0, True)}%, {fmt(100 * hi, 0, True)}%]"
    d, (lo, hi) = item.get("difference", math.nan), item.get("ci95", [math.nan, math.nan])
    if not v._finite(d):
        return "n/a"
    return f"{fmt(d, digits, True)} [{fmt(lo, digits, True)}, {fmt(hi, digits, True)}]"


def _cells(claim: dict, results: dict) -> list[tuple[str, int]]:
    tasks, sizes = tasks_and_sizes(results)
    named = [(c.split()[0], int(c.split()[1])) for c in claim["cells"]]
    return named or [(t, s) for t in tasks for s in sizes]


class _Evaluator:
    """Rows of one reading and cell pair (``pair``: the variants of the two cells compared)."""

    def __init__(self, results: dict, reading: str, pair: tuple[dict, dict]) -> None:
        self.results, self.reading, self.pair = results, reading, pair
        self.alpha = load_claims()["alpha"]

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
        metric = claim["metric"].replace("{reading}", self.reading)
        margin = claim.get("margin") if claim["rule"] in ("no-diff", "most-equivalent") else None
        out = []
        for task, size in cells:
            for s in claim.get("slices", [None]):
                key = metric.replace("{slice}", str(s)) if s else metric
                label = f"{task} {size}" + (f" s{s}" if s else "")
                item = self.item(task, size, key, label, margin, claim.get("relative", False))
                if item is not None:
                    out.append(item)
        return out


def _holm_in_place(items: list[dict], p_key: str, out_key: str, id_key: str, done: dict) -> int:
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
    return sum(v._finite(p) for p in unique.values())


def _adjust(claims: list[dict], gathered: dict[str, list[dict]]) -> dict[str, int]:
    """Holm over the tests that decide the tallied claims (a test named by several rows
    counted once), then over the tests only the other rows name; returns the family sizes."""
    sizes = {}
    for name, rules, p_key, out_key, id_key in (("difference", P_RULES, "p", "p_holm", "key"),
                                                ("equivalence", TOST_RULES, "equivalence_p", "equivalence_p_holm",
                                                 "equivalence_key")):
        done: dict = {}
        for tallied in (True, False):
            items = [i for c in claims if c["rule"] in rules and c["tally"] == tallied for i in gathered[c["id"]]]
            sizes[f"{name} {'tallied' if tallied else 'other'}"] = _holm_in_place(items, p_key, out_key, id_key, done)
    return sizes


def holm_families(results: dict, reading: str = "observer", pair: tuple[dict, dict] = ({}, {})) -> dict[str, int]:
    """The sizes of the Holm families of :func:`evaluate_claims` (difference and equivalence
    tests, of the tallied claims and of the others)."""
    ev = _Evaluator(results, reading, pair)
    claims = load_claims()["claims"]
    return _adjust(claims, _gather(ev, claims))


def _gather(ev: "_Evaluator", claims: list[dict]) -> dict[str, list[dict]]:
    return {c["id"]: ev.items(c, [cell for cell in _cells(c, ev.results) if find_comparison(ev.results, *ev.ids(*cell))])
            for c in claims}


def evaluate_claims(results: dict, reading: str = "observer", pair: tuple[dict, dict] = ({}, {})) -> list[ClaimRow]:
    """Every claim of ``claims.json`` decided on ``results``.

    ``reading`` is the legibility score of the legibility claims (``"observer"``,
    ``"target"`` or ``"agent"``); ``pair`` the variants of the modified and the
    original cells compared (``({}, {})``: the paper's design). With another
    reading only the legibility claims are returned.
    """
    if reading not in ("observer", "target", "agent"):
        raise ValueError(f"reading: expected 'observer', 'target' or 'agent', got {reading!r}")
    ev = _Evaluator(results, reading, pair)
    claims = load_claims()["claims"]
    gathered = _gather(ev, claims)
    _adjust(claims, gathered)
    if reading != "observer":  # only the legibility claims change with the reading
        claims = [c for c in claims if "{reading}" in c["metric"]]
    return [_decide(ev, claim, gathered[claim["id"]]) for claim in claims]


def _row(claim: dict, ours: str, verdict: str, items: list[dict]) -> ClaimRow:
    """The row; p-values are shown where the rule reads them."""
    eq = [f"{i['label']}: p {fmt_p(i.get('equivalence_p'))} (Holm {fmt_p(i.get('equivalence_p_holm'))}), "
          f"margin {fmt(i['margin'], 3)}" for i in items if "equivalence_p" in i]
    shown = items if claim["rule"] in P_RULES else []
    return ClaimRow(claim["id"], claim["section"], claim["group"], claim["claim"], claim["paper"], ours, verdict,
                    claim["rule"], "; ".join(fmt_p(i.get("p")) for i in shown),
                    "; ".join(fmt_p(i.get("p_holm")) for i in shown), "; ".join(eq), claim["tally"],
                    claim.get("sensitivity", ""), items)


def _by_cell(items: list[dict]) -> dict[tuple[str, int], dict]:
    return {(i["label"].split()[0], int(i["label"].split()[1])): i for i in items}


def _decide(ev: _Evaluator, claim: dict, items: list[dict]) -> ClaimRow:
    rule, alpha, relative = claim["rule"], ev.alpha, claim.get("relative", False)
    results = ev.results
    shown_relative = relative or claim["metric"] == FOUND
    text = "; ".join(f"{i['label']}: {fmt_effect(i, 2 if 'reward' in i['key'][2] else 3, shown_relative)}"
                     + (f" (median {fmt(i['medians'][0], 0)} vs {fmt(i['medians'][1], 0)})" if 'medians' in i else "")
                     for i in items)
    if not items and rule not in ("margins", "memory"):
        return _row(claim, "not run", v.NOT_RUN, [])
    if rule == "no-diff":
        return _row(claim, text, v.no_difference(items, alpha, relative), items)
    if rule == "direction":
        return _row(claim, text, v.direction(items, claim["sign"], alpha), items)
    if rule == "magnitude":
        return _row(claim, text, v.magnitude(items, claim["value"], claim["margin"], alpha, relative), items)
    if rule == "largest":
        task, size = claim["cells"][0].split()
        everything = ev.items({**claim, "cells": []}, _cells({**claim, "cells": []}, results))
        verdict, best = v.largest(list(_by_cell(everything).items()), (task, int(size)))
        best_item = _by_cell(everything).get(best, {})
        ours = f"largest |mod - orig|: {best[0]} {best[1]} {fmt_effect(best_item)}; claimed: {text}"
        return _row(claim, ours, verdict, items)
    if rule == "smaller-than":
        everything = _by_cell(ev.items({**claim, "cells": []}, _cells({**claim, "cells": []}, results)))
        flags, parts = [], []
        for task, size in _by_cell(items):
            other = everything.get((claim["than"], size))
            if other:
                mine = everything[(task, size)]["difference"]
                flags.append(mine < other["difference"])
                parts.append(f"{size}: {task} {fmt(mine, 3, True)} vs {claim['than']} {fmt(other['difference'], 3, True)}")
        return _row(claim, "; ".join(parts) or "n/a", v.of_flags(flags), items)
    if rule in ("smallest-size", "best-size"):
        if claim["size"] not in tasks_and_sizes(results)[1]:
            return _row(claim, "not run", v.NOT_RUN, [])
        metrics = [claim["metric"]] if rule == "smallest-size" else \
            [f"{{reading}}/{m}" for m in LEGIBILITY_OBJECTIVES]
        flags, parts = [], []
        for metric in metrics:
            per_size: dict[int, list[float]] = {}
            for (task, size), i in _by_cell(ev.items({**claim, "metric": metric}, _cells(claim, results))).items():
                per_size.setdefault(size, []).append(i["difference"])
            means = {s: sum(d) / len(d) for s, d in per_size.items()}
            if not means:
                continue
            pick = (min if rule == "smallest-size" else max)(means, key=means.get)
            flags.append(pick == claim["size"])
            parts.append(metric.split("/")[-1].replace("_", " ") + ": " +
                         ", ".join(f"{s}: {fmt(m, 3, True)}" for s, m in means.items()))
        verdict = v.of_flags(flags)
        return _row(claim, "mean over tasks, " + "; ".join(parts), verdict, items)
    if rule == "margins":
        halves = []
        for task, size in _cells(claim, results):
            for algorithm, variant in zip(("modified", "original"), ev.pair):
                c = find_cell(results, task, size, algorithm, variant)
                if c:
                    lo, hi = c["metrics"][claim["metric"].replace("{reading}", ev.reading)]["ci95"]
                    if v._finite(lo) and v._finite(hi):
                        halves.append(((hi - lo) / 2, c["id"]))
        if not halves:
            return _row(claim, "n/a", v.NO_DATA, [])
        worst = max(halves)
        within = sum(h <= claim["margin"] for h, _ in halves)
        return _row(claim, f"largest half-width {fmt(worst[0])} ({worst[1]}); {within} of {len(halves)} within "
                    f"{claim['margin']}", v.of_flags([h <= claim["margin"] for h, _ in halves]), [])
    if rule == "both-objectives":
        cells = _cells({**claim, "cells": []}, results)
        # Holm over the two objectives' tests in every cell (a family of their own)
        a, b = (_by_cell(ev.items({**claim, "metric": f"{{reading}}/{m}"}, cells)) for m in LEGIBILITY_OBJECTIVES)
        _holm_in_place(list(a.values()) + list(b.values()), "p", "p_holm", "key", {})
        observed = {c for c in cells if c in a and c in b and all(
            v.significant(i, alpha) and i["difference"] > 0 for i in (a[c], b[c]))}
        expected = {(c.split()[0], int(c.split()[1])) for c in claim["cells"]} & set(cells)
        names = ", ".join(f"{t} {s}" for t, s in cells if (t, s) in observed) or "none"
        return _row(claim, f"both hold at: {names} (of {len(cells)} cells)", v.same_set(observed, expected), [])
    if rule == "most-direction":
        hits = [i for i in items if v.significant(i, alpha) and i["difference"] * claim["sign"] > 0]
        return _row(claim, f"significantly fewer episodes in {len(hits)} of {len(items)} cells",
                    v.most(len(hits), len(items)), items)
    if rule == "most-equivalent":
        cells = {}
        for i in items:
            cells.setdefault(i["label"].rsplit(" ", 1)[0], []).append(
                v._finite(i.get("equivalence_p_holm")) and i["equivalence_p_holm"] < alpha)
        same = sum(all(flags) for flags in cells.values())
        return _row(claim, f"every slice equivalent within {claim['margin']} in {same} of {len(cells)} cells",
                    v.most(same, len(cells)), [])
    if rule == "memory":
        ratios, parts = [], []
        _, sizes = tasks_and_sizes(results)
        for size in sizes:
            mod = next((c for c in results["cells"] if c["size"] == size and c["algorithm"] == "modified"), None)
            orig = next((c for c in results["cells"] if c["size"] == size and c["algorithm"] == "original"), None)
            if mod and orig and "state_bytes_per_run" in mod:
                ratios.append(mod["state_bytes_per_run"] / orig["state_bytes_per_run"])
                parts.append(f"{size}: {fmt(mod['state_bytes_per_run'], 0)} vs {fmt(orig['state_bytes_per_run'], 0)} "
                             f"bytes ({fmt(ratios[-1], 2)}x)")
        return _row(claim, "; ".join(parts) or "n/a", v.ratio_at_least(ratios, claim["value"]), [])
    raise ValueError(f"rule: expected one of {', '.join(v.RULES)}, got {rule!r}")
