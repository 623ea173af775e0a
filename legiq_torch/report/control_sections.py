"""The sections of ``REPORT.md`` on the controls and the ablation: the 2x2 design of
algorithm x decay, the decay sweep, the modified with ``normalize=True``, the parts of the
exploit - explore metric, why claim A cannot hold by construction, and each
specification option switched.

No result number is written here: the text around the numbers is templates, the
numbers come from the results document.
"""

from __future__ import annotations

import math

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
from legiq_torch.results.statistics import Z95

# -- controls --------------------------------------------------------------------------


def _share(paper: dict, matched: dict) -> str:
    """``matched / paper`` difference with a delta-method interval (independent
    estimates); only where the paper-design difference is significant (raw p < 0.05)."""
    d0, d1 = paper.get("difference", math.nan), matched.get("difference", math.nan)
    if not (v.finite(d0) and v.finite(d1)) or d0 == 0:
        return "n/a"
    if not paper.get("p", 1.0) < 0.05:
        return "- (no paper-design difference)"
    se0, se1 = ((c["ci95"][1] - c["ci95"][0]) / (2 * Z95) for c in (paper, matched))
    ratio = d1 / d0
    half = Z95 * math.sqrt(se1**2 + ratio**2 * se0**2) / abs(d0)
    return f"{fmt(100 * ratio, 0)}% [{fmt(100 * (ratio - half), 0)}%, {fmt(100 * (ratio + half), 0)}%]"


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
             "that remains at matched epsilon (matched / paper design, delta-method 95% interval).", ""]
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
                rows.append([f"{task} {size}", label(metric), fmt_effect(p, digits),
                             fmt_effect(a, digits), _share(p, a), fmt_effect(m, digits), _share(p, m)])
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
                parts.append(f"{task} {fmt_effect(p, digits)} -> {fmt_effect(m, digits)} at decay {fmt(d_mod, 3)} "
                             f"(share {_share(p, m)}), {fmt_effect(o, digits)} at decay {fmt(d_orig, 3)}")
        lines.append(f"* {label(metric)}, mod - orig in the paper's design -> at matched decays: " + "; ".join(parts)
                     + ".")
    return lines + [""]


def _controls_sweep(results: dict, tasks: list[str], sizes: list[int]) -> list[str]:
    rates = sorted({c["decay"] for c in results["cells"] if c["role"] in ("main", "sweep")
                    or set(c["variant"]) == {"decay"}})
    lines = ["### The decay sweep", "",
             "Each algorithm at every size over the decay rates " + ", ".join(fmt(d, 3) for d in rates)
             + " (the paper's rates and the 2x2 cells use their full runs, the other rates "
             f"{results.get('spec', {}).get('sweep_runs', 0)} runs per task), scored by the paper's own criterion "
             "(section V.D): the fewest episodes to find both goals (restricted mean over the tasks) and the highest "
             "reward (mean over all episodes and tasks). `*` marks the paper's rate, **bold** the best.", ""]
    rows, summary = [], []
    for size in sizes:
        for algorithm in ("original", "modified"):
            own = find_cell(results, tasks[0], size, algorithm)
            if not own:
                continue
            scored = []
            for d in rates:
                cells = [find_cell(results, t, size, algorithm, {} if d == own["decay"] else {"decay": d})
                         for t in tasks]
                if not all(cells):
                    continue
                found = sum(c["survival"]["restricted_mean"] for c in cells) / len(cells)
                reward = sum(c["metrics"]["reward_mean"]["mean"] for c in cells) / len(cells)
                scored.append((d, found, reward, cells[0]["runs"]))
            if not scored:
                continue
            best_found = min(s[1] for s in scored)
            best_reward = max(s[2] for s in scored)
            rank_found = 1 + sum(s[1] < next(x[1] for x in scored if x[0] == own["decay"]) for s in scored)
            rank_reward = 1 + sum(s[2] > next(x[2] for x in scored if x[0] == own["decay"]) for s in scored)
            summary.append(f"* size {size}, {algorithm}: the paper's rate {fmt(own['decay'], 3)} ranks {rank_found} "
                           f"of {len(scored)} by episodes to find all goals (best "
                           f"{fmt(min(scored, key=lambda s: s[1])[0], 3)}) and {rank_reward} of {len(scored)} by "
                           f"reward (best {fmt(max(scored, key=lambda s: s[2])[0], 3)}).")
            for d, found, reward, n in scored:
                mark = "*" if d == own["decay"] else ""
                rows.append([str(size), algorithm, fmt(d, 3) + mark, str(n),
                             f"**{fmt(found, 2)}**" if found == best_found else fmt(found, 2),
                             f"**{fmt(reward, 2)}**" if reward == best_reward else fmt(reward, 2)])
    if not rows:
        return lines + ["No sweep in these results.", ""]
    return lines + summary + [""] + table(["size", "algorithm", "decay", "runs per task",
                                           "episode all goals found (restricted mean)", "reward per episode"],
                                          rows) + [""]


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
