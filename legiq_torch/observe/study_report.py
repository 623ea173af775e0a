"""``STUDY.md``: the observer study's report, every number from its results document
(:func:`~legiq_torch.observe.analysis.study_results`) and the power analysis's
(:func:`~legiq_torch.observe.power.power_analysis`).

Examples:
    >>> interval({"mean": 0.5, "ci95": [0.25, 0.75], "n": 8})
    '0.50 [0.25, 0.75]'
"""

from __future__ import annotations

from pathlib import Path


def interval(estimate: dict) -> str:
    """``mean [low, high]`` of an estimate, two decimals."""
    low, high = estimate["ci95"]
    return f"{estimate['mean']:.2f} [{low:.2f}, {high:.2f}]"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in rows)]


def _design_lines(results: dict) -> list[str]:
    study, design = results["study"], results["study"]["design"]
    source = study["source"]
    where = f"`{source['from']}`" if "from" in source else f"{source['runs']} fresh run(s) per task, size and algorithm"
    return [f"Stimuli: {study['stimuli']} recorded episodes from {where} (layouts {', '.join(study['layouts'])}), "
            f"frozen into the study with seed {study['seed']}. Each participant saw {design['per_group']} episodes "
            f"of each algorithm and learning phase in blocks of one each, in random order, each pausing at "
            f"{design['pauses']} random steps; algorithm and phase were never shown.",
            "",
            f"Participants: {results['participants']} ({results['complete_participants']} complete), "
            f"{results['answers']} answers. Intervals: 95% percentile bootstrap over participants "
            f"({results['bootstrap']['draws']} draws). Chance for the goal question: {results['chance_goal']:.2f}."]


def _goal_lines(results: dict) -> list[str]:
    rows = [[r["algorithm"], r["phase"], str(r["n"]), interval(r)] for r in results["goal"]]
    quarters = {}
    for r in results["goal_by_quarter"]:
        quarters.setdefault((r["algorithm"], r["phase"]), []).append(interval(r) if r["n"] else "n/a")
    lines = ["## Which goal is the robot heading for?", "", *_table(["algorithm", "phase", "answers", "accuracy"], rows),
             "", "Against how far into the episode the replay paused (step / moves):", "",
             *_table(["algorithm", "phase", "0-25%", "25-50%", "50-75%", "75-100%"],
                     [[a, p, *v] for (a, p), v in quarters.items()]),
             "", "![goal accuracy](figures/goal_accuracy.png)"]
    if results["known_goals"]:
        known = [[r["algorithm"], str(r["known_goals"]), str(r["n"]), interval(r)] for r in results["known_goals"]]
        lines += ["", "By the number of goals the agent knew when the episode began:", "",
                  *_table(["algorithm", "goals known", "answers", "accuracy"], known)]
    else:
        lines += ["", "Goals known: not recorded by this study's stimuli (a results document's trajectories do not "
                  "hold them; `legiq observe create --runs` does)."]
    return lines


def _mode_lines(results: dict) -> list[str]:
    rows = [[r["algorithm"], f"{r['explored']:.2f}", interval(r["accuracy"]), interval(r["auc"])] for r in results["mode"]]
    return ["## Exploring or exploiting?", "",
            *_table(["algorithm", "share of moves that explored", "accuracy", "AUC"], rows), "",
            "The AUC ranks each answer's stated P(exploit) (the answer, as sure as the participant said) against "
            "whether the last move shown exploited.", "", "![explore or exploit](figures/explore_exploit.png)"]


def _effect_lines(results: dict, power: dict | None) -> list[str]:
    needed = {row["effect"]: row for row in power["effects"]} if power else {}
    header = ["effect", "estimate [95% CI]"] + (["participants for 80% power"] if power else [])
    rows = []
    for effect in results["effects"]:
        row = [effect["effect"], interval(effect)]
        if power:
            found = needed.get(effect["effect"])
            row.append("-" if found is None else (str(found["needed"]) if found["needed"] else
                                                  f"more than {power['sizes'][-1]}"))
        rows.append(row)
    return ["## Effects", "", *_table(header, rows)]


def _calibration_lines(results: dict) -> list[str]:
    calibration = results["calibration"]
    rows = [[f"{b['low']:.1f}-{b['high']:.1f}", str(b["human"]["n"]), f"{b['model']:.2f}", interval(b["human"]),
             f"{b['confidence']:.2f}"] for b in calibration["bins"]]
    return ["## Calibration of the model observer", "",
            "Answers binned by the project's model observer (the distance posterior P(g | start -> s) of "
            "`Task.observer_posterior`) for the true goal at the cell shown:", "",
            *_table(["model P(true goal)", "answers", "model mean", "observers' accuracy", "stated confidence"], rows),
            "", f"Expected calibration error: {calibration['expected_calibration_error']:.3f}.", "",
            "![calibration](figures/calibration.png)"]


def _power_lines(power: dict) -> list[str]:
    model = power["observer"]
    rows = [[row["effect"], *(f"{p:.2f}" for p in row["power"]), f"{row['effect_at_largest']:+.3f}"]
            for row in power["effects"]]
    return ["## Power analysis", "",
            f"{power['replicates']} simulated studies per number of participants (Boltzmann-rational observers, "
            f"rationality {model['rationality']}, spread {model['spread']}, noise {model['noise']}; the study's "
            f"stimuli and design), each analysed as above ({power['draws']} bootstrap draws): the share whose "
            "interval excludes 0. A percentile bootstrap over few participants is too narrow, so at the smallest "
            "sizes part of each share is false positives (compare an effect whose mean is near 0).", "",
            *_table(["effect", *(f"n={n}" for n in power["sizes"]), f"mean effect at n={power['sizes'][-1]}"], rows),
            "", "![power](figures/power.png)"]


def render_study_report(results: dict, power: dict | None) -> str:
    """STUDY.md's text; it says so first where simulated observers gave answers (``results["simulations"]``)."""
    head = ["# Observer study", ""]
    for run in results["simulations"]:
        head += [f"**Simulated answers**: {run['participants']} Boltzmann-rational observers (rationality "
                 f"{run['rationality']}, spread {run['spread']}, noise {run['noise']}, seed {run['seed']}) took the "
                 "study through its HTTP API. They test the whole path; they measure nothing about people.", ""]
    body = [*_design_lines(results), "", *_goal_lines(results), "", *_mode_lines(results), "",
            *_effect_lines(results, power), "", *_calibration_lines(results)]
    return "\n".join(head + body + (["", *_power_lines(power)] if power else [])) + "\n"


def write_study_report(results: dict, power: dict | None, out_dir) -> Path:
    """Writes ``out_dir/STUDY.md`` (:func:`render_study_report`); its path."""
    path = Path(out_dir) / "STUDY.md"
    path.write_text(render_study_report(results, power))
    return path
