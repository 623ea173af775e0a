"""The sections of ``REPORT.md`` on the controls and the ablation: the 2x2 design of
algorithm x decay, the decay sweep, the modified with ``normalize=True``, the parts of the
exploit - explore metric, why claim A cannot hold by construction, and each
specification option switched.

No result number is written here: the text around the numbers is templates, the
numbers come from the results document.
"""

from __future__ import annotations

import numpy as np

from legiq_torch.report import verdicts as v
from legiq_torch.report.formatting import fmt, fmt_effect
from legiq_torch.report.markdown_parts import (
    CONTROL_METRICS,
    different_decays,
    dropped_shares,
    label,
    metric_effect,
    table,
)
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import cell_id, find_cell, find_comparison, main_comparison, tasks_and_sizes
from legiq_torch.results.statistics import ratio_of_estimates

# -- controls --------------------------------------------------------------------------


def _mean_covariance(x: dict, y: dict, metric: str) -> float:
    """The covariance of the means of ``metric`` in cells ``x`` and ``y``: the variance of the mean for one
    cell, ``n_xy s_xy / (n_x n_y)`` over the runs both have a value for cells of one algorithm (their runs
    share seeds, run for run), 0 for the two algorithms (independent, as their Welch tests take them)."""
    a, b = (np.asarray(c["values"][metric], dtype=np.float64) for c in (x, y))
    n_x, n_y = int(np.isfinite(a).sum()), int(np.isfinite(b).sum())
    if x["id"] == y["id"]:
        return float(np.nanvar(a, ddof=1)) / n_x
    if x["algorithm"] != y["algorithm"] or (x["first_run"], x["runs"]) != (y["first_run"], y["runs"]):
        return 0.0
    both = np.isfinite(a) & np.isfinite(b)
    if both.sum() < 2:
        return 0.0
    return float(np.cov(a[both], b[both], ddof=1)[0, 1]) * int(both.sum()) / (n_x * n_y)


def share_remaining(results: dict, paper: tuple[str, str], matched: tuple[str, str], metric: str) -> tuple[float, list]:
    """``(matched a - matched b) / (paper a - paper b)`` of ``metric``, cell ids ``a - b``, with its
    delta-method 95% interval (:func:`~legiq_torch.results.statistics.ratio_of_estimates`); the two
    differences share a cell, so their covariance enters (:func:`_mean_covariance` of every pair of cells)."""
    cells = [next(c for c in results["cells"] if c["id"] == i) for i in (*paper, *matched)]

    def cov(i: int, j: int) -> float:
        return _mean_covariance(cells[i], cells[j], metric)

    means = [float(np.nanmean(c["values"][metric])) for c in cells]
    d0, d1 = means[0] - means[1], means[2] - means[3]
    var0, var1 = cov(0, 0) + cov(1, 1) - 2 * cov(0, 1), cov(2, 2) + cov(3, 3) - 2 * cov(2, 3)
    return ratio_of_estimates(d1, d0, var1, var0, cov(0, 2) - cov(0, 3) - cov(1, 2) + cov(1, 3))


def _share(results: dict, paper: tuple[str, str], matched: tuple[str, str], metric: str) -> str:
    """:func:`share_remaining` as text; only where the paper-design difference is significant (raw p < 0.05)."""
    item = find_comparison(results, *paper)["metrics"].get(metric, {})
    if not v.finite(item.get("difference")) or item["difference"] == 0:
        return "n/a"
    if not item.get("p", 1.0) < 0.05:
        return "- (no paper-design difference)"
    ratio, (lo, hi) = share_remaining(results, paper, matched, metric)
    if not v.finite(ratio):
        return "n/a"
    return f"{fmt(100 * ratio, 0)}% [{fmt(100 * lo, 0)}%, {fmt(100 * hi, 0)}%]"


def section_controls(results: dict) -> list[str]:
    """The lines of "Controls" from ``results``: matched decays (the 2x2 design), the decay sweep,
    ``normalize=True``, the exploit / explore parts and the structural check of claim A."""
    tasks, sizes = tasks_and_sizes(results)
    lines = ["## Controls", ""]
    lines += _controls_matched(results, tasks, sizes)
    lines += _controls_sweep(results, tasks, sizes)
    lines += _controls_normalize(results, tasks, sizes)
    lines += _controls_parts(results, tasks, sizes)
    lines += _controls_structure(results)
    return lines


