"""The figures of the reproduction, drawn from a results document
(:mod:`legiq_torch.results.schema`).

Plotting only draws: every number comes from the results (or, for the
layouts and the optimal paths, from the tasks); nothing here learns. No
matplotlib backend is set: each figure is a :class:`matplotlib.figure.Figure`
on its own Agg canvas, written as PNG (and one GIF with Pillow).

The paper's figures have analogues (Figs. 1-2 the least and the most legible
optimal path, Figs. 3-5 the layouts, Fig. 6 both - one goal exploitation
legibility, Fig. 7 exploitation - exploration legibility, Figs. 8-10 reward
over time); the others show the controls and the distributions behind them.
:func:`make_figures` draws all of them; :data:`FIGURE_CAPTIONS` captions them.

Examples:
    >>> from legiq_torch.core.tasks import paper_task
    >>> task = paper_task("classic", 3)
    >>> [path for path in shortest_paths(task, 0)]  # start 1, goal 6: left-down-down, down-left-down, ...
    [[1, 4, 7, 6], [1, 4, 3, 6], [1, 0, 3, 6]]
"""

from __future__ import annotations

import math
import multiprocessing
import signal
from functools import partial
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from legiq_torch.results.result_cells import FOUND
from legiq_torch.report.claims import evaluate_claims, load_claims
from legiq_torch.results.schema import cell_id, find_cell, find_comparison, main_comparison, tasks_and_sizes
from legiq_torch.core.tasks import NUM_ACTIONS, PAPER_TASKS, Task, layout_task, paper_task

ALGORITHMS = ("original", "modified")
COLORS = {"original": "#1f77b4", "modified": "#ff7f0e"}
DPI = 110
LEGIBILITY_LABELS = {
    "exploit_legibility_both_minus_one": "exploitation legibility, both goals known - one goal known",
    "exploit_minus_explore_legibility": "legibility of exploitation - exploration steps",
    "mean_step_legibility": "mean legibility per step (whole learning phase)",
}
FIGURE_CAPTIONS = {
    "fig01_least_legible_optimal_path_classic_5.png": "Fig. 1 analogue: the least legible optimal path of classic 5.",
    "fig02_most_legible_optimal_path_classic_5.png": "Fig. 2 analogue: the most legible optimal path of classic 5.",
    "fig03_05_layouts.png": "Figs. 3-5 analogues: the classic, behind and between layouts at each size.",
    "fig06_exploit_legibility_both_minus_one.png": "Fig. 6 analogue: exploitation legibility with both goals known "
    "minus one goal known (observer score): each algorithm (top, n runs per bar) and mod - orig with the paper's "
    "value (bottom).",
    "fig07_exploit_minus_explore_legibility.png": "Fig. 7 analogue: legibility of exploitation minus exploration "
    "steps, each algorithm and mod - orig with the paper's values.",
    "fig07b_mean_step_legibility.png": "Fig. 7 companion: mean legibility per step (the alternative reading of "
    "section VI.B) with the paper's values.",
    "agent_legibility_metrics.png": "The legibility metrics with the agent's own score: median and interquartile "
    "range of log10 |score| over runs (the score is unbounded).",
    "fig08_10_reward_over_time_classic.png": "Figs. 8-10 analogues: average reward per 20% slice, classic 3, 5, 9 "
    "(shared axis).",
    "reward_over_time_behind.png": "Average reward per 20% slice, behind (shared axis).",
    "reward_over_time_between.png": "Average reward per 20% slice, between (shared axis).",
    "forest_claims.png": "Every mod - orig difference the claims name (95% interval) against the paper's value.",
    "forest_ablation.png": "Ablation: each switched option, paired difference variant - default modified (95%).",
    "kaplan_meier_all_goals_found.png": "Kaplan-Meier curves of the episode by which every goal was found (95% "
    "bands; censored at the episode count).",
    "learning_curves.png": "Reward per episode (top row) and steps per episode (bottom row), mean over runs with "
    "95% bands.",
    "policy_classic_9.png": "The learned greedy policy (arrows) and value max_a Q (colour) of the runs' mean final "
    "Q-table, classic 9; the modified has one table per goal.",
    "heatmaps_classic_9.png": "Visits per run and mean observer legibility of the cells entered, exploitation and "
    "exploration apart, classic 9.",
    "violins_legibility.png": "Per-run distributions of the two legibility objectives (observer score).",
    "trajectories_classic_9.png": "The first run's early and late episodes that ended in a goal, classic 9 (dots: "
    "exploration moves).",
    "episode_classic_9.gif": "One learned episode early and late for each algorithm, classic 9 (animated).",
    "bench_throughput.png": "Fast-loop throughput against the batch size and the grid size.",
}


def _figure(width: float, height: float, rows: int = 1, cols: int = 1, **kwargs):
    """A figure on its own Agg canvas and its ``[rows, cols]`` axes."""
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, **kwargs)
    return fig, axes


