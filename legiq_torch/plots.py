"""The figures of the reproduction, drawn from a ``results.json`` document.

Every figure is a PNG (matplotlib, Agg backend) with labelled axes and a
title; error bars are the 95% intervals stored in the results (nothing is
recomputed here). The paper's figures have analogues:

* Fig. 6, exploitation legibility knowing both goals minus one goal, per task
  and size, both algorithms (:func:`plot_exploit_both_minus_one`);
* Fig. 7, exploitation minus exploration legibility, and the per-step mean
  legibility (:func:`plot_exploit_minus_explore`, :func:`plot_mean_step_legibility`);
* Figs. 8-10, the average reward over time of classic 3, 5, 9, and the same
  for behind and between (:func:`plot_reward_over_time`);
* the episode by which all goals were found (:func:`plot_episode_all_goals_found`);
* Figs. 1 and 2, the least and the most legible optimal path of classic 5
  (:func:`plot_optimal_paths`), from an enumeration of every shortest path
  (:func:`shortest_paths`);
* a learned agent's early and late trajectories (:func:`plot_trajectories`),
  which runs one learning run of each algorithm itself.

:func:`make_figures` draws all of them.

Examples:
    >>> from legiq_torch.tasks import paper_task
    >>> task = paper_task("classic", 3)
    >>> [path for path in shortest_paths(task, 0)]  # start 1, goal 6: left-down-down, down-left-down, ...
    [[1, 4, 7, 6], [1, 4, 3, 6], [1, 0, 3, 6]]
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .tasks import NUM_ACTIONS, PAPER_TASKS, Task, paper_task  # noqa: E402

ALGORITHM_ORDER = ("original", "modified")
COLORS = {"original": "#1f77b4", "modified": "#ff7f0e"}
LEGIBILITY_LABELS = {
    "exploit_legibility_both_minus_one": "exploitation legibility, both goals known - one goal known",
    "exploit_minus_explore_legibility": "legibility of exploitation - exploration steps",
    "mean_step_legibility": "mean legibility per step (whole learning phase)",
}
# Figure file names (stems); the report uses them for captions.
FIGURE_NAMES = {
    "both_minus_one": "fig06_exploit_legibility_both_minus_one.png",
    "exploit_minus_explore": "fig07_exploit_minus_explore_legibility.png",
    "mean_step": "fig07b_mean_step_legibility.png",
    "agent": "agent_legibility_metrics.png",
    "found": "episode_all_goals_found.png",
    "least_path": "fig01_least_legible_optimal_path_classic_5.png",
    "most_path": "fig02_most_legible_optimal_path_classic_5.png",
}
DPI = 110


def reward_figure_name(task: str) -> str:
    """The file name of the reward-over-time figure of ``task`` (Figs. 8-10 for classic)."""
    return f"fig08_10_reward_over_time_{task}.png" if task == "classic" else f"reward_over_time_{task}.png"


def trajectory_figure_name(task: str, size: int) -> str:
    """The file name of the learned-trajectories figure of ``task`` at ``size``."""
    return f"trajectories_{task}_{size}.png"


# -- the results document --------------------------------------------------------


def tasks_and_sizes(results: dict) -> tuple[list[str], list[int]]:
    """The tasks and sizes of the results' main cells, in the spec's order."""
    spec = results.get("spec", {})
    present = {(c["task"], c["size"]) for c in results["cells"]}
    tasks = [t for t in spec.get("tasks", []) if any(p[0] == t for p in present)]
    sizes = [s for s in spec.get("sizes", []) if any(p[1] == s for p in present)]
    for task, size in sorted(present, key=lambda p: (_order(PAPER_TASKS, p[0]), p[1])):
        if task not in tasks:
            tasks.append(task)
        if size not in sizes:
            sizes.append(size)
    return tasks, sizes


def _order(seq: Sequence, item) -> int:
    return seq.index(item) if item in seq else len(seq)


def cell(results: dict, task: str, size: int, algorithm: str) -> dict | None:
    """The main cell of ``(task, size, algorithm)``, ``None`` when it was not run."""
    for c in results["cells"]:
        if c["task"] == task and c["size"] == size and c["algorithm"] == algorithm:
            return c
    return None


def comparison(results: dict, task: str, size: int) -> dict | None:
    """The modified-minus-original comparison of ``(task, size)``, ``None`` when not run."""
    for c in results.get("comparisons", []):
        if c["task"] == task and c["size"] == size:
            return c
    return None


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def _error(summary: dict) -> tuple[float, float, float]:
    """``(mean, lower error, upper error)`` of a ``mean_ci`` summary; nan-safe."""
    mean = summary.get("mean", math.nan)
    lo, hi = summary.get("ci95", [math.nan, math.nan])
    if not _finite(mean):
        return math.nan, 0.0, 0.0
    low = mean - lo if _finite(lo) else 0.0
    high = hi - mean if _finite(hi) else 0.0
    return mean, max(low, 0.0), max(high, 0.0)


# -- grouped bars ----------------------------------------------------------------


def _grouped_bars(ax, results: dict, get_summary, get_comparison, ylabel: str, zero_line: bool = True,
                  annotate=None) -> None:
    """Bars of both algorithms for every (task, size), 95% error bars, ``*`` where the
    Welch difference excludes zero."""
    tasks, sizes = tasks_and_sizes(results)
    groups = [(t, s) for t in tasks for s in sizes if cell(results, t, s, "original") or cell(results, t, s, "modified")]
    width = 0.38
    x = np.arange(len(groups))
    tops = []
    for j, algorithm in enumerate(ALGORITHM_ORDER):
        means, lows, highs = [], [], []
        for task, size in groups:
            c = cell(results, task, size, algorithm)
            mean, low, high = _error(get_summary(c)) if c else (math.nan, 0.0, 0.0)
            means.append(mean)
            lows.append(low)
            highs.append(high)
        heights = np.nan_to_num(np.array(means, dtype=float), nan=0.0)
        pos = x + (j - 0.5) * width
        ax.bar(pos, heights, width, color=COLORS[algorithm], label=algorithm,
               yerr=[lows, highs], capsize=3, error_kw={"elinewidth": 1})
        for p, m in zip(pos, means):
            if not _finite(m):
                ax.text(p, 0.0, "n/a", ha="center", va="bottom", fontsize=7, rotation=90)
        tops.extend(h + e for h, e in zip(heights, highs))
        tops.extend(h - e for h, e in zip(heights, lows))
    span = (max(tops) - min(min(tops), 0.0)) if tops else 1.0
    span = span if span > 0 else 1.0
    for i, (task, size) in enumerate(groups):
        comp = comparison(results, task, size)
        d = get_comparison(comp) if comp else None
        ends = []
        for a in ALGORITHM_ORDER:
            c = cell(results, task, size, a)
            if c:
                mean, _, high = _error(get_summary(c))
                if _finite(mean):
                    ends.append(mean + high)
        top = max(ends + [0.0])
        if d and d.get("excludes_zero"):
            ax.text(i, top + 0.03 * span, "*", ha="center", va="bottom", fontsize=13, fontweight="bold")
        if annotate is not None:
            text = annotate(task, size)
            if text:
                ax.text(i, top + 0.09 * span, text, ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x)
    ax.set_xticklabels([f"{t} {s}" for t, s in groups], rotation=30, ha="right")
    ax.set_xlabel("task and grid size")
    ax.set_ylabel(ylabel)
    if zero_line:
        ax.axhline(0.0, color="black", linewidth=0.8)
    ax.margins(y=0.15)
    ax.legend(loc="best", fontsize=8, title="* Welch 95% CI of mod - orig excludes 0", title_fontsize=7)
    ax.grid(axis="y", alpha=0.3)


def _save(fig, out_dir: Path, name: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / name
    fig.savefig(path, dpi=DPI, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return path


def _legibility_bars(results: dict, out_dir: Path, metric: str, name: str, title: str,
                     reading: str = "observer") -> Path:
    key = "metrics" if reading == "observer" else "agent_metrics"
    fig, ax = plt.subplots(figsize=(9, 4.8))
    _grouped_bars(
        ax,
        results,
        lambda c: c[key][metric],
        lambda comp: comp[reading][metric],
        f"{LEGIBILITY_LABELS[metric]}\n({reading} score; mean over runs, 95% CI)",
    )
    ax.set_title(title)
    return _save(fig, Path(out_dir), name)


def plot_exploit_both_minus_one(results: dict, out_dir) -> list[Path]:
    """Fig. 6 analogue: exploitation legibility knowing both goals minus one goal (observer score)."""
    return [_legibility_bars(
        results, out_dir, "exploit_legibility_both_minus_one", FIGURE_NAMES["both_minus_one"],
        "Fig. 6 analogue: exploitation legibility, both goals known minus one goal known",
    )]


def plot_exploit_minus_explore(results: dict, out_dir) -> list[Path]:
    """Fig. 7 analogue: legibility of exploitation minus exploration steps (observer score)."""
    return [_legibility_bars(
        results, out_dir, "exploit_minus_explore_legibility", FIGURE_NAMES["exploit_minus_explore"],
        "Fig. 7 analogue: legibility during exploitation minus exploration",
    )]


def plot_mean_step_legibility(results: dict, out_dir) -> list[Path]:
    """Companion of Fig. 7: the mean observer legibility per step of the learning phase."""
    return [_legibility_bars(
        results, out_dir, "mean_step_legibility", FIGURE_NAMES["mean_step"],
        "Fig. 7 companion: mean legibility per step over the learning phase",
    )]


def plot_agent_legibility(results: dict, out_dir) -> list[Path]:
    """The three legibility metrics with the agent's own score (section 3 formula), one panel each."""
    metrics = list(LEGIBILITY_LABELS)
    fig, axes = plt.subplots(len(metrics), 1, figsize=(9, 4.2 * len(metrics)))
    for ax, metric in zip(axes, metrics):
        _grouped_bars(ax, results, lambda c, m=metric: c["agent_metrics"][m],
                      lambda comp, m=metric: comp["agent"][m], "agent score\n(mean, 95% CI)")
        ends = []
        for c in results["cells"]:
            summary = c["agent_metrics"][metric]
            ends += [abs(v) for v in [summary["mean"], *summary["ci95"]] if _finite(v)]
        scale = ""
        if ends and max(ends) > 10.0:  # the agent's score is unbounded with propagated distances
            ax.set_yscale("symlog", linthresh=0.1)
            scale = " (symlog axis: the agent's score is unbounded)"
        ax.set_title(LEGIBILITY_LABELS[metric] + scale, fontsize=10)
    fig.suptitle("Legibility metrics scored with the agent's own legibility L(x, G*)", y=1.0)
    fig.tight_layout()
    return [_save(fig, Path(out_dir), FIGURE_NAMES["agent"])]


