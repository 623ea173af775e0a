"""The across-task summaries computed with rliable, each wrapped statistic on a tiny matrix by hand."""

from __future__ import annotations

import numpy as np
import pytest

from legiq_torch.report import aggregates
from legiq_torch.report.aggregates import (
    improvement_probability,
    interquartile_mean,
    performance_profile,
    score_matrices,
    section_aggregates,
)


def test_rliable_imports_with_the_test_extra():
    assert aggregates.aggregate_available()  # the test extra installs it: nothing here is skipped


def test_the_interquartile_mean_is_the_mean_of_the_middle_half():
    # Four runs of one cell, 0 1 2 3: the lowest and the highest quarter cut, mean(1, 2) = 1.5.
    iqm, _ = interquartile_mean({"a": np.array([[0.0], [1.0], [2.0], [3.0]])}, reps=50)["a"]
    assert iqm == pytest.approx(1.5)


def test_the_bootstrap_is_stratified_by_cell():
    # Cell 1 all 0, cell 2 all 1, four runs each: the pooled 0 0 0 0 1 1 1 1 has IQM mean(0, 0, 1, 1) = 0.5.
    # Resampling runs within each cell keeps four 0s and four 1s, so every replicate's IQM is 0.5 and the
    # interval has zero width (runs pooled across cells would move it).
    scores = {"a": np.array([[0.0, 1.0]] * 4)}
    iqm, (lo, hi) = interquartile_mean(scores, reps=200)["a"]
    assert (iqm, lo, hi) == pytest.approx((0.5, 0.5, 0.5))


def test_the_probability_of_improvement_is_the_mann_whitney_share_of_pairs():
    # X = 1, 3 against Y = 2, 0 on one cell: of the four pairs (1, 2) (1, 0) (3, 2) (3, 0), X wins three: 3/4.
    p, (lo, hi) = improvement_probability(np.array([[1.0], [3.0]]), np.array([[2.0], [0.0]]), reps=50)
    assert p == pytest.approx(0.75) and 0.0 <= lo <= hi <= 1.0


def test_the_performance_profile_is_the_share_of_runs_strictly_above_each_threshold():
    # Runs (0.2, 0.8) and (0.5, 0.9) of two cells: above 0.5 are 0.8 and 0.9, 2 of 4; above 0.1 all four.
    profile, band = performance_profile({"a": np.array([[0.2, 0.8], [0.5, 0.9]])}, np.array([0.1, 0.5]),
                                        reps=50)["a"]
    assert profile.tolist() == [1.0, 0.5] and band.shape == (2, 2)


def test_score_matrices_are_runs_by_cells_and_refuse_a_run_without_a_value():
    def cell(task, algorithm, values):
        return {"task": task, "algorithm": algorithm, "role": "main", "values": {"x": values}}

    results = {"cells": [cell("classic", "original", [1.0, 2.0]), cell("classic", "modified", [3.0, 4.0]),
                         cell("behind", "original", [5.0, 6.0]), cell("behind", "modified", [7.0, 8.0])]}
    out = score_matrices(results, "x", 0.5)
    assert out["modified"].tolist() == [[1.5, 3.5], [2.0, 4.0]]
    results["cells"][0]["values"]["x"] = [1.0, float("nan")]
    assert score_matrices(results, "x") is None


def test_the_section_says_so_without_rliable(monkeypatch):
    monkeypatch.setattr(aggregates, "aggregate_available", lambda: False)
    assert "rliable is not installed" in "\n".join(section_aggregates({"cells": []}))


def test_the_same_scores_give_the_same_intervals_and_leave_numpys_generator_as_it_was():
    # rliable resamples with numpy's global generator whatever random_state says: the seed must hold there.
    rng = np.random.default_rng(3)
    scores = {"a": rng.random((12, 3))}
    np.random.seed(11)
    before = np.random.get_state()[1].copy()
    first, second = interquartile_mean(scores, reps=100), interquartile_mean(scores, reps=100)
    assert first == second
    assert (np.random.get_state()[1] == before).all()
