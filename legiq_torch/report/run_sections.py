"""The sections of ``REPORT.md`` on the paper's design: what was run, the claims and
their verdicts, their sensitivity to the reading and their stability over replicates,
where we do not reproduce the paper, the DQN link, the figures and every number.

No result number is written here: the text around the numbers is templates, the
numbers come from the results document and the claim rows of
:mod:`legiq_torch.report.claims`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

from legiq_torch.report import verdicts as v
from legiq_torch.report.claim_items import ClaimRow
from legiq_torch.report.claims import evaluate_claims, holm_families, load_claims, tally, verdicts_by_rule_set
from legiq_torch.report.figures import FIGURE_CAPTIONS
from legiq_torch.report.formatting import fmt, fmt_effect, fmt_p
from legiq_torch.report.rule_sets import DECLARED, RULE_SETS, RuleSet
from legiq_torch.report.markdown_parts import LEGIBILITY, different_decays, dropped_shares, fmt_summary, table
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import find_cell, main_comparison, tasks_and_sizes

READING_TITLES = {"observer": "observer score, ending goal (headline)",
                  "target": "observer score, target goal, no episode dropped",
                  "agent": "agent's own score"}


# -- what was run --------------------------------------------------------------------


def section_run(results: dict) -> list[str]:
    """The lines of "What was run": runs, tasks, sizes, seed, device, wall time, controls and the
    schedule of each size as run, from the results document ``results``."""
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
        o, m = (find_cell(results, tasks[0], s, a) for a in ("original", "modified"))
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
    """The lines of the claim table: each claim of ``claims.json`` with ours and its verdict under the
    declared rule set (``rows``, as :func:`~legiq_torch.report.claims.evaluate_claims` decides them) and
    under the two alternative rule sets beside it, the changes marked, and the tally under each."""
    claims = {c["id"]: c for c in load_claims()["claims"]}
    alpha = load_claims()["alpha"]
    others = [(rules, {r.id: r for r in rows_of}) for rules, rows_of in
              zip(RULE_SETS[1:], verdicts_by_rule_set(results, RULE_SETS[1:]).values())]
    lines = ["## The paper's claims and ours", "",
             f"Each row: our mod - orig difference (95% interval; relative claims and the episode all goals found in "
             f"% of the original's restricted mean), the raw and Holm-adjusted p of each comparison named (episode "
             f"all goals found by log-rank), for \"no difference\" claims the TOST equivalence test with its margin, "
             f"and the verdict by the rule named (alpha = {alpha}) under the declared rule set, then under the two "
             f"alternative rule sets (below the table); **changes** marks a claim whose verdict differs between "
             f"them. The paper's claims with their numbers are the data file `legiq_torch/report/claims.json`.", ""]
    out = []
    for r in rows:
        verdicts = [r.verdict] + [by_id[r.id].verdict for _, by_id in others]
        out.append([r.id, r.section, r.claim, r.paper, r.ours, r.p_raw or "-", r.p_holm or "-", r.equivalence or "-",
                    f"**{r.verdict}**"] + verdicts[1:] + ["**changes**" if len(set(verdicts)) > 1 else "same",
                                                          r.rule, _tally_text(r, claims[r.id])])
    lines += table(["id", "section", "claim", "paper", "ours", "p raw", "p Holm", "equivalence (TOST)",
                    f"verdict ({DECLARED.name})"] + [rules.name for rules, _ in others]
                   + ["rule sets", "rule", "tallied"], out)
    lines += [""] + _families_text(results) + [""] + _tallies(rows, others) + ["", "Rules (`legiq_torch.report.verdicts`):", ""]
    used = [k for k in v.RULES if any(r.rule == k for r in rows)]
    lines += [f"* {v.RULES[k]}" for k in used]
    lines += ["", "A claim whose cells were not run is *not run*; one without a usable comparison is *no data*.", "",
              f"*Margins.* {load_claims()['margins']}", "",
              "*Section VI.C.1 as printed* names classic 5 both as \"about 30% less time ... margin of error of 10%\" "
              "and as \"no significant difference\"; its first sentence names classic 3 and classic 9, so row `C1c` "
              "reads the 10% sentence as classic 9 and row `C1c-lit` takes it as printed.", ""]
    return lines


def _families_text(results: dict) -> list[str]:
    """One line per rule set: what it is and the sizes of its Holm families."""
    lines = ["Rule sets (`legiq_torch.report.rule_sets`):", ""]
    for rules in RULE_SETS:
        f = holm_families(results, rules=rules)
        equivalence = (f"{f['equivalence tallied']} and {f['equivalence other']} equivalence tests"
                       if rules.equivalence_holm else "the equivalence tests each at alpha")
        lines.append(f"* **{rules.name}**: {rules.title}. Holm: {f['difference tallied']} difference tests in the "
                     f"tallied claims' families, {f['difference other']} in the others', {equivalence} "
                     f"({f['families']} families); {f['difference degenerate']} exact difference and "
                     f"{f['equivalence degenerate']} exact equivalence tests (no spread on either side) left out "
                     f"of the families.")
    return lines


def _tallies(rows: list[ClaimRow], others: list[tuple[RuleSet, dict[str, ClaimRow]]]) -> list[str]:
    """The tally of the tallied claims under each rule set, and under the declared one with the
    tally readings of ``claims.json`` (rows read another way)."""
    counted = [r for r in rows if r.tally]
    shown = [name for name in v.VERDICTS if name not in (v.NOT_RUN, v.NO_DATA)
             or any(r.verdict == name for r in counted)]
    sets = [(f"{DECLARED.name} (headline)", tally(rows))]
    sets += [(rules.name, tally([by_id[r.id] for r in rows])) for rules, by_id in others]
    sets += [(f"{DECLARED.name}, {reading['name']}", tally(rows, reading)) for reading in load_claims()["tally_readings"]]
    lines = [f"Tally of the {len(counted)} independent claims (rows that restate others or read a claim another way "
             "are not counted), under each rule set and, for the declared one, with the sensitivity readings in "
             "place of the rows they read:", ""]
    return lines + table(["rule set"] + shown, [[name] + [str(counts[k]) for k in shown] for name, counts in sets])


def section_stability(results: dict, rows: list[ClaimRow]) -> list[str]:
    """The lines of "Verdict stability": how often each claim's verdict (``rows``) holds over the
    replicates of ``results`` (a note where it has none)."""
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


# -- sensitivity ----------------------------------------------------------------------------


def section_sensitivity(results: dict, rows: list[ClaimRow]) -> list[str]:
    """The lines of "Sensitivity": the legibility claims (of ``rows``) decided again under the other
    readings (target goal, agent's score) and cell pairs (``normalize=True``, matched decays); not tallied."""
    lines = ["## Sensitivity of the legibility verdicts", "",
             "The legibility claims decided again under other readings and cell pairs (not tallied): the target-goal "
             "reading, the agent's own score, the modified with `normalize=True`, and both algorithms at matched "
             "decays.", ""]
    tasks, sizes = tasks_and_sizes(results)
    variants = [("target goal", "target", ({}, {})), ("agent score", "agent", ({}, {}))]
    big = max(sizes)
    variants.append(("normalize=True", "observer", ({"normalize": True}, {})))
    decays = different_decays(results, tasks[0], big)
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
               "The paper's shaper behind neural Q-networks (legible DQN's arms: exploitation x exploration and "
               "a beta sweep, beside the tabular algorithms at matched decay) on the same tasks at N = 9 and 15: "
               "[dqn/DQN.md](dqn/DQN.md), written by `scripts/dqn.py` with its own results.", ""]


