"""The DQN run's report: ``DQN.md`` and its learning-curve figure, from the run's ``results.json``.

:func:`write_dqn_report` writes, from the document of
:func:`legiq_torch.deep.run.run`:

* each agent's and tabular algorithm's paper metrics (observer reading), 95%
  intervals over runs;
* the verdict: whether legible DQN keeps the tabular algorithm's legibility
  gain (legible DQN minus DQN beside modified minus original, Welch
  intervals, and their difference), and at what reward cost;
* the weight on legibility: legible DQN at each swept ``(beta, tau)``, its
  reward and legibility beside the baseline's;
* ``learning_curves_dqn.png``: reward per episode, mean with 95% bands, of
  every agent and tabular algorithm, a panel per task and size.

The difference of two independent Welch differences ``d1 - d2`` gets the
normal interval ``d1 - d2 +- 1.96 sqrt(se1^2 + se2^2)``, each ``se`` read
from its interval's half-width over the normal quantile.

Examples:
    >>> gain_difference({"difference": 0.3, "ci95": [0.1, 0.5]}, {"difference": 0.1, "ci95": [0.0, 0.2]})["difference"]
    0.19999999999999998
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from legiq_torch.bench.report import BENCH_BEGIN, BENCH_END
from legiq_torch.report.figure_style import figure, legend_outside, save
from legiq_torch.report.markdown_parts import fmt_summary, table
from legiq_torch.results.schema import algorithm_label, find_cell, find_comparison
from legiq_torch.results.statistics import Z95

# The paper's metrics, observer reading (key, label, digits).
METRICS = (
    ("observer/exploit_legibility_both_minus_one", "exploit legibility, both minus one known", 3),
    ("observer/exploit_minus_explore_legibility", "exploit minus explore legibility", 3),
    ("observer/mean_step_legibility", "mean step legibility", 3),
    ("episode_all_goals_found", "episode all goals found", 1),
    ("reward_slice_5", "reward, last 20% of episodes", 2),
)
GAIN_METRICS = METRICS[:3]
REWARD = "reward_slice_5"
COLORS = {"dqn": "tab:gray", "legible_dqn": "tab:purple", "potential_dqn": "tab:green", "original": "tab:blue",
          "modified": "tab:orange"}
FIGURE = "learning_curves_dqn.png"


def gain_difference(a: dict, b: dict) -> dict:
    """``a - b`` of two independent comparisons' differences, with a normal 95% interval."""
    se = [(c["ci95"][1] - c["ci95"][0]) / (2 * Z95) for c in (a, b)]
    diff = a["difference"] - b["difference"]
    half = Z95 * math.hypot(*se)
    return {"difference": diff, "ci95": [diff - half, diff + half]}


def _effect(c: dict | None, digits: int = 3) -> str:
    if c is None or not all(map(math.isfinite, [c["difference"], *c["ci95"]])):
        return "n/a"
    return f"{c['difference']:+.{digits}f} [{c['ci95'][0]:+.{digits}f}, {c['ci95'][1]:+.{digits}f}]"


def _groups(document: dict) -> list[tuple[str, int]]:
    args = document["args"]
    return [(t, s) for s in args["sizes"] for t in args["tasks"]]


def _algorithms(document: dict) -> list[str]:
    return list(document["args"]["agents"]) + [a for a in ("original", "modified")
                                               if any(c["algorithm"] == a for c in document["cells"])]


def _verdict(kept: int, total: int) -> str:
    return f"{kept} of {total}"


def section_metrics(document: dict) -> list[str]:
    """The lines of the table of each agent and tabular algorithm per task and size: runs, episodes
    and each paper metric (observer legibility), means with 95% intervals over runs."""
    lines = ["## Each agent (observer legibility; means with 95% intervals over runs)", ""]
    rows = []
    for task, size in _groups(document):
        for algorithm in _algorithms(document):
            cell = find_cell(document, task, size, algorithm)
            if cell is None:
                continue
            rows.append([task, str(size), algorithm, str(cell["runs"]), str(cell["episodes"])]
                        + [fmt_summary(cell["metrics"][key], digits) for key, _, digits in METRICS])
    return lines + table(["task", "N", "agent", "runs", "episodes"] + [label for _, label, _ in METRICS], rows) + [""]