def plot_episode_all_goals_found(results: dict, out_dir) -> list[Path]:
    """The episode (from 1) by whose end both goals were visited; censored fractions annotated."""

    def censored(task, size):
        parts = []
        for a in ALGORITHM_ORDER:
            c = cell(results, task, size, a)
            f = c["metrics"]["episode_all_goals_found"].get("censored_fraction") if c else None
            if _finite(f) and f > 0:
                parts.append(f"{a[0]}:{100 * f:.0f}%")
        return ("cens. " + " ".join(parts)) if parts else ""

    fig, ax = plt.subplots(figsize=(9, 4.8))
    _grouped_bars(
        ax, results, lambda c: c["metrics"]["episode_all_goals_found"],
        lambda comp: comp["episode_all_goals_found"],
        "episode all goals found (from 1)\n(mean over runs, 95% CI; censored runs = episode count)",
        annotate=censored,
    )
    ax.set_title("Average episode by which all goals were found (o/m: censored runs, never found)")
    return [_save(fig, Path(out_dir), FIGURE_NAMES["found"])]


# -- reward over time --------------------------------------------------------------


def plot_reward_over_time(results: dict, out_dir) -> list[Path]:
    """Figs. 8-10 analogues: mean episode return per 20% slice, one figure per task,
    one panel per size; ``*`` marks slices whose Welch difference excludes zero."""
    tasks, sizes = tasks_and_sizes(results)
    paths = []
    fig_numbers = {3: "Fig. 8", 5: "Fig. 9", 9: "Fig. 10"}
    for task in tasks:
        run_sizes = [s for s in sizes if cell(results, task, s, "original") or cell(results, task, s, "modified")]
        fig, axes = plt.subplots(1, len(run_sizes), figsize=(4.6 * len(run_sizes), 4.2), squeeze=False)
        for ax, size in zip(axes[0], run_sizes):
            slices = None
            for j, algorithm in enumerate(ALGORITHM_ORDER):
                c = cell(results, task, size, algorithm)
                if not c:
                    continue
                points = [_error(p) for p in c["metrics"]["reward_over_time"]]
                slices = len(points)
                xs = np.arange(1, slices + 1) + (j - 0.5) * 0.08
                ax.errorbar(xs, [p[0] for p in points], yerr=[[p[1] for p in points], [p[2] for p in points]],
                            color=COLORS[algorithm], marker="o", capsize=3, label=algorithm)
            comp = comparison(results, task, size)
            if comp and slices:
                for i, d in enumerate(comp["reward_over_time"]):
                    if d.get("excludes_zero"):
                        ax.annotate("*", (i + 1, 1.0), xycoords=("data", "axes fraction"), ha="center",
                                    va="top", fontsize=13, fontweight="bold")
            slices = slices or 5
            ax.set_xticks(np.arange(1, slices + 1))
            ax.set_xticklabels([f"{100 * i // slices}-{100 * (i + 1) // slices}%" for i in range(slices)], fontsize=8)
            ax.set_xlabel("slice of the episodes")
            ax.set_ylabel("average reward per episode (95% CI)")
            label = f" ({fig_numbers[size]} analogue)" if task == "classic" and size in fig_numbers else ""
            ax.set_title(f"{task} {size}{label}", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="lower right")
        fig.suptitle(f"Average reward over time, {task} (* = Welch 95% CI of mod - orig excludes 0)", fontsize=11)
        fig.tight_layout()
        paths.append(_save(fig, Path(out_dir), reward_figure_name(task)))
    return paths


