"""The reading search's part of ``SCALING.md`` and its figure, from the document's ``readings`` section
(:func:`legiq_torch.study.readings.search_section`); every number comes from that section.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from legiq_torch.report.claims import load_claims
from legiq_torch.report.figure_style import figure, save
from legiq_torch.report.formatting import fmt
from legiq_torch.report.markdown_parts import table

SCORE_COLORS = {"observer": "black", "target": "#2ca02c", "agent": "#9467bd"}
# Distances beyond this are drawn at it (triangles): the agent score's un-normalised legibility reaches 1e30.
DISTANCE_CAP = 20.0


def plot_readings(document: dict, out_dir) -> Path:
    """``scaling_readings.png`` in ``out_dir``: every reading's held-out distance against its in-sample
    one, with the noise floor (left), and per tallied claim the held-out share of readings that agree (right)."""
    readings = document["readings"]
    fig, axes = figure(11, 4, 1, 2)
    scatter, bars = axes[0]
    for score, color in SCORE_COLORS.items():
        rows = [r for r in readings["all"] if r["score"] == score]
        x, y = (np.array([r[part]["distance"] for r in rows]) for part in ("selection", "held_out"))
        inside = (x <= DISTANCE_CAP) & (y <= DISTANCE_CAP)
        scatter.plot(x[inside], y[inside], ".", ms=5, color=color, label=f"{score} score")
        scatter.plot(np.minimum(x[~inside], DISTANCE_CAP), np.minimum(y[~inside], DISTANCE_CAP), "^", ms=4,
                     color=color, alpha=0.5)
    scatter.plot([0, DISTANCE_CAP], [0, DISTANCE_CAP], color="grey", lw=0.8, label="held out = in sample")
    low, high = readings["noise_floor"]["ci95"]
    scatter.axhspan(low, high, color="#1f77b4", alpha=0.15, label="the defaults' noise floor (95%)")
    scatter.set_xlabel("distance to the paper, selection runs (in sample)")
    scatter.set_ylabel("distance to the paper, held-out runs")
    scatter.legend(fontsize=7)
    claims = readings["claims"]
    x = np.arange(len(claims))
    bars.bar(x, [c["agree_fraction"] for c in claims], color=["#ff7f0e" if c["affected"] else "#bbbbbb"
                                                               for c in claims])
    bars.set_xticks(x)
    bars.set_xticklabels([c["id"] for c in claims], rotation=90, fontsize=7)
    bars.set_ylabel("share of readings that agree (held out)")
    bars.set_ylim(0, 1.05)
    for ax in axes[0]:
        ax.grid(alpha=0.3)
    return save(fig, out_dir, "scaling_readings.png")


def _reading_text(reading: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in reading.items())


def _interval(values: list[float]) -> str:
    return f"[{fmt(values[0], 2)}, {fmt(values[1], 2)}]"


def _numeric_text(claim: dict) -> str:
    value, margin = claim["value"], claim["margin"]
    if claim["relative"]:
        return f"{claim['id']} {claim['cells'][0]} {100 * value:+.0f}% ± {100 * margin:.0f}%"
    return f"{claim['id']} {claim['cells'][0]} {value:+.2f} ± {margin:.2f}"


def section_readings(document: dict) -> list[str]:
    """The lines of "The reading that reproduces the paper" (without its figure)."""
    readings = document["readings"]
    claims = {c["id"]: c for c in load_claims()["claims"]}
    numeric = readings["numeric_claims"]
    sets = readings["seed_sets"]
    lines = ["## The reading that reproduces the paper", "",
             f"A reading is one value of each option the paper leaves open ({', '.join(readings['options'])}; "
             f"min_goals 1 or 2): {readings['space']} readings, each read with each legibility score "
             f"({', '.join(readings['scores'])}). {readings['scored']} were scored"
             + (" (all of them)" if readings["scored"] == readings["space"] else "") +
             f", at N = {', '.join(map(str, readings['sizes']))}, {readings['runs']} runs per task and "
             f"configuration in each of two seed sets, in {readings['loops']} batched loops. Every reading keeps "
             "the paper's decays: other decays are a sensitivity axis of their own (below), not a reading.", "",
             f"**Chosen on one set, reported on another.** Readings are ranked on the *selection* runs "
             f"{sets['selection'][0]}-{sets['selection'][1] - 1} and reported on the *held-out* runs "
             f"{sets['held_out'][0]}-{sets['held_out'][1] - 1} (other random streams), so the chosen reading's "
             "held-out distance carries no winner's curse.", "",
             "**Distance to the paper**: the root mean square, over the paper's numeric section VI figures ("
             + "; ".join(map(_numeric_text, numeric)) + "), of (ours - paper) / the paper's margin. 1 means every "
             "figure is off by one margin on average; ties go to the reading that agrees with more tallied claims.",
             ""]
    rows = []
    for rank, r in enumerate(readings["top"], start=1):
        rows.append([rank, _reading_text(r["reading"]), r["score"], fmt(r["selection"]["distance"], 2),
                     fmt(r["held_out"]["distance"], 2), r["held_out"]["agrees"]]
                    + [fmt(r["held_out"]["deviations"][c["id"]]["ours"], 3, True) for c in numeric])
    default = readings["default"]
    rows.append([f"defaults ({default['rank']})", _reading_text(default["selection"]["reading"]),
                 default["selection"]["score"], fmt(default["selection"]["distance"], 2),
                 fmt(default["held_out"]["distance"], 2), default["held_out"]["agrees"]]
                + [fmt(default["held_out"]["deviations"][c["id"]]["ours"], 3, True) for c in numeric])
    rows.append(["the paper", "", "", "0", "0", ""] + [fmt(c["value"], 3, True) for c in numeric])
    lines += table(["rank (in sample)", "reading", "score", "distance in sample", "distance held out",
                    "claims agreed (held out)"] + [f"{c['id']} (held out)" for c in numeric], rows)
    best, floor = readings["top"][0], readings["noise_floor"]
    tallied = len(best["held_out"]["verdicts"])
    lines += ["", f"**The chosen reading**: {_reading_text(best['reading'])}, {best['score']} score: distance "
              f"{fmt(best['selection']['distance'], 2)} in sample, **{fmt(best['held_out']['distance'], 2)} held "
              f"out**; it agrees with {best['held_out']['agrees']} of {tallied} tallied claims held out. The "
              f"defaults' reading: {fmt(default['selection']['distance'], 2)} in sample, "
              f"{fmt(default['held_out']['distance'], 2)} held out.", "",
              f"**Noise floor**: the defaults' reading ({floor['score']} score) on {floor['resamples']} "
              f"resamplings of the held-out runs (within each cell, with replacement; seed {floor['seed']}) has "
              f"distance {fmt(floor['mean'], 2)} ± {fmt(floor['sd'], 2)} (sd), 95% {_interval(floor['ci95'])}: two "
              "readings whose distances differ by less than about twice that sd are not told apart by these "
              f"runs. The rank correlation of the in-sample and held-out distances over every reading and score "
              f"is {fmt(readings['rank_correlation'], 2)} (Spearman).", ""]
    lines += _distribution(readings) + _agreement(readings, claims) + _decay_axis(readings)
    return lines


def _distribution(readings: dict) -> list[str]:
    """The distribution of the held-out distances, per legibility score."""
    rows = []
    for score in readings["scores"]:
        held = np.array([r["held_out"]["distance"] for r in readings["all"] if r["score"] == score])
        chosen = np.array([r["selection"]["distance"] for r in readings["all"] if r["score"] == score])
        rows.append([score, len(held)] + [fmt(float(np.nanquantile(held, q)), 2) for q in (0.0, 0.25, 0.5, 0.75, 1.0)]
                    + [fmt(float(np.nanmin(chosen)), 2)])
    return ["**Every reading's held-out distance** (quantiles over the readings):", ""] + \
        table(["score", "readings", "min", "25%", "median", "75%", "max", "min in sample"], rows) + [""]


def _agreement(readings: dict, claims: dict) -> list[str]:
    """Per claim, the held-out share of readings that agree; the unreproduced and the reading-independent claims."""
    rows = [[c["id"], fmt(c["agree_fraction"], 2), ", ".join(f"{v} {n}" for v, n in c["verdicts"].items()),
             "yes" if c["affected"] else "no"] for c in readings["claims"]]
    lines = ["**Per claim** (held out, over every reading and score): the share of readings whose verdict "
             "agrees, and whether any reading changes the verdict.", ""]
    lines += table(["claim", "share agreeing", "verdicts", "moved by the reading"], rows) + [""]
    missing, fixed = readings["unreproduced"], readings["reading_independent"]
    lines += [f"**No reading reproduces** ({len(missing)} tallied claims that some reading moves but none to "
              "*agrees*):", ""] + ([f"* {i}: {claims[i]['claim']}" for i in missing] or ["* none"]) + [""]
    verdict = {c["id"]: next(iter(c["verdicts"])) for c in readings["claims"] if not c["affected"]}
    lines += [f"**Not a matter of reading** ({len(fixed)} tallied claims whose verdict is the same under every "
              "reading, so no reading can reproduce or lose them): "
              + (", ".join(f"{i} ({verdict[i]})" for i in fixed) or "none") + ".", ""]
    lines += ["**Not decided by the search's cells** (claims on sizes or controls it does not run): "
              + (", ".join(readings["not_evaluated"]) or "none") + ".", ""]
    pairs = readings["exclusive_pairs"]
    lines += ["**Claims no reading satisfies together** (each agrees under some reading, never both under one): "
              + (", ".join(f"{a} and {b}" for a, b in pairs) or "none") + ".", ""]
    return lines


def _decay_axis(readings: dict) -> list[str]:
    """The decay sensitivity axis: the defaults' options at each decay pair, held out, observer score."""
    decays = readings["decays"]
    values = decays["values"]
    cell = {(r["decay_original"], r["decay_modified"]): r for r in decays["settings"] if r["score"] == "observer"}
    rows = [[f"original {a}"] + [f"{fmt(cell[a, m]['distance'], 2)} ({cell[a, m]['agrees']})" for m in values]
            for a in values]
    best = min(cell.values(), key=lambda r: r["distance"] if math.isfinite(r["distance"]) else math.inf)
    paper = cell["paper", "paper"]
    return ["**Sensitivity to the decays** (not a reading: the paper states its decays). The defaults' options "
            "with each algorithm's decay (*paper*: the paper's table), held-out runs, observer score: distance "
            "(claims agreed).", ""] + table(["", *[f"modified {m}" for m in values]], rows) + \
        ["", f"The closest pair, original {best['decay_original']} and modified {best['decay_modified']}, has "
             f"distance {fmt(best['distance'], 2)} against {fmt(paper['distance'], 2)} at the paper's decays: "
             "that much of a reading's closeness would be re-tuning a stated hyperparameter.", ""]
