"""The verdict rules: how a claim of the paper is decided from our comparisons.

A rule sees *items*, one per comparison the claim names (a cell, or a reward
slice of a cell): the difference modified - original with its 95% interval
(``difference``, ``ci95``, or ``relative``, ``relative_ci95`` for relative
claims), its Holm-adjusted p-value ``p_holm`` and, for "no difference"
claims, the Holm-adjusted TOST p-value ``equivalence_p_holm``. Significance
is ``p_holm < alpha``. The verdicts:

* ``agrees``; ``partly`` (some items agree); ``does not agree``;
* ``opposite``: a significant effect against the paper's direction;
* ``equivalent`` is never a verdict: a "no difference" claim *agrees* when
  its items are shown equivalent within the margin (TOST), whatever their
  significance;
* ``underpowered``: the data can tell neither way (not significant and not
  equivalent, or an interval too wide to check the paper's value).

:data:`RULES` holds each rule's text as printed under the report's claim table.

Examples:
    >>> item = {"difference": 0.40, "ci95": [0.35, 0.45], "p_holm": 0.001}
    >>> magnitude([item], value=0.4, margin=0.1)
    'agrees'
    >>> no_difference([{**item, "equivalence_p_holm": 0.6}])
    'does not agree'
"""

from __future__ import annotations

import math
from typing import Sequence

AGREES, PARTLY, DISAGREES, OPPOSITE, UNDERPOWERED = "agrees", "partly", "does not agree", "opposite", "underpowered"
NOT_RUN, NO_DATA = "not run", "no data"
VERDICTS = (AGREES, PARTLY, DISAGREES, OPPOSITE, UNDERPOWERED, NOT_RUN, NO_DATA)

RULES = {
    "no-diff": "**no-diff** (\"no significant difference\"): each item is *equivalent* if the TOST of |mod - orig| < "
    "margin has Holm p < alpha, *different* if the difference has Holm p < alpha and is not equivalent, *undecided* "
    "otherwise. *agrees*: all equivalent; *does not agree*: all different; *underpowered*: none different but some "
    "undecided; *partly* otherwise.",
    "direction": "**direction** (\"significantly higher / lower\"): each item is *with* the paper if Holm p < alpha "
    "with the claimed sign, *against* if Holm p < alpha with the other sign, *not significant* otherwise. *agrees*: "
    "all with; *opposite*: some against and none with; *does not agree*: none significant; *partly* otherwise.",
    "magnitude": "**magnitude** (\"about v, margin m\"): *agrees* if our mean is within m of v and our 95% interval "
    "half-width is at most m (precise enough to tell); *underpowered* if the interval holds v but is wider than that; "
    "*partly* if significant (Holm) with the paper's sign but farther than m from v; *opposite* if significant with "
    "the other sign; *does not agree* otherwise. Relative claims read the ratio of restricted means minus 1 "
    "(delta-method interval).",
    "largest": "**largest**: the item with the largest mean mod - orig in the claimed direction (|mod - orig| where "
    "the claim names none) over the cells run; *agrees* if it is the claimed cell, *partly* if its task or its size "
    "matches, *does not agree* otherwise or if no cell differs in the claimed direction.",
    "smallest-size": "**smallest-size**: the size whose mod - orig, averaged over the tasks, is lowest; *agrees* if "
    "it is the claimed size, *does not agree* otherwise.",
    "best-size": "**best-size**: for each legibility objective (both - one, exploit - explore) the size with the "
    "largest mod - orig averaged over the tasks; *agrees* if the claimed size for both, *partly* for one.",
    "margins": "**margins**: each algorithm's 95% half-width in every cell run; *agrees* if all are within the "
    "margin, *does not agree* if none, *partly* otherwise.",
    "smaller-than": "**smaller-than**: at each size, between's mean mod - orig below classic's; *agrees* for all "
    "sizes, *does not agree* for none, *partly* otherwise.",
    "both-objectives": "**both-objectives**: the cells where both mod - orig differences are significant (Holm over "
    "these 2 x cells tests) and "
    "positive equal the claimed cells: *agrees*; overlap: *partly*; none of the claimed: *does not agree*.",
    "most-direction": "**most-direction**: *agrees* if more than half the cells are significant (Holm) with the "
    "claimed sign, *partly* if at least one, *does not agree* if none.",
    "most-equivalent": "**most-equivalent**: a cell is *not much different* if every reward slice is equivalent "
    "within the margin (TOST, Holm); *agrees* in more than half the cells, *partly* in at least one.",
    "trend": "**trend**: in every cell the modified's runs' trend over the learning phase (the least-squares slope "
    "of the per-episode mean on the episode's place in the phase, 0 to 1: the fitted change from the first episode "
    "to the last) is tested against 0 (one-sample t, Holm over the claim's cells) and decided as *direction*.",
    "memory": "**memory**: the ratio of the bytes per run each algorithm needs, modified / plain Q-learning, at each "
    "size, counted from the shapes and dtypes of the tables each needs (plain Q-learning: its Q-table and the cell, "
    "step and episode counters; the modified: its per-goal Q-tables, F, D, the known goals, the target and the "
    "visit clocks); *agrees* if at least v at every size, *partly* if above 1 but below v somewhere, *does not "
    "agree* if at most 1 somewhere.",
}


def finite(x) -> bool:
    """A real number (not a bool) that is neither NaN nor infinite.

    Examples:
        >>> finite(0.5), finite(math.nan), finite(True), finite(None)
        (True, False, False, False)
    """
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _effect(item: dict, relative: bool = False) -> tuple[float, float, float]:
    if relative:
        lo, hi = item.get("relative_ci95", [math.nan, math.nan])
        return item.get("relative", math.nan), lo, hi
    lo, hi = item.get("ci95", [math.nan, math.nan])
    return item.get("difference", math.nan), lo, hi


def _usable(items: Sequence[dict], relative: bool = False) -> list[dict]:
    return [i for i in items if i and finite(_effect(i, relative)[0])]


def significant(item: dict, alpha: float = 0.05) -> bool:
    """Holm p below ``alpha``."""
    p = item.get("p_holm", math.nan)
    return finite(p) and p < alpha


def of_flags(flags: Sequence[bool]) -> str:
    """``agrees`` if every flag holds, ``does not agree`` if none, ``partly`` otherwise (``no data`` if empty)."""
    flags = list(flags)
    if not flags:
        return NO_DATA
    return AGREES if all(flags) else DISAGREES if not any(flags) else PARTLY


def no_difference(items: Sequence[dict], alpha: float = 0.05, relative: bool = False) -> str:
    """Rule ``no-diff``."""
    items = _usable(items, relative)
    if not items:
        return NO_DATA
    states = []
    for i in items:
        p_eq = i.get("equivalence_p_holm", math.nan)
        if finite(p_eq) and p_eq < alpha:
            states.append("equivalent")
        elif significant(i, alpha):
            states.append("different")
        else:
            states.append("undecided")
    if all(s == "equivalent" for s in states):
        return AGREES
    if all(s == "different" for s in states):
        return DISAGREES
    if "different" not in states:
        return UNDERPOWERED
    return PARTLY


def direction(items: Sequence[dict], sign: int, alpha: float = 0.05) -> str:
    """Rule ``direction``: the claimed effect has sign ``sign`` (+1 higher, -1 lower)."""
    items = _usable(items)
    if not items:
        return NO_DATA
    with_paper = [significant(i, alpha) and i["difference"] * sign > 0 for i in items]
    against = [significant(i, alpha) and i["difference"] * sign < 0 for i in items]
    if all(with_paper):
        return AGREES
    if any(against) and not any(with_paper):
        return OPPOSITE
    if not any(with_paper):
        return DISAGREES
    return PARTLY


def magnitude(items: Sequence[dict], value: float, margin: float, alpha: float = 0.05, relative: bool = False) -> str:
    """Rule ``magnitude`` on one item."""
    items = _usable(items, relative)
    if not items:
        return NO_DATA
    item = items[0]
    mean, lo, hi = _effect(item, relative)
    half = (hi - lo) / 2 if finite(lo) and finite(hi) else math.inf
    if abs(mean - value) <= margin + 1e-12 and half <= margin + 1e-12:
        return AGREES
    if finite(lo) and lo <= value <= hi:
        return UNDERPOWERED
    if significant(item, alpha):
        return PARTLY if mean * value > 0 else OPPOSITE
    return DISAGREES


def largest(items: Sequence[tuple[tuple[str, int], dict]], claimed: tuple[str, int],
            sign: int = 0) -> tuple[str, tuple[str, int]]:
    """Rule ``largest`` over ``((task, size), item)`` pairs; returns the verdict and the largest cell.

    ``sign`` 0 ranks ``|difference|``; +1 (-1) the difference in the claimed direction, ``sign *
    difference``, and a largest one that is not in that direction (every cell against it) does not agree.

    Examples:
        >>> pairs = [(("classic", 9), {"difference": -0.3}), (("behind", 3), {"difference": 0.1})]
        >>> largest(pairs, ("classic", 9)), largest(pairs, ("classic", 9), sign=1)
        (('agrees', ('classic', 9)), ('does not agree', ('behind', 3)))
    """
    scored = [(sign * i["difference"] if sign else abs(i["difference"]), cell) for cell, i in items
              if i and finite(i.get("difference"))]
    if not scored:
        return NO_DATA, ("", 0)
    top, best = max(scored)
    if sign and top <= 0:
        return DISAGREES, best
    if best == claimed:
        return AGREES, best
    return (PARTLY if best[0] == claimed[0] or best[1] == claimed[1] else DISAGREES), best


def most(count: int, total: int) -> str:
    """``agrees`` if ``count`` is more than half of ``total``, ``partly`` if at least one."""
    if total == 0:
        return NO_DATA
    return AGREES if count * 2 > total else PARTLY if count else DISAGREES


def same_set(observed: set, expected: set) -> str:
    """Rule ``both-objectives``."""
    if observed == expected:
        return AGREES
    return PARTLY if observed & expected else DISAGREES


def ratio_at_least(ratios: Sequence[float], value: float) -> str:
    """Rule ``memory``."""
    ratios = [r for r in ratios if finite(r)]
    if not ratios:
        return NO_DATA
    if all(r >= value for r in ratios):
        return AGREES
    return DISAGREES if any(r <= 1.0 for r in ratios) else PARTLY


def stability(verdicts: Sequence[str]) -> tuple[str, float]:
    """The most frequent verdict over replicates (ties: the first seen) and how often it holds."""
    if not verdicts:
        return NO_DATA, math.nan
    counts = {v: verdicts.count(v) for v in dict.fromkeys(verdicts)}
    mode = max(counts, key=counts.get)
    return mode, counts[mode] / len(verdicts)
