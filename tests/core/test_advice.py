"""Advise's formulas (core.advice): P(a optimal | delta), the feedback policy, the teacher's optimal
actions, the labels; each with its arithmetic written out."""

from __future__ import annotations

import torch

from legiq_torch.core.advice import (
    advice_at,
    advice_policy,
    advice_rows,
    optimal_actions,
    optimal_probability,
    record_advice,
    teacher_labels,
)
from legiq_torch.core.tasks import parse_layout


def test_optimal_probability_is_griffith_s_ratio():
    # C = 0.8: delta 2 -> 0.64 / (0.64 + 0.04) = 0.9411...; delta -1 -> 0.2 / (0.2 + 0.8) = 0.2;
    # delta 0 -> 1 / 2; delta 3 -> 0.512 / (0.512 + 0.008) = 0.98461...
    got = optimal_probability(torch.tensor([2, -1, 0, 3]), 0.8)
    expected = torch.tensor([0.64 / 0.68, 0.2, 0.5, 0.512 / 0.52], dtype=torch.float64)
    assert torch.allclose(got, expected, rtol=0, atol=1e-15)


def test_a_perfect_teacher_decides_and_a_coin_says_nothing():
    # C = 1: 1^d / (1^d + 0^d): 1 for d > 0, 0 for d < 0, 1 / (1 + 1) for d = 0 (0^0 = 1)
    assert optimal_probability(torch.tensor([3, -2, 0]), 1.0).tolist() == [1.0, 0.0, 0.5]
    # C = 1/2: 0.5^d / (2 * 0.5^d) = 1/2 whatever the labels
    assert optimal_probability(torch.tensor([5, -5, 0]), 0.5).tolist() == [0.5, 0.5, 0.5]


def test_the_feedback_policy_is_normalised_over_the_actions():
    # C = 0.8, delta [2, 0, -1, 0]: [0.9412, 0.5, 0.2, 0.5], sum 2.1412 -> [0.4396, 0.2335, 0.0934, 0.2335]
    probability = [0.64 / 0.68, 0.5, 0.2, 0.5]
    expected = torch.tensor(probability, dtype=torch.float64) / sum(probability)
    got = advice_policy(torch.tensor([[2, 0, -1, 0]]), 0.8)
    assert torch.allclose(got, expected[None], rtol=0, atol=1e-15)
    assert abs(float(got.sum()) - 1.0) < 1e-15


def test_every_action_ruled_out_leaves_the_policy_uniform():
    # C = 1 and every action labelled wrong on balance: every probability 0, the sum 0 -> 1/4 each
    got = advice_policy(torch.tensor([[-1, -2, -1, -3], [1, 0, 0, -1]]), 1.0)
    assert got.tolist() == [[0.25] * 4, [0.5, 0.25, 0.25, 0.0]]  # second: [1, .5, .5, 0] / 2


def test_per_run_consistency_applies_to_each_run_s_tables():
    delta = torch.tensor([1, 1]).view(2, 1, 1, 1).expand(2, 1, 1, 2)  # [B=2, T=1, S=1, A=2], delta 1 everywhere
    got = optimal_probability(delta, torch.tensor([1.0, 0.75]))  # run 1: 0.75 / (0.75 + 0.25)
    assert got.flatten().tolist() == [1.0, 1.0, 0.75, 0.75]


def test_the_teacher_s_optimal_actions_step_nearer_the_goal():
    # G . S    start cell 2; goal 0 at cell 0, goal 1 at cell 8
    # . . .    from cell 2: left nears goal 0 (2 -> 1 step), down nears goal 1 (2 -> 1);
    # . . G    both goals are 2 away, so both are optimal for the nearest goal (row G = 2)
    optimal = optimal_actions(parse_layout("G.S\n...\n..G"))  # [G + 1, S, A], actions up, down, left, right
    assert optimal.shape == (3, 9, 4)
    assert optimal[:, 2].int().tolist() == [[0, 0, 1, 0], [0, 1, 0, 0], [0, 1, 1, 0]]
    # cell 4 (centre): towards goal 0 up or left; goal 1 down or right; all four near one of them
    assert optimal[:, 4].int().tolist() == [[1, 0, 1, 0], [0, 1, 0, 1], [1, 1, 1, 1]]
    assert not optimal[0, 0].any() and not optimal[2, 8].any()  # a goal's own cell: none


def test_labels_add_to_the_chosen_row_and_only_where_given():
    advice = torch.zeros(2, 3, 4, 4, dtype=torch.int64)  # B = 2, T = 3 rows, S = 4, A = 4
    row, cell, action = torch.tensor([2, 0]), torch.tensor([1, 3]), torch.tensor([0, 2])
    record_advice(advice, row, cell, action, torch.tensor([True, False]), torch.tensor([True, True]))
    record_advice(advice, row, cell, action, torch.tensor([True, False]), torch.tensor([False, True]))
    assert int(advice[0, 2, 1, 0]) == 1 and int(advice[1, 0, 3, 2]) == -2
    assert int(advice.abs().sum()) == 3
    assert advice_at(advice, row, cell).tolist() == [[1, 0, 0, 0], [0, 0, -2, 0]]


def test_a_label_is_flipped_where_the_draw_is_at_or_above_c():
    optimal = torch.tensor([True, True, False, False])
    draws = torch.tensor([0.1, 0.9, 0.1, 0.8])
    assert teacher_labels(optimal, draws, 0.8).tolist() == [True, False, False, True]


def test_one_row_for_the_original_one_per_goal_for_the_modified():
    assert (advice_rows(False, 3), advice_rows(True, 3)) == (1, 3)
