"""The study report's figures, from its results document (and the power analysis's) alone.

* ``goal_accuracy.png`` (the main figure): goal-inference accuracy against the quarter of the
  episode at which the replay paused, per algorithm, early and late in learning;
* ``explore_exploit.png``: how well observers told exploring from exploiting, accuracy and AUC;
* ``calibration.png``: the model observer's posterior of the true goal against the observers' accuracy;
* ``power.png``: the power of each effect against the number of participants.
"""

from __future__ import annotations

from pathlib import Path

from legiq_torch.report.figure_style import ALGORITHMS, COLORS, errors, figure, legend_outside, save


def plot_goal_accuracy(results: dict, out_dir) -> Path:
    """``goal_accuracy.png``: accuracy per quarter of the episode, per algorithm, early and late panels."""
    fig, axes = figure(9.0, 3.4, 1, 2, sharey=True)
    for ax, phase in zip(axes[0], ("early", "late")):
        for offset, algorithm in zip((-0.02, 0.02), ALGORITHMS):
            rows = [r for r in results["goal_by_quarter"] if r["algorithm"] == algorithm and r["phase"] == phase]
            if not rows:
                continue
            x = [sum(r["quarter"]) / 2 + offset for r in rows]
            mean, low, high = zip(*(errors(r) for r in rows))
            ax.errorbar(x, mean, yerr=[low, high], marker="o", capsize=3, color=COLORS[algorithm], label=algorithm)
        ax.axhline(results["chance_goal"], color="0.5", linestyle="--", linewidth=1, label="chance")
        ax.set(title=f"{phase} in learning", xlabel="how far into the episode (step / moves)", xlim=(0, 1), ylim=(0, 1.05))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("goal-inference accuracy")
    legend_outside(axes[0][1])
    fig.suptitle(f"Which goal? {results['participants']} observers, 95% bootstrap intervals over participants",
                 fontsize=10, y=1.03)
    return save(fig, out_dir, "goal_accuracy.png")


def plot_explore_exploit(results: dict, out_dir) -> Path:
    """``explore_exploit.png``: the explore/exploit accuracy and AUC of each algorithm."""
    fig, axes = figure(7.0, 3.0, 1, 2)
    for ax, key, label in zip(axes[0], ("accuracy", "auc"), ("accuracy", "AUC")):
        for i, row in enumerate(results["mode"]):
            mean, low, high = errors(row[key])
            ax.bar(i, mean, yerr=[[low], [high]], capsize=4, color=COLORS[row["algorithm"]])
        ax.axhline(0.5, color="0.5", linestyle="--", linewidth=1)
        ax.set(xticks=range(len(results["mode"])), xticklabels=[r["algorithm"] for r in results["mode"]],
               ylim=(0, 1), title=f"explore or exploit: {label}")
    return save(fig, out_dir, "explore_exploit.png")


def plot_calibration(results: dict, out_dir) -> Path:
    """``calibration.png``: per bin of the model's P(true goal), the observers' accuracy and confidence."""
    fig, axes = figure(4.2, 3.8)
    ax = axes[0][0]
    bins = results["calibration"]["bins"]
    mean, low, high = zip(*(errors(b["human"]) for b in bins)) if bins else ((), (), ())
    ax.errorbar([b["model"] for b in bins], mean, yerr=[low, high], marker="o", capsize=3, label="observers' accuracy")
    ax.plot([b["model"] for b in bins], [b["confidence"] for b in bins], "s:", color="0.4", label="stated confidence")
    ax.plot([0, 1], [0, 1], color="0.6", linewidth=1)
    ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="model observer: P(true goal | path)", ylabel="observers",
           title="calibration of the model observer")
    ax.legend(fontsize=8, loc="upper left")
    return save(fig, out_dir, "calibration.png")


def plot_power(power: dict, out_dir) -> Path:
    """``power.png``: each effect's power against the number of participants."""
    fig, axes = figure(7.5, 3.4)
    ax = axes[0][0]
    for row in power["effects"]:
        ax.plot(power["sizes"], row["power"], marker="o", label=row["effect"])
    ax.axhline(power["target_power"], color="0.5", linestyle="--", linewidth=1)
    ax.set(xscale="log", xticks=power["sizes"], xticklabels=[str(n) for n in power["sizes"]], ylim=(0, 1.02),
           xlabel="participants", ylabel="power (interval excludes 0)",
           title=f"power over {power['replicates']} simulated studies per size")
    legend_outside(ax)
    return save(fig, out_dir, "power.png")


def make_study_figures(results: dict, power: dict | None, out_dir) -> list[Path]:
    """Every figure of the study report into ``out_dir``; the power figure where ``power`` is given."""
    paths = [plot_goal_accuracy(results, out_dir), plot_explore_exploit(results, out_dir),
             plot_calibration(results, out_dir)]
    return paths + ([plot_power(power, out_dir)] if power else [])