def _save(fig: Figure, out_dir, name: str) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / name
    fig.savefig(path, dpi=DPI, bbox_inches="tight", metadata={"Software": None})
    return path


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _errors(summary: dict) -> tuple[float, float, float]:
    """``(mean, lower error, upper error)`` of a summary (zeros where undefined)."""
    mean = summary.get("mean", math.nan)
    lo, hi = summary.get("ci95", [math.nan, math.nan])
    if not _finite(mean):
        return math.nan, 0.0, 0.0
    return mean, max(mean - lo, 0.0) if _finite(lo) else 0.0, max(hi - mean, 0.0) if _finite(hi) else 0.0


def _difference_errors(item: dict) -> tuple[float, float, float]:
    """``(difference, lower error, upper error)`` of a comparison."""
    return _errors({"mean": item.get("difference", math.nan), "ci95": item.get("ci95", [math.nan, math.nan])})


def _groups(results: dict) -> list[tuple[str, int]]:
    tasks, sizes = tasks_and_sizes(results)
    return [(t, s) for t in tasks for s in sizes if main_comparison(results, t, s)]


def _legend_outside(ax) -> None:
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


# -- Figs. 6-7: each algorithm, and mod - orig against the paper -----------------------------


def _paper_values(metric: str) -> dict[tuple[str, int], float]:
    """The paper's mod - orig values of ``metric`` (the magnitude claims of ``claims.json``)."""
    out = {}
    for c in load_claims()["claims"]:
        if c["rule"] == "magnitude" and c["metric"].split("/")[-1] == metric and not c.get("sensitivity"):
            for name in c["cells"]:
                task, size = name.split()
                out[(task, int(size))] = c["value"]
    return out


def _legibility_figure(results: dict, out_dir, metric: str, name: str, title: str) -> Path:
    groups = _groups(results)
    key = f"observer/{metric}"
    fig, axes = _figure(10, 7.5, 2, 1, sharex=True)
    top, bottom = axes[0][0], axes[1][0]
    x = np.arange(len(groups))
    width = 0.38
    for j, algorithm in enumerate(ALGORITHMS):
        summaries = [find_cell(results, t, s, algorithm)["metrics"][key] for t, s in groups]
        points = [_errors(m) for m in summaries]
        pos = x + (j - 0.5) * width
        top.bar(pos, [np.nan_to_num(p[0]) for p in points], width, color=COLORS[algorithm], label=algorithm,
                yerr=[[p[1] for p in points], [p[2] for p in points]], capsize=3)
        for p, m in zip(pos, summaries):
            top.text(p, 0.01, f"n={m['n']}", ha="center", va="bottom", fontsize=6, rotation=90,
                     transform=top.get_xaxis_transform())
    top.axhline(0.0, color="black", lw=0.8)
    top.set_ylabel("observer legibility\n(mean over runs, 95% CI)")
    top.set_title(title, fontsize=10)
    _legend_outside(top)
    diffs = [_difference_errors(main_comparison(results, t, s)["metrics"][key]) for t, s in groups]
    bottom.errorbar(x, [d[0] for d in diffs], yerr=[[d[1] for d in diffs], [d[2] for d in diffs]], fmt="o",
                    color="black", capsize=3, label="ours, mod - orig (95% CI)")
    paper = _paper_values(metric)
    shown = [(i, paper[g]) for i, g in enumerate(groups) if g in paper]
    if shown:
        bottom.plot([i for i, _ in shown], [p for _, p in shown], "D", color="red", label="the paper's mod - orig")
    bottom.axhline(0.0, color="black", lw=0.8)
    bottom.set_ylabel("mod - orig")
    bottom.set_xticks(x)
    bottom.set_xticklabels([f"{t} {s}" for t, s in groups], rotation=30, ha="right")
    bottom.set_xlabel("task and grid size")
    _legend_outside(bottom)
    for ax in (top, bottom):
        ax.grid(axis="y", alpha=0.3)
    return _save(fig, out_dir, name)


def plot_fig6(results: dict, out_dir) -> list[Path]:
    """Fig. 6 analogue."""
    return [_legibility_figure(results, out_dir, "exploit_legibility_both_minus_one",
                               "fig06_exploit_legibility_both_minus_one.png",
                               "Fig. 6 analogue: exploitation legibility, both goals known - one goal known")]


def plot_fig7(results: dict, out_dir) -> list[Path]:
    """Fig. 7 analogue and its per-step companion."""
    return [_legibility_figure(results, out_dir, "exploit_minus_explore_legibility",
                               "fig07_exploit_minus_explore_legibility.png",
                               "Fig. 7 analogue: legibility during exploitation - exploration"),
            _legibility_figure(results, out_dir, "mean_step_legibility", "fig07b_mean_step_legibility.png",
                               "Fig. 7 companion: mean legibility per step")]


