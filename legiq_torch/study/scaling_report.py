"""``SCALING.md`` and its figures (``figures/scaling_*.png``), drawn from a ``scaling.json`` document.

Every number comes from the document (:func:`legiq_torch.study.scaling_run.run`);
the figures use the style helpers of :mod:`legiq_torch.report.figure_style`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from matplotlib.ticker import NullLocator

from legiq_torch.results.result_cells import FOUND
from legiq_torch.report.figure_style import COLORS, difference_errors, figure, legend_outside, save
from legiq_torch.report.formatting import fmt, fmt_effect
from legiq_torch.report.markdown_parts import fmt_summary, label, table
from legiq_torch.study.readings_report import plot_readings, section_readings
from legiq_torch.study.scaling import SCHEDULES

TASK_MARKERS = {"classic": "o", "behind": "s", "between": "^"}
SCHEDULE_LINES = {"paper": "-", "matched": "--"}
SCALING_CAPTIONS = {
    "scaling_differences.png": "Each of the paper's four metrics, mod - orig (Welch 95% interval) against the grid "
    "side N, per task; solid: the paper's decays, dashed: both algorithms at the modified's decay.",
    "scaling_cost.png": "Cost per run against N: seconds (learning loop, and loop with the metrics, amortised over "
    "the batch) and bytes (the agent's state, and the estimated peak of its step records and metrics).",
    "scaling_goals.png": "More goals, N = 9: each metric of each algorithm (mean over runs, 95% interval) against "
    "the number of goals G, one line per layout family (edge, ring; classic is G = 2).",
    "scaling_direction.png": "Direction-aware legibility, classic: the modified with each legibility score minus "
    "the original (solid, Welch) and minus the modified with the paper's score (dashed, paired), 95% intervals, "
    "against N.",
    "scaling_readings.png": "The reading search: every reading's distance to the paper on the held-out runs against "
    "its distance on the selection runs, with the defaults' noise floor (left; triangles: distances above 20 drawn at 20), and per tallied claim the share of "
    "readings whose held-out verdict agrees (right; grey: no reading changes the verdict).",
}


def _digits(metric: str) -> int:
    return 2 if metric in (FOUND, "reward_mean") else 3


def _errorbar(ax, xs: list[float], items: list[dict], **style) -> None:
    """Differences (or summaries as ``{"difference": mean, "ci95"}``) with their 95% intervals at ``xs``."""
    points = [difference_errors(item) for item in items]
    ax.errorbar(xs, [p[0] for p in points], yerr=[[p[1] for p in points], [p[2] for p in points]], capsize=3,
                **style)


def _legend_and_hide(axes, used: int) -> None:
    """The legend on the first panel; the panels after the first ``used`` hidden."""
    axes[0][0].legend(fontsize=7)
    for ax in axes.ravel()[used:]:
        ax.set_visible(False)


def plot_differences(document: dict, out_dir) -> Path:
    """``scaling_differences.png`` in ``out_dir``: each metric's mod - orig against N, per task and schedule."""
    metrics = document["metrics"]
    fig, axes = figure(11, 7.5, 2, 2, sharex=True)
    sizes = sorted({d["size"] for d in document["differences"]})
    for ax, metric in zip(axes.ravel(), metrics):
        for schedule in SCHEDULES:
            for k, task in enumerate(TASK_MARKERS):
                rows = [d for d in document["differences"] if d["metric"] == metric and d["schedule"] == schedule
                        and d["task"] == task]
                if not rows:
                    continue
                shift = 1 + 0.03 * (k - 1) + (0.012 if schedule == "matched" else 0.0)  # apart on the log axis
                _errorbar(ax, [d["size"] * shift for d in rows], rows, marker=TASK_MARKERS[task],
                          ls=SCHEDULE_LINES[schedule], ms=4, lw=1, label=f"{task}, {schedule} decays")
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_xscale("log")
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xticks(sizes)
        ax.set_xticklabels([str(s) for s in sizes])
        ax.set_title(label(metric), fontsize=9)
        ax.set_ylabel("mod - orig")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("grid side N")
    legend_outside(axes[0][1])
    return save(fig, out_dir, "scaling_differences.png")