# -- optimal paths (Figs. 1 and 2) -----------------------------------------------------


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


def _draw_grid(ax, task: Task, values: np.ndarray | None = None, cmap: str = "viridis", label: str = "",
               annotate_values: bool = False):
    n = task.size
    image = None
    if values is not None:
        image = ax.imshow(values.reshape(n, n), cmap=cmap, vmin=0.0, vmax=1.0, origin="upper")
        if annotate_values:
            for s in range(n * n):
                r, c = divmod(s, n)
                v = values[s]
                ax.text(c, r + 0.32, f"{v:.2f}", ha="center", va="center", fontsize=6,
                        color="white" if v < 0.55 else "black")
    else:
        ax.imshow(np.ones((n, n)), cmap="Greys", vmin=0.0, vmax=4.0, origin="upper")
    for w in task.walls:
        r, c = divmod(w, n)
        ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, color="black"))
    ax.set_xticks(np.arange(n))
    ax.set_yticks(np.arange(n))
    ax.set_xticks(np.arange(-0.5, n, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, n, 1), minor=True)
    ax.grid(which="minor", color="white" if values is not None else "grey", linewidth=0.8)
    ax.tick_params(which="minor", length=0)
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    r, c = divmod(task.start, n)
    ax.text(c, r, "S", ha="center", va="center", fontsize=12, fontweight="bold", color="red")
    for g, cellnum in enumerate(task.goals):
        r, c = divmod(cellnum, n)
        ax.text(c, r, f"G{g + 1}", ha="center", va="center", fontsize=11, fontweight="bold", color="red")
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
    for kind, path, name, number in (("least", least, FIGURE_NAMES["least_path"], 1),
                                     ("most", most, FIGURE_NAMES["most_path"], 2)):
        if task.name != "classic_5":
            name = name.replace("classic_5", task.name)
        fig, ax = plt.subplots(figsize=(5.6, 5.0))
        image = _draw_grid(ax, task, posterior, annotate_values=task.size <= 7)
        _draw_path(ax, task, path, color="red", linewidth=2.0)
        fig.colorbar(image, ax=ax, label=f"observer legibility P(G{goal + 1} | S' -> x)")
        ax.set_title(
            f"Fig. {number} analogue: the {kind} legible optimal path, {task.name.replace('_', ' ')}\n"
            f"to G{goal + 1}: mean P(G{goal + 1} | S'->x) = {path_legibility(task, path, goal):.3f} "
            f"({count} shortest paths)",
            fontsize=9,
        )
        paths.append(_save(fig, Path(out_dir), name))
    return paths