def section_verdict(document: dict) -> list[str]:
    """Legible DQN minus DQN beside modified minus original, per metric, and the reward cost."""
    baseline = document["args"]["agents"][0]
    agents = [a for a in document["args"]["agents"] if a != baseline]
    lines = ["## Does legible DQN keep the tabular algorithm's legibility gain?", "",
             "Gain = agent minus its baseline (legible DQN minus DQN; modified minus original), Welch 95%; "
             "`DQN gain - tabular gain` is the difference of the two (normal interval). A gain is *kept* where "
             "the DQN gain's interval lies above zero.", ""]
    kept = {a: [0, 0] for a in agents}
    for agent in agents:
        rows = []
        for task, size in _groups(document):
            a, b = (f"{task} {size} {x}" for x in (agent, baseline))
            dqn_gain = find_comparison(document, a, b)
            tab_gain = find_comparison(document, f"{task} {size} modified", f"{task} {size} original")
            if dqn_gain is None:
                continue
            for key, label, digits in GAIN_METRICS:
                d = dqn_gain["metrics"][key]
                t = tab_gain["metrics"][key] if tab_gain else None
                both = gain_difference(d, t) if t is not None else None
                kept[agent][1] += 1
                kept[agent][0] += bool(d["ci95"][0] > 0)
                rows.append([task, str(size), label, _effect(t, digits), _effect(d, digits), _effect(both, digits)])
        lines += [f"### {agent}", ""]
        lines += table(["task", "N", "metric", "tabular gain (mod - orig)", f"DQN gain ({agent} - {baseline})",
                        "DQN gain - tabular gain"], rows) + [""]
        lines += [f"Kept (DQN gain above zero): {_verdict(*kept[agent])} task-size-metric rows.", ""]
        rows = []
        for task, size in _groups(document):
            dqn_cost = find_comparison(document, f"{task} {size} {agent}", f"{task} {size} {baseline}")
            tab_cost = find_comparison(document, f"{task} {size} modified", f"{task} {size} original")
            versus = find_comparison(document, f"{task} {size} {agent}", f"{task} {size} modified")
            if dqn_cost is None:
                continue
            rows.append([task, str(size), _effect(tab_cost["metrics"][REWARD] if tab_cost else None, 2),
                         _effect(dqn_cost["metrics"][REWARD], 2),
                         _effect(versus["metrics"][REWARD] if versus else None, 2),
                         _effect(versus["metrics"]["observer/mean_step_legibility"] if versus else None, 3)])
        lines += ["Reward cost (mean episode return, last 20% of episodes; 10 per episode reaching a goal):", ""]
        lines += table(["task", "N", "tabular (mod - orig)", f"DQN ({agent} - {baseline})", f"{agent} - modified",
                        f"mean step legibility, {agent} - modified"], rows) + [""]
    return lines


def section_weights(document: dict) -> list[str]:
    """Legible DQN at each swept ``(beta, tau)`` beside the run's own: reward and legibility, each minus DQN."""
    args = document["args"]
    sweep = [c for c in document["cells"] if c["role"] == "sweep"]
    if not sweep:
        return []
    baseline, size = args["agents"][0], sweep[0]["size"]
    lines = ["## The weight on legibility", "",
             f"Legible DQN's shaped score is `beta * log L + log sigma(Q / tau)`; the run's own is beta = "
             f"{args['legibility_weight']:g}, tau = {args['q_temperature']:g}. Each other setting is one more training "
             f"at N = {size} (one factor at a time). Differences are minus {baseline} on the same task, Welch 95%.", ""]
    rows = []
    for task in args["tasks"]:
        own = find_cell(document, task, size, "legible_dqn")
        for cell in [own] + [c for c in sweep if c["task"] == task]:
            if cell is None:
                continue
            beta = cell["variant"].get("legibility_weight", args["legibility_weight"])
            tau = cell["variant"].get("q_temperature", args["q_temperature"])
            versus = find_comparison(document, cell["id"], f"{task} {size} {baseline}")
            effects = [_effect(versus["metrics"][key] if versus else None, digits) for key, digits in (
                (REWARD, 2), ("observer/mean_step_legibility", 3), ("observer/exploit_minus_explore_legibility", 3))]
            rows.append([task, f"{beta:g}", f"{tau:g}", fmt_summary(cell["metrics"][REWARD], 2),
                         fmt_summary(cell["metrics"]["observer/mean_step_legibility"], 3), *effects])
    return lines + table(["task", "beta", "tau", "reward, last 20%", "mean step legibility",
                          f"reward - {baseline}", f"mean step legibility - {baseline}",
                          f"exploit minus explore legibility - {baseline}"], rows) + [""]