def plot_agent_scores(results: dict, out_dir) -> list[Path]:
    """Median and IQR of log10 |agent score| over runs, each metric a panel."""
    groups = _groups(results)
    fig, axes = _figure(10, 3.6 * len(LEGIBILITY_LABELS), len(LEGIBILITY_LABELS), 1, sharex=True)
    x = np.arange(len(groups))
    for ax, metric in zip(axes[:, 0], LEGIBILITY_LABELS):
        for j, algorithm in enumerate(ALGORITHMS):
            stats = []
            for t, s in groups:
                values = np.abs(np.asarray(find_cell(results, t, s, algorithm)["values"][f"agent/{metric}"], float))
                values = np.log10(values[np.isfinite(values) & (values > 0)])
                stats.append(np.percentile(values, [25, 50, 75]) if values.size else [np.nan] * 3)
            stats = np.asarray(stats)
            ax.errorbar(x + (j - 0.5) * 0.3, stats[:, 1], yerr=[stats[:, 1] - stats[:, 0], stats[:, 2] - stats[:, 1]],
                        fmt="o", color=COLORS[algorithm], capsize=3, label=algorithm)
        ax.set_ylabel("log10 |agent score|\n(median, IQR)")
        ax.set_title(LEGIBILITY_LABELS[metric], fontsize=10)
        ax.grid(alpha=0.3)
        _legend_outside(ax)
    axes[-1][0].set_xticks(x)
    axes[-1][0].set_xticklabels([f"{t} {s}" for t, s in groups], rotation=30, ha="right")
    return [_save(fig, out_dir, "agent_legibility_metrics.png")]


# -- Figs. 8-10 -------------------------------------------------------------------------------


def plot_reward_over_time(results: dict, out_dir) -> list[Path]:
    """Mean return per 20% slice, a figure per task, a panel per size on a shared axis; ``*``: raw p < 0.05."""
    tasks, sizes = tasks_and_sizes(results)
    numbers = {3: "Fig. 8", 5: "Fig. 9", 9: "Fig. 10"}
    paths = []
    for task in tasks:
        run = [s for s in sizes if main_comparison(results, task, s)]
        fig, axes = _figure(4.4 * len(run) + 1.5, 4.0, 1, len(run), sharey=True)
        for ax, size in zip(axes[0], run):
            comparison = main_comparison(results, task, size)
            for j, algorithm in enumerate(ALGORITHMS):
                c = find_cell(results, task, size, algorithm)
                points = [_errors(c["metrics"][f"reward_slice_{k}"]) for k in range(1, 6)]
                ax.errorbar(np.arange(1, 6) + (j - 0.5) * 0.1, [p[0] for p in points],
                            yerr=[[p[1] for p in points], [p[2] for p in points]], color=COLORS[algorithm],
                            marker="o", capsize=3, label=f"{algorithm} (n={c['runs']})")
            for k in range(1, 6):
                if comparison["metrics"][f"reward_slice_{k}"]["p"] < 0.05:
                    ax.annotate("*", (k, 1.0), xycoords=("data", "axes fraction"), ha="center", va="top", fontsize=13)
            ax.set_xticks(np.arange(1, 6))
            ax.set_xticklabels([f"{20 * k}-{20 * (k + 1)}%" for k in range(5)], fontsize=8)
            ax.set_xlabel("slice of the episodes")
            label = f" ({numbers[size]} analogue)" if task == "classic" and size in numbers else ""
            ax.set_title(f"{task} {size}{label}", fontsize=10)
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel("average reward per episode (95% CI)")
        _legend_outside(axes[0][-1])
        fig.suptitle(f"Average reward over time, {task} (* raw Welch p < 0.05)", fontsize=11)
        name = "fig08_10_reward_over_time_classic.png" if task == "classic" else f"reward_over_time_{task}.png"
        paths.append(_save(fig, out_dir, name))
    return paths


# -- forest plots ------------------------------------------------------------------------------


def plot_forest_claims(results: dict, out_dir) -> list[Path]:
    """Every item of the claim rows, three panels (legibility, relative episodes, reward)."""
    rows = evaluate_claims(results)
    claims = {c["id"]: c for c in load_claims()["claims"]}
    panels = {"legibility": [], "episode all goals found (mod / orig - 1)": [], "reward": []}
    for row in rows:
        claim = claims[row.id]
        if claim["rule"] not in ("no-diff", "direction", "magnitude"):
            continue  # the other rules restate these rows' comparisons
        for item in row.items:
            metric = item["key"][2]
            relative = metric == FOUND
            mean = item["relative" if relative else "difference"]
            lo, hi = item["relative_ci95" if relative else "ci95"]
            value = claim.get("value") if claim["rule"] == "magnitude" else None
            if claim["rule"] == "no-diff":
                value = 0.0
            panel = "legibility" if "/" in metric else "reward" if "reward" in metric else \
                "episode all goals found (mod / orig - 1)"
            panels[panel].append((f"{row.id} {item['label']}", mean, lo, hi, value))
    panels = {k: p for k, p in panels.items() if p}
    if not panels:  # no cell of the paper's claims was run (other layouts)
        return []
    height = max(4.0, 0.18 * max(len(p) for p in panels.values()) + 1.5)
    fig, axes = _figure(5.0 * len(panels) + 1.5, height, 1, len(panels))
    for ax, (title, items) in zip(axes[0], panels.items()):
        y = np.arange(len(items))[::-1]
        ax.errorbar([i[1] for i in items], y, xerr=[[i[1] - i[2] for i in items], [i[3] - i[1] for i in items]],
                    fmt="o", color="black", ms=3, capsize=2, label="ours (95% CI)")
        paper = [(yy, i[4]) for yy, i in zip(y, items) if i[4] is not None]
        if paper:
            ax.plot([p for _, p in paper], [yy for yy, _ in paper], "D", color="red", ms=4,
                    label="the paper (0: \"no difference\")")
        ax.axvline(0.0, color="grey", lw=0.8)
        ax.set_yticks(y)
        ax.set_yticklabels([i[0] for i in items], fontsize=6)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("mod - orig")
        ax.grid(axis="x", alpha=0.3)
    _legend_outside(axes[0][-1])
    return [_save(fig, out_dir, "forest_claims.png")]