# -- learned trajectories ----------------------------------------------------------------


def learning_episodes(task: Task, config, seed: int = 0, engine: str = "learner") -> list[dict]:
    """One learning run of ``config`` on ``task``; per episode its cells, explore flags and goal.

    ``engine="learner"`` runs :func:`legiq_torch.learners.make_learner` with one
    run; ``"reference"`` the plain-Python reference learner (its oracle).

    Returns:
        one dict per episode: ``episode``, ``cells`` (start then each cell
        entered), ``explore`` (one flag per move) and ``goal`` (-1 none).
    """
    episodes: dict[int, dict] = {}
    if engine == "learner":
        from .learners import make_learner

        records = make_learner(task, config, 1, seed=seed).run(progress=False).records
        active = records["active"][:, 0].tolist()
        rows = zip(records["episode"][:, 0].tolist(), records["state"][:, 0].tolist(),
                   records["next_state"][:, 0].tolist(), records["explore"][:, 0].tolist(),
                   records["goal_entered"][:, 0].tolist())
        rows = [row for row, on in zip(rows, active) if on]
    elif engine == "reference":
        from .reference import run_reference_batch

        run = run_reference_batch(task, config, seed, [0])[0]
        rows = list(zip(run.episodes, run.states, run.next_states, run.explore, run.goals_entered))
    else:
        raise ValueError(f"engine: expected 'learner' or 'reference', got {engine!r}")
    for e, s, s2, explore, goal in rows:
        ep = episodes.setdefault(int(e), {"episode": int(e), "cells": [int(s)], "explore": [], "goal": -1})
        ep["cells"].append(int(s2))
        ep["explore"].append(bool(explore))
        if goal >= 0:
            ep["goal"] = int(goal)
    return [episodes[e] for e in sorted(episodes)]