def plot_cost(document: dict, out_dir) -> Path:
    """``scaling_cost.png`` in ``out_dir``: seconds and bytes per run against N, per algorithm."""
    fig, axes = figure(11, 4, 1, 2)
    for algorithm in ("original", "modified"):
        rows = [c for c in document["costs"] if c["algorithm"] == algorithm]
        sizes = [c["size"] for c in rows]
        seconds, bytes_ = axes[0]
        seconds.plot(sizes, [c["seconds_per_run"] for c in rows], "o-", color=COLORS[algorithm],
                     label=f"{algorithm}, loop and metrics")
        seconds.plot(sizes, [c["loop_seconds_per_run"] for c in rows], "o:", color=COLORS[algorithm],
                     label=f"{algorithm}, learning loop")
        bytes_.plot(sizes, [c["state_bytes_per_run"] for c in rows], "o-", color=COLORS[algorithm],
                    label=f"{algorithm}, agent state")
        bytes_.plot(sizes, [c["peak_bytes_per_run"] for c in rows], "o:", color=COLORS[algorithm],
                    label=f"{algorithm}, records and metrics (peak)")
    for ax, unit in zip(axes[0], ("seconds per run", "bytes per run")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("grid side N")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=7)
    axes[0][1].legend(fontsize=7)
    return save(fig, out_dir, "scaling_cost.png")


def _family(task: str) -> str:
    """A layout's family: ``ring6goals`` -> ``ring``; a paper task is its own."""
    return re.sub(r"\d+goals$", "", task)


def plot_goals(document: dict, out_dir) -> Path:
    """``scaling_goals.png`` in ``out_dir``: each metric of each algorithm against the number of goals G."""
    goals = document["goals"]
    metrics = list(goals["cells"][0]["metrics"])[:-1]  # the section's metrics, not the no-goal share
    count = {layout["task"]: layout["goals"] for layout in goals["layouts"]}
    families = list(dict.fromkeys(_family(t) for t in count))
    fig, axes = figure(12, 7, 2, 3)
    for ax, metric in zip(axes.ravel(), metrics):
        for algorithm in ("original", "modified"):
            for k, family in enumerate(families):
                cells = sorted((c for c in goals["cells"] if c["algorithm"] == algorithm and
                                _family(c["task"]) == family), key=lambda c: count[c["task"]])
                _errorbar(ax, [count[c["task"]] + 0.06 * (k - 1) for c in cells],
                          [{"difference": c["metrics"][metric]["mean"], "ci95": c["metrics"][metric]["ci95"]}
                           for c in cells], marker="osv^D"[k % 5], ls=("-", "--", ":")[k % 3],
                          color=COLORS[algorithm], label=f"{algorithm}, {family}")
        ax.set_title(label(metric), fontsize=9)
        ax.set_xticks(sorted(set(count.values())))
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("goals G")
    _legend_and_hide(axes, len(metrics))
    return save(fig, out_dir, "scaling_goals.png")


