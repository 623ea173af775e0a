"""What changed from the DQN report before issue 21: each claim of the old ``DQN.md``, kept with this
run's evidence or withdrawn, and why.

The old report (commit 975d4e8, ``reports/dqn/DQN.md``) compared legible DQN with a plain DQN that
explored with a uniform epsilon annealed from 1.0 to 0.05 over 3,000 frames, while legible DQN ran the
paper's ``0.7 exp(-0.01 e)`` per episode with least-legible exploration, and set its gains beside the
tabular gain of the paper's design (each algorithm at its own decay). Both mix the legibility shaping
with the exploration schedule. :data:`OLD_CLAIMS` lists what it claimed; :func:`section_what_changed`
gives each one's fate from the new document (numbers read from it, not written here).
"""

from __future__ import annotations

import math

from legiq_torch.deep.arms import PAPER_ARM
from legiq_torch.deep.factor_gains import ALPHA, FACTOR_GAINS, factor_gain, matched_comparator
from legiq_torch.report.markdown_parts import fmt_summary
from legiq_torch.results.schema import cell_id, find_comparison

GAP = "observer/exploit_minus_explore_legibility"
REWARD = "reward_slice_5"
AGENT = "legible_dqn"


def _signed(value: float) -> str:
    return f"{value:+.3f}" if math.isfinite(value) else "n/a"


def _paper_cell_id(task: str, size: int) -> str:
    return cell_id(task, size, AGENT, PAPER_ARM.variant)


def _significant(document: dict, gain: int, key: str) -> str:
    """``k of n`` task-size pairs where gain ``gain`` of :data:`FACTOR_GAINS` on ``key`` is Holm-significant and
    positive."""
    args = document["args"]
    _, a, b = FACTOR_GAINS[gain]
    items = [c["metrics"][key] for s in args["sizes"] for t in args["tasks"]
             for c in [factor_gain(document, t, s, args["legibility_weight"], a, b)] if c is not None]
    up = sum(i.get("p_holm", math.nan) < ALPHA and i["difference"] > 0 for i in items)
    return f"{up} of {len(items)}"


def _schedule_claim(document: dict) -> tuple[str, str]:
    lines = [f"{name}: {_significant(document, k, GAP)}" for k, (name, _, _) in enumerate(FACTOR_GAINS)]
    return "withdrawn", ("the comparison mixed the shaping with the exploration schedule. At one schedule, "
                         "exploit minus explore legibility rises significantly (Holm) in: " + "; ".join(lines))


def _comparator_claim(document: dict) -> tuple[str, str]:
    args = document["args"]
    shown = []
    for size in args["sizes"]:
        for task in args["tasks"]:
            matched = matched_comparator(document, task, size)
            paper = find_comparison(document, cell_id(task, size, "modified"), cell_id(task, size, "original"))
            if matched and paper:
                shown.append(f"{task} {size}: {_signed(paper['metrics'][GAP]['difference'])} in the paper's design, "
                             f"{_signed(matched['metrics'][GAP]['difference'])} at matched decay")
    return "withdrawn", "the comparator is now the tabular gain at matched decay (" + "; ".join(shown) + ")"


def _reward_claim(document: dict) -> tuple[str, str]:
    args = document["args"]
    size = min(args["sizes"])
    cells = {c["id"]: c for c in document["cells"]}
    found = [(t, cells.get(_paper_cell_id(t, size))) for t in args["tasks"]]
    shown = [f"{t} {fmt_summary(c['metrics'][REWARD], 2)}" for t, c in found if c]
    kept = bool(shown) and all(c["metrics"][REWARD]["mean"] >= 9.95 for _, c in found if c)
    return ("kept" if kept else "withdrawn"), f"the paper arm's late reward at N = {size}: " + "; ".join(shown)


def _tabular_reward_claim(document: dict) -> tuple[str, str]:
    args = document["args"]
    size = max(args["sizes"])
    items = [(t, find_comparison(document, _paper_cell_id(t, size), cell_id(t, size, "modified")))
             for t in args["tasks"]]
    items = [(t, c["metrics"][REWARD]) for t, c in items if c]
    above = [t for t, i in items if i["ci95"][0] > 0]
    shown = "; ".join(f"{t} {i['difference']:+.2f} [{i['ci95'][0]:+.2f}, {i['ci95'][1]:+.2f}]" for t, i in items)
    status = f"kept on {', '.join(above)}" if above else "withdrawn"
    return status, f"paper arm minus the modified tabular algorithm, late reward at N = {size}: {shown}"


def _potential_claim(document: dict) -> tuple[str, str]:
    if "potential_dqn" in document["args"]["agents"]:
        return "not retested", "potential_dqn ran at its defaults (tabled under each agent), without the old baseline"
    return "withdrawn", "potential_dqn and the plain dqn baseline are not in this run (their code and tests stay)"


def _sweep_claim(document: dict) -> tuple[str, str]:
    weights = document["args"]["pareto_weights"]
    return "withdrawn", ("the paper's score is run at beta = 1 only; the weight is swept for the policy score "
                         f"(beta = {', '.join(f'{b:g}' for b in weights)}), whose terms share one scale: see the "
                         "Pareto section")


def _found_claim(document: dict) -> tuple[str, str]:
    return "withdrawn", ("'episode all goals found' of dqn against legible DQN measured the two exploration "
                         "schedules; every arm now shares one (each arm's value is in the last table)")


def _cost_claim(document: dict) -> tuple[str, str]:
    return "replaced", (f"this run: {document['dqn_frames']:,} frames in {document['dqn_wall_seconds']:.0f} s "
                        f"({document['dqn_frames_per_second']:.0f} frames/s), whole run {document['wall_seconds']:.0f} s")


# (the old report's claim, the function giving its fate and evidence from the new document)
OLD_CLAIMS = (
    ("Legible DQN keeps the tabular legibility gain in 3 of 18 task-size-metric rows (legible_dqn - dqn above "
     "zero)", _schedule_claim),
    ("The tabular gain to match is the paper's design, mod - orig (e.g. +0.090 on classic 9's exploit minus "
     "explore legibility)", _comparator_claim),
    ("Legible DQN reaches a goal in every late episode at N = 9 (reward 10.00)", _reward_claim),
    ("At N = 15 legible DQN earns more late reward than the modified tabular algorithm (+0.23 classic, "
     "+5.21 behind)", _tabular_reward_claim),
    ("Potential-based shaping keeps none of the gain and costs 1.9 to 6.3 reward against dqn", _potential_claim),
    ("The weight on legibility (beta 0.25, 4; tau 0.1) moves nothing beyond the seeds' noise", _sweep_claim),
    ("DQN finds every goal later than legible DQN (e.g. 58.9 against 6.9 episodes, classic 9)", _found_claim),
    ("6.48 M frames in 564 s, 11,475 frames/s", _cost_claim),
)


def section_what_changed(document: dict) -> list[str]:
    """The lines of the "What changed" section: each old claim, its fate and this run's evidence."""
    lines = ["## What changed", "",
             "The report before issue 21 compared legible DQN with a DQN on another exploration schedule "
             "(uniform epsilon annealed 1.0 -> 0.05 over 3,000 frames, against the paper's 0.7 exp(-0.01 e) "
             "with least-legible exploration), and set its gains beside the tabular gain of the paper's design. "
             "Each of its claims:", ""]
    for claim, fate in OLD_CLAIMS:
        status, evidence = fate(document)
        lines.append(f"* *{claim}*: **{status}**; {evidence}.")
    return lines + [""]
