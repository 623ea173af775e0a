"""The building blocks of ``REPORT.md``'s sections: a Markdown table, the text of a
summary and of a metric's name, and the readings of the results the sections share
(the decays of the 2x2 design, one metric's difference, the share of dropped episodes).

Examples:
    >>> table(["a", "b"], [["1", "x|y"]])
    ['| a | b |', '|---|---|', '| 1 | x/y |']
"""

from __future__ import annotations

from typing import Iterable, Sequence

from legiq_torch.report.formatting import fmt, fmt_effect
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import find_cell

LEGIBILITY = {
    "exploit_legibility_both_minus_one": "exploit legibility, both - one goal",
    "exploit_minus_explore_legibility": "exploit - explore legibility",
    "exploit_legibility": "exploit legibility",
    "explore_legibility": "explore legibility",
    "mean_step_legibility": "mean legibility per step",
}
CONTROL_METRICS = (("observer/exploit_legibility_both_minus_one", 3), ("observer/exploit_minus_explore_legibility", 3),
                   (FOUND, 2), ("reward_mean", 2), ("reward_slice_5", 2))


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A Markdown table (``|`` inside a cell becomes ``/``)."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return out + ["| " + " | ".join(str(x).replace("|", "/") for x in row) + " |" for row in rows]


def fmt_summary(summary: dict | None, digits: int = 3) -> str:
    """``mean [lo, hi]`` of a summary."""
    if not summary:
        return "n/a"
    return f"{fmt(summary['mean'], digits)} [{fmt(summary['ci95'][0], digits)}, {fmt(summary['ci95'][1], digits)}]"


def label(metric: str) -> str:
    """The name of ``metric`` in the report's tables."""
    name = metric.split("/")[-1]
    return {FOUND: "episode all goals found (restricted mean)", "reward_mean": "reward, all episodes",
            "reward_slice_5": "reward, last 20%"}.get(name, LEGIBILITY.get(name, name))


def different_decays(results: dict, task: str, size: int) -> tuple[float, float] | None:
    """``(original's decay, modified's decay)`` at ``size`` where they differ (the 2x2 design), else ``None``."""
    cells = [find_cell(results, task, size, a) for a in ("original", "modified")]
    if not all(cells) or cells[0]["decay"] == cells[1]["decay"]:
        return None
    return cells[0]["decay"], cells[1]["decay"]


def metric_effect(comparison: dict | None, metric: str, digits: int) -> str:
    """The difference of ``metric`` in ``comparison`` with its interval (``n/a`` where either is missing)."""
    if not comparison:
        return "n/a"
    item = comparison["metrics"].get(metric)
    return fmt_effect(item, digits) if item else "n/a"


def dropped_shares(*cells: dict | None) -> str:
    """The share of episodes that ended in no goal in each cell, ``"12.5% / 3.0%"``."""
    return " / ".join(fmt(100 * c["metrics"]["no_goal_episode_fraction"]["mean"], 1) + "%" if c else "n/a"
                      for c in cells)
