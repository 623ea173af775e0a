"""The generated report ``REPORT.md``: its sections, rendered from a results
document (:mod:`legiq_torch.results.schema`), the claim rows of
:mod:`legiq_torch.report.claims` and the rules of :mod:`legiq_torch.report.verdicts`.

No result number is written in this module: the text around the numbers is
templates, the numbers come from the results. The same results give the same
report, byte for byte.

Examples:
    >>> table(["a", "b"], [["1", "x|y"]])
    ['| a | b |', '|---|---|', '| 1 | x/y |']
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterable, Sequence

from legiq_torch.report import verdicts as v
from legiq_torch.results.result_cells import FOUND
from legiq_torch.report.claim_items import ClaimRow
from legiq_torch.report.claims import evaluate_claims, holm_families, load_claims
from legiq_torch.report.figures import FIGURE_CAPTIONS
from legiq_torch.report.formatting import fmt, fmt_effect, fmt_p
from legiq_torch.results.schema import cell_id, find_cell, find_comparison, main_comparison, tasks_and_sizes
from legiq_torch.results.statistics import Z95

LEGIBILITY = {
    "exploit_legibility_both_minus_one": "exploit legibility, both - one goal",
    "exploit_minus_explore_legibility": "exploit - explore legibility",
    "exploit_legibility": "exploit legibility",
    "explore_legibility": "explore legibility",
    "mean_step_legibility": "mean legibility per step",
}
READING_TITLES = {"observer": "observer score, ending goal (headline)",
                  "target": "observer score, target goal, no episode dropped",
                  "agent": "agent's own score"}
CONTROL_METRICS = (("observer/exploit_legibility_both_minus_one", 3), ("observer/exploit_minus_explore_legibility", 3),
                   (FOUND, 2), ("reward_mean", 2), ("reward_slice_5", 2))


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A Markdown table (``|`` inside a cell becomes ``/``)."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return out + ["| " + " | ".join(str(x).replace("|", "/") for x in row) + " |" for row in rows]


def fmt_summary(summary: dict | None, digits: int = 3) -> str:
    """``mean [lo, hi]`` of a summary."""
    if not summary:
        return "n/a"
    return f"{fmt(summary['mean'], digits)} [{fmt(summary['ci95'][0], digits)}, {fmt(summary['ci95'][1], digits)}]"


def _label(metric: str) -> str:
    name = metric.split("/")[-1]
    return {FOUND: "episode all goals found (restricted mean)", "reward_mean": "reward, all episodes",
            "reward_slice_5": "reward, last 20%"}.get(name, LEGIBILITY.get(name, name))


def _main(results: dict, task: str, size: int, algorithm: str) -> dict | None:
    return find_cell(results, task, size, algorithm)


def _different_decays(results: dict, task: str, size: int) -> tuple[float, float] | None:
    """``(original's decay, modified's decay)`` at ``size`` where they differ (the 2x2 design), else ``None``."""
    cells = [_main(results, task, size, a) for a in ("original", "modified")]
    if not all(cells) or cells[0]["decay"] == cells[1]["decay"]:
        return None
    return cells[0]["decay"], cells[1]["decay"]


# -- what was run --------------------------------------------------------------------


def section_run(results: dict) -> list[str]:
    spec = results.get("spec", {})
    tasks, sizes = tasks_and_sizes(results)
    runs = spec.get("runs", "n/a")
    lines = ["## What was run", "",
             f"* Learning runs (the paper's \"learning periods\") per task, size and algorithm: {runs} (the paper: 150).",
             f"* Tasks: {', '.join(tasks)}; grid sizes: {', '.join(map(str, sizes))}; seed {results.get('seed')}; "
             f"device {results.get('device', 'n/a')}; {results.get('workers', 'n/a')} worker processes.",
             f"* Wall time of the experiment: {fmt(results.get('wall_seconds'), 1)} s (all loops below, controls "
             f"included).",
             f"* Controls: {'yes' if spec.get('controls') else 'no'}; decay sweep: {spec.get('sweep_runs', 0)} runs per "
             f"task and rate; replicates for verdict stability: {spec.get('replicates', 0)}.", ""]
    if spec.get("options"):
        lines += [f"* Option overrides for both algorithms: `{spec['options']}`.", ""]
    rows = []
    for s in sizes:
        o, m = (_main(results, tasks[0], s, a) for a in ("original", "modified"))
        base = o or m
        rows.append([str(s), str(base["episodes"]), str(base["max_steps"]), fmt(o["decay"], 3) if o else "n/a",
                     fmt(m["decay"], 3) if m else "n/a"])
    lines += ["The paper's schedule (section V.D), as run:", ""]
    lines += table(["size", "episodes", "step limit", "decay original", "decay modified"], rows)
    main = [c for c in results["cells"] if c["role"] == "main"]
    if main:
        config = main[0]["config"]
        lines += ["", f"* alpha = {fmt(config['alpha'], 3)}, gamma = {fmt(config['gamma'], 3)}, epsilon_0 = "
                  f"{fmt(config['epsilon_start'], 3)}; epsilon_e = epsilon_0 * exp(-decay * e); table dtype "
                  f"{config.get('dtype', 'n/a')}."]
        modified = next((c for c in main if c["algorithm"] == "modified"), None)
        if modified:
            lines.append("* Specification options (docs/algorithms.md section 6) of the modified algorithm: "
                         + ", ".join(f"`{k}={val}`" for k, val in modified["options"].items()) + ".")
    versions = results.get("versions", {})
    if versions:
        lines.append("* Versions: " + ", ".join(f"{k} {val}" for k, val in versions.items()) + ".")
    loops = results.get("loops", [])
    if loops:
        lines += ["", "Batched loops (every task of a size in one batch; the configurations name what each switches "
                  "from the paper's):", ""]
        lines += table(["size", "algorithm", "runs", "configurations", "wall s"],
                       [[str(l["size"]), l["algorithm"], str(l["runs"]), "; ".join(l["configurations"]),
                         fmt(l["wall_seconds"], 1)] for l in loops])
    lines += ["", "Metrics (docs/metrics.md) are computed per run, then summarised over runs (mean with a "
              "Student-t 95% interval). Legibility is the observer's posterior P(G | S' -> x) with exact distances "
              "for the goal the episode ended in (headline; episodes that end in no goal are dropped, their share is "
              "printed beside every legibility number), or for the episode's target goal with no episode dropped "
              "(`target`), or the agent's own section 3 score (`agent`). \"Episode all goals found\" is a time "
              "right-censored at the episode count: Kaplan-Meier medians, the restricted mean (the mean of "
              "min(time, episodes)), log-rank and Mann-Whitney tests. Modified - original comparisons are Welch; "
              "comparisons of one algorithm's configurations are paired (their runs share seeds).", ""]
    return lines


# -- claims --------------------------------------------------------------------------


def _tally_text(row: ClaimRow, claim: dict) -> str:
    if row.tally:
        return "yes"
    return f"sensitivity: {row.sensitivity}" if row.sensitivity else f"no (restates {claim.get('restates', '-')})"


def section_claims(results: dict, rows: list[ClaimRow]) -> list[str]:
    claims = {c["id"]: c for c in load_claims()["claims"]}
    alpha = load_claims()["alpha"]
    lines = ["## The paper's claims and ours", "",
             f"Each row: our mod - orig difference (95% interval; relative claims and the episode all goals found in "
             f"% of the original's restricted mean), the raw and Holm-adjusted p of each comparison named (Holm over "
             f"every comparison the claims name; episode all goals found by log-rank), for \"no difference\" claims "
             f"the TOST equivalence test (Holm over those tests) with its margin, and the verdict by the rule named "
             f"(alpha = {alpha}). The paper's claims with their numbers are the data file `legiq_torch/claims.json`.",
             ""]
    lines += table(["id", "section", "claim", "paper", "ours", "p raw", "p Holm", "equivalence (TOST)", "verdict",
                    "rule", "tallied"],
                   [[r.id, r.section, r.claim, r.paper, r.ours, r.p_raw or "-", r.p_holm or "-", r.equivalence or "-",
                     f"**{r.verdict}**", r.rule, _tally_text(r, claims[r.id])] for r in rows])
    families = holm_families(results)
    lines += ["", f"Holm families: {families['difference tallied']} difference tests decide the tallied claims "
              f"(each test once), {families['difference other']} more only the other rows; "
              f"{families['equivalence tallied']} and {families['equivalence other']} equivalence tests."]
    tallied = [r for r in rows if r.tally]
    counts = {name: sum(r.verdict == name for r in tallied) for name in v.VERDICTS}
    lines += ["", f"Tally of the {len(tallied)} independent claims (rows that restate others or read a claim another "
              "way are not counted): " + ", ".join(f"{name}: {n}" for name, n in counts.items() if n) + ".", "",
              "Rules (`legiq_torch.report.verdicts`):", ""]
    used = [k for k in v.RULES if any(r.rule == k for r in rows)]
    lines += [f"* {v.RULES[k]}" for k in used]
    lines += ["", "A claim whose cells were not run is *not run*; one without a usable comparison is *no data*. The "
              "margins of \"no difference\" claims are not the paper's (it states none); each row's source is in "
              "`claims.json`.", "",
              "*Section VI.C.1 as printed* names classic 5 both as \"about 30% less time ... margin of error of 10%\" "
              "and as \"no significant difference\"; its first sentence names classic 3 and classic 9, so row `C1c` "
              "reads the 10% sentence as classic 9 and row `C1c-lit` takes it as printed.", ""]
    return lines


def section_stability(results: dict, rows: list[ClaimRow]) -> list[str]:
    replicates = results.get("spec", {}).get("replicates", 0)
    lines = ["## Verdict stability", ""]
    if not replicates:
        return lines + ["No replicates in these results (`replicates=0`, the default, which keeps the reproduction "
                        "within its time budget). `python scripts/reproduce.py --replicates 4` reruns the paper's "
                        "design on 4 more disjoint sets of runs and shows here how often each verdict holds over the 5.",
                        ""]
    per_replicate = [evaluate_claims(results, "observer", ({"replicate": k}, {"replicate": k}))
                     for k in range(1, replicates + 1)]
    lines += [f"The paper's design rerun on {replicates} more sets of {results['spec']['runs']} runs per cell (disjoint "
              f"decision streams: statistically, other master seeds); the verdict of each claim over all "
              f"{replicates + 1} sets, and how often the most frequent verdict holds.", ""]
    out = []
    for i, row in enumerate(rows):
        verdicts = [row.verdict] + [rep[i].verdict for rep in per_replicate]
        mode, share = v.stability(verdicts)
        out.append([row.id, row.verdict, ", ".join(verdicts[1:]), mode, f"{round(share * len(verdicts))} of "
                    f"{len(verdicts)}"])
    return lines + table(["id", "verdict (main runs)", "verdicts (replicates)", "most frequent", "holds in"], out) + [""]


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


def _metric_effect(comparison: dict | None, metric: str, digits: int) -> str:
    if not comparison:
        return "n/a"
    item = comparison["metrics"].get(metric)
    return fmt_effect(item, digits) if item else "n/a"


def section_controls(results: dict) -> list[str]:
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
        decays = _different_decays(results, tasks[0], size)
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
                rows.append([f"{task} {size}", _label(metric), fmt_effect(p, digits),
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
        decays = _different_decays(results, tasks[0], size)
        if decays is None:
            continue
        for task in tasks:
            o = find_comparison(results, cell_id(task, size, "original", {"decay": decays[1]}),
                                cell_id(task, size, "original"))
            m = find_comparison(results, cell_id(task, size, "modified"),
                                cell_id(task, size, "modified", {"decay": decays[0]}))
            for metric, digits in CONTROL_METRICS:
                rows.append([f"{task} {size}", _label(metric), _metric_effect(o, metric, digits),
                             _metric_effect(m, metric, digits)])
    lines += table(["cell", "metric", "original: its decay -> the modified's", "modified: the original's decay -> "
                    "its own"], rows) + [""]
    return lines


def _matched_summary(results: dict, tasks: list[str], size: int) -> list[str]:
    """One sentence per metric: how much of each size-``size`` difference remains at matched epsilon."""
    decays = _different_decays(results, tasks[0], size)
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
        lines.append(f"* {_label(metric)}, mod - orig in the paper's design -> at matched decays: " + "; ".join(parts)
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
            own = _main(results, tasks[0], size, algorithm)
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
                rows.append([f"{task} {size}"] + [_metric_effect(c, m, d) for m, d in CONTROL_METRICS])
    if not rows:
        return lines[:2] + ["No `normalize=True` cells in these results.", ""]
    lines += table(["cell"] + [_label(m) for m, _ in CONTROL_METRICS], rows) + [""]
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
            o, m = _main(results, task, size, "original"), _main(results, task, size, "modified")
            if not c:
                continue
            rows.append([f"{task} {size}", _metric_effect(c, "observer/exploit_minus_explore_legibility", 3),
                         _metric_effect(c, "observer/exploit_legibility", 3),
                         _metric_effect(c, "observer/explore_legibility", 3),
                         _metric_effect(c, "target/exploit_minus_explore_legibility", 3),
                         _metric_effect(c, "target/exploit_legibility_both_minus_one", 3), _dropped(o, m)])
    return lines + table(["cell", "exploit - explore", "exploit part", "explore part", "exploit - explore (target)",
                          "both - one (target)", "dropped (orig / mod)"], rows) + [""]


def _dropped(*cells: dict | None) -> str:
    return " / ".join(fmt(100 * c["metrics"]["no_goal_episode_fraction"]["mean"], 1) + "%" if c else "n/a"
                      for c in cells)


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


# -- sensitivity ----------------------------------------------------------------------------


def section_sensitivity(results: dict, rows: list[ClaimRow]) -> list[str]:
    lines = ["## Sensitivity of the legibility verdicts", "",
             "The legibility claims decided again under other readings and cell pairs (not tallied): the target-goal "
             "reading, the agent's own score, the modified with `normalize=True`, and both algorithms at matched "
             "decays.", ""]
    tasks, sizes = tasks_and_sizes(results)
    variants = [("target goal", "target", ({}, {})), ("agent score", "agent", ({}, {}))]
    big = max(sizes)
    variants.append(("normalize=True", "observer", ({"normalize": True}, {})))
    decays = _different_decays(results, tasks[0], big)
    if decays is not None:
        variants.append((f"both at the original's size-{big} decay", "observer", ({"decay": decays[0]}, {})))
        variants.append((f"both at the modified's size-{big} decay", "observer", ({}, {"decay": decays[1]})))
    evaluated = [(name, {r.id: r for r in evaluate_claims(results, reading, pair)}) for name, reading, pair in variants]
    out = []
    for row in rows:
        if row.group not in ("A", "B", "D") or row.id not in evaluated[0][1]:
            continue
        cells = [row.id, row.verdict]
        for _, by_id in evaluated:
            other = by_id.get(row.id)
            if other is None or other.verdict == v.NOT_RUN:
                cells.append("not run")
            else:
                cells.append(f"{other.verdict}: {other.ours}")
        out.append(cells)
    lines += table(["id", "headline"] + [name for name, _, _ in variants], out)
    lines += ["", f"The matched-decay columns use the size-{big} decays, so they decide the claims on the size-{big} "
              "cells only.", ""]
    return lines


# -- figures and numbers -------------------------------------------------------------------------


DQN_SECTION = ["## Legible DQN", "",
               "The paper's shaper behind neural Q-networks (legible DQN, beside a DQN baseline and the tabular "
               "algorithms) on the same tasks at N = 9 and 15: [dqn/DQN.md](dqn/DQN.md), written by "
               "`scripts/dqn.py` with its own results.", ""]


def section_dqn(out_dir: Path) -> list[str]:
    """A link to the DQN run's report where ``out_dir/dqn/DQN.md`` exists."""
    return DQN_SECTION if (Path(out_dir) / "dqn" / "DQN.md").exists() else []


def section_figures(out_dir: Path, figures: Sequence[os.PathLike]) -> list[str]:
    lines = ["## Figures", ""]
    if not figures:
        return lines + ["No figures were made.", ""]
    for path in figures:
        path = Path(path)
        rel = Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()
        caption = FIGURE_CAPTIONS.get(path.name, path.stem.replace("_", " "))
        lines += [f"**{caption}**", "", f"![{caption}]({rel})", ""]
    return lines


def section_numbers(results: dict) -> list[str]:
    tasks, sizes = tasks_and_sizes(results)
    keys = [(t, s) for s in sizes for t in tasks if main_comparison(results, t, s)]
    lines = ["## All numbers of the paper's design", "",
             "Means over runs with 95% intervals; `n` is the number of runs with a value; `dropped` the share of "
             "episodes left out of the reading (no goal reached; the target reading drops none); mod - orig Welch, "
             "with raw p.", ""]
    for reading in ("observer", "target", "agent"):
        for name in LEGIBILITY:
            metric = f"{reading}/{name}"
            lines += [f"### {LEGIBILITY[name]}, {READING_TITLES[reading]}", ""]
            rows = []
            for t, s in keys:
                o, m = _main(results, t, s, "original"), _main(results, t, s, "modified")
                c = main_comparison(results, t, s)["metrics"][metric]
                dropped = "0% / 0%" if reading == "target" else _dropped(o, m)
                digits = 3 if reading != "agent" else 2
                rows.append([t, str(s), fmt_summary(o["metrics"][metric], digits), str(o["metrics"][metric]["n"]),
                             fmt_summary(m["metrics"][metric], digits), str(m["metrics"][metric]["n"]), dropped,
                             fmt_effect(c, digits), fmt_p(c["p"])])
            lines += table(["task", "size", "original", "n", "modified", "n", "dropped (orig / mod)", "mod - orig",
                            "p"], rows) + [""]
    lines += ["### episode all goals found (right-censored at the episode count)", ""]
    rows = []
    for t, s in keys:
        o, m = _main(results, t, s, "original"), _main(results, t, s, "modified")
        c = main_comparison(results, t, s)
        km = [x["survival"] for x in (o, m)]
        rows.append([t, str(s)] + [f"{fmt(k['median'], 0)} [{fmt(k['median_ci95'][0], 0)}, {fmt(k['median_ci95'][1], 0)}]"
                                   for k in km]
                    + [fmt(k["restricted_mean"], 2) for k in km] + [f"{fmt(100 * k['censored_fraction'], 1)}%"
                                                                     for k in km]
                    + [fmt_effect(c["metrics"][FOUND], relative=True), fmt_p(c["survival"]["logrank_p"]),
                       fmt_p(c["survival"]["mannwhitney_p"])])
    lines += table(["task", "size", "median orig [95%]", "median mod [95%]", "restricted mean orig",
                    "restricted mean mod", "censored orig", "censored mod", "mod / orig - 1 (restricted mean)",
                    "log-rank p", "Mann-Whitney p"], rows) + [""]
    lines += ["### reward over time (mean episode return per 20% slice; 10 per episode reaching a goal)", ""]
    rows = []
    for t, s in keys:
        o, m = _main(results, t, s, "original"), _main(results, t, s, "modified")
        c = main_comparison(results, t, s)
        for j in range(1, 6):
            key = f"reward_slice_{j}"
            rows.append([t, str(s), str(j), fmt_summary(o["metrics"][key], 2), fmt_summary(m["metrics"][key], 2),
                         fmt_effect(c["metrics"][key], 2), fmt_p(c["metrics"][key]["p"])])
    return lines + table(["task", "size", "slice", "original", "modified", "mod - orig", "p"], rows) + [""]


ABLATION_METRICS = (("observer/exploit_legibility_both_minus_one", 3), ("observer/exploit_minus_explore_legibility", 3),
                    ("observer/mean_step_legibility", 3), (FOUND, 2), ("reward_slice_5", 2))


def section_ablation(results: dict) -> list[str]:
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
        rows.append([f"`{option}={value}`", f"{c['task']} {c['size']}", _dropped(base, c)]
                    + [_metric_effect(comp, m, d) for m, d in ABLATION_METRICS])
    return lines + table(["option switched", "task", "dropped (default / variant)"]
                         + [_label(m) for m, _ in ABLATION_METRICS], rows) + [""]


def section_differences(results: dict, rows: list[ClaimRow]) -> list[str]:
    lines = ["## Where we do not reproduce the paper, in short", ""]
    off = [r for r in rows if r.tally and r.verdict not in (v.AGREES, v.NOT_RUN)]
    if not off:
        return lines + ["Every tallied claim that was run agrees.", ""]
    lines += ["The tallied claims that do not agree, and where the controls above bear on them:", ""]
    pointers = {"A": "the structural finding (claim A cannot hold with `normalize=False`) and the `normalize=True` "
                     "control",
                "B": "the 2x2 design (how much of the difference is the exploration schedule) and the exploit / "
                     "explore parts",
                "C1": "the 2x2 design and the decay sweep (the schedules were tuned for discovery); the Kaplan-Meier "
                      "medians",
                "C2": "the 2x2 design (the reward at matched epsilon) and the saturation of rewards at 10",
                "D": "the claims they restate"}
    pointers_by_rule = {"memory": "the state bytes per run in the claim table (BENCH.md also measures the cost per "
                                  "step)"}
    for r in off:
        where = pointers_by_rule.get(r.rule, pointers.get(r.group, "above"))
        lines.append(f"* `{r.id}` {r.claim}: **{r.verdict}** ({r.rule}); see {where}.")
    return lines + [""]


def render_report(results: dict, out_dir, figures: Sequence[os.PathLike] = ()) -> str:
    """The text of ``REPORT.md`` (figure links relative to ``out_dir``)."""
    rows = evaluate_claims(results, "observer")
    lines = ["# Reproduction report: Increasing Legibility During Learning Through Policy Shaping", "",
             f"Generated by `legiq_torch.report.markdown` from a results document (schema {results.get('schema', 'n/a')}). "
             "Every number below comes from that document.", ""]
    lines += section_run(results)
    lines += section_claims(results, rows)
    lines += section_controls(results)
    lines += section_sensitivity(results, rows)
    lines += section_stability(results, rows)
    lines += section_differences(results, rows)
    lines += section_dqn(Path(out_dir))
    lines += section_figures(Path(out_dir), figures)
    lines += section_numbers(results)
    lines += section_ablation(results)
    return "\n".join(lines).rstrip() + "\n"


def write_report(results: dict, out_dir, figures: Sequence[os.PathLike] = ()) -> Path:
    """Writes ``out_dir/REPORT.md`` for ``results`` and the figure files ``figures``; returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "REPORT.md"
    tmp = out_dir / ".REPORT.md.tmp"
    tmp.write_text(render_report(results, out_dir, figures))
    os.replace(tmp, path)
    return path
