"""The statistics module against hand computations and textbook examples."""

from __future__ import annotations

import gc
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from legiq_torch.results.statistics import compare_survival, equivalence, holm, paired, summarize, survival, welch


def test_holm_matches_the_textbook_example_of_four_hypotheses():
    # Holm (1979), as on Wikipedia: p = 0.01, 0.04, 0.03, 0.005, alpha 0.05.
    # Sorted: 0.005 * 4 = 0.02, 0.01 * 3 = 0.03, 0.03 * 2 = 0.06, 0.04 * 1 = 0.04 -> kept monotone: 0.06.
    # Back in the input order: 0.03, 0.06, 0.06, 0.02; H1 and H4 are rejected at 0.05.
    adjusted = holm([0.01, 0.04, 0.03, 0.005])
    assert adjusted == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert [p < 0.05 for p in adjusted] == [True, False, False, True]


def test_holm_leaves_the_garbage_collector_alone(monkeypatch):
    # statsmodels' Holm ends with a full gc.collect(); the freeze around it cost more than the collect it
    # spared: gc.get_freeze_count() walks every frozen object (35 ms a call in a reproduction's process, 250,000
    # objects frozen; a report calls holm about 200 times). Before: AttributeError from the first gc call.
    for name in ("collect", "freeze", "unfreeze", "get_freeze_count"):
        monkeypatch.delattr(gc, name)
    assert holm([0.01, 0.04]) == [0.02, 0.04]


@pytest.mark.parametrize("seed", range(5))
def test_holm_equals_statsmodels_bit_for_bit_with_ties_and_nan(seed):
    from statsmodels.stats.multitest import multipletests

    rng = np.random.default_rng(seed)
    p = rng.choice([0.001, 0.01, 0.02, 0.3, 0.5, 0.9], size=12) * rng.choice([1.0, 1.0, 0.5], size=12)
    p[rng.choice(12, size=3, replace=False)] = math.nan
    finite = ~np.isnan(p)
    expected = np.full(12, math.nan)
    expected[finite] = multipletests(p[finite], method="holm")[1]
    assert np.array_equal(np.array(holm(p.tolist())), expected, equal_nan=True)


def test_holm_leaves_nan_out_of_the_family():
    # Two finite p: 0.01 * 2 = 0.02, then max(0.02, 0.04 * 1) = 0.04.
    adjusted = holm([0.01, math.nan, 0.04])
    assert adjusted[0] == pytest.approx(0.02) and math.isnan(adjusted[1]) and adjusted[2] == pytest.approx(0.04)


def test_kaplan_meier_matches_a_hand_computation():
    # Six runs, horizon 6: events at 2, 3, 5; censored at 3 and twice at 6.
    # t=2: 6 at risk, 1 event -> S = 5/6; t=3: 5 at risk, 1 event -> 5/6 * 4/5 = 2/3;
    # t=5: 3 at risk, 1 event -> 2/3 * 2/3 = 4/9; t=6: censored only -> 4/9.
    km = survival([2, 3, 3, 5, 6, 6], [False, False, True, False, True, True], horizon=6)
    assert km["times"] == [2.0, 3.0, 5.0, 6.0]
    assert km["survival"] == pytest.approx([5 / 6, 2 / 3, 4 / 9, 4 / 9])
    assert km["median"] == 5.0  # the first time S <= 1/2
    # Area under S up to 6: 2 * 1 + 1 * 5/6 + 2 * 2/3 + 1 * 4/9 = 83/18.
    assert km["restricted_mean"] == pytest.approx(83 / 18)
    assert km["censored_fraction"] == pytest.approx(3 / 6)
    assert all(lo <= s <= hi for lo, s, hi in zip(km["lower"], km["survival"], km["upper"]))


def test_restricted_mean_without_early_censoring_is_the_capped_mean():
    times = [1, 4, 4, 7, 10, 10]
    km = survival(times, [False, False, False, False, True, True], horizon=10)
    assert km["restricted_mean"] == pytest.approx(np.mean(times))


