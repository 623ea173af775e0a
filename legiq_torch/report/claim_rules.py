"""How each rule of ``claims.json`` decides a claim: one function per rule
(:data:`RULE_DECIDERS`), each giving the claim's row with its text (our numbers)
and the verdict of :mod:`legiq_torch.report.verdicts`.

A rule function takes the :class:`~legiq_torch.report.claim_items.Evaluation`
(the results, the reading, the cell pair), the claim and its items
(Holm-adjusted); most rules decide on the items, some (``largest``,
``smaller-than``, ...) read the claim's metric in every cell run.

Examples:
    >>> sorted(RULE_DECIDERS) == sorted(v.RULES)
    True
"""

from __future__ import annotations

from typing import Callable

from legiq_torch.core.tables import needed_state_bytes
from legiq_torch.core.tasks import layout_task
from legiq_torch.report import verdicts as v
from legiq_torch.report.claim_items import (
    LEGIBILITY_OBJECTIVES,
    ClaimRow,
    Evaluation,
    by_cell,
    claim_cells,
    claim_row,
    every_cell,
    holm_in_place,
)
from legiq_torch.report.formatting import fmt, fmt_effect
from legiq_torch.report.rule_sets import claim_margin
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import cell_id, find_cell, tasks_and_sizes
from legiq_torch.results.statistics import one_sample

# The rules decided from the results' cells, not from the claim's items (a claim without items still has a row).
RULES_WITHOUT_ITEMS = ("margins", "memory", "trend")


def _effects(claim: dict, items: list[dict]) -> str:
    """Each item's difference with its interval (relative for relative claims and the episode all goals found)."""
    relative = claim.get("relative", False) or claim["metric"] == FOUND
    return "; ".join(f"{i['label']}: {fmt_effect(i, 2 if 'reward' in i['key'][2] else 3, relative)}"
                     + (f" (median {fmt(i['medians'][0], 0)} vs {fmt(i['medians'][1], 0)})" if 'medians' in i else "")
                     for i in items)


