"""``ADVISE.md``, the Advise experiment's report, from its ``results.json`` alone.

:func:`render_advise_report` writes: how the feedback shapes each algorithm and what the teacher calls
optimal; per size and algorithm, the tasks pooled, each arm's labels, reward per phase (first and last
20% of the episodes, all episodes) and observer legibility with 95% intervals, and its difference from
no feedback (Welch); per task, the difference in mean reward of every arm; the run's wall time.

Examples:
    >>> arm_cell({"algorithm": "original", "arm": "C=1 L=1", "vs_no_feedback": {"reward_mean":
    ...           {"difference": 0.5, "ci95": [0.25, 0.75], "excludes_zero": True}}}, "reward_mean", 2)
    '+0.50 [+0.25, +0.75]*'
"""

from __future__ import annotations

from legiq_torch.report.formatting import fmt, fmt_effect
from legiq_torch.report.markdown_parts import fmt_summary, table

POOLED = "all"  # the task name of the cells that pool every task's runs
# The pooled tables' columns: (metric, heading, digits).
PHASE_COLUMNS = (
    ("reward_slice_1", "reward, first 20%", 2),
    ("reward_slice_5", "reward, last 20%", 2),
    ("reward_mean", "reward, all", 2),
    ("steps_slice_1", "steps, first 20%", 1),
    ("steps_slice_5", "steps, last 20%", 1),
    ("observer/exploit_legibility", "exploit legibility", 3),
    ("observer/explore_legibility", "explore legibility", 3),
    ("observer/mean_step_legibility", "mean step legibility", 3),
)
# The differences from no feedback the pooled tables show: (metric, heading, digits).
DIFFERENCE_COLUMNS = (
    ("reward_slice_1", "Δ reward, first 20%", 2),
    ("reward_mean", "Δ reward, all", 2),
    ("steps_slice_5", "Δ steps, last 20%", 1),
    ("observer/exploit_legibility", "Δ exploit legibility", 3),
)


def arm_cell(cell: dict, metric: str, digits: int) -> str:
    """The difference of ``cell``'s arm from no feedback in ``metric``, with its 95% interval, starred where
    the interval excludes zero; ``-`` for the no-feedback arm itself."""
    if cell["arm"] == "no feedback":
        return "-"
    comparison = cell["vs_no_feedback"][metric]
    return fmt_effect(comparison, digits) + ("*" if comparison["excludes_zero"] else "")


def _cells(document: dict, task: str, size: int, algorithm: str) -> list[dict]:
    return [c for c in document["cells"] if (c["task"], c["size"], c["algorithm"]) == (task, size, algorithm)]


def section_pooled(document: dict, size: int, algorithm: str) -> list[str]:
    """The table of one size and algorithm, the tasks pooled: a row per arm."""
    cells = _cells(document, POOLED, size, algorithm)
    header = ["arm", "labels per run", *(h for _, h, _ in PHASE_COLUMNS), *(h for _, h, _ in DIFFERENCE_COLUMNS)]
    rows = [[c["arm"], fmt(c["labels_per_run"]["mean"], 0),
             *(fmt_summary(c["metrics"][m], d) for m, _, d in PHASE_COLUMNS),
             *(arm_cell(c, m, d) for m, _, d in DIFFERENCE_COLUMNS)] for c in cells]
    runs = cells[0]["metrics"]["reward_mean"]["n"] if cells else 0
    return [f"### {algorithm}, size {size} (tasks pooled, {runs} runs per arm)", "", *table(header, rows), ""]


def section_per_task(document: dict) -> list[str]:
    """Per task, size and algorithm: every arm's difference from no feedback in mean reward."""
    arms = [a["label"] for a in document["arms"] if a["likelihood"] > 0]
    args = document["args"]
    rows = []
    for size in args["sizes"]:
        for algorithm in args["algorithms"]:
            for task in args["tasks"]:
                by_arm = {c["arm"]: c for c in _cells(document, task, size, algorithm)}
                base = by_arm["no feedback"]["metrics"]["reward_mean"]
                rows.append([task, str(size), algorithm, fmt_summary(base, 2),
                             *(arm_cell(by_arm[a], "reward_mean", 2) for a in arms)])
    return ["## Per task: difference in mean reward from no feedback", "",
            "Mean reward over all episodes without feedback, and each teacher's difference from it (Welch 95% "
            "interval; * where it excludes zero).", "",
            *table(["task", "size", "algorithm", "no feedback", *arms], rows), ""]