def test_rank_tests_of_two_censored_samples_come_from_scipy():
    a, ca = [1, 2, 2, 3, 4, 10], [False] * 5 + [True]
    b, cb = [5, 6, 8, 10, 10, 10], [False, False, False, True, True, True]
    tests = compare_survival(a, ca, b, cb)
    expected = stats.logrank(stats.CensoredData(uncensored=[1, 2, 2, 3, 4], right=[10]),
                             stats.CensoredData(uncensored=[5, 6, 8], right=[10, 10, 10])).pvalue
    assert tests["logrank_p"] == pytest.approx(expected)
    assert tests["mannwhitney_p"] == pytest.approx(stats.mannwhitneyu(a, b).pvalue)


def test_summarize_uses_the_student_t_interval_and_ignores_nan():
    summary = summarize([1.0, 2.0, 3.0, math.nan])
    # mean 2, sd 1, n 3: t(0.975, 2) = 4.302653 -> half width 4.302653 / sqrt(3) = 2.484138
    assert summary["mean"] == 2.0 and summary["n"] == 3 and summary["median"] == 2.0
    assert summary["ci95"] == pytest.approx([2.0 - 2.484138, 2.0 + 2.484138], abs=1e-6)
    assert summary["iqr"] == [1.5, 2.5]
    assert math.isnan(summary["values"][3])
    assert math.isnan(summarize([math.nan])["mean"])


def test_welch_difference_and_degrees_of_freedom_match_a_hand_computation():
    a, b = [1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0]
    result = welch(a, b)
    # means 2.5 and 4; variances/n: (5/3)/4 = 5/12 and 4/3; se = sqrt(5/12 + 4/3) = sqrt(1.75) = 1.3228757
    # dof = 1.75^2 / ((5/12)^2/3 + (4/3)^2/2) = 3.0625 / (0.0578704 + 0.8888889) = 3.2347188
    assert result["difference"] == pytest.approx(-1.5)
    half = (result["ci95"][1] - result["ci95"][0]) / 2
    assert half == pytest.approx(stats.t.ppf(0.975, 3.2347188) * 1.3228757, rel=1e-6)
    assert result["p"] == pytest.approx(2 * stats.t.sf(1.5 / 1.3228757, 3.2347188), rel=1e-6)
    assert result["excludes_zero"] is False and result["relative"] == pytest.approx(-1.5 / 4.0)


def test_relative_interval_stays_above_minus_100_percent():
    result = welch([1.0, 3.0, 0.5, 2.0, 0.2], [10.0, 2.0, 30.0, 4.0, 1.0])
    assert result["relative_ci95"][0] > -1.0 and result["relative_ci95"][0] < result["relative"]


def test_paired_difference_matches_a_hand_computation():
    # d = a - b = -0.5, 0, -0.5, 0: mean -0.25, sd = sqrt(4 * 0.0625 / 3) = 0.2886751;
    # half width t(0.975, 3) * 0.2886751 / 2 = 3.1824463 * 0.1443376 = 0.4593467.
    result = paired([1.0, 2.0, 3.0, 4.0], [1.5, 2.0, 3.5, 4.0])
    assert result["difference"] == pytest.approx(-0.25)
    assert result["ci95"] == pytest.approx([-0.25 - 0.4593467, -0.25 + 0.4593467], rel=1e-6)
    assert result["p"] == pytest.approx(stats.ttest_rel([1, 2, 3, 4], [1.5, 2, 3.5, 4]).pvalue)
    assert result["test"] == "paired"


def test_paired_runs_with_identical_values_differ_by_exactly_zero():
    values = [3.0, 8.0, 1.0, 12.0]
    result = paired(values, values)
    assert result["difference"] == 0.0 and result["ci95"] == [0.0, 0.0] and result["p"] == 1.0
    assert welch(values, values)["ci95"] != [0.0, 0.0]  # unpaired, the same runs look uncertain


