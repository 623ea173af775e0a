"""The figures of a results document (:mod:`legiq_torch.results.schema`): the
analogues of the paper's Figs. 6-10 (legibility, mod - orig against the paper,
reward over time), the forest plots of the claims and the ablation, the
Kaplan-Meier curves, the learning curves and the per-run distributions.

Plotting only draws: every number comes from the results.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from legiq_torch.report.claims import evaluate_claims, load_claims
from legiq_torch.report.figure_style import ALGORITHMS, COLORS, difference_errors, errors, figure, legend_outside, save
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import cell_id, find_cell, find_comparison, main_comparison, tasks_and_sizes

LEGIBILITY_LABELS = {
    "exploit_legibility_both_minus_one": "exploitation legibility, both goals known - one goal known",
    "exploit_minus_explore_legibility": "legibility of exploitation - exploration steps",
    "mean_step_legibility": "mean legibility per step (whole learning phase)",
}


def _groups(results: dict) -> list[tuple[str, int]]:
    tasks, sizes = tasks_and_sizes(results)
    return [(t, s) for t in tasks for s in sizes if main_comparison(results, t, s)]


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
    fig, axes = figure(10, 7.5, 2, 1, sharex=True)
    top, bottom = axes[0][0], axes[1][0]
    x = np.arange(len(groups))
    width = 0.38
    for j, algorithm in enumerate(ALGORITHMS):
        summaries = [find_cell(results, t, s, algorithm)["metrics"][key] for t, s in groups]
        points = [errors(m) for m in summaries]
        pos = x + (j - 0.5) * width
        top.bar(pos, [np.nan_to_num(p[0]) for p in points], width, color=COLORS[algorithm], label=algorithm,
                yerr=[[p[1] for p in points], [p[2] for p in points]], capsize=3)
        for p, m in zip(pos, summaries):
            top.text(p, 0.01, f"n={m['n']}", ha="center", va="bottom", fontsize=6, rotation=90,
                     transform=top.get_xaxis_transform())
    top.axhline(0.0, color="black", lw=0.8)
    top.set_ylabel("observer legibility\n(mean over runs, 95% CI)")
    top.set_title(title, fontsize=10)
    legend_outside(top)
    diffs = [difference_errors(main_comparison(results, t, s)["metrics"][key]) for t, s in groups]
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
    legend_outside(bottom)
    for ax in (top, bottom):
        ax.grid(axis="y", alpha=0.3)
    return save(fig, out_dir, name)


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
    fig, axes = figure(10, 3.6 * len(LEGIBILITY_LABELS), len(LEGIBILITY_LABELS), 1, sharex=True)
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
        legend_outside(ax)
    axes[-1][0].set_xticks(x)
    axes[-1][0].set_xticklabels([f"{t} {s}" for t, s in groups], rotation=30, ha="right")
    return [save(fig, out_dir, "agent_legibility_metrics.png")]


# -- Figs. 8-10 -------------------------------------------------------------------------------


def plot_reward_over_time(results: dict, out_dir) -> list[Path]:
    """Mean return per 20% slice, a figure per task, a panel per size on a shared axis; ``*``: raw p < 0.05."""
    tasks, sizes = tasks_and_sizes(results)
    numbers = {3: "Fig. 8", 5: "Fig. 9", 9: "Fig. 10"}
    paths = []
    for task in tasks:
        run = [s for s in sizes if main_comparison(results, task, s)]
        fig, axes = figure(4.4 * len(run) + 1.5, 4.0, 1, len(run), sharey=True)
        for ax, size in zip(axes[0], run):
            comparison = main_comparison(results, task, size)
            for j, algorithm in enumerate(ALGORITHMS):
                c = find_cell(results, task, size, algorithm)
                points = [errors(c["metrics"][f"reward_slice_{k}"]) for k in range(1, 6)]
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
        legend_outside(axes[0][-1])
        fig.suptitle(f"Average reward over time, {task} (* raw Welch p < 0.05)", fontsize=11)
        name = "fig08_10_reward_over_time_classic.png" if task == "classic" else f"reward_over_time_{task}.png"
        paths.append(save(fig, out_dir, name))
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
    fig, axes = figure(5.0 * len(panels) + 1.5, height, 1, len(panels))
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
    legend_outside(axes[0][-1])
    return [save(fig, out_dir, "forest_claims.png")]


ABLATION_METRICS = ("observer/exploit_legibility_both_minus_one", "observer/exploit_minus_explore_legibility",
                    FOUND, "reward_mean")


def plot_forest_ablation(results: dict, out_dir) -> list[Path]:
    """Paired variant - default differences of the modified's switched options."""
    cells = [c for c in results["cells"] if c["role"] == "variant" and c["algorithm"] == "modified"
             and "decay" not in c["variant"]]
    if not cells:
        return []
    fig, axes = figure(4.2 * len(ABLATION_METRICS) + 1, 0.25 * len(cells) + 1.8, 1, len(ABLATION_METRICS),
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
    return [save(fig, out_dir, "forest_ablation.png")]


# -- survival, curves, distributions ---------------------------------------------------------------


def plot_kaplan_meier(results: dict, out_dir) -> list[Path]:
    """A panel per (task, size): both algorithms' Kaplan-Meier curves with bands and medians."""
    tasks, sizes = tasks_and_sizes(results)
    fig, axes = figure(4.0 * len(sizes) + 1.5, 3.2 * len(tasks), len(tasks), len(sizes))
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
    return [save(fig, out_dir, "kaplan_meier_all_goals_found.png")]


def plot_learning_curves(results: dict, out_dir) -> list[Path]:
    """Reward and steps per episode, mean with 95% bands, a column per size and task."""
    groups = [(t, s) for s in tasks_and_sizes(results)[1] for t in tasks_and_sizes(results)[0]
              if main_comparison(results, t, s)]
    fig, axes = figure(3.2 * len(groups) + 1.5, 6.0, 2, len(groups))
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
    legend_outside(axes[0][-1])
    return [save(fig, out_dir, "learning_curves.png")]


def plot_violins(results: dict, out_dir) -> list[Path]:
    """Per-run distributions of the two legibility objectives, both algorithms side by side."""
    groups = _groups(results)
    metrics = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility")
    fig, axes = figure(11, 3.8 * len(metrics), len(metrics), 1, sharex=True)
    x = np.arange(len(groups))
    for ax, metric in zip(axes[:, 0], metrics):
        for j, algorithm in enumerate(ALGORITHMS):
            values = [np.asarray(find_cell(results, t, s, algorithm)["values"][f"observer/{metric}"], float)
                      for t, s in groups]
            _violins(ax, [v[np.isfinite(v)] for v in values], x + (j - 0.5) * 0.4, COLORS[algorithm])
            ax.plot([], [], color=COLORS[algorithm], lw=6, label=algorithm)
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_ylabel("per run")
        ax.set_title(LEGIBILITY_LABELS[metric], fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        legend_outside(ax)
    axes[-1][0].set_xticks(x)
    axes[-1][0].set_xticklabels([f"{t} {s}" for t, s in groups], rotation=30, ha="right")
    return [save(fig, out_dir, "violins_legibility.png")]



def _violins(ax, samples: list[np.ndarray], positions: np.ndarray, color: str) -> None:
    """A violin of each sample of two or more values at its position, a dot for a sample of one, nothing
    for an empty one (a cell of one run, or whose runs have no value: no exploitation step, say)."""
    wide = [i for i, v in enumerate(samples) if v.size > 1]
    if wide:
        parts = ax.violinplot([samples[i] for i in wide], positions=positions[wide], widths=0.38, showmedians=True)
        for body in parts["bodies"]:
            body.set_facecolor(color)
            body.set_alpha(0.6)
    single = [i for i, v in enumerate(samples) if v.size == 1]
    ax.plot(positions[single], [samples[i][0] for i in single], "o", color=color, ms=5)