def section_held_out(document: dict) -> list[str]:
    """The lines of "Held-out seed": per size and algorithm, how many of the per-task differences that
    exclude zero hold on the held-out seed's runs (:func:`legiq_torch.advise.run.replication`)."""
    held = document.get("held_out")
    if not held:
        return ["## Held-out seed", "", "Not run (`held_out_seed` -1): no difference here was checked on other runs.", ""]
    rows = [[r["algorithm"], r["size"], r["found"], r["same_sign"], r["replicated"]] for r in held["replication"]]
    lines = ["## Held-out seed", "",
             f"Every cell ran again with seed {held['seed']} (other runs, the same design). Of the per-task "
             "differences from no feedback whose Welch 95% interval excludes zero on seed "
             f"{document['args']['seed']} (the metrics of the tables above, every task and teacher): how many have "
             "the same sign on the held-out seed, and how many of those exclude zero there too. A conclusion "
             "below rests on the differences that hold.", ""]
    lines += table(["algorithm", "size", "excluding zero", "same sign held out", "excluding zero held out"], rows)
    turned = [(r["algorithm"], r["size"], t) for r in held["replication"] for t in r["turned"]]
    lines += ["", f"**Sign lost or turned on the held-out seed** ({len(turned)}): "
              + ("; ".join(f"{a} {n} {t['task']} {t['arm']} {t['metric']} {t['difference']:+.3g} -> "
                           f"{t['held_out_difference']:+.3g}" for a, n, t in turned) or "none") + ".", ""]
    return lines


def render_advise_report(document: dict) -> str:
    """``ADVISE.md`` of the Advise experiment's ``document`` (:func:`legiq_torch.advise.run.run`)."""
    args = document["args"]
    lines = [
        "# Policy shaping from human feedback (Advise) with simulated teachers",
        "",
        "Griffith et al. (2013), *Policy Shaping: Integrating Human Feedback with Reinforcement Learning*: a "
        "teacher labels the agent's state-action pairs right or wrong; with `delta = #right - #wrong` and the "
        "teacher's consistency `C`, `P(a optimal) = C^delta / (C^delta + (1 - C)^delta)`, normalised over the "
        "actions, is the feedback policy, which multiplies the agent's own (docs/advise.md).",
        "",
        "* **original**: the action is drawn from the epsilon-greedy policy times the feedback policy; the "
        "labels judge the step towards the nearest goal (one Q-table, every goal rewards it).",
        "* **modified**: the legibility-shaped exploit score gets `log` of the feedback policy added (the "
        "product in log space); its least-legible explore step is unchanged; the labels judge the step towards "
        "the episode's target goal and are kept per goal (no labels before a goal is known).",
        "* **the simulated teacher** labels each step with probability `L` (likelihood), correctly with "
        "probability `C`: an action is optimal when it takes the agent one step nearer that goal by the "
        "task's exact distances. The agent assumes the teacher's true `C`.",
        "",
        f"Tasks {', '.join(args['tasks'])}; sizes {', '.join(map(str, args['sizes']))}; {args['runs']} runs per "
        f"task, size, algorithm and arm; the paper's schedules (`paper_config`); seed {args['seed']}. Means with "
        "95% Student-t intervals over runs; differences from no feedback with Welch's 95% interval (* where it "
        "excludes zero). Reward is the return per episode (10 for a goal), steps the episode's length (the "
        "step limit where it reached no goal); legibility is the observer reading (docs/metrics.md).",
        "",
        "## Reward and legibility per phase, tasks pooled",
        "",
    ]
    for size in args["sizes"]:
        for algorithm in args["algorithms"]:
            lines += section_pooled(document, size, algorithm)
    lines += section_per_task(document)
    lines += section_held_out(document)
    batches = ", ".join(f"{b['algorithm']} {b['size']}: {b['wall_seconds']:.0f} s wall, {b['cpu_seconds']:.0f} s CPU"
                        for b in document["batches"])
    load = ", ".join(f"{x:.1f}" for x in document["load_average"])
    lines += [
        "## Run",
        "",
        f"Whole run {document['wall_seconds']:.0f} s wall, {document['cpu_seconds']:.0f} s CPU, on "
        f"{document['threads']} torch thread(s) ({batches}); load average at the end {load} (other work shared "
        f"the machine's cores, so the wall time is above the CPU time); torch {document['machine']['torch']}, "
        f"Python {document['machine']['python']}.",
        "",
    ]
    return "\n".join(lines)