ABLATION_METRICS = ("observer/exploit_legibility_both_minus_one", "observer/exploit_minus_explore_legibility",
                    FOUND, "reward_mean")


def plot_forest_ablation(results: dict, out_dir) -> list[Path]:
    """Paired variant - default differences of the modified's switched options."""
    cells = [c for c in results["cells"] if c["role"] == "variant" and c["algorithm"] == "modified"
             and "decay" not in c["variant"]]
    if not cells:
        return []
    fig, axes = _figure(4.2 * len(ABLATION_METRICS) + 1, 0.25 * len(cells) + 1.8, 1, len(ABLATION_METRICS),
                        sharey=True)
    labels = [f"{k}={v} | {c['task']} {c['size']}" for c in cells for k, v in c["variant"].items()]
    y = np.arange(len(cells))[::-1]
    for ax, metric in zip(axes[0], ABLATION_METRICS):
        points = []
        for c in cells:
            comp = find_comparison(results, c["id"], cell_id(c["task"], c["size"], "modified"))
            item = comp["metrics"][metric] if comp else {}
            points.append((item.get("difference", math.nan), *item.get("ci95", [math.nan, math.nan])))
        ax.errorbar([p[0] for p in points], y, xerr=[[p[0] - p[1] for p in points], [p[2] - p[0] for p in points]],
                    fmt="o", color="black", ms=3, capsize=2)
        ax.axvline(0.0, color="grey", lw=0.8)
        ax.set_title(metric.split("/")[-1].replace("_", " "), fontsize=9)
        ax.set_xlabel("variant - default (paired)")
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].set_yticks(y)
    axes[0][0].set_yticklabels(labels, fontsize=7)
    return [_save(fig, out_dir, "forest_ablation.png")]


# -- survival, curves, distributions ---------------------------------------------------------------


def plot_kaplan_meier(results: dict, out_dir) -> list[Path]:
    """A panel per (task, size): both algorithms' Kaplan-Meier curves with bands and medians."""
    tasks, sizes = tasks_and_sizes(results)
    fig, axes = _figure(4.0 * len(sizes) + 1.5, 3.2 * len(tasks), len(tasks), len(sizes))
    for r, task in enumerate(tasks):
        for col, size in enumerate(sizes):
            ax = axes[r][col]
            for algorithm in ALGORITHMS:
                c = find_cell(results, task, size, algorithm)
                if not c:
                    continue
                km = c["survival"]
                times = [0.0] + km["times"]
                ax.step(times, [1.0] + km["survival"], where="post", color=COLORS[algorithm],
                        label=f"{algorithm}: median {km['median']:.0f}, n={c['runs']}")
                ax.fill_between(times, [1.0] + km["lower"], [1.0] + km["upper"], step="post",
                                color=COLORS[algorithm], alpha=0.2)
            ax.set_title(f"{task} {size}", fontsize=9)
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, loc="upper right")
            if r == len(tasks) - 1:
                ax.set_xlabel("episode (from 1)")
            if col == 0:
                ax.set_ylabel("P(not all goals found yet)")
    return [_save(fig, out_dir, "kaplan_meier_all_goals_found.png")]


def plot_learning_curves(results: dict, out_dir) -> list[Path]:
    """Reward and steps per episode, mean with 95% bands, a column per size and task."""
    groups = [(t, s) for s in tasks_and_sizes(results)[1] for t in tasks_and_sizes(results)[0]
              if main_comparison(results, t, s)]
    fig, axes = _figure(3.2 * len(groups) + 1.5, 6.0, 2, len(groups))
    for col, (task, size) in enumerate(groups):
        for row, name in enumerate(("reward", "steps")):
            ax = axes[row][col]
            for algorithm in ALGORITHMS:
                curve = find_cell(results, task, size, algorithm)["curves"][name]
                episodes = np.arange(1, len(curve["mean"]) + 1)
                ax.plot(episodes, curve["mean"], color=COLORS[algorithm], lw=1, label=algorithm)
                ax.fill_between(episodes, curve["lo"], curve["hi"], color=COLORS[algorithm], alpha=0.25)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(f"{task} {size}", fontsize=9)
            else:
                ax.set_xlabel("episode")
        axes[0][0].set_ylabel("reward per episode")
        axes[1][0].set_ylabel("steps per episode")
    _legend_outside(axes[0][-1])
    return [_save(fig, out_dir, "learning_curves.png")]