def _controls_matched(results: dict, tasks: list[str], sizes: list[int]) -> list[str]:
    lines = ["### Shaping or schedule? The 2x2 design of algorithm x decay", "",
             "The paper gives the two algorithms different decays at sizes 3 and 9 (schedule table above), so its "
             "mod - orig differences mix the legibility shaping with the exploration schedule. Each algorithm also "
             "ran at the other's decay with the same seeds. Below: mod - orig in the paper's design, at matched "
             "decays (both at the original's, both at the modified's), and the share of the paper-design difference "
             "that remains at matched epsilon (matched / paper design, delta-method 95% interval with the covariance of "
             "the cell the two differences share, and of the paired runs of one algorithm at two decays).", ""]
    rows = []
    for size in sizes:
        decays = different_decays(results, tasks[0], size)
        if decays is None:
            continue
        d_orig, d_mod = decays
        for task in tasks:
            paper = main_comparison(results, task, size)
            at_orig = find_comparison(results, cell_id(task, size, "modified", {"decay": d_orig}),
                                      cell_id(task, size, "original"))
            at_mod = find_comparison(results, cell_id(task, size, "modified"),
                                     cell_id(task, size, "original", {"decay": d_mod}))
            if not (paper and at_orig and at_mod):
                continue
            for metric, digits in CONTROL_METRICS:
                p, a, m = (c["metrics"].get(metric, {}) for c in (paper, at_orig, at_mod))
                ids = [(c["a"], c["b"]) for c in (paper, at_orig, at_mod)]
                rows.append([f"{task} {size}", label(metric), fmt_effect(p, digits), fmt_effect(a, digits),
                             _share(results, ids[0], ids[1], metric), fmt_effect(m, digits),
                             _share(results, ids[0], ids[2], metric)])
    if not rows:
        return lines + ["No matched-decay cells in these results (controls off, or equal decays).", ""]
    lines += _matched_summary(results, tasks, max(sizes))
    lines += table(["cell", "metric", "paper design", "both at the original's decay", "share remaining",
                    "both at the modified's decay", "share remaining"], rows)
    lines += ["", "Decay effect within each algorithm (paired: the same seeds), the other algorithm's decay minus "
              "its own:", ""]
    rows = []
    for size in sizes:
        decays = different_decays(results, tasks[0], size)
        if decays is None:
            continue
        for task in tasks:
            o = find_comparison(results, cell_id(task, size, "original", {"decay": decays[1]}),
                                cell_id(task, size, "original"))
            m = find_comparison(results, cell_id(task, size, "modified"),
                                cell_id(task, size, "modified", {"decay": decays[0]}))
            for metric, digits in CONTROL_METRICS:
                rows.append([f"{task} {size}", label(metric), metric_effect(o, metric, digits),
                             metric_effect(m, metric, digits)])
    lines += table(["cell", "metric", "original: its decay -> the modified's", "modified: the original's decay -> "
                    "its own"], rows) + [""]
    return lines


def _matched_summary(results: dict, tasks: list[str], size: int) -> list[str]:
    """One sentence per metric: how much of each size-``size`` difference remains at matched epsilon."""
    decays = different_decays(results, tasks[0], size)
    if decays is None:
        return []
    d_orig, d_mod = decays
    lines = [f"**At size {size}** (decays {fmt(d_orig, 3)} original, {fmt(d_mod, 3)} modified):", ""]
    for metric, digits in CONTROL_METRICS:
        parts = []
        for task in tasks:
            paper = main_comparison(results, task, size)
            at_mod = find_comparison(results, cell_id(task, size, "modified"),
                                     cell_id(task, size, "original", {"decay": d_mod}))
            at_orig = find_comparison(results, cell_id(task, size, "modified", {"decay": d_orig}),
                                      cell_id(task, size, "original"))
            if paper and at_mod and at_orig:
                p, m, o = (c["metrics"][metric] for c in (paper, at_mod, at_orig))
                share = _share(results, (paper["a"], paper["b"]), (at_mod["a"], at_mod["b"]), metric)
                parts.append(f"{task} {fmt_effect(p, digits)} -> {fmt_effect(m, digits)} at decay {fmt(d_mod, 3)} "
                             f"(share {share}), {fmt_effect(o, digits)} at decay {fmt(d_orig, 3)}")
        lines.append(f"* {label(metric)}, mod - orig in the paper's design -> at matched decays: " + "; ".join(parts)
                     + ".")
    return lines + [""]


# The task the paper tuned its decays on (V.D: "in accordance with the best performance for the classic task").
TUNING_TASK = "classic"


