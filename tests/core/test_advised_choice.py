"""The action choice shaped by advice (core.advised_choice), with its arithmetic written out."""

from __future__ import annotations

import math

import torch

from legiq_torch.core.advised_choice import advised_epsilon_greedy, advised_exploit_score, sample_weights


def test_sample_weights_inverts_the_cumulative_weights():
    weights = torch.tensor([[0.0, 1.0, 0.0, 3.0]] * 3)  # cumulative [0, 1, 1, 4]
    # u * 4 = 0 -> first above 0 is action 1; 3.96 -> action 3; 0.996 -> action 1 (1 > 0.996)
    assert sample_weights(weights, torch.tensor([0.0, 0.99, 0.249])).tolist() == [1, 3, 1]


def test_the_epsilon_greedy_policy_times_the_feedback_policy():
    # eps = 1/2, greedy action 0 (Q = [1, 0, 0, 0]), pi_F = [0.1, 0.4, 0.4, 0.1]:
    # explore part 0.5 * mean(pi_F) = 0.125, exploit part 0.5 * 0.1 / 1 = 0.05, so P(explore) = 0.125 / 0.175 = 5/7
    eps = torch.tensor([0.5, 0.5, 0.5])
    q = torch.tensor([[1.0, 0.0, 0.0, 0.0]] * 3)
    policy = torch.tensor([[0.1, 0.4, 0.4, 0.1]] * 3, dtype=torch.float64)
    part = torch.tensor([0.5, 0.71, 0.72])  # 0.5 * 0.175 = 0.0875 < 0.125; 0.71 * 0.175 = 0.12425 < 0.125; 0.126 > 0.125
    action, explore = advised_epsilon_greedy(eps, q, policy, part, torch.tensor([0.3, 0.95, 0.3]))
    # explore: pi_F's cumulative [0.1, 0.5, 0.9, 1.0] at 0.3 -> action 1, at 0.95 -> action 3; exploit: action 0
    assert explore.tolist() == [True, True, False]
    assert action.tolist() == [1, 3, 0]


def test_ties_share_the_exploit_part_and_a_ruled_out_greedy_action_explores():
    eps = torch.tensor([0.0, 0.2])
    q = torch.tensor([[2.0, 2.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    # run 0: eps 0, greedy {0, 1} with pi_F [0.25, 0.75] -> exploit weights [0.125, 0.375] / 2 ... at u 0.3: 0.3 * 0.5
    #        = 0.15 -> cumulative [0.125, 0.5] -> action 1; run 1: the greedy action's pi_F is 0, so it explores
    policy = torch.tensor([[0.25, 0.75, 0.0, 0.0], [0.0, 0.5, 0.5, 0.0]], dtype=torch.float64)
    action, explore = advised_epsilon_greedy(eps, q, policy, torch.tensor([0.9, 0.0]), torch.tensor([0.3, 0.6]))
    assert explore.tolist() == [False, True]
    assert action.tolist() == [1, 2]  # run 1: cumulative [0, 0.5, 1, 1] at 0.6 -> action 2


def test_the_modified_exploit_score_adds_log_pi_f():
    score = torch.tensor([[-1.0, -2.0, -3.0, -4.0]])
    policy = torch.tensor([[0.5, 0.25, 0.25, 0.0]], dtype=torch.float64)
    got = advised_exploit_score(score, policy)
    assert got[0, :3].tolist() == [-1.0 + math.log(0.5), -2.0 + math.log(0.25), -3.0 + math.log(0.25)]
    assert got[0, 3] == -math.inf
