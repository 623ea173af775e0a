"""The DQN run's report: ``DQN.md`` and its figures, from the run's ``results.json``.

:func:`write_dqn_report` writes, from the document of :func:`legiq_torch.deep.run.run`:

* the 2x2 of exploitation x exploration: each factor's gain with Welch intervals and Holm across the
  family, beside the tabular algorithms at matched decay (:mod:`legiq_torch.deep.factor_gains`);
* the reward-legibility Pareto front of the policy score's beta sweep, legible DQN and tabular, with
  the paper's algorithm as a point (:mod:`legiq_torch.deep.pareto`, ``pareto_front.png``);
* the network ablation and the large grids, where the document has them (:data:`PLUGGED_SECTIONS`);
* each arm's and tabular algorithm's paper metrics (observer reading), 95% intervals over runs;
* what changed from the report before issue 21 (:mod:`legiq_torch.deep.what_changed`);
* ``learning_curves_dqn.png``: reward per episode, mean with 95% bands, of the 2x2's arms, the paper
  arm and the tabular algorithms, a panel per task and size.

Examples:
    >>> cell_label({"algorithm": "legible_dqn", "variant": {"exploit_score": "policy", "legibility_weight": 0.0,
    ...             "explore_rule": "uniform"}}, beta=1.0)
    'greedy, uniform'
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legiq_torch.bench.report import BENCH_BEGIN, BENCH_END
from legiq_torch.deep.arms import ARM_OPTIONS, PAPER_ARM, arm_of, factorial_arms
from legiq_torch.deep.dqn_sections import ablation_lines, large_grid_lines
from legiq_torch.deep.factor_gains import FACTOR_METRICS, section_factors
from legiq_torch.deep.pareto import plot_pareto, section_pareto
from legiq_torch.deep.what_changed import section_what_changed
from legiq_torch.report.figure_style import figure, legend_outside, save
from legiq_torch.report.markdown_parts import fmt_summary, table
from legiq_torch.results.schema import algorithm_label, find_cell

# The paper's metrics, observer reading (key, label, digits): the factor gains' and the episode all goals are found.
METRICS = FACTOR_METRICS[:-1] + (("episode_all_goals_found", "episode all goals found", 1),) + FACTOR_METRICS[-1:]
# The learning curves' colours: the 2x2's arms (factorial_arms' order), the paper arm, the tabular algorithms.
ARM_COLORS = ("tab:gray", "tab:green", "tab:blue", "tab:purple")
COLORS = {"paper": "tab:red", "original": "tab:cyan", "modified": "tab:orange"}
FIGURE = "learning_curves_dqn.png"
# The sections other modules add to the document (issue 21 items 4 and 6, branch deepx): the document key
# each reads, its heading, and what the report says until a run has it. Their renderers plug in here.
PLUGGED_SECTIONS = (
    ("ablation", "## Does the network matter? Trained, random and zero networks", ablation_lines,
     "Not in this run (`ablation=False`): a trained, a randomly initialised and a zero network behind the shaped "
     "policy, over a fixed probe set of states."),
    ("large_grids", "## Where tables cannot go: N = 25 and 51", large_grid_lines,
     "Not in this run (`large_grids=False`): DQN and legible DQN on the large grids with coordinate features, "
     "on a stated frame budget."),
)


def cell_label(cell: dict, beta: float) -> str:
    """A cell's name in the report: a legible DQN arm's label (:mod:`legiq_torch.deep.arms`), a tabular cell of an
    arm's options as ``"modified: <label>"``, else its algorithm and variant."""
    if set(ARM_OPTIONS) <= set(cell["variant"]):
        label = arm_of(cell["variant"], beta).label
        return label if cell["algorithm"] == "legible_dqn" else f"{cell['algorithm']}: {label}"
    return algorithm_label(cell["algorithm"], cell["variant"])


def _groups(document: dict) -> list[tuple[str, int]]:
    args = document["args"]
    return [(t, s) for s in args["sizes"] for t in args["tasks"]]


def _curve_cells(document: dict, task: str, size: int) -> list[tuple[str, dict, str]]:
    """``(label, cell, colour)`` of the learning curves of ``task`` at ``size``: the 2x2, the paper arm, the
    tabular algorithms (those that ran)."""
    beta = document["args"]["legibility_weight"]
    wanted = [(arm.label, "legible_dqn", arm.variant, color) for arm, color in zip(factorial_arms(beta), ARM_COLORS)]
    wanted += [(PAPER_ARM.label, "legible_dqn", PAPER_ARM.variant, COLORS["paper"])]
    wanted += [(name, name, {}, COLORS[name]) for name in ("original", "modified")]
    found = [(label, find_cell(document, task, size, algorithm, variant), color)
             for label, algorithm, variant, color in wanted]
    return [(label, cell, color) for label, cell, color in found if cell is not None]


def section_metrics(document: dict) -> list[str]:
    """The lines of the table of each cell per task and size (the arms, the other agents, the tabular
    algorithms): runs, episodes and each paper metric (observer legibility), means with 95% intervals over runs."""
    beta = document["args"]["legibility_weight"]
    lines = ["## Each arm and algorithm (observer legibility; means with 95% intervals over runs)", ""]
    rows = []
    for task, size in _groups(document):
        for cell in document["cells"]:
            if cell["task"] == task and cell["size"] == size:
                rows.append([task, str(size), cell_label(cell, beta), str(cell["runs"]), str(cell["episodes"])]
                            + [fmt_summary(cell["metrics"].get(key), digits) for key, _, digits in METRICS])
    return lines + table(["task", "N", "agent", "runs", "episodes"] + [label for _, label, _ in METRICS], rows) + [""]