def no_diff(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``no-diff``: agrees when every item is equivalent (Holm-adjusted equivalence test, relative if the
    claim says so), by :func:`~legiq_torch.report.verdicts.no_difference`."""
    return claim_row(claim, _effects(claim, items),
                     v.no_difference(items, ev.alpha, claim.get("relative", False)), items)


def direction(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``direction``: agrees when every item differs significantly with the claim's ``sign`` (+1 higher, -1 lower)."""
    return claim_row(claim, _effects(claim, items), v.direction(items, claim["sign"], ev.alpha), items)


def magnitude(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``magnitude``: agrees when the item's difference and its interval's half-width are within the
    claim's ``margin`` of its ``value`` (:func:`~legiq_torch.report.verdicts.magnitude`)."""
    verdict = v.magnitude(items, claim["value"], claim["margin"], ev.alpha, claim.get("relative", False))
    return claim_row(claim, _effects(claim, items), verdict, items)


def largest(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``largest``: the claim's cell has the largest ``sign * (mod - orig)`` (``|mod - orig|`` without a
    ``sign``) of the metric over every cell run."""
    task, size = claim["cells"][0].split()
    everything = by_cell(ev.everywhere(claim))
    sign = claim.get("sign", 0)
    verdict, best = v.largest(list(everything.items()), (task, int(size)), sign)
    ours = (f"largest {'mod - orig' if sign > 0 else 'orig - mod' if sign else '|mod - orig|'}: {best[0]} {best[1]} "
            f"{fmt_effect(everything.get(best, {}))}; "
            f"claimed: {_effects(claim, items)}")
    return claim_row(claim, ours, verdict, items)


def smaller_than(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``smaller-than``: at each size, the claim's task's difference is below that of the task ``than``."""
    everything = by_cell(ev.everywhere(claim))
    flags, parts = [], []
    for task, size in by_cell(items):
        other = everything.get((claim["than"], size))
        if other:
            mine = everything[(task, size)]["difference"]
            flags.append(mine < other["difference"])
            parts.append(f"{size}: {task} {fmt(mine, 3, True)} vs {claim['than']} {fmt(other['difference'], 3, True)}")
    return claim_row(claim, "; ".join(parts) or "n/a", v.of_flags(flags), items)


def _size_pick(ev: Evaluation, claim: dict, items: list[dict], metrics: list[str], pick: Callable) -> ClaimRow:
    """Whether the size that ``pick`` (``min`` or ``max``) chooses by the mean over tasks of each metric's
    mod - orig is the claimed size."""
    if claim["size"] not in tasks_and_sizes(ev.results)[1]:
        return claim_row(claim, "not run", v.NOT_RUN, [])
    flags, parts = [], []
    for metric in metrics:
        per_size: dict[int, list[float]] = {}
        for (task, size), i in by_cell(ev.items({**claim, "metric": metric}, claim_cells(claim, ev.results))).items():
            per_size.setdefault(size, []).append(i["difference"])
        means = {s: sum(d) / len(d) for s, d in per_size.items()}
        if not means:
            continue
        flags.append(pick(means, key=means.get) == claim["size"])
        parts.append(metric.split("/")[-1].replace("_", " ") + ": " +
                     ", ".join(f"{s}: {fmt(m, 3, True)}" for s, m in means.items()))
    return claim_row(claim, "mean over tasks, " + "; ".join(parts), v.of_flags(flags), items)


def smallest_size(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``smallest-size``: the claim's ``size`` has the smallest mean over tasks of the metric's difference."""
    return _size_pick(ev, claim, items, [claim["metric"]], min)


def best_size(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``best-size``: the claim's ``size`` has the largest mean over tasks of each legibility objective's difference."""
    return _size_pick(ev, claim, items, [f"{{reading}}/{m}" for m in LEGIBILITY_OBJECTIVES], max)


def margins(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``margins``: every cell's 95% interval of the metric has a half-width within the claim's ``margin``."""
    halves = []
    for task, size in claim_cells(claim, ev.results):
        for algorithm, variant in zip(("modified", "original"), ev.pair):
            summary = (find_cell(ev.results, task, size, algorithm, variant) or {}).get("metrics", {}).get(
                claim["metric"].replace("{reading}", ev.reading))
            if summary:
                lo, hi = summary["ci95"]
                if v.finite(lo) and v.finite(hi):
                    halves.append(((hi - lo) / 2, cell_id(task, size, algorithm, variant)))
    if not halves:
        return claim_row(claim, "n/a", v.NO_DATA, [])
    worst = max(halves)
    within = sum(h <= claim["margin"] for h, _ in halves)
    return claim_row(claim, f"largest half-width {fmt(worst[0])} ({worst[1]}); {within} of {len(halves)} within "
                     f"{claim['margin']}", v.of_flags([h <= claim["margin"] for h, _ in halves]), [])


def both_objectives(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``both-objectives``: the cells where both legibility objectives are significantly higher
    (Holm over the two in every cell) are the claim's cells."""
    cells = every_cell(ev.results)
    # Holm over the two objectives' tests in every cell (a family of their own)
    a, b = (by_cell(ev.items({**claim, "metric": f"{{reading}}/{m}"}, cells)) for m in LEGIBILITY_OBJECTIVES)
    holm_in_place(list(a.values()) + list(b.values()), "p", "p_holm", "key", {})
    observed = {c for c in cells if c in a and c in b and all(
        v.significant(i, ev.alpha) and i["difference"] > 0 for i in (a[c], b[c]))}
    expected = {(c.split()[0], int(c.split()[1])) for c in claim["cells"]} & set(cells)
    names = ", ".join(f"{t} {s}" for t, s in cells if (t, s) in observed) or "none"
    return claim_row(claim, f"both hold at: {names} (of {len(cells)} cells)", v.same_set(observed, expected), [])


def most_direction(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``most-direction``: more than half of the items differ significantly with the claim's ``sign``."""
    hits = [i for i in items if v.significant(i, ev.alpha) and i["difference"] * claim["sign"] > 0]
    return claim_row(claim, f"significantly fewer episodes in {len(hits)} of {len(items)} cells",
                     v.most(len(hits), len(items)), items)


def most_equivalent(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``most-equivalent``: in more than half of the cells every slice is equivalent within the
    claim's ``margin`` (Holm-adjusted equivalence tests)."""
    cells = {}
    for i in items:
        cells.setdefault(i["label"].rsplit(" ", 1)[0], []).append(
            v.finite(i.get("equivalence_p_holm")) and i["equivalence_p_holm"] < ev.alpha)
    same = sum(all(flags) for flags in cells.values())
    margin = fmt(claim_margin(claim, ev.rules), 3)
    return claim_row(claim, f"every slice equivalent within {margin} in {same} of {len(cells)} cells",
                     v.most(same, len(cells)), [])


def memory(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``memory``: at each size the bytes per run the modified algorithm needs are at least ``value``
    times those of plain Q-learning, each counted from the shapes and dtypes of the tables it needs
    (:func:`~legiq_torch.core.tables.needed_state_bytes`); the harness's state per run (both carry
    every table) is shown beside."""
    ratios, parts = [], []
    for size in tasks_and_sizes(ev.results)[1]:
        mod, orig = (next((c for c in ev.results["cells"] if c["size"] == size and c["algorithm"] == a
                           and c["role"] == "main"), None) for a in ("modified", "original"))
        if not (mod and orig):
            continue
        goals = layout_task(mod["task"], size).num_goals
        need_mod, need_orig = (needed_state_bytes(c["algorithm"], size * size, goals, c["config"]["dtype"])
                               for c in (mod, orig))
        ratios.append(need_mod / need_orig)
        parts.append(f"{size}: {need_mod} vs {need_orig} bytes ({fmt(ratios[-1], 2)}x); harness "
                     f"{fmt(mod.get('state_bytes_per_run'), 0)} vs {fmt(orig.get('state_bytes_per_run'), 0)}")
    return claim_row(claim, "; ".join(parts) or "n/a", v.ratio_at_least(ratios, claim["value"]), [])


def trend(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """Rule ``trend``: in every cell the modified's per-run trend of the metric (one value per run, e.g.
    ``exploit_legibility_trend``) has the claim's ``sign``: a one-sample t-test of the runs' trends
    against 0 (:func:`~legiq_torch.results.statistics.one_sample`), Holm over the claim's cells, decided
    as the rule ``direction`` decides."""
    found = []
    for task, size in claim_cells(claim, ev.results):
        cell = find_cell(ev.results, task, size, "modified", ev.pair[0])
        values = (cell or {}).get("values", {}).get(claim["metric"])
        if values is not None:
            found.append({**one_sample(values), "label": f"{task} {size}",
                          "key": (cell["id"], "against 0", claim["metric"])})
    if not found:
        return claim_row(claim, "n/a (no per-run trend in these results)", v.NO_DATA, [])
    holm_in_place(found, "p", "p_holm", "key", {})
    return claim_row(claim, _effects(claim, found), v.direction(found, claim["sign"], ev.alpha), found)


# Each rule name of claims.json and the function that decides a claim by it.
RULE_DECIDERS: dict[str, Callable[[Evaluation, dict, list[dict]], ClaimRow]] = {
    "no-diff": no_diff,
    "direction": direction,
    "magnitude": magnitude,
    "largest": largest,
    "smaller-than": smaller_than,
    "smallest-size": smallest_size,
    "best-size": best_size,
    "margins": margins,
    "both-objectives": both_objectives,
    "most-direction": most_direction,
    "most-equivalent": most_equivalent,
    "memory": memory,
    "trend": trend,
}


def decide(ev: Evaluation, claim: dict, items: list[dict]) -> ClaimRow:
    """The row of ``claim`` decided by its rule (*not run* where it has no items and its rule needs them)."""
    if claim["rule"] not in RULE_DECIDERS:
        raise ValueError(f"rule of claim {claim['id']}: expected one of {', '.join(RULE_DECIDERS)}, "
                         f"got {claim['rule']!r}")
    if not items and claim["rule"] not in RULES_WITHOUT_ITEMS:
        return claim_row(claim, "not run", v.NOT_RUN, [])
    return RULE_DECIDERS[claim["rule"]](ev, claim, items)