def plot_direction(document: dict, out_dir) -> Path:
    """``scaling_direction.png`` in ``out_dir``: each direction-aware score minus the original and the paper's score."""
    direction = document["direction"]
    rows = direction["differences"]
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    fig, axes = figure(12, 7.5, 2, 3)
    for ax, metric in zip(axes.ravel(), metrics):
        for k, (score, versus) in enumerate((s, v) for s in direction["scores"]
                                            for v in dict.fromkeys(r["versus"] for r in rows)):
            mine = [r for r in rows if r["metric"] == metric and r["versus"] == versus and r["value"] == score]
            _errorbar(ax, [r["size"] * (1 + 0.03 * k) for r in mine], mine, marker="o",
                      ls="-" if versus == "original" else "--", label=f"{score} - {versus}")
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_xscale("log")
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xticks(direction["sizes"])
        ax.set_xticklabels([str(n) for n in direction["sizes"]])
        ax.set_title(label(metric), fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("difference")
    for ax in axes[-1]:
        ax.set_xlabel("grid side N")
    _legend_and_hide(axes, len(metrics))
    return save(fig, out_dir, "scaling_direction.png")


def make_scaling_figures(document: dict, out_dir) -> list[Path]:
    """Every figure of ``SCALING.md`` into ``out_dir``."""
    figures = [plot_differences(document, out_dir), plot_cost(document, out_dir), plot_readings(document, out_dir)]
    if document.get("goals"):
        figures.append(plot_goals(document, out_dir))
    if document.get("direction"):
        figures.append(plot_direction(document, out_dir))
    return figures


def _figure_lines(out_dir: Path, path: Path) -> list[str]:
    caption = SCALING_CAPTIONS[path.name]
    rel = Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()
    return [f"**{caption}**", "", f"![{caption}]({rel})", ""]


def _figure_named(out_dir: Path, figures: list[Path], name: str) -> list[str]:
    return [line for path in figures if path.name == name for line in _figure_lines(out_dir, path)]


def _effect(row: dict, metric: str) -> str:
    if metric == FOUND:
        return fmt_effect(row, 1) + " (" + fmt_effect(row, relative=True) + ")"
    return fmt_effect(row, _digits(metric))


def _shared(timing: dict) -> str:
    """A note when the 1-minute load average rose above the core count: other processes shared the cores."""
    busiest = max(timing["loadavg_start"][0], timing["loadavg_end"][0])
    return " (above the core count: other processes shared the machine)" if busiest > timing["cpus"] else ""


def section_study_run(document: dict) -> list[str]:
    """The lines of "The run": sizes, tasks, seed, wall and CPU time, load and the scaling rule of ``document``."""
    timing, args = document["timing"], document["args"]
    rule = document["rule"]
    lines = ["## The run", "",
             f"Sizes N = {', '.join(str(r['size']) for r in document['runs'])}, tasks {', '.join(args['tasks'])}, "
             f"seed {args['seed']}, the compiled (numba) loop where it runs. Wall time **{timing['wall_seconds']:.0f} s** "
             f"(study {timing['study_seconds']:.0f} s, reading search {timing['search_seconds']:.0f} s, goals and "
             f"direction {timing.get('sections_seconds', 0.0):.0f} s), "
             f"{timing['cpu_seconds']:.0f} s of CPU time over all threads, on "
             f"{timing['cpus']} cores, torch threads {timing['torch_threads']}; load average (1, 5, 15 min) "
             f"{', '.join(f'{x:.2f}' for x in timing['loadavg_start'])} at the start and "
             f"{', '.join(f'{x:.2f}' for x in timing['loadavg_end'])} at the end{_shared(timing)}.", "",
             f"**The scaling rule**: episodes = {rule['episodes']}, step limit = {rule['max_steps']}. The paper's "
             "three sizes lie exactly on these lines, which the rule extends. Decays: " + rule["decays"] + ".", ""]
    runs = {r["size"]: r["runs"] for r in document["runs"]}
    lines += table(["N", "episodes", "step limit", "decay original (paper)", "decay modified", "runs per cell"],
                   [[s["size"], s["episodes"], s["max_steps"], s["decay_original_paper"], s["decay_modified_paper"],
                     runs[s["size"]]] for s in rule["sizes"]])
    return lines + ["", "Runs per cell fall with N to bound the compute: a run at N = 51 costs about 2 s on an "
                    "idle core (the metrics of its step records, up to 780k steps, dominate; see the cost table). "
                    "The direction-aware scores run in the torch loop (the compiled one scores only the paper's "
                    "legibility), whose cost is its sequential steps.", ""]


def section_sizes(document: dict, out_dir: Path, figures: list[Path]) -> list[str]:
    """The lines of "Larger worlds": each metric's mod - orig per schedule, task and N, the trends and the cost."""
    lines = ["## Larger worlds: mod - orig against N", "",
             "Each cell below is mod - orig with its Welch 95% interval over the runs of each algorithm "
             "(the episode all goals were found: the difference of restricted means, censored at the episode "
             "count, and the relative difference). *paper*: each algorithm at its paper decay; *matched*: both at "
             "the modified's (at N = 5 the two decays are equal and the schedules coincide).", ""]
    sizes = [r["size"] for r in document["runs"]]
    tasks = document["args"]["tasks"]
    for metric in document["metrics"]:
        lines += [f"### {label(metric)}", ""]
        rows = []
        for schedule in SCHEDULES:
            for task in tasks:
                by_size = {d["size"]: d for d in document["differences"] if d["metric"] == metric
                           and d["schedule"] == schedule and d["task"] == task}
                rows.append([schedule, task] + [_effect(by_size[s], metric) if s in by_size else "n/a"
                                                for s in sizes])
        lines += table(["decays", "task"] + [f"N = {s}" for s in sizes], rows) + [""]
    lines += _trend_lines(document)
    for path in figures[:2]:
        lines += _figure_lines(out_dir, path)
    lines += ["### Cost per run", ""]
    lines += table(["N", "algorithm", "runs", "s per run (loop)", "s per run (loop + metrics)", "agent steps per run",
                    "state bytes per run", "records + metrics peak bytes per run"],
                   [[c["size"], c["algorithm"], c["runs"], f"{c['loop_seconds_per_run']:.4f}",
                     f"{c['seconds_per_run']:.4f}", f"{c['agent_steps_per_run']:,.0f}",
                     f"{c['state_bytes_per_run']:,.0f}", f"{c['peak_bytes_per_run']:,.0f}"]
                    for c in document["costs"]])
    return lines + [""]


def _trend_lines(document: dict) -> list[str]:
    """Per metric and schedule, the sizes where mod - orig is significant (p < 0.05, unadjusted) each way."""
    lines = ["### Where the difference holds", ""]
    for metric in document["metrics"]:
        parts = []
        for schedule in SCHEDULES:
            rows = [d for d in document["differences"] if d["metric"] == metric and d["schedule"] == schedule]
            up = [f"{d['task']} {d['size']}" for d in rows if d["p"] < 0.05 and d["difference"] > 0]
            down = [f"{d['task']} {d['size']}" for d in rows if d["p"] < 0.05 and d["difference"] < 0]
            parts.append(f"{schedule} decays: higher at {', '.join(up) or 'none'}; lower at {', '.join(down) or 'none'}")
        lines.append(f"* {label(metric)} (mod - orig, p < 0.05 unadjusted) — " + "; ".join(parts) + ".")
    return lines + [""]


def section_goals(goals: dict, out_dir: Path, figures: list[Path]) -> list[str]:
    """The lines of "More than two goals" from the document's ``goals``: each layout's metrics and mod - orig."""
    count = {layout["task"]: layout["goals"] for layout in goals["layouts"]}
    lines = [f"Each layout at N = {goals['size']} with the paper's size-{goals['size']} schedule, "
              f"{goals['runs']} runs per algorithm. *both - one* reads *all goals known - one known*; the "
              "observer's prior is uniform over the goals; *all goals found* needs every goal.", ""]
    metrics = list(goals["cells"][0]["metrics"])[:-1]
    rows = []
    for task in sorted(count, key=count.get):
        for algorithm in ("original", "modified"):
            cell = next(c for c in goals["cells"] if c["task"] == task and c["algorithm"] == algorithm)
            rows.append([count[task], task, algorithm] + [fmt_summary(cell["metrics"][m], _digits(m)) for m in metrics]
                        + [fmt(cell["survival"].get("censored_fraction"), 2)])
    lines += table(["G", "layout", "algorithm"] + [label(m) for m in metrics] + ["share never finding all goals"],
                   rows) + ["", "mod - orig:", ""]
    rows = []
    for task in sorted(count, key=count.get):
        by_metric = {d["metric"]: d for d in goals["differences"] if d["task"] == task}
        rows.append([count[task], task] + [_effect(by_metric[m], m) for m in metrics])
    lines += table(["G", "layout"] + [label(m) for m in metrics], rows) + [""]
    return lines + _figure_named(out_dir, figures, "scaling_goals.png")


def section_direction(direction: dict, out_dir: Path, figures: list[Path]) -> list[str]:
    """The lines of "Direction-aware legibility" from the document's ``direction``: each score's differences."""
    lines = ["The modified with each direction-aware legibility score (option `legibility_score`, "
              "docs/algorithms.md) on classic at N = " + ", ".join(map(str, direction["sizes"])) + " (runs: "
              + ", ".join(f"{r['runs']} at {r['size']}" for r in direction["runs"]) + "), against the original "
              "(Welch) and against the modified with the paper's score (paired: the same seeds).", ""]
    rows = direction["differences"]
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    table_rows = []
    for score in direction["scores"]:
        for versus in dict.fromkeys(r["versus"] for r in rows):
            for size in direction["sizes"]:
                by_metric = {r["metric"]: r for r in rows if r["value"] == score and r["versus"] == versus
                             and r["size"] == size}
                table_rows.append([score, versus, size] + [_effect(by_metric[m], m) for m in metrics])
    lines += table(["score", "minus", "N"] + [label(m) for m in metrics], table_rows) + [""]
    return lines + _figure_named(out_dir, figures, "scaling_direction.png")


def render_scaling_report(document: dict, out_dir, figures: list[Path]) -> str:
    """The text of ``SCALING.md`` (figure links relative to ``out_dir``)."""
    out_dir = Path(out_dir)
    lines = ["# Beyond the paper: larger worlds, the reading that reproduces the paper, more goals, direction", "",
             "Generated by `legiq_torch.study.scaling_report` from `scaling.json` (`legiq scaling`, "
             "`python scripts/scaling.py`). Every number below comes from that document.", ""]
    lines += section_study_run(document)
    lines += section_sizes(document, out_dir, figures)
    lines += section_readings(document) + _figure_named(out_dir, figures, "scaling_readings.png")
    for title, key, flag, section in (("More than two goals", "goals", "goal_tasks", section_goals),
                                      ("Direction-aware legibility", "direction", "direction_scores",
                                       section_direction)):
        lines += [f"## {title}", ""]
        lines += section(document[key], out_dir, figures) if document.get(key) else \
            [f"Not run (no `{flag}` given).", ""]
    return "\n".join(lines).rstrip() + "\n"


def write_scaling_report(document: dict, out_dir) -> Path:
    """Writes the figures and ``out_dir/SCALING.md``; returns its path."""
    out_dir = Path(out_dir)
    figures = make_scaling_figures(document, out_dir / "figures")
    path = out_dir / "SCALING.md"
    tmp = out_dir / ".SCALING.md.tmp"
    tmp.write_text(render_scaling_report(document, out_dir, figures))
    os.replace(tmp, path)
    return path
