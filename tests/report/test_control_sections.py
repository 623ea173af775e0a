"""The control sections on hand-built cells: the share of a difference that remains at matched decays
(with the covariance of the cell both differences share) and the decay sweep ranked on classic."""

from __future__ import annotations

import math

import pytest

from legiq_torch.report.control_sections import section_controls, share_remaining
from legiq_torch.results.statistics import Z95


def _cell(cell_id: str, algorithm: str, values: list[float]) -> dict:
    return {"id": cell_id, "algorithm": algorithm, "first_run": 0, "runs": len(values), "values": {"x": values}}


# Four runs a cell. The modified M: 2, 4, 2, 4 (mean 3, variance of the mean (4/3) / 4 = 1/3); the original
# O: 0 everywhere; the original at the modified's decay O': 1 everywhere; the modified at the original's
# decay M': M + 1, run for run (the same seeds).
CELLS = [_cell("M", "modified", [2.0, 4.0, 2.0, 4.0]), _cell("O", "original", [0.0] * 4),
         _cell("O'", "original", [1.0] * 4), _cell("M'", "modified", [3.0, 5.0, 3.0, 5.0])]


def test_the_share_remaining_counts_the_covariance_of_the_cell_both_differences_share():
    # Paper design d0 = M - O = 3, matched d1 = M - O' = 2: share 2/3. Both move with M, so
    # var d0 = var d1 = cov = 1/3 and var(d1 - r d0) = 1/3 (1 - 2 r + r^2) = 1/3 (1/9) = 1/27:
    # half-width z sqrt(1/27) / 3 = 0.1257, not the z sqrt(1/3 + r^2 / 3) / 3 = 0.4533 of independent estimates.
    ratio, (lo, hi) = share_remaining({"cells": CELLS}, ("M", "O"), ("M", "O'"), "x")
    half = Z95 * math.sqrt(1 / 27) / 3
    assert (ratio, lo, hi) == pytest.approx((2 / 3, 2 / 3 - half, 2 / 3 + half))
    assert half == pytest.approx(0.1257, abs=1e-4)


def test_the_share_remaining_counts_the_paired_runs_of_one_algorithm_at_two_decays():
    # At the original's decay: d1 = M' - O = 4, share 4/3; M' = M + 1 run for run, so cov(M', M) = var M = 1/3:
    # var(d1 - r d0) = 1/3 (1 - 2 r + r^2) = 1/3 (1/3)^2 = 1/27 again.
    ratio, (lo, hi) = share_remaining({"cells": CELLS}, ("M", "O"), ("M'", "O"), "x")
    half = Z95 * math.sqrt(1 / 27) / 3
    assert (ratio, lo, hi) == pytest.approx((4 / 3, 4 / 3 - half, 4 / 3 + half))


def _sweep_cell(task: str, decay: float, main: bool, found: float, reward: float) -> dict:
    return {"id": f"{task} 3 original" + ("" if main else f" decay={decay}"), "task": task, "size": 3,
            "algorithm": "original", "variant": {} if main else {"decay": decay}, "role": "main" if main else "sweep",
            "decay": decay, "runs": 4, "survival": {"restricted_mean": found}, "metrics": {"reward_mean": {"mean": reward}}}


def test_the_decay_sweep_ranks_the_rates_on_classic_the_task_the_paper_tuned_on():
    # Classic: the paper's 0.025 finds both goals by episode 5, decay 0 by 8. Behind: 20 against 6. Over both
    # tasks decay 0 is better (7 < 12.5), but the paper tuned on classic, where 0.025 ranks first.
    results = {"spec": {"tasks": ["classic", "behind"], "sizes": [3]}, "cells": [
        _sweep_cell("classic", 0.025, True, 5.0, 9.0), _sweep_cell("classic", 0.0, False, 8.0, 8.0),
        _sweep_cell("behind", 0.025, True, 20.0, 7.0), _sweep_cell("behind", 0.0, False, 6.0, 9.5)]}
    text = "\n".join(section_controls(results))
    assert ("* size 3, original: the paper's rate 0.025 ranks 1 of 2 by episodes to find all goals (best 0.025) and "
            "1 of 2 by reward (best 0.025), on classic.") in text
    assert "| 3 | original | 0.025* | 4 | **5.00** | **9.00** | 12.50 | 8.00 |" in text
