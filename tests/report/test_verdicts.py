"""Each verdict rule on hand-built numbers: agrees, partly, opposite, equivalent, underpowered."""

from __future__ import annotations

import math

from legiq_torch.report import verdicts as v


def item(d, lo, hi, p_holm, eq=math.nan, rel=None):
    out = {"difference": d, "ci95": [lo, hi], "p_holm": p_holm, "equivalence_p_holm": eq}
    if rel is not None:
        out["relative"], out["relative_ci95"] = rel
    return out


SIG_UP = item(0.10, 0.05, 0.15, 0.001)
SIG_DOWN = item(-0.10, -0.15, -0.05, 0.001)
NOT_SIG = item(0.01, -0.05, 0.07, 0.6)


def test_no_difference_agrees_when_every_item_is_shown_equivalent():
    assert v.no_difference([item(0.0, -0.01, 0.01, 0.9, eq=0.001)] * 3) == v.AGREES


def test_no_difference_agrees_when_a_significant_difference_is_still_within_the_margin():
    # Ten failed episodes out of 3,000: "significant", but equivalent within the margin.
    tiny = item(-0.03, -0.05, -0.01, 0.002, eq=0.0001)
    assert v.no_difference([tiny]) == v.AGREES


def test_no_difference_is_underpowered_when_neither_different_nor_equivalent():
    assert v.no_difference([item(0.02, -0.2, 0.24, 0.7, eq=0.4)]) == v.UNDERPOWERED


def test_no_difference_does_not_agree_when_every_item_differs():
    assert v.no_difference([item(0.3, 0.2, 0.4, 1e-6, eq=0.99)] * 2) == v.DISAGREES


def test_no_difference_is_partly_when_some_differ_and_some_are_equivalent():
    assert v.no_difference([item(0.3, 0.2, 0.4, 1e-6, eq=0.99), item(0.0, -0.01, 0.01, 0.9, eq=0.001)]) == v.PARTLY


def test_direction_agrees_with_every_item_significant_in_the_claimed_sign():
    assert v.direction([SIG_UP, SIG_UP], +1) == v.AGREES


def test_direction_is_opposite_when_significant_against_the_claim_and_never_with_it():
    assert v.direction([SIG_DOWN, NOT_SIG], +1) == v.OPPOSITE


def test_direction_does_not_agree_without_any_significant_item():
    assert v.direction([NOT_SIG], +1) == v.DISAGREES


def test_direction_is_partly_when_only_some_items_agree():
    assert v.direction([SIG_UP, NOT_SIG], +1) == v.PARTLY
    assert v.direction([SIG_UP, SIG_DOWN], +1) == v.PARTLY


def test_direction_uses_the_holm_p_not_the_interval():
    # The raw interval excludes 0, but Holm's p does not clear alpha.
    assert v.direction([item(0.1, 0.01, 0.19, 0.08)], +1) == v.DISAGREES


def test_magnitude_agrees_when_close_and_precise():
    # |0.38 - 0.40| = 0.02 <= 0.1 and half-width 0.05 <= 0.1.
    assert v.magnitude([item(0.38, 0.33, 0.43, 1e-6)], value=0.4, margin=0.1) == v.AGREES


def test_magnitude_is_underpowered_when_a_wide_interval_merely_holds_the_value():
    # The interval [-0.5, 0.9] holds 0.4 but its half-width 0.7 exceeds the margin 0.1.
    assert v.magnitude([item(0.2, -0.5, 0.9, 0.6)], value=0.4, margin=0.1) == v.UNDERPOWERED


def test_magnitude_is_partly_when_significant_with_the_papers_sign_but_off_in_size():
    assert v.magnitude([item(0.09, 0.08, 0.10, 1e-9)], value=0.33, margin=0.03) == v.PARTLY


def test_magnitude_is_opposite_when_significant_against_the_papers_sign():
    assert v.magnitude([item(-0.1, -0.14, -0.05, 1e-5)], value=0.4, margin=0.1) == v.OPPOSITE


def test_magnitude_does_not_agree_without_significance_and_away_from_the_value():
    assert v.magnitude([item(0.01, -0.02, 0.04, 0.5)], value=0.4, margin=0.1) == v.DISAGREES


def test_magnitude_reads_the_relative_effect_when_asked():
    # Relative -55% [-70%, -40%] against -30% +- 10%: significant, same sign, too far.
    found = item(-8.6, -14.0, -3.0, 1e-4, rel=(-0.55, [-0.70, -0.40]))
    assert v.magnitude([found], value=-0.30, margin=0.10, relative=True) == v.PARTLY
    assert v.magnitude([found], value=-0.55, margin=0.20, relative=True) == v.AGREES


def test_largest_is_decided_by_magnitude_not_sign():
    items = [(("classic", 9), item(-0.10, -0.14, -0.05, 1e-4)), (("between", 3), item(0.03, -0.02, 0.08, 0.3))]
    assert v.largest(items, ("classic", 9)) == (v.AGREES, ("classic", 9))
    assert v.largest(items, ("classic", 3))[0] == v.PARTLY  # the task matches
    assert v.largest(items, ("behind", 5))[0] == v.DISAGREES


def test_counting_rules():
    assert v.most(5, 9) == v.AGREES and v.most(2, 9) == v.PARTLY and v.most(0, 9) == v.DISAGREES
    assert v.of_flags([True, True]) == v.AGREES and v.of_flags([True, False]) == v.PARTLY
    assert v.of_flags([]) == v.NO_DATA
    assert v.same_set({1, 2}, {1, 2}) == v.AGREES and v.same_set({1}, {1, 2}) == v.PARTLY
    assert v.same_set(set(), {1}) == v.DISAGREES


def test_memory_rule_needs_the_ratio_at_every_size():
    assert v.ratio_at_least([2.5, 3.0], 2.0) == v.AGREES
    assert v.ratio_at_least([1.25, 1.24], 2.0) == v.PARTLY
    assert v.ratio_at_least([0.9, 3.0], 2.0) == v.DISAGREES


def test_stability_counts_the_most_frequent_verdict():
    assert v.stability([v.AGREES, v.AGREES, v.PARTLY, v.AGREES, v.UNDERPOWERED]) == (v.AGREES, 0.6)


def test_nan_items_give_no_data():
    blank = item(math.nan, math.nan, math.nan, math.nan)
    assert v.no_difference([blank]) == v.direction([blank], 1) == v.magnitude([blank], 0.4, 0.1) == v.NO_DATA


def test_largest_with_a_sign_ranks_the_difference_in_the_claimed_direction():
    # A3: classic 9's -0.065 has the largest |mod - orig|, but the paper claims the modified higher there;
    # behind 3's +0.014 is the largest difference in that direction, another task and size.
    pairs = [(("classic", 9), {"difference": -0.065}), (("behind", 3), {"difference": 0.014}),
             (("classic", 3), {"difference": -0.004})]
    assert v.largest(pairs, ("classic", 9)) == (v.AGREES, ("classic", 9))
    assert v.largest(pairs, ("classic", 9), sign=1) == (v.DISAGREES, ("behind", 3))
    assert v.largest(pairs[:1], ("classic", 9), sign=1) == (v.DISAGREES, ("classic", 9))  # none higher