def test_paired_leaves_out_pairs_with_a_nan():
    result = paired([1.0, math.nan, 3.0, 5.0], [0.0, 2.0, 2.0, 4.0])
    assert result["n"] == [3, 3] and result["difference"] == pytest.approx(1.0)


def test_equivalence_needs_the_interval_inside_the_margin():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.0, 1.0, 300), rng.normal(0.0, 1.0, 300)
    assert equivalence(a, b, margin=0.5)["p"] < 0.05
    assert equivalence(a, b, margin=0.01)["p"] > 0.4
    assert equivalence(a + 3.0, b, margin=0.5)["p"] > 0.99


def test_equivalence_of_groups_without_spread_is_exact():
    # Rewards pinned at 10: the exact difference 0 lies within the margin, 1.0 does not.
    assert equivalence([10.0] * 5, [10.0] * 5, margin=0.5)["p"] == 0.0
    assert equivalence([10.0] * 5, [9.0] * 5, margin=0.5)["p"] == 1.0
    with pytest.raises(ValueError, match="margin"):
        equivalence([1.0, 2.0], [1.0, 2.0], margin=0.0)


def test_welch_relative_interval_of_huge_means_is_not_an_overflow_error():
    # means 2e200 and 1.5e200 (their squares overflow a float): relative 2 / 1.5 - 1 = 1/3
    out = welch([1e200, 3e200], [1e200, 2e200])
    assert out["relative"] == pytest.approx(1 / 3)
    # b's mean 5e-10 is positive but its spread is not: the log ratio's half-width (about 1e9) is too
    # large for exp: an infinite upper bound, no OverflowError
    out = welch([1.0, 2.0], [-1.0, 1.0 + 1e-9])
    assert out["relative_ci95"][1] == math.inf


def test_the_relative_interval_is_the_delta_method_docs_metrics_md_states():
    # a = 1, 2, 3 and b = 2, 3, 4: means 2 and 3, variances of the means 1/3 and 1/3, ratio 2/3. Both
    # positive, so on the log of the ratio: h = z sqrt((1/3) / 4 + (1/3) / 9) = 1.95996 * 0.346944 = 0.680,
    # interval [2/3 e^-h - 1, 2/3 e^h - 1] = [-0.662, +0.316]: the denominator's uncertainty counts.
    out = welch([1.0, 2.0, 3.0], [2.0, 3.0, 4.0])
    h = stats.norm.ppf(0.975) * math.sqrt(1 / 12 + 1 / 27)
    assert out["relative"] == pytest.approx(-1 / 3)
    assert out["relative_ci95"] == pytest.approx([2 / 3 * math.exp(-h) - 1, 2 / 3 * math.exp(h) - 1])
    assert out["relative_ci95"] == pytest.approx([-0.6623, 0.3159], abs=1e-4)
    docs = (Path(__file__).parents[2] / "docs" / "metrics.md").read_text()
    assert "ignoring the uncertainty" not in docs and "v_a / mean(a)² + v_b / mean(b)²" in docs


def test_the_experiments_statistics_load_neither_statsmodels_nor_pandas():
    # The experiment's comparisons (welch, paired, survival) need scipy alone; statsmodels (holm, equivalence:
    # the report's) loads pandas, 0.6 s that `legiq reproduce --no-figures` paid before.
    import json
    import os
    import subprocess
    import sys

    probe = ("import json, sys; from legiq_torch.results import statistics as s\n"
             "s.welch([1.0, 2.0, 3.0], [2.0, 3.0, 5.0]); s.paired([1.0, 2.0, 3.0], [2.0, 3.0, 5.0])\n"
             "s.holm([0.01, 0.04])\n"
             "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & {'statsmodels', 'pandas'})))")
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(root)})
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == []
