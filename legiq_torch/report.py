"""The generated report ``REPORT.md``: what was run, the paper's claims next to
ours, the figures, every number and the ablation, all from a ``results.json``
document.

Every claim of the paper's section VI (and the discussion's summary) is one
:class:`ClaimRow`, decided by an explicit rule (:data:`RULES`, printed under
the claim table) applied to the Welch comparisons of the results:

* :func:`verdict_no_difference` for "no significant difference" claims;
* :func:`verdict_direction` for "significantly better / worse" claims;
* :func:`verdict_magnitude` for "about +0.4" claims;
* :func:`verdict_all` for claims over several items (e.g. margins, "less than").

No result number is written in this module: the text around the numbers is
templates, the numbers come from the results. The same results give the same
report, byte for byte.

Examples:
    >>> w = {"difference": 0.4, "ci95": [0.3, 0.5], "excludes_zero": True}
    >>> verdict_magnitude(w, 0.4, margin=0.1)
    'agrees'
    >>> verdict_no_difference([{"difference": 0.15, "ci95": [0.1, 0.2], "excludes_zero": True}])
    'does not agree'
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

from .plots import FIGURE_NAMES, cell, comparison, reward_figure_name, tasks_and_sizes

AGREES, PARTLY, DISAGREES, NOT_RUN, NO_DATA = "agrees", "partly", "does not agree", "not run", "no data"
LEGIBILITY_METRICS = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility", "mean_step_legibility")
METRIC_SHORT = {
    "exploit_legibility_both_minus_one": "exploit legibility, both - one goal",
    "exploit_minus_explore_legibility": "exploit - explore legibility",
    "mean_step_legibility": "mean legibility per step",
    "episode_all_goals_found": "episode all goals found",
    "final_reward": "reward, last 20%",
}
PAPER_SIZES = (3, 5, 9)

# The rules, as printed under the claim table.
RULES = {
    "no-diff": "**no-diff**: over the comparisons the claim names (task x size, or reward slices), "
    "*agrees* if no Welch 95% interval of mod - orig excludes 0, *does not agree* if every one does, *partly* otherwise.",
    "direction": "**direction**: *agrees* if every named comparison excludes 0 with the claimed sign, "
    "*does not agree* if none does, *partly* otherwise.",
    "magnitude": "**magnitude**: *agrees* if the paper's value lies inside our 95% interval of mod - orig, or our mean "
    "is within the paper's stated margin of it; *partly* if not, but our interval excludes 0 with the paper's sign; "
    "*does not agree* otherwise. For episode-all-goals-found the value is relative to the original's mean "
    "(difference / mean(original), the interval scaled the same way).",
    "argmax": "**argmax**: the largest mean mod - orig over the cells run; *agrees* if it is the claimed task and size, "
    "*partly* if only one of them matches, *does not agree* otherwise.",
    "argmin": "**argmin**: the size whose mod - orig, averaged over the tasks run, is lowest; *agrees* if it is the "
    "claimed size, *does not agree* otherwise.",
    "all": "**all**: the claimed property checked item by item (named in the row); *agrees* if it holds for all, "
    "*does not agree* if for none, *partly* otherwise.",
    "most": "**most**: *agrees* if the property holds in more than half of the cells run, *partly* if in at least one, "
    "*does not agree* if in none.",
    "set": "**set**: the cells where the property holds equal the claimed cells (among the cells run): *agrees*; "
    "they overlap: *partly*; no claimed cell has it: *does not agree*.",
}
RULE_FOOTNOTE = (
    "A claim whose task or size is not in these results is *not run*; one whose comparisons are all NaN "
    "(too few runs with a value) is *no data*. A claim over several cells is decided on the cells that were run "
    "(the row names any that were not). `*` marks a Welch interval that excludes 0."
)


# -- formatting ----------------------------------------------------------------------


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def fmt(x, digits: int = 3, signed: bool = False) -> str:
    """``x`` with ``digits`` decimals (``+`` kept when ``signed``); ``n/a`` for NaN/None."""
    if not _finite(x):
        return "n/a"
    if abs(x) >= 1e4:  # the agent's score is unbounded (see the report's notes)
        return f"{x:+.2e}" if signed else f"{x:.2e}"
    text = f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"
    if text in ("-0." + "0" * digits, "+0." + "0" * digits) or text == "-0":
        text = ("+" if signed else "") + text[1:]
    return text


def fmt_ci(ci: Sequence[float], digits: int = 3, signed: bool = False) -> str:
    return f"[{fmt(ci[0], digits, signed)}, {fmt(ci[1], digits, signed)}]"


def fmt_summary(summary: dict | None, digits: int = 3) -> str:
    """``mean [lo, hi]`` of a ``mean_ci`` summary."""
    if not summary:
        return "n/a"
    return f"{fmt(summary['mean'], digits)} {fmt_ci(summary['ci95'], digits)}"


def fmt_diff(w: dict | None, digits: int = 3, relative: bool = False) -> str:
    """``+d [lo, hi]*`` of a Welch comparison (``*``: excludes 0); percentages when ``relative``."""
    if not w:
        return "n/a"
    if relative:
        m, (lo, hi) = w.get("relative", math.nan), w.get("relative_ci95", [math.nan, math.nan])
        if not _finite(m):
            return "n/a"
        text = f"{fmt(100 * m, 0, True)}% [{fmt(100 * lo, 0, True)}%, {fmt(100 * hi, 0, True)}%]"
    else:
        if not _finite(w.get("difference")):
            return "n/a"
        text = f"{fmt(w['difference'], digits, True)} {fmt_ci(w['ci95'], digits, True)}"
    return text + ("*" if w.get("excludes_zero") else "")


def _star(w: dict | None) -> str:
    return "*" if w and w.get("excludes_zero") else ""


def _cells_text(items: Sequence[tuple[str, dict]], relative: bool = False, digits: int = 3) -> str:
    return "; ".join(f"{label}: {fmt_diff(w, digits, relative)}" for label, w in items)


# -- the rules --------------------------------------------------------------------------


def _value(w: dict, relative: bool = False) -> tuple[float, float, float]:
    if relative:
        lo, hi = w.get("relative_ci95", [math.nan, math.nan])
        return w.get("relative", math.nan), lo, hi
    lo, hi = w.get("ci95", [math.nan, math.nan])
    return w.get("difference", math.nan), lo, hi


def _usable(comps: Iterable[dict | None]) -> list[dict]:
    return [w for w in comps if w and _finite(w.get("difference"))]


def verdict_all(flags: Sequence[bool]) -> str:
    """``agrees`` if every flag holds, ``does not agree`` if none, ``partly`` otherwise (``no data`` if empty)."""
    flags = list(flags)
    if not flags:
        return NO_DATA
    if all(flags):
        return AGREES
    if not any(flags):
        return DISAGREES
    return PARTLY


def verdict_no_difference(comparisons: Sequence[dict | None]) -> str:
    """A "no significant difference" claim over Welch comparisons (rule ``no-diff``)."""
    usable = _usable(comparisons)
    if not usable:
        return NO_DATA
    return verdict_all([not w.get("excludes_zero", False) for w in usable])


def verdict_direction(comparisons: Sequence[dict | None], sign: int) -> str:
    """A "significantly higher (``sign=+1``) / lower (``-1``)" claim (rule ``direction``)."""
    usable = _usable(comparisons)
    if not usable:
        return NO_DATA
    return verdict_all([bool(w.get("excludes_zero")) and (w["difference"] * sign > 0) for w in usable])


def verdict_magnitude(comparison: dict | None, value: float, margin: float, relative: bool = False) -> str:
    """An "about ``value`` (margin ``margin``)" claim on one Welch comparison (rule ``magnitude``)."""
    if not comparison:
        return NO_DATA
    m, lo, hi = _value(comparison, relative)
    if not _finite(m):
        return NO_DATA
    inside = _finite(lo) and _finite(hi) and lo <= value <= hi
    if inside or abs(m - value) <= margin + 1e-12:
        return AGREES
    if comparison.get("excludes_zero") and m * value > 0:
        return PARTLY
    return DISAGREES


# -- the claims -------------------------------------------------------------------------


@dataclass
class ClaimRow:
    """One claim of the paper, our number and the verdict."""

    id: str
    section: str
    claim: str
    paper: str
    ours: str
    verdict: str
    rule: str
    group: str
    cells: tuple = field(default_factory=tuple)


class _Claims:
    """Builds the claim rows of one results document for one legibility reading."""

    def __init__(self, results: dict, reading: str = "observer") -> None:
        self.results = results
        self.reading = reading
        self.tasks, self.sizes = tasks_and_sizes(results)
        self.rows: list[ClaimRow] = []

    # helpers
    def comp(self, task: str, size: int) -> dict | None:
        return comparison(self.results, task, size)

    def leg(self, task: str, size: int, metric: str) -> dict | None:
        c = self.comp(task, size)
        return c[self.reading][metric] if c else None

    def present(self, cells: Iterable[tuple[str, int]]) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
        cells = list(cells)
        run = [c for c in cells if self.comp(*c) is not None]
        return run, [c for c in cells if c not in run]

    def add(self, id, section, claim, paper, ours, verdict, rule, group, cells=(), missing=()) -> None:
        if missing and verdict != NOT_RUN:
            ours = f"{ours} (not run: {', '.join(f'{t} {s}' for t, s in missing)})"
        self.rows.append(ClaimRow(id, section, claim, paper, ours, verdict, rule, group, tuple(cells)))

    def not_run(self, id, section, claim, paper, rule, group, cells=()) -> None:
        self.rows.append(ClaimRow(id, section, claim, paper, "not run", NOT_RUN, rule, group, tuple(cells)))

    def no_diff_cells(self, id, section, claim, paper, group, cells, getter, labeler, relative=False) -> None:
        run, missing = self.present(cells)
        if not run:
            return self.not_run(id, section, claim, paper, "no-diff", group, cells)
        comps = [(labeler(c), getter(c)) for c in run]
        self.add(id, section, claim, paper, _cells_text(comps, relative), verdict_no_difference([w for _, w in comps]),
                 "no-diff", group, run, missing)

    def magnitude(self, id, section, claim, paper, group, task, size, getter, value, margin, relative=False,
                  digits=3) -> None:
        if self.comp(task, size) is None:
            return self.not_run(id, section, claim, paper, "magnitude", group, [(task, size)])
        w = getter((task, size))
        self.add(id, section, claim, paper, fmt_diff(w, digits, relative), verdict_magnitude(w, value, margin, relative),
                 "magnitude", group, [(task, size)])

    def direction_cells(self, id, section, claim, paper, group, cells, getter, labeler, sign, relative=False) -> None:
        run, missing = self.present(cells)
        if not run:
            return self.not_run(id, section, claim, paper, "direction", group, cells)
        comps = [(labeler(c), getter(c)) for c in run]
        self.add(id, section, claim, paper, _cells_text(comps, relative), verdict_direction([w for _, w in comps], sign),
                 "direction", group, run, missing)

    # the claims, in the paper's order
    def build(self) -> list[ClaimRow]:
        self.claims_a()
        self.claims_b()
        self.claims_c1()
        self.claims_c2()
        self.claims_d()
        return self.rows

    def claims_a(self) -> None:
        m = "exploit_legibility_both_minus_one"
        get = lambda c: self.leg(*c, m)  # noqa: E731
        label = lambda c: f"{c[0]} {c[1]}"  # noqa: E731
        self.no_diff_cells("A1", "VI.A", "Exploitation legibility (both - one goal): behind shows no significant "
                           "mod - orig difference at any size", "no significant difference (behind 3, 5, 9)", "A",
                           [("behind", s) for s in PAPER_SIZES], get, label)
        self.magnitude("A2", "VI.A", "Greatest mod - orig difference of exploitation legibility (both - one) is at "
                       "classic 9, about 0.4", "+0.4 (classic 9, mod - orig), margin <= 0.1", "A", "classic", 9, get,
                       0.4, 0.1)
        claim = "The largest mod - orig differences (both - one) are in the classic task and at size 9"
        paper = "largest in classic, and at size 9"
        if self.comp("classic", 9) is None:
            self.not_run("A3", "VI.A", claim, paper, "argmax", "A", [("classic", 9)])
        else:
            cells = [(t, s) for t in self.tasks for s in self.sizes if self.comp(t, s)]
            scored = [(get(c)["difference"], c) for c in cells if get(c) and _finite(get(c)["difference"])]
            if not scored:
                self.add("A3", "VI.A", claim, paper, "n/a", NO_DATA, "argmax", "A", cells)
            else:
                best_value, best = max(scored, key=lambda p: p[0])
                verdict = AGREES if best == ("classic", 9) else PARTLY if (best[0] == "classic" or best[1] == 9) \
                    else DISAGREES
                ours = f"largest: {best[0]} {best[1]} {fmt_diff(get(best))}; classic 9: {fmt_diff(get(('classic', 9)))}"
                self.add("A3", "VI.A", claim, paper, ours, verdict, "argmax", "A", cells)
        # margins of the Fig. 6 values (each algorithm's both - one)
        key = "metrics" if self.reading == "observer" else "agent_metrics"
        halves = []
        for t in self.tasks:
            for s in self.sizes:
                for a in ("original", "modified"):
                    c = cell(self.results, t, s, a)
                    if c:
                        summary = c[key][m]
                        lo, hi = summary["ci95"]
                        if _finite(lo) and _finite(hi):
                            halves.append(((hi - lo) / 2, f"{t} {s} {a}"))
        claim = "All values in Fig. 6 have a margin of error of at most 0.1"
        if not halves:
            self.add("A4", "VI.A", claim, "margin <= 0.1", "n/a", NO_DATA, "all", "A")
        else:
            worst = max(halves, key=lambda h: h[0])
            within = sum(h[0] <= 0.1 for h in halves)
            ours = f"largest half-width {fmt(worst[0])} ({worst[1]}); {within} of {len(halves)} within 0.1"
            self.add("A4", "VI.A", claim, "margin <= 0.1", ours, verdict_all([h[0] <= 0.1 for h in halves]), "all", "A")

    def claims_b(self) -> None:
        primary = "exploit_minus_explore_legibility"
        alt = "mean_step_legibility"
        label = lambda c: f"{c[0]} {c[1]}"  # noqa: E731
        paper_values = {3: 0.12, 5: 0.13, 9: 0.33}
        for i, size in enumerate(PAPER_SIZES, start=1):
            self.magnitude(f"B{i}", "VI.B", f"Classic {size}: modified improves exploitation - exploration legibility "
                           f"(primary reading)", f"about +{paper_values[size]:.2f} (classic {size}), margin <= 0.03",
                           "B", "classic", size, lambda c: self.leg(*c, primary), paper_values[size], 0.03)
        for i, size in enumerate(PAPER_SIZES, start=1):
            self.magnitude(f"B{i}m", "VI.B", f"Classic {size}, alternative reading: mean legibility per step of the "
                           f"learning phase, mod - orig", f"about +{paper_values[size]:.2f} (classic {size}), "
                           f"margin <= 0.03", "B", "classic", size, lambda c: self.leg(*c, alt), paper_values[size], 0.03)
        get = lambda c: self.leg(*c, primary)  # noqa: E731
        self.direction_cells("B4", "VI.B", "Between: modified significantly improves exploitation - exploration "
                             "legibility", "improved (between)", "B", [("between", s) for s in PAPER_SIZES], get, label, +1)
        claim = "Between's improvement is smaller than classic's (same size)"
        paper = "between improved, but not as well as classic"
        pairs = [s for s in PAPER_SIZES if self.comp("between", s) and self.comp("classic", s)]
        if not pairs:
            self.not_run("B5", "VI.B", claim, paper, "all", "B", [("between", s) for s in PAPER_SIZES])
        else:
            flags, parts = [], []
            for s in pairs:
                b, c = get(("between", s)), get(("classic", s))
                if _finite(b["difference"]) and _finite(c["difference"]):
                    flags.append(b["difference"] < c["difference"])
                    parts.append(f"{s}: between {fmt(b['difference'], 3, True)} vs classic {fmt(c['difference'], 3, True)}")
            missing = [("between", s) for s in PAPER_SIZES if s not in pairs]
            self.add("B5", "VI.B", claim, paper, "; ".join(parts) or "n/a", verdict_all(flags), "all", "B",
                     [(t, s) for s in pairs for t in ("between", "classic")], missing)
        self.no_diff_cells("B6", "VI.B", "Behind: no significant difference in exploitation - exploration legibility",
                           "no significant difference (behind)", "B", [("behind", s) for s in PAPER_SIZES], get, label)
        claim = "Size 5 is the size with the worst mod - orig improvement (exploit - explore)"
        paper = "size 5 the worst"
        if 5 not in self.sizes or len(self.sizes) < 2:
            self.not_run("B7", "VI.B", claim, paper, "argmin", "B", [(t, 5) for t in self.tasks])
        else:
            means = {}
            for s in self.sizes:
                vals = [get((t, s))["difference"] for t in self.tasks if self.comp(t, s)]
                vals = [v for v in vals if _finite(v)]
                if vals:
                    means[s] = sum(vals) / len(vals)
            if 5 not in means:
                self.add("B7", "VI.B", claim, paper, "n/a", NO_DATA, "argmin", "B")
            else:
                worst = min(means, key=lambda s: means[s])
                ours = "mean over tasks: " + "; ".join(f"{s}: {fmt(v, 3, True)}" for s, v in means.items())
                self.add("B7", "VI.B", claim, paper, ours, AGREES if worst == 5 else DISAGREES, "argmin", "B",
                         [(t, s) for t in self.tasks for s in means])

    def claims_c1(self) -> None:
        m = "episode_all_goals_found"
        get = lambda c: self.comp(*c)[m]  # noqa: E731
        label = lambda c: f"{c[0]} {c[1]}"  # noqa: E731
        self.direction_cells("C1a", "VI.C.1", "Modified finds all goals in significantly fewer episodes at classic 3 "
                             "and classic 9", "\"significantly better for classic 3 and classic 9\"", "C1",
                             [("classic", 3), ("classic", 9)], get, label, -1, relative=True)
        self.magnitude("C1b", "VI.C.1", "Classic 3: modified needs about 30% fewer episodes to find all goals",
                       "~30% less (+-20%), classic 3", "C1", "classic", 3, get, -0.30, 0.20, relative=True)
        self.magnitude("C1c", "VI.C.1", "Classic 9: modified needs about 30% fewer episodes (the paper's sentence "
                       "names classic 5; read as classic 9)", "~30% less (+-10%), printed as \"classic 5\"", "C1",
                       "classic", 9, get, -0.30, 0.10, relative=True)
        self.direction_cells("C1d", "VI.C.1", "Between 5: modified takes longer to find all goals",
                             "modified took longer (between 5)", "C1", [("between", 5)], get, label, +1, relative=True)
        self.no_diff_cells("C1e", "VI.C.1", "Classic 5: no significant difference in the episode all goals found",
                           "no significant difference (classic 5)", "C1", [("classic", 5)], get, label, relative=True)
        cells = [(t, s) for t in self.tasks for s in self.sizes]
        self.direction_cells("C1f", "VI.C.2", "All goals were found earlier by the modified for every size and task",
                             "\"all goals were found earlier for every grid size and task type\"", "C1", cells, get,
                             label, -1, relative=True)

    def claims_c2(self) -> None:
        def slices(task, size, which=range(5)):
            c = self.comp(task, size)
            return [(f"{task} {size} s{j + 1}", c["reward_over_time"][j]) for j in which
                    if j < len(c["reward_over_time"])]

        def no_diff(id, claim, paper, cells):
            run, missing = self.present(cells)
            if not run:
                return self.not_run(id, "VI.C.2", claim, paper, "no-diff", "C2", cells)
            items = [item for c in run for item in slices(*c)]
            self.add(id, "VI.C.2", claim, paper, _cells_text(items, digits=2), verdict_no_difference([w for _, w in items]),
                     "no-diff", "C2", run, missing)

        no_diff("C2a", "Classic 3: no significant difference in reward over time (any slice)",
                "no significant difference (Fig. 8)", [("classic", 3)])
        no_diff("C2b", "Classic 5: no significant difference in reward over time (any slice)",
                "no significant difference (Fig. 9)", [("classic", 5)])
        no_diff("C2c", "Behind 3 and 5: no significant difference in reward over time",
                "no significant difference (behind 3, 5)", [("behind", 3), ("behind", 5)])
        no_diff("C2d", "Between 3 and 5: no significant difference in reward over time",
                "no significant difference (between 3, 5)", [("between", 3), ("between", 5)])
        for id, task, fig in (("C2e", "classic", " (Fig. 10)"), ("C2f", "behind", ""), ("C2g", "between", "")):
            claim = f"{task.capitalize()} 9: modified's reward significantly higher over the last 80% (slices 2-5)"
            paper = f"significantly higher, last 80% of episodes, size 9{fig}"
            if self.comp(task, 9) is None:
                self.not_run(id, "VI.C.2", claim, paper, "direction", "C2", [(task, 9)])
                continue
            items = slices(task, 9, range(1, 5))
            self.add(id, "VI.C.2", claim, paper, _cells_text(items, digits=2),
                     verdict_direction([w for _, w in items], +1), "direction", "C2", [(task, 9)])

    def claims_d(self) -> None:
        cells = [(t, s) for t in self.tasks for s in self.sizes if self.comp(t, s)]
        claim = "Both objectives (mod - orig > 0 for both - one and for exploit - explore) met only at sizes 3 and 9, " \
                "only in classic and between"
        paper = "met only for sizes 3, 9 and classic, between"
        if not cells:
            self.not_run("D1", "VII", claim, paper, "set", "D")
        else:
            def met(c):
                a = self.leg(*c, "exploit_legibility_both_minus_one")
                b = self.leg(*c, "exploit_minus_explore_legibility")
                return all(w and w.get("excludes_zero") and w["difference"] > 0 for w in (a, b))

            expected = {c for c in cells if c[0] in ("classic", "between") and c[1] in (3, 9)}
            observed = {c for c in cells if met(c)}
            if observed == expected:
                verdict = AGREES
            elif observed & expected:
                verdict = PARTLY
            else:
                verdict = DISAGREES
            names = ", ".join(f"{t} {s}" for t, s in cells if (t, s) in observed) or "none"
            ours = f"met at: {names} (of {len(cells)} cells run)"
            self.add("D1", "VII", claim, paper, ours, verdict, "set", "D", cells)
        found = [(c, self.comp(*c)["episode_all_goals_found"]) for c in cells]
        if not cells:
            self.not_run("D2", "VII", "In most cases the modified finds both goals faster", "most cases", "most", "D")
            self.not_run("D3", "VII", "Rewards over time not much different in most cases", "most cases", "most", "D")
            return
        faster = [c for c, w in found if w.get("excludes_zero") and _finite(w["difference"]) and w["difference"] < 0]
        self.add("D2", "VII", "In most cases the modified finds both goals faster (significantly fewer episodes)",
                 "\"in most cases ... able to find both goals faster\"",
                 f"significantly faster in {len(faster)} of {len(cells)} cells", _most(len(faster), len(cells)),
                 "most", "D", cells)
        same = [c for c in cells if not any(w.get("excludes_zero") for w in self.comp(*c)["reward_over_time"])]
        self.add("D3", "VII", "Rewards over time not much different in most cases (no slice significantly different)",
                 "\"not much different ... for most cases\"",
                 f"no significant slice in {len(same)} of {len(cells)} cells", _most(len(same), len(cells)),
                 "most", "D", cells)


def _most(count: int, total: int) -> str:
    if total == 0:
        return NO_DATA
    if count * 2 > total:
        return AGREES
    return PARTLY if count else DISAGREES


def evaluate_claims(results: dict, reading: str = "observer") -> list[ClaimRow]:
    """Every claim row of the paper's section VI (and VII's summary) for ``results``.

    ``reading`` is the legibility score of the legibility claims: ``"observer"``
    (the headline) or ``"agent"`` (the agent's own section 3 score).
    """
    if reading not in ("observer", "agent"):
        raise ValueError(f"reading: expected 'observer' or 'agent', got {reading!r}")
    return _Claims(results, reading).build()


# -- the report's sections ----------------------------------------------------------------


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(x).replace("|", "/") for x in row) + " |" for row in rows]
    return out


def _main_config(results: dict, algorithm: str, size: int) -> dict | None:
    for c in results["cells"]:
        if c["algorithm"] == algorithm and c["size"] == size:
            return c["config"]
    return None


def _section_run(results: dict) -> list[str]:
    spec = results.get("spec", {})
    tasks, sizes = tasks_and_sizes(results)
    lines = ["## What was run", ""]
    runs = sorted({c["runs"] for c in results["cells"]})
    lines.append(f"* Learning runs (the paper's \"learning periods\") per task, size and algorithm: "
                 f"{', '.join(map(str, runs))} (the paper: 150).")
    lines.append(f"* Tasks: {', '.join(tasks)}; grid sizes: {', '.join(map(str, sizes))}.")
    lines.append(f"* Seed: {results.get('seed')}; device: {results.get('device', spec.get('device', 'n/a'))}.")
    wall = results.get("wall_seconds")
    main = results.get("main_wall_seconds")
    lines.append(f"* Wall time: {fmt(wall, 1)} s in all, {fmt(main, 1)} s of it for the main cells"
                 + (", the rest for the ablation." if results.get("ablation") else "."))
    if spec.get("options"):
        lines.append(f"* Option overrides for both algorithms: `{spec['options']}`.")
    lines += ["", "The paper's schedule (section V.D), as run:", ""]
    rows = []
    for s in sizes:
        o, m = _main_config(results, "original", s), _main_config(results, "modified", s)
        base = o or m
        rows.append([str(s), str(base["episodes"]), str(base["max_steps"]), fmt(o["decay"], 3) if o else "n/a",
                     fmt(m["decay"], 3) if m else "n/a"])
    lines += _table(["size", "episodes", "step limit", "decay original", "decay modified"], rows)
    configs = [c["config"] for c in results["cells"]]
    shared = []
    for key, label in (("alpha", "learning rate alpha"), ("gamma", "discount gamma"),
                       ("epsilon_start", "epsilon at episode 0")):
        values = sorted({c[key] for c in configs})
        shared.append(f"{label} = {', '.join(fmt(v, 3) for v in values)}")
    lines += ["", "* " + "; ".join(shared) + "; epsilon_e = epsilon_0 * exp(-decay * e)."]
    modified = [c for c in results["cells"] if c["algorithm"] == "modified"]
    if modified:
        options = modified[0]["options"]
        lines.append("* DESIGN.md options of the modified algorithm (defaults unless overridden): "
                     + ", ".join(f"`{k}={v}`" for k, v in options.items()) + ".")
    dtypes = sorted({c.get("dtype", "n/a") for c in configs})
    lines.append(f"* Table dtype: {', '.join(dtypes)}.")
    versions = results.get("versions", {})
    if versions:
        lines.append("* Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()) + ".")
    loops = results.get("loops", [])
    if loops:
        lines += ["", "Batched loops (all tasks of a size in one batch):", ""]
        lines += _table(["size", "algorithm", "wall s"],
                        [[str(l["size"]), l["algorithm"], fmt(l["wall_seconds"], 2)] for l in loops])
    lines += ["", "Metrics (DESIGN.md section 5): legibility is the observer's posterior P(G* | S' -> x) with exact "
              "distances (headline) or the agent's own score L(x, G*) (section 3); G* is the goal the episode ended "
              "in; episodes without a goal are left out of legibility (their share is in the numbers section). Each "
              "metric is computed per run, then mean and Student-t 95% interval over runs; comparisons are Welch "
              "differences modified - original.", ""]
    return lines


def _section_claims(rows: list[ClaimRow]) -> list[str]:
    lines = ["## The paper's claims (section VI) and ours", "",
             "Legibility claims use the observer score; *primary reading* of section VI.B is exploitation minus "
             "exploration legibility (what Fig. 7 and the claim compare), the per-step mean is the alternative "
             "reading (rows `B1m`-`B3m`).", ""]
    lines += _table(["id", "section", "claim", "paper", "ours (mod - orig, 95% CI)", "verdict", "rule"],
                    [[r.id, r.section, r.claim, r.paper, r.ours, f"**{r.verdict}**", r.rule] for r in rows])
    counts = {v: sum(r.verdict == v for r in rows) for v in (AGREES, PARTLY, DISAGREES, NOT_RUN, NO_DATA)}
    lines += ["", "Verdicts: " + ", ".join(f"{v}: {n}" for v, n in counts.items() if n) + ".", "",
              "Rules (applied by `legiq_torch.report`):", ""]
    used = [k for k in RULES if any(r.rule == k for r in rows)]
    lines += [f"* {RULES[k]}" for k in used]
    lines += ["", RULE_FOOTNOTE, "",
              "The paper's section VI.C.1, as printed (its claims `C1a`-`C1e` follow it; it names classic 5 both as "
              "\"about 30% less ... margin of error of 10%\" and as \"no significant difference\", and its first "
              "sentence names classic 3 and classic 9, so we read the 10% sentence as classic 9):", "",
              "> The average episode in which both rewards were found was significantly better for classic 3 and "
              "classic 9. The modified algorithm took about 30% less time than the original algorithm did to find "
              "both tasks in classic 3, with a margin of error of 20%. The modified algorithm performed similarly "
              "with classic 5, taking about 30% less time with a margin of error of 10%. The modified algorithm "
              "actually took longer to find both rewards for between 5, and had no significant difference for "
              "classic 5.", ""]
    return lines


FIGURE_CAPTIONS = {
    FIGURE_NAMES["both_minus_one"]: "Fig. 6 analogue: exploitation legibility with both goals known minus one goal "
    "known (observer score), both algorithms.",
    FIGURE_NAMES["exploit_minus_explore"]: "Fig. 7 analogue: legibility of exploitation minus exploration steps "
    "(observer score).",
    FIGURE_NAMES["mean_step"]: "Fig. 7 companion: mean legibility per step of the learning phase (the alternative "
    "reading of section VI.B).",
    FIGURE_NAMES["agent"]: "The three legibility metrics with the agent's own score.",
    FIGURE_NAMES["found"]: "Episode (from 1) by which all goals were found; censored runs (never found) count as "
    "the episode count.",
    FIGURE_NAMES["least_path"]: "Fig. 1 analogue: the least legible optimal path of classic 5.",
    FIGURE_NAMES["most_path"]: "Fig. 2 analogue: the most legible optimal path of classic 5.",
    reward_figure_name("classic"): "Figs. 8-10 analogues: average reward over time, classic 3, 5 and 9.",
}


def _caption(name: str) -> str:
    if name in FIGURE_CAPTIONS:
        return FIGURE_CAPTIONS[name]
    stem = Path(name).stem
    if stem.startswith("reward_over_time_"):
        return f"Average reward over time, {stem[len('reward_over_time_'):]}, a panel per size."
    if stem.startswith("trajectories_"):
        parts = stem.split("_")
        return (f"A learned agent's paths early and late in one learning run, {' '.join(parts[1:])}, "
                f"both algorithms (dots: exploration moves).")
    return stem.replace("_", " ")


def _section_figures(out_dir: Path, figures: Sequence[os.PathLike]) -> list[str]:
    lines = ["## Figures", ""]
    if not figures:
        return lines + ["No figures were made.", ""]
    lines.append("Error bars are the 95% intervals of the results; `*` marks a Welch difference (mod - orig) whose "
                 "interval excludes 0.")
    lines.append("")
    for path in figures:
        path = Path(path)
        rel = Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()
        caption = _caption(path.name)
        lines += [f"**{caption}**", "", f"![{caption}]({rel})", ""]
    return lines


def _section_numbers(results: dict) -> list[str]:
    tasks, sizes = tasks_and_sizes(results)
    keys = [(t, s) for t in tasks for s in sizes if comparison(results, t, s)]
    lines = ["## All numbers", "",
             "Means over runs with 95% intervals; `n` is the number of runs with a value (legibility metrics leave "
             "out runs without the steps they need); the difference is modified - original (Welch), `*` where its "
             "interval excludes 0.", ""]
    for reading, key, title in (("observer", "metrics", "observer score (headline)"),
                                ("agent", "agent_metrics", "agent's own score")):
        for m in LEGIBILITY_METRICS:
            lines += [f"### {METRIC_SHORT[m]}, {title}", ""]
            rows = []
            for t, s in keys:
                o, mo = cell(results, t, s, "original"), cell(results, t, s, "modified")
                w = comparison(results, t, s)[reading][m]
                rows.append([t, str(s), fmt_summary(o[key][m]), str(o[key][m]["n"]), fmt_summary(mo[key][m]),
                             str(mo[key][m]["n"]), fmt_diff(w).rstrip("*"), _star(w)])
            lines += _table(["task", "size", "original", "n", "modified", "n", "mod - orig", "sig"], rows) + [""]
    lines += ["### episode all goals found", ""]
    rows = []
    for t, s in keys:
        o, mo = cell(results, t, s, "original"), cell(results, t, s, "modified")
        fo, fm = o["metrics"]["episode_all_goals_found"], mo["metrics"]["episode_all_goals_found"]
        w = comparison(results, t, s)["episode_all_goals_found"]
        rows.append([t, str(s), fmt_summary(fo, 2), fmt(fo.get("censored_fraction"), 3), fmt_summary(fm, 2),
                     fmt(fm.get("censored_fraction"), 3), fmt_diff(w, 2).rstrip("*"), fmt_diff(w, relative=True).rstrip("*"),
                     _star(w)])
    lines += _table(["task", "size", "original", "censored", "modified", "censored", "mod - orig", "relative", "sig"],
                    rows) + [""]
    lines += ["### reward over time (mean episode return per 20% slice)", ""]
    rows = []
    for t, s in keys:
        o, mo = cell(results, t, s, "original"), cell(results, t, s, "modified")
        for j, w in enumerate(comparison(results, t, s)["reward_over_time"]):
            rows.append([t, str(s), str(j + 1), fmt_summary(o["metrics"]["reward_over_time"][j], 2),
                         fmt_summary(mo["metrics"]["reward_over_time"][j], 2), fmt_diff(w, 2).rstrip("*"), _star(w)])
    lines += _table(["task", "size", "slice", "original", "modified", "mod - orig", "sig"], rows) + [""]
    lines += ["### episodes that ended in no goal (left out of legibility)", ""]
    rows = []
    for t, s in keys:
        o, mo = cell(results, t, s, "original"), cell(results, t, s, "modified")
        rows.append([t, str(s), fmt_summary(o.get("no_goal_episode_fraction"), 3),
                     fmt_summary(mo.get("no_goal_episode_fraction"), 3)])
    lines += _table(["task", "size", "original (fraction)", "modified (fraction)"], rows) + [""]
    return lines


ABLATION_METRICS = LEGIBILITY_METRICS + ("episode_all_goals_found", "final_reward")


def _section_ablation(results: dict) -> list[str]:
    lines = ["## Ablation: each DESIGN.md option switched", ""]
    cells = results.get("ablation") or []
    if not cells:
        return lines + ["No ablation in these results (`spec.ablation` was false).", ""]
    sizes = sorted({c["size"] for c in cells})
    lines += [f"The modified algorithm at size {', '.join(map(str, sizes))} with one option switched from its default; "
              "each entry is the Welch difference variant - default modified (observer score), 95% interval, `*` where "
              "it excludes 0.", ""]
    rows = []
    for c in cells:
        vs = c.get("versus_default", {})
        rows.append([f"`{c['ablation']['option']}={c['ablation']['value']}`", f"{c['task']} {c['size']}"]
                    + [fmt_diff(vs.get(m), 2 if m in ("episode_all_goals_found", "final_reward") else 3)
                       for m in ABLATION_METRICS])
    lines += _table(["option switched", "task"] + [METRIC_SHORT[m] for m in ABLATION_METRICS], rows) + [""]
    return lines


# -- where we do not reproduce ----------------------------------------------------------------


def _ablation_effect(results: dict, option: str, metric: str) -> tuple[str, bool] | None:
    """``(sentence, any significant)`` of the ablation of ``option`` on ``metric``; ``None`` without it."""
    cells = [c for c in results.get("ablation") or [] if c["ablation"]["option"] == option]
    if not cells:
        return None
    value = cells[0]["ablation"]["value"]
    parts = [f"{c['task']} {c['size']} {fmt_diff(c['versus_default'].get(metric))}" for c in cells]
    significant = any(c["versus_default"].get(metric, {}).get("excludes_zero") for c in cells)
    text = (f"In the ablation, `{option}={value}` changes the {METRIC_SHORT[metric]} of the modified agent by "
            + "; ".join(parts) + " (variant - default)")
    if significant:
        text += ": a significant change in at least one task, so this reading moves the result."
    else:
        text += ": no significant change, so in our runs this reading does not explain the gap."
    return text, significant


def _epsilon_last(results: dict, algorithm: str, size: int) -> float:
    eps0 = _cfg_value(results, algorithm, size, "epsilon_start")
    episodes = _cfg_value(results, algorithm, size, "episodes")
    return eps0 * math.exp(-_cfg_value(results, algorithm, size, "decay") * (episodes - 1))


def _largest_agent_mean(results: dict) -> tuple[float, str] | None:
    best = None
    for c in results["cells"]:
        for m in LEGIBILITY_METRICS:
            v = c["agent_metrics"][m]["mean"]
            if _finite(v) and (best is None or abs(v) > abs(best[0])):
                best = (v, f"{METRIC_SHORT[m]}, {c['task']} {c['size']} {c['algorithm']}")
    return best


def _cfg_value(results: dict, algorithm: str, size: int, key: str):
    c = _main_config(results, algorithm, size)
    return c[key] if c else math.nan


def _reasons(group: str, results: dict, agent_rows: dict[str, ClaimRow], rows: list[ClaimRow]) -> list[str]:
    """The cautious explanations of one claim group, numbers filled in from ``results``."""
    tasks, sizes = tasks_and_sizes(results)
    big = max(sizes)
    out: list[str] = []
    comparable = [r for r in rows if r.id in agent_rows]
    agent_text = None
    if comparable:
        parts = [f"{r.id}: {agent_rows[r.id].ours} -> {agent_rows[r.id].verdict}" for r in comparable]
        agent_text = ("*The legibility measure.* Our headline is the observer's posterior with exact distances; the "
                      "paper scores trajectories with its own formula, whose distances and prior are the agent's. With "
                      "the agent's own score the same rules give: " + "; ".join(parts) + ".")
    if group in ("A", "B"):
        metric = "exploit_legibility_both_minus_one" if group == "A" else "exploit_minus_explore_legibility"
        text = ("*Exploitation as printed in Algorithm 1.* An action whose next state or distance the agent does not "
                "know scores the default P(E) = 1/|known goals|, while a known action scores L(x, E) * sigmoid(Q) with "
                "L(x, E) = P(E) * exp(D[E, S'] - (t + 1) - D[E, x]). Where the agent's distances are consistent with "
                "the path walked (D[E, S'] <= t + 1 + D[E, x]), L(x, E) <= P(E) and, as sigmoid(Q) < 1, every known "
                "action scores below an unknown one, so exploitation with both goals known prefers actions it cannot "
                "score yet to a legible path.")
        effect = _ablation_effect(results, "unknown_score", metric)
        out.append(text + (" " + effect[0] if effect else " (No `unknown_score` ablation in these results.)"))
        effect = _ablation_effect(results, "q_squash", metric)
        if effect:
            out.append("*The sign of the sigmoid.* Algorithm 1 prints 1/(1 + exp(q)), which prefers low Q; we default "
                       "to the logistic 1/(1 + exp(-q)) that policy shaping intends. " + effect[0])
        if group == "B":
            effect = _ablation_effect(results, "distances", metric)
            out.append("*Least-legible exploration needs known distances.* Exploration picks the least legible action "
                       "only when every neighbour's feedback and distance is known; before that it takes untried "
                       "actions at random, as the original does." + (" " + effect[0] if effect else ""))
        biggest = _largest_agent_mean(results)
        if biggest is not None and abs(biggest[0]) > 1.0:
            out.append(f"*The agent's score is unbounded.* With the propagated (`paper`) distances the start's distance "
                       f"D[E, S'] can keep the length of an early, long episode while cells near the goal get short "
                       f"distances, so exp(D[E, S'] - (t + 1) - D[E, x]) can be huge: the largest agent-score mean in "
                       f"these results is {fmt(biggest[0], 3, True)} ({biggest[1]}). Agent-score means are dominated by "
                       f"such steps and their intervals are wide; they are not probabilities.")
        if agent_text:
            out.append(agent_text)
        if group == "A":
            o = cell(results, "classic", big, "original")
            if o:
                summ = o["metrics"]["exploit_legibility_both_minus_one"]
                lo = summ["ci95"][0]
                if _finite(lo) and lo > 0:
                    out.append(f"*The baseline is not flat.* The original's own both - one value is "
                               f"{fmt_summary(summ)} at classic {big}, significantly above 0: episodes started knowing "
                               f"both goals come later in learning, when the Q-table leads more directly to a goal, so "
                               f"the original gains legibility from learning alone and the mod - orig gap is what is "
                               f"left.")
            out.append("*What is averaged.* The paper does not say how it averaged the \"overall trajectory\" (per "
                       "step, episode or run) or how it decided which goals the original knew; we average per run over "
                       "exploitation steps and let the harness track the goals each agent visited.")
        if group == "B":
            parts = []
            for a in ("original", "modified"):
                parts.append(f"the {a}'s decay is {fmt(_cfg_value(results, a, big, 'decay'), 3)} (epsilon "
                             f"{fmt(_cfg_value(results, a, big, 'epsilon_start'), 2)} -> "
                             f"{fmt(_epsilon_last(results, a, big), 2)} at the last episode)")
            out.append(f"*The decays were tuned on the paper's implementation* for the classic task's discovery and "
                       f"reward, not for legibility (section V.D). At size {big} " + " and ".join(parts)
                       + ", so the two algorithms split their steps between exploring and exploiting differently, "
                       "which enters both readings of section VI.B.")
    if group == "C1":
        out.append("*The paper's paragraph is inconsistent* (quoted under the claim table): it names classic 5 both as "
                   "30% faster and as not significantly different; rows `C1b`-`C1e` follow our reading of it.")
        o, m = cell(results, "classic", big, "original"), cell(results, "classic", big, "modified")
        if o and m:
            fo, fm = o["metrics"]["episode_all_goals_found"], m["metrics"]["episode_all_goals_found"]
            order = "sooner than" if fo["mean"] < fm["mean"] else "no sooner than"
            out.append(f"*Exploration schedules.* At size {big} the original's epsilon goes "
                       f"{fmt(_cfg_value(results, 'original', big, 'epsilon_start'), 2)} -> "
                       f"{fmt(_epsilon_last(results, 'original', big), 2)} and the modified's -> "
                       f"{fmt(_epsilon_last(results, 'modified', big), 2)}; in classic {big} the original finds all "
                       f"goals {order} the modified (original {fmt_summary(fo, 2)} episodes, modified "
                       f"{fmt_summary(fm, 2)}). Our modified agent explores untried actions first (unknown feedback); "
                       f"the paper does not say how its implementation drew unknown actions or ties, which sets how "
                       f"fast each agent sweeps the grid.")
        censored = []
        for t in tasks:
            for sz in sizes:
                for a in ("original", "modified"):
                    c = cell(results, t, sz, a)
                    f = c["metrics"]["episode_all_goals_found"].get("censored_fraction") if c else None
                    if _finite(f) and f > 0:
                        censored.append(f"{t} {sz} {a} {fmt(100 * f, 0)}%")
        if censored:
            out.append("*Censoring.* Runs that never visit every goal count as the episode count: "
                       + ", ".join(censored) + ". The paper does not say how it counted them.")
    if group == "C2":
        small = [sz for sz in sizes if sz < big] or sizes
        saturated, total, parts = 0, 0, []
        first_slice, later_slices = 0, 0
        for t in tasks:
            for sz in small:
                o, m = cell(results, t, sz, "original"), cell(results, t, sz, "modified")
                comp = comparison(results, t, sz)
                if comp:
                    flags = [bool(w.get("excludes_zero")) for w in comp["reward_over_time"]]
                    first_slice += sum(flags[:1])
                    later_slices += sum(flags[1:])
                if o and m and len(o["metrics"]["reward_over_time"]) > 1:
                    total += 1
                    a, b = o["metrics"]["reward_over_time"][1]["mean"], m["metrics"]["reward_over_time"][1]["mean"]
                    saturated += _finite(a) and _finite(b) and min(a, b) >= 9.5
                    parts.append(f"{t} {sz}: original {fmt(a, 2)}, modified {fmt(b, 2)}")
        if parts:
            out.append(f"*Rewards saturate.* An episode returns 10 for any goal reached within the step limit; in "
                       f"{saturated} of {total} cells below size {big} both algorithms average at least 9.5 from the "
                       f"second slice on (slice 2: " + "; ".join(parts) + "). A group whose runs all score 10 has a "
                       "zero-width interval, so a few missed episodes make a significant difference. Of the "
                       f"significant slice differences in these cells, {first_slice} are in slice 1 and "
                       f"{later_slices} in slices 2-5.")
        o, m = cell(results, "classic", big, "original"), cell(results, "classic", big, "modified")
        if o and m:
            ro, rm = o["metrics"]["reward_over_time"], m["metrics"]["reward_over_time"]
            text = (f"*Size {big}.* The original's epsilon at the last episode is "
                    f"{fmt(_epsilon_last(results, 'original', big), 2)}, the modified's "
                    f"{fmt(_epsilon_last(results, 'modified', big), 2)}; classic {big} reward per slice, original: "
                    + ", ".join(fmt(p["mean"], 2) for p in ro) + "; modified: "
                    + ", ".join(fmt(p["mean"], 2) for p in rm) + ".")
            if len(ro) > 1 and _finite(rm[1]["mean"]) and _finite(ro[1]["mean"]) and rm[1]["mean"] < ro[1]["mean"]:
                episodes = _cfg_value(results, "modified", big, "episodes")
                eps0 = _cfg_value(results, "modified", big, "epsilon_start")
                eps_slice2 = eps0 * math.exp(-_cfg_value(results, "modified", big, "decay") * (episodes // 5))
                text += (f" The modified is still lower in slice 2, where its epsilon starts at {fmt(eps_slice2, 2)}; "
                         f"the paper's claim includes that slice.")
            out.append(text)
    if group == "D":
        out.append("*This summary follows from the A and B rows* (see their reasons); row `D1` lists the cells where "
                   "both objectives hold with the observer score.")
        if agent_text:
            out.append(agent_text)
    return out


def _section_differences(results: dict, rows: list[ClaimRow], agent_rows: dict[str, ClaimRow]) -> list[str]:
    lines = ["## Where we do not reproduce the paper and why we think so", ""]
    off = [r for r in rows if r.verdict in (DISAGREES, PARTLY)]
    if not off:
        return lines + ["Every claim that was run agrees by the rules above.", ""]
    lines += ["The rows below do not agree, or agree only in part, by the rules under the claim table. The reasons are "
              "our reading of the paper and of our own runs, not a verified account of the authors' implementation.",
              ""]
    runs = sorted({c["runs"] for c in results["cells"]})
    if runs and runs[0] < 150:
        lines += [f"*Fewer runs than the paper:* {runs[0]} runs per cell against its 150, so our intervals are wider: "
                  "\"significant\" claims and the paper's margins are harder to meet, \"no difference\" claims easier.",
                  ""]
    titles = {"A": "Exploitation legibility, one vs. both goals (VI.A)",
              "B": "Exploration vs. exploitation legibility (VI.B)",
              "C1": "Episode all goals found (VI.C.1)", "C2": "Average reward over time (VI.C.2)",
              "D": "The discussion's summary (VII)"}
    for group in ("A", "B", "C1", "C2", "D"):
        mine = [r for r in off if r.group == group]
        if not mine:
            continue
        lines += [f"### {titles[group]}", ""]
        for r in mine:
            lines.append(f"* `{r.id}` {r.claim}: paper {r.paper}; ours {r.ours} -> **{r.verdict}**.")
        lines += ["", "Why we think so:", ""]
        agent_for_group = {k: v for k, v in agent_rows.items() if k in {r.id for r in mine}}
        lines += [f"* {text}" for text in _reasons(group, results, agent_for_group, mine)]
        lines.append("")
    return lines


# -- the report ---------------------------------------------------------------------------------


def render_report(results: dict, out_dir, figures: Sequence[os.PathLike] = ()) -> str:
    """The text of ``REPORT.md`` (figure links relative to ``out_dir``)."""
    out_dir = Path(out_dir)
    rows = evaluate_claims(results, "observer")
    legibility_groups = {"A", "B", "D"}
    agent_rows = {r.id: r for r in evaluate_claims(results, "agent") if r.group in legibility_groups}
    # D2, D3 do not depend on the legibility score.
    agent_rows = {k: v for k, v in agent_rows.items() if k not in ("D2", "D3")}
    runs = sorted({c["runs"] for c in results["cells"]})
    lines = ["# Reproduction report: Increasing Legibility During Learning Through Policy Shaping", "",
             f"Generated by `legiq_torch.report` from a results document (schema {results.get('schema', 'n/a')}, "
             f"{', '.join(map(str, runs))} runs per cell). Every number below comes from that document.", ""]
    lines += _section_run(results)
    lines += _section_claims(rows)
    lines += _section_differences(results, rows, agent_rows)
    lines += _section_figures(out_dir, figures)
    lines += _section_numbers(results)
    lines += _section_ablation(results)
    return "\n".join(lines).rstrip() + "\n"


def write_report(results: dict, out_dir, figures: Sequence[os.PathLike] = ()) -> Path:
    """Writes ``out_dir/REPORT.md`` for ``results`` and the figure files ``figures``; returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "REPORT.md"
    text = render_report(results, out_dir, figures)
    tmp = out_dir / ".REPORT.md.tmp"
    tmp.write_text(text)
    os.replace(tmp, path)
    return path
