"""The reward-legibility Pareto front of the policy score: its figure and table, from the DQN run's document.

Each point is one cell: the late reward (mean return over the last 20% of episodes,
``reward_slice_5``) against the observer's exploit legibility (``observer/exploit_legibility``,
:mod:`legiq_torch.results.metrics`), both means over runs with 95% intervals. One line per agent
joins the ``beta`` sweep of the policy score with least-legible exploration
(:func:`~legiq_torch.deep.arms.pareto_arms`): legible DQN (``legible_dqn`` cells) and the modified
tabular algorithm (``modified`` cells, :mod:`legiq_torch.deep.tabular_cells`); the paper's algorithm
(``exploit_score="paper"``, ``beta = 1``) is a point of each: legible DQN's paper arm and the modified
algorithm's own cell.

Examples:
    >>> cell = {"metrics": {"observer/exploit_legibility": {"mean": 0.8, "ci95": [0.7, 0.9]},
    ...                     "reward_slice_5": {"mean": 9.5, "ci95": [9.0, 10.0]}}}
    >>> point(cell, 0.3)["beta"], point(cell, 0.3)["legibility"]["mean"]
    (0.3, 0.8)
"""

from __future__ import annotations

from pathlib import Path

from legiq_torch.deep.arms import PAPER_ARM, pareto_arms
from legiq_torch.report.figure_style import errors, figure, legend_outside, save
from legiq_torch.report.markdown_parts import fmt_summary, table
from legiq_torch.results.schema import find_cell

LEGIBILITY = "observer/exploit_legibility"
REWARD = "reward_slice_5"
FIGURE = "pareto_front.png"
# Each agent of the figure: its cells' algorithm, its paper point's variant, its colour.
AGENTS = {"legible DQN": ("legible_dqn", PAPER_ARM.variant, "tab:purple"), "tabular": ("modified", {}, "tab:orange")}


def point(cell: dict, beta: float | None) -> dict:
    """A cell as a point: its ``beta`` (``None``: the paper point), legibility and reward summaries."""
    return {"beta": beta, "legibility": cell["metrics"][LEGIBILITY], "reward": cell["metrics"][REWARD]}


def front(document: dict, task: str, size: int, algorithm: str) -> list[dict]:
    """The points of ``algorithm``'s sweep on ``task`` at ``size``, by ``beta`` (the betas that ran)."""
    points = []
    for arm in pareto_arms(document["args"]["pareto_weights"]):
        cell = find_cell(document, task, size, algorithm, arm.variant)
        if cell is not None:
            points.append(point(cell, arm.legibility_weight))
    return points


def paper_point(document: dict, task: str, size: int, algorithm: str, variant: dict) -> dict | None:
    """The paper's algorithm's point of ``algorithm`` (its cell of ``variant``), ``None`` where not run."""
    cell = find_cell(document, task, size, algorithm, variant)
    return point(cell, None) if cell is not None else None


def _groups(document: dict) -> list[tuple[str, int]]:
    args = document["args"]
    return [(t, s) for s in args["sizes"] for t in args["tasks"]]


def plot_pareto(document: dict, out_dir: Path) -> Path | None:
    """The figure: a panel per task and size, late reward against exploit legibility, each agent's sweep
    as a line with 95% intervals on both axes (``beta`` beside each point) and its paper point (a star);
    ``None`` where no sweep ran."""
    args = document["args"]
    if not args["pareto_weights"]:
        return None
    tasks, sizes = args["tasks"], args["sizes"]
    fig, axes = figure(3.2 * len(tasks) + 1.6, 3.3 * len(sizes), len(sizes), len(tasks))
    for row, size in enumerate(sizes):
        for col, task in enumerate(tasks):
            ax = axes[row][col]
            for name, (algorithm, variant, color) in AGENTS.items():
                _plot_agent(ax, front(document, task, size, algorithm),
                            paper_point(document, task, size, algorithm, variant), name, color)
            ax.set_title(f"{task} {size}", fontsize=9)
            ax.grid(alpha=0.3)
            if row == len(sizes) - 1:
                ax.set_xlabel("observer exploit legibility")
            if col == 0:
                ax.set_ylabel("reward, last 20% of episodes")
    legend_outside(axes[0][-1])
    return save(fig, out_dir, FIGURE)


def _plot_agent(ax, points: list[dict], paper: dict | None, name: str, color: str) -> None:
    """One agent's sweep (a line through its points, labelled by beta) and paper point on ``ax``."""
    if points:
        x = [errors(p["legibility"]) for p in points]
        y = [errors(p["reward"]) for p in points]
        ax.errorbar([v[0] for v in x], [v[0] for v in y], xerr=[[v[1] for v in x], [v[2] for v in x]],
                    yerr=[[v[1] for v in y], [v[2] for v in y]], color=color, marker="o", ms=3, lw=1, capsize=2,
                    label=f"{name}, policy score")
        for p, xv, yv in zip(points, x, y):
            ax.annotate(f"{p['beta']:g}", (xv[0], yv[0]), textcoords="offset points", xytext=(3, 3), fontsize=6,
                        color=color)
    if paper is not None:
        xv, yv = errors(paper["legibility"]), errors(paper["reward"])
        ax.errorbar([xv[0]], [yv[0]], xerr=[[xv[1]], [xv[2]]], yerr=[[yv[1]], [yv[2]]], color=color, marker="*",
                    ms=10, mec="black", mew=0.6, lw=0, elinewidth=1, capsize=2, label=f"{name}, paper's algorithm")


def section_pareto(document: dict, figure_name: str = FIGURE) -> list[str]:
    """The lines of the Pareto section: the figure and its numbers."""
    args = document["args"]
    if not args["pareto_weights"]:
        return []
    lines = ["## Reward against legibility: the beta sweep", "",
             f"The policy score with least-legible exploration at beta = "
             f"{', '.join(f'{b:g}' for b in args['pareto_weights'])} (legible DQN, and the modified tabular "
             f"algorithm with the same options), and the paper's algorithm (its score `beta * log L + log sigma(Q)`, "
             "beta = 1) as a star: late reward against the observer's exploit legibility, means over runs with 95% "
             "intervals on both axes.", "", f"![Pareto front]({figure_name})", ""]
    rows = []
    for task, size in _groups(document):
        for name, (algorithm, variant, _) in AGENTS.items():
            points = front(document, task, size, algorithm)
            paper = paper_point(document, task, size, algorithm, variant)
            for p in points + ([paper] if paper else []):
                beta = "paper" if p["beta"] is None else f"{p['beta']:g}"
                rows.append([task, str(size), name, beta, fmt_summary(p["legibility"], 3), fmt_summary(p["reward"], 2)])
    return lines + table(["task", "N", "agent", "beta", "observer exploit legibility", "reward, last 20%"], rows) + [""]