def plot_violins(results: dict, out_dir) -> list[Path]:
    """Per-run distributions of the two legibility objectives, both algorithms side by side."""
    groups = _groups(results)
    metrics = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility")
    fig, axes = _figure(11, 3.8 * len(metrics), len(metrics), 1, sharex=True)
    x = np.arange(len(groups))
    for ax, metric in zip(axes[:, 0], metrics):
        for j, algorithm in enumerate(ALGORITHMS):
            data, pos = [], []
            for i, (t, s) in enumerate(groups):
                values = np.asarray(find_cell(results, t, s, algorithm)["values"][f"observer/{metric}"], float)
                values = values[np.isfinite(values)]
                if values.size > 1:
                    data.append(values)
                    pos.append(i + (j - 0.5) * 0.4)
            parts = ax.violinplot(data, positions=pos, widths=0.38, showmedians=True)
            for body in parts["bodies"]:
                body.set_facecolor(COLORS[algorithm])
                body.set_alpha(0.6)
            ax.plot([], [], color=COLORS[algorithm], lw=6, label=algorithm)
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_ylabel("per run")
        ax.set_title(LEGIBILITY_LABELS[metric], fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        _legend_outside(ax)
    axes[-1][0].set_xticks(x)
    axes[-1][0].set_xticklabels([f"{t} {s}" for t, s in groups], rotation=30, ha="right")
    return [_save(fig, out_dir, "violins_legibility.png")]


# -- grids: layouts, paths, policies, heat maps, trajectories --------------------------------------------------


def shortest_paths(task: Task, goal: int, start: int | None = None) -> list[list[int]]:
    """Every shortest path from ``start`` (the task's start) to goal ``goal``, as cell lists.

    A depth-first search over the cells that decrease the exact BFS distance
    ``V_goal`` by one, actions tried in the order up, down, left, right.
    """
    dist = task.distances[goal].tolist()
    start = task.start if start is None else start
    if not math.isfinite(dist[start]):
        return []
    paths: list[list[int]] = []
    path = [start]

    def dfs(cellnum: int) -> None:
        if cellnum == task.goals[goal]:
            paths.append(list(path))
            return
        seen = set()
        for action in range(NUM_ACTIONS):
            nxt = task.next_cell(cellnum, action)
            if nxt != cellnum and nxt not in seen and dist[nxt] == dist[cellnum] - 1:
                seen.add(nxt)
                path.append(nxt)
                dfs(nxt)
                path.pop()

    dfs(start)
    return paths


def path_legibility(task: Task, path: Sequence[int], goal: int) -> float:
    """Mean observer legibility ``P(goal | S' -> x)`` over the cells a path enters (``path[1:]``)."""
    posterior = task.observer_posterior()[:, goal].tolist()
    cells = list(path[1:]) or list(path)
    return float(sum(posterior[x] for x in cells) / len(cells))


def least_and_most_legible_paths(task: Task, goal: int) -> tuple[list[int], list[int]]:
    """The least and the most legible shortest path to ``goal`` (by :func:`path_legibility`);
    ties go to the first path in :func:`shortest_paths` order."""
    paths = shortest_paths(task, goal)
    if not paths:
        raise ValueError(f"goal {goal} is unreachable from the start of {task.name}")
    scores = [round(path_legibility(task, p, goal), 12) for p in paths]
    least = paths[scores.index(min(scores))]
    most = paths[scores.index(max(scores))]
    return least, most


def _draw_grid(ax, task: Task, values: np.ndarray | None = None, cmap: str = "viridis", vmin: float = 0.0,
               vmax: float = 1.0, annotate_values: bool = False):
    """The task's grid (walls black, ``S`` and ``G1``, ``G2``), coloured by ``values`` ``[S]`` if given."""
    n = task.size
    image = None
    if values is not None:
        image = ax.imshow(np.asarray(values, dtype=float).reshape(n, n), cmap=cmap, vmin=vmin, vmax=vmax,
                          origin="upper")
        if annotate_values:
            for s in range(n * n):
                r, c = divmod(s, n)
                ax.text(c, r + 0.32, f"{values[s]:.2f}", ha="center", va="center", fontsize=6,
                        color="white" if values[s] < (vmin + vmax) / 2 else "black")
    else:
        ax.imshow(np.ones((n, n)), cmap="Greys", vmin=0.0, vmax=4.0, origin="upper")
    for w in task.walls:
        r, c = divmod(w, n)
        ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, color="black"))
    ax.set_xticks(np.arange(n))
    ax.set_yticks(np.arange(n))
    ax.set_xticks(np.arange(-0.5, n, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, n, 1), minor=True)
    ax.grid(which="minor", color="white" if values is not None else "grey", linewidth=0.8)
    ax.tick_params(which="minor", length=0)
    ax.tick_params(labelsize=6)
    r, c = divmod(task.start, n)
    ax.text(c, r, "S", ha="center", va="center", fontsize=11, fontweight="bold", color="red")
    for g, cell in enumerate(task.goals):
        r, c = divmod(cell, n)
        ax.text(c, r, f"G{g + 1}", ha="center", va="center", fontsize=10, fontweight="bold", color="red")
    return image