def plot_dqn_curves(document: dict, out_dir: Path) -> Path:
    """Reward per episode, mean with 95% bands, of every agent and tabular algorithm, a panel per task and size."""
    groups = _groups(document)
    fig, axes = figure(3.0 * len(groups) + 1.5, 3.2, 1, len(groups))
    for col, (task, size) in enumerate(groups):
        ax = axes[0][col]
        for algorithm in _algorithms(document):
            cell = find_cell(document, task, size, algorithm)
            if cell is None:
                continue
            curve = cell["curves"]["reward"]
            episodes = np.arange(1, len(curve["mean"]) + 1)
            color = COLORS.get(algorithm)
            ax.plot(episodes, curve["mean"], color=color, lw=1, label=algorithm)
            ax.fill_between(episodes, curve["lo"], curve["hi"], color=color, alpha=0.2)
        ax.set_title(f"{task} {size}", fontsize=9)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("reward per episode")
    legend_outside(axes[0][-1])
    return save(fig, out_dir, FIGURE)


def render_dqn_report(document: dict, figure: str = FIGURE) -> str:
    """The text of ``DQN.md`` from the DQN run's ``document``, its learning curves linked as ``figure``."""
    load = document["load_average"]
    sources = "; ".join(f"N={k}: {v}" for k, v in document.get("tabular_source", {}).items()) or "none"
    lines = ["# Legible DQN on the paper's tasks", "",
             "Generated by `legiq_torch.deep.report` from `results.json` beside it (`python scripts/dqn.py`). "
             "Every number below comes from that document.", "",
             f"* Agents: {', '.join(document['args']['agents'])}; {document['args']['seeds']} seeds each, batched "
             "(every task and seed of a size in one training, one network each), one grid per seed.",
             f"* Tabular cells: {sources}.",
             f"* DQN training: {document['dqn_frames']:,} frames in {document['dqn_wall_seconds']:.0f} s, "
             f"{document['dqn_frames_per_second']:.0f} frames/s; whole run {document['wall_seconds']:.0f} s "
             f"(load average 1/5/15 min at start {load['start']}, end {load['end']}, 2 cores).",
             f"* DQN hyperparameters: {', '.join(f'{k}={v}' for k, v in document['dqn'].items())}.", "",
             f"![learning curves]({figure})", "",
             "Reward per episode, mean over runs with 95% bands.", ""]
    lines += section_verdict(document)
    lines += section_weights(document)
    lines += section_metrics(document)
    return "\n".join(lines).rstrip() + "\n"


def write_dqn_report(document: dict, out_dir: Path) -> Path:
    """Writes ``DQN.md`` and the figure to ``out_dir``; returns the report's path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plot_dqn_curves(document, out_dir)
    path = out_dir / "DQN.md"
    path.write_text(render_dqn_report(document))
    return path


def bench_section(document: dict) -> str:
    """The DQN run's frames/s rows for ``BENCH.md``: one per training (agent and size) and the whole run."""
    load = document["load_average"]
    rows, seen = [], set()
    for cell in document["cells"]:
        name = algorithm_label(cell["algorithm"], cell["variant"])
        if "frames_per_second" not in cell or (name, cell["size"]) in seen:
            continue
        seen.add((name, cell["size"]))
        members = cell["runs"] * len(document["args"]["tasks"])
        rows.append([name, str(cell["size"]), str(members), f"{cell['frames_per_second']:,.0f}",
                     f"{cell['wall_seconds']:.0f}"])
    rows.append(["all DQN trainings", ", ".join(map(str, document["args"]["sizes"])), "",
                 f"{document['dqn_frames_per_second']:,.0f}", f"{document['dqn_wall_seconds']:.0f}"])
    lines = [BENCH_BEGIN, "## DQN training (seeds and tasks batched)", "",
             f"From one run of `scripts/dqn.py` ({document['args']['out']}/results.json): frames are env steps over every "
             f"seed and task of a training; load average 1/5/15 min at start {load['start']}, end {load['end']} "
             "on 2 cores; whole run "
             f"{document['wall_seconds']:.0f} s.", ""]
    lines += table(["agent", "N", "networks (tasks x seeds)", "frames/s", "wall s"], rows)
    return "\n".join(lines + ["", BENCH_END]) + "\n"


def write_bench_section(document: dict, path: Path) -> None:
    """Puts :func:`bench_section` into ``path`` between its markers (appended the first time)."""
    text = path.read_text() if path.exists() else ""
    if BENCH_BEGIN in text and BENCH_END in text:
        head, rest = text.split(BENCH_BEGIN, 1)
        text = head + rest.split(BENCH_END, 1)[1].lstrip("\n")
    path.write_text(text.rstrip("\n") + "\n\n" + bench_section(document))
