"""Summaries across the tasks with the field's library, rliable (Agarwal et al. 2021, "Deep
reinforcement learning at the edge of the statistical precipice"): the interquartile mean (IQM)
of every run of every cell with a stratified bootstrap interval, the probability that the
modified improves on the original, and performance profiles (the share of runs above each
score), for the scores of :data:`SCORES`.

A *task* here is a cell of the paper's design (task x size); each algorithm's scores are a
``[runs, cells]`` matrix (:func:`score_matrices`). The stratified bootstrap resamples runs within
each cell. The intervals are rliable's percentile intervals from :data:`REPS` replications
(:data:`IMPROVEMENT_REPS` for the probability of improvement, whose Mann-Whitney statistic per
cell is the costly part), seeded (:func:`_seeded`), so the same results give the same numbers. rliable is an
optional dependency (the ``aggregate`` extra): :func:`aggregate_available` says whether it imports.

:func:`summaries` computes everything once per score matrices (later calls with equal matrices
reuse it, so that the figure and the report's section pay once);
:func:`section_aggregates` is the report's section, :func:`plot_aggregates` the figure.
"""

from __future__ import annotations

import contextlib
import hashlib
from pathlib import Path

import numpy as np

from legiq_torch.report.figure_style import ALGORITHMS, COLORS, figure, save
from legiq_torch.report.formatting import fmt
from legiq_torch.report.markdown_parts import table

# The scores aggregated: a name, the per-run value of the cells, the factor that brings it to a common
# scale and the range of its performance profile's thresholds: the success rate (reward / 10 per
# episode) and the exploit - explore legibility (VI.B's objective).
SCORES = (("success rate over the learning phase", "reward_mean", 0.1, (0.0, 1.0)),
          ("exploit - explore legibility (observer)", "observer/exploit_minus_explore_legibility", 1.0, (-0.5, 1.0)))
REPS, IMPROVEMENT_REPS, SEED = 1000, 200, 0
PROFILE_POINTS = 41  # thresholds per profile
FIGURE_NAME = "aggregates_rliable.png"
_computed: dict[str, dict] = {}  # the summaries of each score matrices' digest


def aggregate_available() -> bool:
    """Whether rliable (and its bootstrap library, arch) imports."""
    try:
        import rliable.library  # noqa: F401  (deferred: an optional dependency)
    except ImportError:
        return False
    return True


def score_matrices(results: dict, metric: str, scale: float = 1.0) -> dict[str, np.ndarray] | None:
    """Each algorithm's ``[runs, cells]`` matrix of ``metric`` times ``scale`` over the main cells (the
    cells in the results' order); ``None`` where a cell misses the metric, has a run without a value,
    or the cells differ in their runs."""
    main = [c for c in results["cells"] if c.get("role") == "main"]
    out = {}
    for algorithm in ALGORITHMS:
        columns = [np.asarray(c["values"].get(metric, []), dtype=np.float64) * scale for c in main
                   if c["algorithm"] == algorithm]
        if not columns or len({c.size for c in columns}) != 1 or not all(np.isfinite(c).all() and c.size
                                                                           for c in columns):
            return None
        out[algorithm] = np.stack(columns, axis=1)
    return out


def _rliable():
    from rliable import library, metrics  # deferred: an optional dependency that loads arch and pandas

    return library, metrics


@contextlib.contextmanager
def _seeded(seed: int):
    """numpy's global generator seeded with ``seed``, and put back after: rliable's stratified bootstraps
    draw their resamples from it (their ``update_indices`` call ``np.random.choice`` whatever
    ``random_state`` says), so this, not ``random_state``, makes the intervals reproducible."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def interquartile_mean(scores: dict[str, np.ndarray], reps: int = REPS, seed: int = SEED) -> dict[str, tuple]:
    """Per algorithm, rliable's IQM of every run and cell (``metrics.aggregate_iqm``: the mean of the
    middle 50% of the pooled scores) with its stratified bootstrap 95% interval: ``(iqm, [lo, hi])``."""
    library, metrics = _rliable()
    with _seeded(seed):
        points, intervals = library.get_interval_estimates(
            scores, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps)
    return {k: (float(points[k][0]), [float(intervals[k][0, 0]), float(intervals[k][1, 0])]) for k in scores}


def improvement_probability(better: np.ndarray, worse: np.ndarray, reps: int = IMPROVEMENT_REPS,
                            seed: int = SEED) -> tuple[float, list[float]]:
    """rliable's probability of improvement ``P(X > Y)`` of ``better`` over ``worse`` (``[runs, cells]``
    each; the Mann-Whitney probability per cell, averaged over the cells) with its stratified bootstrap
    95% interval (runs resampled within each cell, the two algorithms independently)."""
    library, metrics = _rliable()
    with _seeded(seed):
        points, intervals = library.get_interval_estimates(
            {"x,y": (better, worse)}, lambda x, y: np.array([metrics.probability_of_improvement(x, y)]),
            reps=reps)
    return float(points["x,y"][0]), [float(intervals["x,y"][0, 0]), float(intervals["x,y"][1, 0])]


def performance_profile(scores: dict[str, np.ndarray], thresholds: np.ndarray, reps: int = REPS,
                        seed: int = SEED) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per algorithm, rliable's score distribution (``library.score_distributions``: the share of runs
    of every cell above each threshold) with its stratified bootstrap 95% band: ``(profile, [2, T])``."""
    library, _ = _rliable()
    with _seeded(seed):
        points, intervals = library.get_interval_estimates(
            scores, lambda x: library.score_distributions(x, thresholds), reps=reps)
    return {k: (np.asarray(points[k]), np.asarray(intervals[k])) for k in scores}