def plot_trajectories(out_dir, task_name: str = "classic", size: int = 9, seed: int = 0, options: dict | None = None,
                      shown: int = 3, engine: str = "learner") -> list[Path]:
    """A learned agent's paths early and late in learning: one run of each algorithm
    (``paper_config``, ``seed``), the first and the last ``shown`` episodes that
    ended in a goal; a panel per algorithm x early/late. Exploration moves are dotted."""
    from .config import paper_config

    task = paper_task(task_name, size)
    fig, axes = plt.subplots(2, 2, figsize=(10, 10))
    palette = plt.get_cmap("tab10")
    for row, algorithm in enumerate(ALGORITHM_ORDER):
        config = paper_config(algorithm, size, **(options or {}))
        episodes = [ep for ep in learning_episodes(task, config, seed, engine) if ep["goal"] >= 0]
        for col, (phase, chosen) in enumerate((("early", episodes[:shown]), ("late", episodes[-shown:]))):
            ax = axes[row][col]
            _draw_grid(ax, task)
            for i, ep in enumerate(chosen):
                offset = (i - (len(chosen) - 1) / 2) * 0.12
                color = palette(i + 3 * col)
                _draw_path(ax, task, ep["cells"], color=color, offset=offset, linewidth=1.6,
                           label=f"episode {ep['episode'] + 1}: G{ep['goal'] + 1}, {len(ep['explore'])} steps")
                n = task.size
                for s2, explored in zip(ep["cells"][1:], ep["explore"]):
                    if explored:
                        r, c = divmod(s2, n)
                        ax.plot(c + offset, r + offset, ".", color=color, markersize=5)
            if not chosen:
                ax.text(0.5, 0.5, "no episode ended in a goal", transform=ax.transAxes, ha="center")
            else:
                ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
            ax.set_title(f"{algorithm}, {phase}: {'first' if phase == 'early' else 'last'} {len(chosen)} "
                         f"episodes ending in a goal", fontsize=10)
    fig.suptitle(f"Learned trajectories, {task_name} {size}, one learning run (seed {seed}); "
                 f"dots mark exploration moves", fontsize=11)
    fig.tight_layout()
    return [_save(fig, Path(out_dir), trajectory_figure_name(task_name, size))]


# -- all figures --------------------------------------------------------------------------


def make_figures(results: dict, out_dir, *, trajectory_task: tuple[str, int] = ("classic", 9),
                 trajectory_engine: str = "reference", path_goal: int = 0) -> list[Path]:
    """Draws every figure of ``results`` into ``out_dir``; returns the written paths.

    The trajectory picture replays one learning run per algorithm. By default
    it uses the plain-Python reference, which follows the same rules (tested
    step for step against the tensor learner in float64) and runs one run
    about a hundred times faster than a batch of one.
    """
    out_dir = Path(out_dir)
    paths: list[Path] = []
    paths += plot_exploit_both_minus_one(results, out_dir)
    paths += plot_exploit_minus_explore(results, out_dir)
    paths += plot_mean_step_legibility(results, out_dir)
    paths += plot_agent_legibility(results, out_dir)
    paths += plot_reward_over_time(results, out_dir)
    paths += plot_episode_all_goals_found(results, out_dir)
    paths += plot_optimal_paths(out_dir, goal=path_goal)
    if trajectory_task:
        task_name, size = trajectory_task
        options = results.get("spec", {}).get("options") or {}
        paths += plot_trajectories(out_dir, task_name, size, seed=int(results.get("seed", 0)), options=options,
                                   engine=trajectory_engine)
    return paths