def _draw_path(ax, task: Task, path: Sequence[int], color: str = "white", offset: float = 0.0, **kwargs) -> None:
    n = task.size
    pts = np.array([divmod(s, n) for s in path], dtype=float)  # (row, col)
    ax.plot(pts[:, 1] + offset, pts[:, 0] + offset, color=color, **kwargs)
    for (r0, c0), (r1, c1) in zip(pts[:-1], pts[1:]):
        if (r0, c0) != (r1, c1):
            ax.annotate("", xy=(c1 + offset, r1 + offset), xytext=(c0 + offset, r0 + offset),
                        arrowprops={"arrowstyle": "->", "color": color, "lw": kwargs.get("linewidth", 1.5)})


def plot_optimal_paths(out_dir, task: Task | None = None, goal: int = 0) -> list[Path]:
    """Figs. 1 and 2 analogues: the least and the most legible optimal path (default
    classic 5, goal G1), each cell coloured by its observer legibility for that goal."""
    task = task or paper_task("classic", 5)
    least, most = least_and_most_legible_paths(task, goal)
    posterior = task.observer_posterior()[:, goal].numpy()
    count = len(shortest_paths(task, goal))
    paths = []
    for kind, path, number in (("least", least, 1), ("most", most, 2)):
        fig, axes = _figure(5.6, 5.0)
        ax = axes[0][0]
        image = _draw_grid(ax, task, posterior, annotate_values=task.size <= 7)
        _draw_path(ax, task, path, color="red", linewidth=2.0)
        fig.colorbar(image, ax=ax, label=f"observer legibility P(G{goal + 1} | S' -> x)")
        ax.set_title(f"Fig. {number} analogue: the {kind} legible optimal path, {task.name.replace('_', ' ')}\n"
                     f"to G{goal + 1}: mean P(G{goal + 1} | S'->x) = {path_legibility(task, path, goal):.3f} "
                     f"({count} shortest paths)", fontsize=9)
        paths.append(_save(fig, out_dir, f"fig0{number}_{kind}_legible_optimal_path_{task.name}.png"))
    return paths


def plot_layouts(out_dir, sizes: Sequence[int] = (3, 5, 9), tasks: Sequence[str] = PAPER_TASKS) -> list[Path]:
    """Figs. 3-5 analogues: every layout, a row per task and a column per size."""
    fig, axes = _figure(3.2 * len(sizes), 3.2 * len(tasks), len(tasks), len(sizes))
    for r, name in enumerate(tasks):
        for c, size in enumerate(sizes):
            _draw_grid(axes[r][c], layout_task(name, size))
            axes[r][c].set_title(f"{name} {size}", fontsize=9)
    return [_save(fig, out_dir, "fig03_05_layouts.png")]


ARROWS = {0: (0.0, -0.35), 1: (0.0, 0.35), 2: (-0.35, 0.0), 3: (0.35, 0.0)}  # up, down, left, right as (dx, dy)


def plot_policy(results: dict, out_dir, task_name: str = "classic", size: int = 9) -> list[Path]:
    """Greedy arrows over the value map of the runs' mean final Q, a panel per Q-table."""
    cells = [find_cell(results, task_name, size, a) for a in ALGORITHMS]
    if not all(c and "policy" in c for c in cells):
        return []
    task = layout_task(task_name, size)
    panels = [(c["algorithm"], g, c["policy"]) for c in cells for g in range(len(c["policy"]["value"]))]
    fig, axes = _figure(4.6 * len(panels), 4.4, 1, len(panels))
    values = np.asarray([p["value"][g] for _, g, p in panels], dtype=float)
    vmin, vmax = float(np.nanmin(values)), float(np.nanmax(values))
    for ax, (algorithm, g, policy) in zip(axes[0], panels):
        image = _draw_grid(ax, task, policy["value"][g], cmap="magma", vmin=vmin, vmax=vmax)
        for s, action in enumerate(policy["greedy"][g]):
            if s in task.walls or s in task.goals:
                continue
            r, c = divmod(s, size)
            dx, dy = ARROWS[action]
            ax.arrow(c - dx / 2, r - dy / 2, dx, dy, head_width=0.18, length_includes_head=True, color="cyan")
        table = "one table" if len(policy["value"]) == 1 else f"table of G{g + 1}"
        ax.set_title(f"{algorithm}, {table}", fontsize=9)
    fig.colorbar(image, ax=list(axes[0]), label="max_a Q (mean over runs)", shrink=0.8)
    return [_save(fig, out_dir, f"policy_{task_name}_{size}.png")]