def summaries(results: dict) -> dict[str, dict]:
    """Per score of :data:`SCORES` with its matrices: ``{"iqm", "improvement", "thresholds", "profile",
    "cells", "runs"}`` (see above)."""
    out = {}
    for name, metric, scale, (low, high) in SCORES:
        scores = score_matrices(results, metric, scale)
        if scores is None:
            continue
        digest = hashlib.sha256(b"".join(scores[a].tobytes() + str(scores[a].shape).encode()
                                         for a in ALGORITHMS)).hexdigest()
        if digest not in _computed:
            thresholds = np.linspace(low, high, PROFILE_POINTS)
            _computed[digest] = {"iqm": interquartile_mean(scores),
                                 "improvement": improvement_probability(scores["modified"], scores["original"]),
                                 "thresholds": thresholds, "profile": performance_profile(scores, thresholds),
                                 "cells": scores["modified"].shape[1], "runs": scores["modified"].shape[0]}
        out[name] = _computed[digest]
    return out


def section_aggregates(results: dict) -> list[str]:
    """The lines of "Across the tasks": the IQM of each algorithm and the probability of improvement
    of each score, from :func:`summaries`; a line saying why where rliable is missing."""
    lines = ["## Across the tasks (rliable)", ""]
    if not aggregate_available():
        return lines + ["rliable is not installed (the `aggregate` extra: `pip install legiq-torch[aggregate]`): "
                        "no across-task summaries.", ""]
    found = summaries(results)
    if not found:
        return lines + ["No score with a value for every run of every main cell in these results.", ""]
    first = next(iter(found.values()))
    lines += [f"Every run of every main cell ({first['cells']} cells, {first['runs']} runs each) pooled per algorithm "
              "with the field's library (rliable): the interquartile mean (the mean of the middle 50% of the "
              "scores), the probability that a run of the modified beats a run of the original on the same cell "
              "(Mann-Whitney, averaged over the cells; 0.5 is no difference), and performance profiles in the "
              f"figure. 95% stratified bootstrap intervals (runs resampled within each cell; {REPS} replications, "
              f"{IMPROVEMENT_REPS} for the probability of improvement; seed {SEED}).", ""]
    rows = []
    for name, s in found.items():
        p, (lo, hi) = s["improvement"]
        rows.append([name] + [f"{fmt(s['iqm'][a][0])} [{fmt(s['iqm'][a][1][0])}, {fmt(s['iqm'][a][1][1])}]"
                              for a in ALGORITHMS] + [f"{fmt(p)} [{fmt(lo)}, {fmt(hi)}]"])
    return lines + table(["score", "IQM original", "IQM modified", "P(modified > original)"], rows) + [""]


def plot_aggregates(results: dict, out_dir) -> list[Path]:
    """The figure of :func:`summaries`: each score's IQM per algorithm and probability of improvement
    (with intervals), and each score's performance profile (bands); none without rliable or scores."""
    found = summaries(results) if aggregate_available() else {}
    if not found:
        return []
    fig, axes = figure(4.2 * (len(found) + 1), 3.6, 1, len(found) + 1)
    ax = axes[0][0]
    for row, (name, s) in enumerate(found.items()):
        for j, algorithm in enumerate(ALGORITHMS):
            iqm, (lo, hi) = s["iqm"][algorithm]
            ax.errorbar([iqm], [row + (j - 0.5) * 0.25], xerr=[[iqm - lo], [hi - iqm]], fmt="o", capsize=3,
                        color=COLORS[algorithm], label=algorithm if row == 0 else None)
        p, (lo, hi) = s["improvement"]
        ax.annotate(f"P(mod > orig) = {p:.2f} [{lo:.2f}, {hi:.2f}]", (0.02, row + 0.3), fontsize=7,
                    xycoords=("axes fraction", "data"))
    ax.set_yticks(range(len(found)))
    ax.set_yticklabels(list(found), fontsize=8)
    ax.set_ylim(-0.6, len(found) - 0.3)
    ax.set_xlabel("interquartile mean (95% stratified bootstrap)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="center right")
    for ax, (name, s) in zip(axes[0][1:], found.items()):
        for algorithm in ALGORITHMS:
            profile, band = s["profile"][algorithm]
            ax.plot(s["thresholds"], profile, color=COLORS[algorithm], label=algorithm)
            ax.fill_between(s["thresholds"], band[0], band[1], color=COLORS[algorithm], alpha=0.25)
        ax.set_xlabel(f"{name} threshold")
        ax.set_ylabel("share of runs above")
        ax.set_title(f"Performance profile: {name}", fontsize=9)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return [save(fig, out_dir, FIGURE_NAME)]