def _sweep_scores(results: dict, tasks: list[str], size: int, algorithm: str, rates: list[float]) -> list[tuple]:
    """Per decay rate run for every task: ``(rate, found, reward, found over the tasks, reward over the
    tasks, runs)``, ``found`` and ``reward`` on the tuning task (the tasks' mean where it was not run)."""
    own = find_cell(results, tasks[0], size, algorithm)
    ranked_on = [TUNING_TASK] if TUNING_TASK in tasks else tasks
    scored = []
    for d in rates:
        variant = {} if d == own["decay"] else {"decay": d}
        cells = {t: find_cell(results, t, size, algorithm, variant) for t in tasks}
        if not all(cells.values()):
            continue
        found = [cells[t]["survival"]["restricted_mean"] for t in tasks]
        reward = [cells[t]["metrics"]["reward_mean"]["mean"] for t in tasks]
        mine = [tasks.index(t) for t in ranked_on]
        scored.append((d, sum(found[i] for i in mine) / len(mine), sum(reward[i] for i in mine) / len(mine),
                       sum(found) / len(found), sum(reward) / len(reward), cells[tasks[0]]["runs"]))
    return scored


def _controls_sweep(results: dict, tasks: list[str], sizes: list[int]) -> list[str]:
    rates = sorted({c["decay"] for c in results["cells"] if c["role"] in ("main", "sweep")
                    or set(c["variant"]) == {"decay"}})
    on = TUNING_TASK if TUNING_TASK in tasks else "the mean over the tasks"
    lines = ["### The decay sweep", "",
             "Each algorithm at every size over the decay rates " + ", ".join(fmt(d, 3) for d in rates)
             + " (the paper's rates and the 2x2 cells use their full runs, the other rates "
             f"{results.get('spec', {}).get('sweep_runs', 0)} runs per task), ranked by the paper's own criterion "
             f"on the task it tuned on (section V.D: {on}): the fewest episodes to find both goals (restricted "
             "mean) and the highest reward (mean over all episodes); the means over every task are shown beside. "
             "`*` marks the paper's rate, **bold** the best on the tuning task.", ""]
    rows, summary = [], []
    for size in sizes:
        for algorithm in ("original", "modified"):
            own = find_cell(results, tasks[0], size, algorithm)
            scored = _sweep_scores(results, tasks, size, algorithm, rates) if own else []
            if not scored:
                continue
            mine = next(s for s in scored if s[0] == own["decay"])
            best_found, best_reward = min(scored, key=lambda s: s[1]), max(scored, key=lambda s: s[2])
            rank_found = 1 + sum(s[1] < mine[1] for s in scored)
            rank_reward = 1 + sum(s[2] > mine[2] for s in scored)
            summary.append(f"* size {size}, {algorithm}: the paper's rate {fmt(own['decay'], 3)} ranks {rank_found} "
                           f"of {len(scored)} by episodes to find all goals (best {fmt(best_found[0], 3)}) and "
                           f"{rank_reward} of {len(scored)} by reward (best {fmt(best_reward[0], 3)}), on {on}.")
            for d, found, reward, found_all, reward_all, n in scored:
                rows.append([str(size), algorithm, fmt(d, 3) + ("*" if d == own["decay"] else ""), str(n),
                             f"**{fmt(found, 2)}**" if found == best_found[1] else fmt(found, 2),
                             f"**{fmt(reward, 2)}**" if reward == best_reward[2] else fmt(reward, 2),
                             fmt(found_all, 2), fmt(reward_all, 2)])
    if not rows:
        return lines + ["No sweep in these results.", ""]
    return lines + summary + [""] + table(["size", "algorithm", "decay", "runs per task",
                                           f"episode all goals found, {on} (restricted mean)",
                                           f"reward per episode, {on}", "episode all goals found, every task",
                                           "reward per episode, every task"], rows) + [""]


def _controls_normalize(results: dict, tasks: list[str], sizes: list[int]) -> list[str]:
    lines = ["### `normalize=True` at every size", "",
             "The modified algorithm with Dragan's normalisation (the one reading in which the goals compete, see "
             "below) against the original (whose learning does not depend on the option), and the legibility claims "
             "decided on it:", ""]
    rows = []
    for size in sizes:
        for task in tasks:
            c = find_comparison(results, cell_id(task, size, "modified", {"normalize": True}),
                                cell_id(task, size, "original"))
            if c:
                rows.append([f"{task} {size}"] + [metric_effect(c, m, d) for m, d in CONTROL_METRICS])
    if not rows:
        return lines[:2] + ["No `normalize=True` cells in these results.", ""]
    lines += table(["cell"] + [label(m) for m, _ in CONTROL_METRICS], rows) + [""]
    return lines


