"""The figures drawn on the grid: the layouts (Figs. 3-5 analogues), the least and the
most legible optimal path (Figs. 1-2), and, from a results document, one cell's
learned policy, visit and legibility heat maps, trajectories and an animated
episode (a GIF, with Pillow).

Examples:
    >>> from legiq_torch.core.tasks import paper_task
    >>> task = paper_task("classic", 3)
    >>> [path for path in shortest_paths(task, 0)]  # start 1, goal 6: left-down-down, down-left-down, ...
    [[1, 4, 7, 6], [1, 4, 3, 6], [1, 0, 3, 6]]
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.patches import Rectangle

from legiq_torch.core.tasks import NUM_ACTIONS, PAPER_TASKS, Task, layout_task, paper_task
from legiq_torch.report.figure_style import ALGORITHMS, COLORS, figure, save
from legiq_torch.results.schema import find_cell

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
        fig, axes = figure(5.6, 5.0)
        ax = axes[0][0]
        image = _draw_grid(ax, task, posterior, annotate_values=task.size <= 7)
        _draw_path(ax, task, path, color="red", linewidth=2.0)
        fig.colorbar(image, ax=ax, label=f"observer legibility P(G{goal + 1} | S' -> x)")
        ax.set_title(f"Fig. {number} analogue: the {kind} legible optimal path, {task.name.replace('_', ' ')}\n"
                     f"to G{goal + 1}: mean P(G{goal + 1} | S'->x) = {path_legibility(task, path, goal):.3f} "
                     f"({count} shortest paths)", fontsize=9)
        paths.append(save(fig, out_dir, f"fig0{number}_{kind}_legible_optimal_path_{task.name}.png"))
    return paths


def plot_layouts(out_dir, sizes: Sequence[int] = (3, 5, 9), tasks: Sequence[str] = PAPER_TASKS) -> list[Path]:
    """Figs. 3-5 analogues: every layout, a row per task and a column per size."""
    fig, axes = figure(3.2 * len(sizes), 3.2 * len(tasks), len(tasks), len(sizes))
    for r, name in enumerate(tasks):
        for c, size in enumerate(sizes):
            _draw_grid(axes[r][c], layout_task(name, size))
            axes[r][c].set_title(f"{name} {size}", fontsize=9)
    return [save(fig, out_dir, "fig03_05_layouts.png")]


ARROWS = {0: (0.0, -0.35), 1: (0.0, 0.35), 2: (-0.35, 0.0), 3: (0.35, 0.0)}  # up, down, left, right as (dx, dy)


def plot_policy(results: dict, out_dir, task_name: str = "classic", size: int = 9) -> list[Path]:
    """Greedy arrows over the value map of the runs' mean final Q, a panel per Q-table."""
    cells = [find_cell(results, task_name, size, a) for a in ALGORITHMS]
    if not all(c and "policy" in c for c in cells):
        return []
    task = layout_task(task_name, size)
    panels = [(c["algorithm"], g, c["policy"]) for c in cells for g in range(len(c["policy"]["value"]))]
    fig, axes = figure(4.6 * len(panels), 4.4, 1, len(panels))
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
    return [save(fig, out_dir, f"policy_{task_name}_{size}.png")]


def plot_heatmaps(results: dict, out_dir, task_name: str = "classic", size: int = 9) -> list[Path]:
    """Visits per run and mean observer legibility per cell, exploitation and exploration apart."""
    cells = [find_cell(results, task_name, size, a) for a in ALGORITHMS]
    if not all(c and "grid" in c for c in cells):
        return []
    task = layout_task(task_name, size)
    kinds = [("visits_exploit", "visits per run, exploitation"), ("visits_explore", "visits per run, exploration"),
             ("legibility_exploit", "legibility, exploitation"), ("legibility_explore", "legibility, exploration")]
    fig, axes = figure(4.2 * len(kinds), 8.4, 2, len(kinds))
    for col, (key, title) in enumerate(kinds):
        top = max(float(np.nanmax(np.asarray(c["grid"][key], float))) for c in cells) if "visits" in key else 1.0
        for row, c in enumerate(cells):
            image = _draw_grid(axes[row][col], task, c["grid"][key], cmap="viridis", vmin=0.0, vmax=top)
            axes[row][col].set_title(f"{c['algorithm']}: {title}", fontsize=8)
        fig.colorbar(image, ax=[axes[0][col], axes[1][col]], shrink=0.6)
    return [save(fig, out_dir, f"heatmaps_{task_name}_{size}.png")]


def plot_trajectories(results: dict, out_dir, task_name: str = "classic", size: int = 9) -> list[Path]:
    """The first run's early and late goal-reaching episodes (stored in the results), per algorithm."""
    cells = [find_cell(results, task_name, size, a) for a in ALGORITHMS]
    if not all(c and c.get("trajectory") for c in cells):
        return []
    task = layout_task(task_name, size)
    fig, axes = figure(10, 10, 2, 2)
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
    return [save(fig, out_dir, f"trajectories_{task_name}_{size}.png")]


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
    fig, axes = figure(3.0 * len(shown), 3.4, 1, len(shown))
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