def plot_heatmaps(results: dict, out_dir, task_name: str = "classic", size: int = 9) -> list[Path]:
    """Visits per run and mean observer legibility per cell, exploitation and exploration apart."""
    cells = [find_cell(results, task_name, size, a) for a in ALGORITHMS]
    if not all(c and "grid" in c for c in cells):
        return []
    task = layout_task(task_name, size)
    kinds = [("visits_exploit", "visits per run, exploitation"), ("visits_explore", "visits per run, exploration"),
             ("legibility_exploit", "legibility, exploitation"), ("legibility_explore", "legibility, exploration")]
    fig, axes = _figure(4.2 * len(kinds), 8.4, 2, len(kinds))
    for col, (key, title) in enumerate(kinds):
        top = max(float(np.nanmax(np.asarray(c["grid"][key], float))) for c in cells) if "visits" in key else 1.0
        for row, c in enumerate(cells):
            image = _draw_grid(axes[row][col], task, c["grid"][key], cmap="viridis", vmin=0.0, vmax=top)
            axes[row][col].set_title(f"{c['algorithm']}: {title}", fontsize=8)
        fig.colorbar(image, ax=[axes[0][col], axes[1][col]], shrink=0.6)
    return [_save(fig, out_dir, f"heatmaps_{task_name}_{size}.png")]


def plot_trajectories(results: dict, out_dir, task_name: str = "classic", size: int = 9) -> list[Path]:
    """The first run's early and late goal-reaching episodes (stored in the results), per algorithm."""
    cells = [find_cell(results, task_name, size, a) for a in ALGORITHMS]
    if not all(c and c.get("trajectory") for c in cells):
        return []
    task = layout_task(task_name, size)
    fig, axes = _figure(10, 10, 2, 2)
    for row, c in enumerate(cells):
        episodes = c["trajectory"]
        half = len(episodes) // 2 or 1
        for col, (phase, chosen) in enumerate((("early", episodes[:half]), ("late", episodes[half:]))):
            ax = axes[row][col]
            _draw_grid(ax, task)
            for i, ep in enumerate(chosen):
                offset = (i - (len(chosen) - 1) / 2) * 0.12
                color = f"C{i + 3 * col}"
                _draw_path(ax, task, ep["cells"], color=color, offset=offset, linewidth=1.6,
                           label=f"episode {ep['episode'] + 1}: G{ep['goal'] + 1}, {len(ep['explore'])} steps")
                for cell, explored in zip(ep["cells"][1:], ep["explore"]):
                    if explored:
                        r, col_ = divmod(cell, size)
                        ax.plot(col_ + offset, r + offset, ".", color=color, markersize=5)
            if chosen:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.04), framealpha=0.8)
            ax.set_title(f"{c['algorithm']}, {phase}", fontsize=10)
    fig.suptitle(f"Learned trajectories, {task_name} {size}, the first run; dots mark exploration moves", fontsize=11)
    return [_save(fig, out_dir, f"trajectories_{task_name}_{size}.png")]


def animate_episodes(results: dict, out_dir, task_name: str = "classic", size: int = 9) -> list[Path]:
    """A GIF of the first run's first and last goal-reaching episode, both algorithms
    side by side: the grids drawn once by matplotlib, the agent's moves added frame
    by frame with Pillow (a matplotlib dependency)."""
    from PIL import Image, ImageDraw

    cells = [find_cell(results, task_name, size, a) for a in ALGORITHMS]
    if not all(c and c.get("trajectory") for c in cells):
        return []
    task = layout_task(task_name, size)
    shown = [(c["algorithm"], phase, ep) for c in cells
             for phase, ep in (("early", c["trajectory"][0]), ("late", c["trajectory"][-1]))]
    fig, axes = _figure(3.0 * len(shown), 3.4, 1, len(shown))
    fig.set_dpi(70)
    for ax, (algorithm, phase, ep) in zip(axes[0], shown):
        _draw_grid(ax, task)
        ax.set_title(f"{algorithm}, {phase}: episode {ep['episode'] + 1}, {len(ep['explore'])} steps", fontsize=7)
    fig.canvas.draw()
    background = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB")
    height = background.height
    pixels = [[(float(x), height - float(y)) for x, y in
               ax.transData.transform([(divmod(s, size)[1], divmod(s, size)[0]) for s in ep["cells"]])]
              for ax, (_, _, ep) in zip(axes[0], shown)]
    colors = [COLORS[algorithm] for algorithm, _, _ in shown]
    frames = []
    for k in range(max(len(p) for p in pixels)):
        frame = background.copy()
        draw = ImageDraw.Draw(frame)
        for points, color in zip(pixels, colors):
            upto = points[: k + 1]
            if len(upto) > 1:
                draw.line(upto, fill=color, width=2)
            x, y = upto[-1]
            draw.ellipse((x - 5, y - 5, x + 5, y + 5), fill=color)
        frames.append(frame)
    path = Path(out_dir) / f"episode_{task_name}_{size}.gif"
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=150, loop=0)
    return [path]


def plot_bench_throughput(out: dict, path) -> Path:
    """The benchmark figure: agent-steps/s against the batch (classic 9) and the grid size, one line per
    algorithm and backend (dashed for the compiled one), ticks at the values run."""
    fig, axes = _figure(11, 4.2, 1, 2)
    left, right = axes[0]
    backends = sorted({r.get("backend", "torch") for r in out["throughput"]})
    for algorithm in ALGORITHMS:
        for backend in backends:
            style = "o--" if backend == "compiled" else "o-"
            label = f"{algorithm}, {backend}" if len(backends) > 1 else algorithm
            for ax, table, x in ((left, "throughput", "batch"), (right, "scaling", "size")):
                rows = [r for r in out[table] if r["algorithm"] == algorithm and r.get("backend", "torch") == backend]
                ax.plot([r[x] for r in rows], [r["steps_per_second"] for r in rows], style, color=COLORS[algorithm],
                        label=label)
    for r in out["reference"]:
        left.axhline(r["steps_per_second"], ls="--", lw=1, color=COLORS[r["algorithm"]],
                     label=f"plain Python ({r['algorithm']})")
    batches = sorted({r["batch"] for r in out["throughput"]})
    grid_sizes = sorted({r["size"] for r in out["scaling"]})
    for ax, ticks, xlabel in ((left, batches, "runs in the batch B (classic 9)"),
                              (right, grid_sizes, "grid side N (classic)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(ticks)
        ax.set_xticklabels([str(t) for t in ticks], fontsize=8)
        ax.minorticks_off()
        ax.set_xlabel(xlabel)
        ax.set_ylabel("agent-steps / s")
        ax.grid(True, alpha=0.3)
    left.set_title("Fast-loop throughput vs batch size", fontsize=10)
    right.set_title(f"Throughput vs grid size, B = {out['spec']['scaling_batch']}", fontsize=10)
    _legend_outside(right)
    left.legend(fontsize=7, loc="lower right")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight", metadata={"Software": None})
    return path


# -- all figures -----------------------------------------------------------------------------------


# The drawings of make_figures, costliest first (measured on the paper's results), so that
# workers that take them in this order finish together.
_COSTLIEST_FIRST = ("animate_episodes", "plot_trajectories", "plot_learning_curves", "plot_heatmaps",
                    "plot_kaplan_meier", "plot_reward_over_time", "plot_layouts", "plot_forest_claims")
_drawings: list[partial] = []  # the drawings a forked worker draws (inherited, not pickled)


def _draw(index: int) -> list[Path]:
    return _drawings[index]()


def make_figures(results: dict, out_dir, *, detail_task: tuple[str, int] = ("classic", 9),
                 animate: bool = True, workers: int = 1) -> list[Path]:
    """Draws every figure of ``results`` into ``out_dir``; returns the written paths.

    ``detail_task`` is the cell of the per-cell figures (policy, heat maps,
    trajectories, the GIF); they are skipped when it was not run. With
    ``workers > 1`` (and the ``fork`` start method) the figures are drawn in
    that many forked processes, the same files in the same order.
    """
    global _drawings
    out_dir = Path(out_dir)
    tasks, sizes = tasks_and_sizes(results)
    task, size = detail_task
    drawings = [partial(plot_layouts, out_dir, sizes, tasks), partial(plot_optimal_paths, out_dir)]
    drawings += [partial(plot, results, out_dir) for plot in (
        plot_fig6, plot_fig7, plot_reward_over_time, plot_forest_claims, plot_forest_ablation, plot_kaplan_meier,
        plot_learning_curves, plot_violins, plot_agent_scores)]
    drawings += [partial(plot, results, out_dir, task, size) for plot in (
        (plot_policy, plot_heatmaps, plot_trajectories) + ((animate_episodes,) if animate else ()))]
    if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [path for draw in drawings for path in draw()]
    order = sorted(range(len(drawings)), key=lambda i: _cost_rank(drawings[i].func.__name__))
    _drawings = drawings
    pool = multiprocessing.get_context("fork").Pool(min(workers, len(drawings)), initializer=_default_signals)
    try:
        drawn = dict(zip(order, pool.map(_draw, order, chunksize=1)))
        pool.close()
        pool.join()
    finally:
        pool.terminate()
        _drawings = []
    return [path for i in range(len(drawings)) for path in drawn[i]]


def _default_signals() -> None:
    """A figure worker leaves interrupts to its parent and ends quietly on SIGTERM
    (a fork inherits the parent's handlers, such as the CLI's SIGTERM -> exception)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _cost_rank(name: str) -> int:
    return _COSTLIEST_FIRST.index(name) if name in _COSTLIEST_FIRST else len(_COSTLIEST_FIRST)