def _controls_parts(results: dict, tasks: list[str], sizes: list[int]) -> list[str]:
    lines = ["### The parts of the exploit - explore metric, and the target-goal reading", "",
             "Section VI.B's metric is exploitation legibility minus exploration legibility; the modified can raise "
             "it by more legible exploitation or by less legible exploration. Below, mod - orig of each part "
             "(headline reading) and of the metric under the target-goal reading (no episode dropped), with the "
             "share of dropped episodes (original / modified) of the headline reading.", ""]
    rows = []
    for size in sizes:
        for task in tasks:
            c = main_comparison(results, task, size)
            o, m = find_cell(results, task, size, "original"), find_cell(results, task, size, "modified")
            if not c:
                continue
            rows.append([f"{task} {size}", metric_effect(c, "observer/exploit_minus_explore_legibility", 3),
                         metric_effect(c, "observer/exploit_legibility", 3),
                         metric_effect(c, "observer/explore_legibility", 3),
                         metric_effect(c, "target/exploit_minus_explore_legibility", 3),
                         metric_effect(c, "target/exploit_legibility_both_minus_one", 3), dropped_shares(o, m)])
    return lines + table(["cell", "exploit - explore", "exploit part", "explore part", "exploit - explore (target)",
                          "both - one (target)", "dropped (orig / mod)"], rows) + [""]


def _controls_structure(results: dict) -> list[str]:
    check = results.get("checks", {}).get("claim_a")
    lines = ["### Why claim A cannot hold by construction under the default reading", "",
             "With `normalize=False` the score of a candidate next state x for the target goal E is, in log space "
             "(section 3, Algorithm 1), log L(x, E) = [D[E, S'] - (t + 1) + log P(E)] - D[E, x]. Every term in the "
             "bracket is the same for all actions of one step (the start S', the step t and the known goals do not "
             "depend on the action). So, among actions whose legibility is known, the exploit choice argmax_x "
             "log(L(x, E) * sigmoid(Q(x))) is argmax_x (-D[E, x] + log sigmoid(Q(x))): a shortest-known-path policy "
             "toward E, softened by Q. The other goal never enters it, so knowing a second goal cannot make "
             "exploitation more legible with respect to it; only `normalize=True` (L(x, E) / sum_g L(x, g)) lets the "
             "goals compete.", ""]
    if check:
        lines += [f"Checked numerically on {check['cases']} random steps with the package's exploit rule: the "
                  f"`normalize=False` choice equals argmax(-D[E, x] + log sigmoid(Q)) in "
                  f"{fmt(100 * check['matches_shortest_path_rule'], 1)}% of them; redrawing only the other goal's "
                  f"distances changes the choice in {fmt(100 * check['changes_with_other_goal']['normalize=False'], 1)}"
                  f"% of them with `normalize=False` and in "
                  f"{fmt(100 * check['changes_with_other_goal']['normalize=True'], 1)}% with `normalize=True`.", ""]
    return lines


ABLATION_METRICS = (("observer/exploit_legibility_both_minus_one", 3), ("observer/exploit_minus_explore_legibility", 3),
                    ("observer/mean_step_legibility", 3), (FOUND, 2), ("reward_slice_5", 2))


def section_ablation(results: dict) -> list[str]:
    """The lines of "Ablation": the modified algorithm with one option switched, each metric's paired
    difference variant - default (95% interval) and the shares of episodes dropped."""
    lines = ["## Ablation: each specification option switched", ""]
    cells = [c for c in results["cells"] if c["role"] == "variant" and c["algorithm"] == "modified"
             and "decay" not in c["variant"]]
    sizes = sorted({c["size"] for c in cells if len(c["variant"]) == 1 and "normalize" not in c["variant"]})
    cells = [c for c in cells if c["size"] in sizes]
    if not cells:
        return lines + ["No ablation in these results.", ""]
    lines += [f"The modified algorithm at size {', '.join(map(str, sizes))} with one option switched; each entry is "
              "the paired difference variant - default modified (same seeds), 95% interval; `dropped` the share of "
              "episodes ending in no goal (default / variant), left out of the legibility numbers.", ""]
    rows = []
    for c in cells:
        base = find_cell(results, c["task"], c["size"], "modified")
        comp = find_comparison(results, c["id"], base["id"]) if base else None
        (option, value), = c["variant"].items()
        rows.append([f"`{option}={value}`", f"{c['task']} {c['size']}", dropped_shares(base, c)]
                    + [metric_effect(comp, m, d) for m, d in ABLATION_METRICS])
    return lines + table(["option switched", "task", "dropped (default / variant)"]
                         + [label(m) for m, _ in ABLATION_METRICS], rows) + [""]