def section_dqn(out_dir: Path) -> list[str]:
    """A link to the DQN run's report where ``out_dir/dqn/DQN.md`` exists."""
    return DQN_SECTION if (Path(out_dir) / "dqn" / "DQN.md").exists() else []


def section_figures(out_dir: Path, figures: Sequence[os.PathLike],
                    failed: Mapping[str, str] | None = None) -> list[str]:
    """The lines of "Figures": each of ``figures`` with its caption, linked relative to ``out_dir``
    (the folder of ``REPORT.md``), then the drawings that ``failed`` (name: error)."""
    lines = ["## Figures", ""]
    for name, error in (failed or {}).items():
        lines += [f"Not drawn: `{name}` failed ({error}).", ""]
    if not figures:
        return lines + ["No figures were made.", ""]
    for path in figures:
        path = Path(path)
        rel = Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()
        caption = FIGURE_CAPTIONS.get(path.name, path.stem.replace("_", " "))
        lines += [f"**{caption}**", "", f"![{caption}]({rel})", ""]
    return lines


def section_numbers(results: dict) -> list[str]:
    """The lines of "All numbers": for each reading and legibility metric, the episode all goals were
    found (Kaplan-Meier) and each fifth of the reward over time, every task and size's values and its
    mod - orig comparison with its p."""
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
                o, m = find_cell(results, t, s, "original"), find_cell(results, t, s, "modified")
                c = main_comparison(results, t, s)["metrics"][metric]
                dropped = "0% / 0%" if reading == "target" else dropped_shares(o, m)
                digits = 3 if reading != "agent" else 2
                rows.append([t, str(s), fmt_summary(o["metrics"][metric], digits), str(o["metrics"][metric]["n"]),
                             fmt_summary(m["metrics"][metric], digits), str(m["metrics"][metric]["n"]), dropped,
                             fmt_effect(c, digits), fmt_p(c["p"])])
            lines += table(["task", "size", "original", "n", "modified", "n", "dropped (orig / mod)", "mod - orig",
                            "p"], rows) + [""]
    lines += ["### episode all goals found (right-censored at the episode count)", ""]
    rows = []
    for t, s in keys:
        o, m = find_cell(results, t, s, "original"), find_cell(results, t, s, "modified")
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
        o, m = find_cell(results, t, s, "original"), find_cell(results, t, s, "modified")
        c = main_comparison(results, t, s)
        for j in range(1, 6):
            key = f"reward_slice_{j}"
            rows.append([t, str(s), str(j), fmt_summary(o["metrics"][key], 2), fmt_summary(m["metrics"][key], 2),
                         fmt_effect(c["metrics"][key], 2), fmt_p(c["metrics"][key]["p"])])
    return lines + table(["task", "size", "slice", "original", "modified", "mod - orig", "p"], rows) + [""]


def section_differences(results: dict, rows: list[ClaimRow]) -> list[str]:
    """The lines of "Where we do not reproduce the paper": each tallied claim of ``rows`` that does not
    agree, with the section of the report that bears on it."""
    lines = ["## Where we do not reproduce the paper, in short", ""]
    off = [r for r in rows if r.tally and r.verdict not in (v.AGREES, v.NOT_RUN, v.NO_DATA)]
    undecided = [r.id for r in rows if r.tally and r.verdict == v.NO_DATA]
    if undecided:
        lines += [f"Not decided on these results (their metric is not in the document): {', '.join(undecided)}.", ""]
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

