"""ADVISE.md from a results document alone: the pooled tables, the per-task table, the starred differences."""

from __future__ import annotations

from legiq_torch.advise.report import PHASE_COLUMNS, arm_cell, render_advise_report


def _summary(mean):
    return {"mean": mean, "ci95": [mean - 0.5, mean + 0.5], "n": 3, "median": mean, "iqr": [mean, mean]}


def _cell(task, arm, likelihood, difference):
    comparison = {"difference": difference, "ci95": [difference - 0.5, difference + 0.5],
                  "excludes_zero": abs(difference) > 0.5}
    metrics = {m: _summary(5.0 + difference) for m, _, _ in PHASE_COLUMNS}
    metrics.update({m: _summary(5.0 + difference) for m in ("reward_slice_1",)})
    return {"task": task, "size": 5, "algorithm": "original", "arm": arm, "consistency": 1.0, "likelihood": likelihood,
            "metrics": metrics, "labels_per_run": _summary(10.0 * likelihood),
            "vs_no_feedback": {m: comparison for m in ("reward_slice_1", "reward_mean", "steps_slice_5",
                                                       "observer/exploit_legibility")}}


DOCUMENT = {
    "args": {"tasks": ["classic"], "sizes": [5], "algorithms": ["original"], "runs": 3, "seed": 0},
    "arms": [{"label": "no feedback", "consistency": 1.0, "likelihood": 0.0},
             {"label": "C=1 L=1", "consistency": 1.0, "likelihood": 1.0}],
    "cells": [_cell(t, "no feedback", 0.0, 0.0) for t in ("classic", "all")]
    + [_cell(t, "C=1 L=1", 1.0, 1.25) for t in ("classic", "all")],
    "batches": [{"algorithm": "original", "size": 5, "wall_seconds": 12.3, "cpu_seconds": 11.6}],
    "wall_seconds": 12.6, "cpu_seconds": 11.8, "load_average": [1.04, 2.0, 3.0], "threads": 1,
    "machine": {"torch": "2.x", "python": "3.x"},
}


def test_a_difference_is_starred_where_its_interval_excludes_zero():
    assert arm_cell(DOCUMENT["cells"][2], "reward_mean", 2) == "+1.25 [+0.75, +1.75]*"
    assert arm_cell(DOCUMENT["cells"][0], "reward_mean", 2) == "-"


def test_the_report_renders_from_the_document_alone():
    report = render_advise_report(DOCUMENT)
    assert "### original, size 5 (tasks pooled, 3 runs per arm)" in report
    assert "| C=1 L=1 | 10 | 6.25 [5.75, 6.75] |" in report  # labels per run, then reward in the first 20%
    assert "| classic | 5 | original | 5.00 [4.50, 5.50] | +1.25 [+0.75, +1.75]* |" in report
    assert ("Whole run 13 s wall, 12 s CPU, on 1 torch thread(s) (original 5: 12 s wall, 12 s CPU); load average "
            "at the end 1.0, 2.0, 3.0") in report