def section_plugged(document: dict) -> list[str]:
    """The lines of the sections of :data:`PLUGGED_SECTIONS`: each rendered from the document's section
    under its heading, or what the report says where the run left it out."""
    lines = []
    for key, heading, render, missing in PLUGGED_SECTIONS:
        lines += [heading, ""] + (render(document[key]) if key in document else [missing, ""])
        if lines[-1]:
            lines.append("")
    return lines


def plot_dqn_curves(document: dict, out_dir: Path) -> Path:
    """Reward per episode, mean with 95% bands, of the 2x2's arms, the paper arm and the tabular algorithms,
    a panel per task and size."""
    groups = _groups(document)
    fig, axes = figure(3.0 * len(groups) + 1.5, 3.2, 1, len(groups))
    for col, (task, size) in enumerate(groups):
        ax = axes[0][col]
        for label, cell, color in _curve_cells(document, task, size):
            curve = cell["curves"]["reward"]
            episodes = np.arange(1, len(curve["mean"]) + 1)
            ax.plot(episodes, curve["mean"], color=color, lw=1, label=label)
            ax.fill_between(episodes, curve["lo"], curve["hi"], color=color, alpha=0.2)
        ax.set_title(f"{task} {size}", fontsize=9)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("reward per episode")
    legend_outside(axes[0][-1])
    return save(fig, out_dir, FIGURE)


def render_dqn_report(document: dict, figure: str = FIGURE) -> str:
    """The text of ``DQN.md`` from the DQN run's ``document``, its learning curves linked as ``figure``."""
    args, load = document["args"], document["load_average"]
    sources = "; ".join(f"N={k}: {v}" for k, v in document.get("tabular_source", {}).items()) or "none"
    others = f"; other agents at their defaults: {', '.join(args['agents'])}" if args["agents"] else ""
    lines = ["# Legible DQN on the paper's tasks", "",
             "Generated by `legiq_torch.deep.report` from `results.json` beside it (`python scripts/dqn.py`). "
             "Every number below comes from that document.", "",
             f"* Arms of legible DQN: {'; '.join(a['label'] for a in document['arms'])}{others}; "
             f"{args['seeds']} seeds each (the same seeds in every arm), every task, seed and arm of a size batched "
             "(one network each), one grid per seed; episodes per size "
             f"{', '.join(f'N={s}: {e}' for s, e in document['episodes'].items())}.",
             f"* Tabular comparator (modified and original at matched decay): {sources}; the tabular Pareto sweep: "
             f"{args['pareto_runs']} runs per task and beta, run here.",
             f"* DQN training: {document['dqn_frames']:,} frames in {document['dqn_wall_seconds']:.0f} s, "
             f"{document['dqn_frames_per_second']:.0f} frames/s; tabular cells {document['tabular_wall_seconds']:.0f} s; "
             f"whole run {document['wall_seconds']:.0f} s, workers: {document['workers']} (load average 1/5/15 "
             f"min at start {_load(load['start'])}, end {_load(load['end'])}, {document.get('cores', 2)} cores).",
             f"* DQN hyperparameters: {', '.join(f'{k}={v}' for k, v in document['dqn'].items())}.", ""]
    lines += section_factors(document)
    lines += section_pareto(document)
    lines += section_plugged(document)
    lines += section_metrics(document)
    lines += section_what_changed(document)
    lines += ["## Learning curves", "", f"![learning curves]({figure})", "",
              "Reward per episode, mean over runs with 95% bands: the 2x2's arms, the paper arm and the tabular "
              "algorithms (each at its own decay).", ""]
    return "\n".join(lines).rstrip() + "\n"


def _load(values: list[float]) -> str:
    return "/".join(f"{v:.2f}" for v in values)


def write_dqn_report(document: dict, out_dir: Path) -> Path:
    """Writes ``DQN.md`` and its figures to ``out_dir``; returns the report's path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plot_dqn_curves(document, out_dir)
    plot_pareto(document, out_dir)
    path = out_dir / "DQN.md"
    path.write_text(render_dqn_report(document))
    return path


def bench_section(document: dict) -> str:
    """The DQN run's frames/s rows for ``BENCH.md``: one per training and the whole run."""
    load = document["load_average"]
    rows, seen = [], set()
    for cell in document["cells"]:
        name = cell.get("training")
        if name is None or name in seen:
            continue
        seen.add(name)
        rows.append([name, str(cell["size"]), str(cell["networks"]), f"{cell['frames_per_second']:,.0f}",
                     f"{cell['wall_seconds']:.0f}"])
    rows.append(["all DQN trainings", ", ".join(map(str, document["args"]["sizes"])), "",
                 f"{document['dqn_frames_per_second']:,.0f}", f"{document['dqn_wall_seconds']:.0f}"])
    lines = [BENCH_BEGIN, "## DQN training (seeds, tasks and arms batched)", "",
             f"From one run of `scripts/dqn.py` ({document['args']['out']}/results.json): frames are env steps over every "
             f"member (arm, task and seed) of a training; load average 1/5/15 min at start {_load(load['start'])}, "
             f"end {_load(load['end'])} on {document.get('cores', 2)} cores; whole run {document['wall_seconds']:.0f} s.", ""]
    lines += table(["training", "N", "networks (arms x tasks x seeds)", "frames/s", "wall s"], rows)
    return "\n".join(lines + ["", BENCH_END]) + "\n"


def write_bench_section(document: dict, path: Path) -> None:
    """Puts :func:`bench_section` into ``path`` between its markers (appended the first time)."""
    text = path.read_text() if path.exists() else ""
    if BENCH_BEGIN in text and BENCH_END in text:
        head, rest = text.split(BENCH_BEGIN, 1)
        text = head + rest.split(BENCH_END, 1)[1].lstrip("\n")
    path.write_text(text.rstrip("\n") + "\n\n" + bench_section(document))
