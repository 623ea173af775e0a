"""The scoring modules' options and the shaper's acting by sampling: the shaper follows the
exploit score, beta and tau, the explorer the explore rule, and a sampling shaper draws from
softmax of the shaped score with its own generator (greedy where it does not shape, and when
deterministic); the policy takes a sampling shaper in place of its own."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from support_agents import agent_env
from legiq_torch.agents.score_modules import ExploreOrExploit, LeastLegibleExplorer, LegibilityShaper
from legiq_torch.core.scores import ShapingOptions

F64 = torch.float64
POLICY = ShapingOptions(exploit_score="policy")
# The classic 3 state of tests/core/test_scores.py's golden test: Q = [0, 0.5, 0, 1.5], log L =
# [-1 - log 2, -log 2, -log 2, -2 - log 2], both goals known. At beta = 1 the policy score is
# [-3.788759, -2.288759, -2.788759, -3.288759]: relative to down, e^[-1.5, 0, -0.5, -1] =
# [0.223130, 1, 0.606531, 0.367879], sum 2.197540, so softmax = [0.101536, 0.455054, 0.276004, 0.167405].
SOFTMAX = [0.101536, 0.455054, 0.276004, 0.167405]


def _state(rows: int, known=(True, True)) -> TensorDict:
    log_2 = math.log(2)
    return TensorDict(
        action_value=torch.tensor([[0.0, 0.5, 0.0, 1.5]] * rows, dtype=F64),
        log_legibility=torch.tensor([[-1 - log_2, -log_2, -log_2, -2 - log_2]] * rows, dtype=F64),
        legibility_known=torch.ones(rows, 4, dtype=torch.bool),
        known_goals=torch.tensor([known] * rows),
        action_keys=torch.tensor([[0, 1, 2, 3]] * rows),
        explore=torch.zeros(rows, dtype=torch.bool),
        explore_score=torch.zeros(rows, 4, dtype=F64),
        batch_size=[rows],
    )


def _actions(shaper, td) -> torch.Tensor:
    return ExploreOrExploit()(shaper(td.clone()))["action"]


def test_the_softmax_of_the_golden_state_by_hand():
    scores = torch.tensor([-3.788759, -2.288759, -2.788759, -3.288759], dtype=F64)
    assert scores.softmax(dim=0).tolist() == pytest.approx(SOFTMAX, abs=1e-6)


def test_a_greedy_shaper_takes_the_argmax_and_holds_no_generator():
    shaper = LegibilityShaper(POLICY)
    assert "sample_state" not in dict(shaper.named_buffers())
    assert _actions(shaper, _state(5)).tolist() == [1] * 5  # down, the best policy score


def test_a_sampling_shaper_draws_each_action_with_its_softmax_probability():
    rows = 20000
    actions = _actions(LegibilityShaper(POLICY, sample=True, seed=3), _state(rows))
    shares = torch.bincount(actions, minlength=4).double() / rows
    # Binomial standard errors are at most 0.0036 here: each share within 4 of them.
    assert shares.tolist() == pytest.approx(SOFTMAX, abs=0.015)


def test_a_sampling_shaper_is_greedy_when_deterministic_and_where_it_does_not_shape():
    shaper = LegibilityShaper(POLICY, sample=True, seed=3)
    state = shaper.sample_state.clone()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert _actions(shaper, _state(50)).tolist() == [1] * 50
    assert torch.equal(shaper.sample_state, state)  # nothing drawn
    one_goal = _state(50, known=(True, False))  # below min_goals = 2: greedy on Q, right
    assert _actions(shaper, one_goal).tolist() == [3] * 50
    no_goal = ExploreOrExploit()(shaper(_state(3, known=(False, False))))  # zeros: the largest key
    assert no_goal["exploit_score"].abs().sum() == 0 and no_goal["action"].tolist() == [3] * 3


def test_a_sampling_shaper_replays_from_its_seed_and_its_state_dict():
    first, again = (LegibilityShaper(POLICY, sample=True, seed=7) for _ in range(2))
    draws = [_actions(first, _state(200)) for _ in range(3)]
    assert not torch.equal(draws[0], draws[1])  # the generator advances
    assert all(torch.equal(d, _actions(again, _state(200))) for d in draws)
    resumed = LegibilityShaper(POLICY, sample=True, seed=0)
    saved = LegibilityShaper(POLICY, sample=True, seed=7)
    _actions(saved, _state(200))
    resumed.load_state_dict(saved.state_dict())
    assert torch.equal(_actions(resumed, _state(200)), draws[1])


def test_the_shaper_scores_with_each_runs_beta_tau_and_exploit_score():
    options = ShapingOptions.per_run([ShapingOptions(exploit_score="policy", legibility_weight=0.3),
                                      ShapingOptions(exploit_score="policy", legibility_weight=0.7),
                                      ShapingOptions(exploit_score="policy", legibility_weight=0.7, q_temperature=0.5),
                                      ShapingOptions()])
    shaper = LegibilityShaper(options)
    assert shaper.legibility_weight.tolist() == [0.3, 0.7, 0.7, 1.0] and shaper.exploit_score.tolist() == [True] * 3 + [False]
    # The golden test's choices: right below beta = 1/2 (tau = 1) and below beta = 1 (tau = 0.5), else down;
    # the paper's score: log(L * sigmoid(Q)) = [-2.386294, -1.167224, -1.386294, -2.894560] -> down.
    assert _actions(shaper, _state(4)).tolist() == [3, 1, 3, 1]


def test_the_explorer_follows_each_runs_explore_rule():
    td = TensorDict(
        feedback_known=torch.tensor([[True, True, False, True]] * 2),
        log_legibility=torch.tensor([[-1.0, -3.0, -2.0, -0.5]] * 2, dtype=F64),
        legibility_known=torch.ones(2, 4, dtype=torch.bool),
        target_goal=torch.tensor([0, 0]),
        action_keys=torch.tensor([[0, 1, 2, 3]] * 2),
        explore=torch.ones(2, dtype=torch.bool),
        exploit_score=torch.zeros(2, 4),
        batch_size=[2],
    )
    explorer = LeastLegibleExplorer(ShapingOptions.per_run([ShapingOptions(explore_rule="uniform"), ShapingOptions()]))
    assert explorer.explore_rule.tolist() == [True, False] and LeastLegibleExplorer().options == ShapingOptions()
    # uniform: every score 0, the largest key (action 3); least legible: the untried action 2.
    assert ExploreOrExploit()(explorer(td))["action"].tolist() == [3, 2]


def test_the_agents_policy_takes_a_sampling_shaper_and_its_explore_rule():
    env, agent = agent_env("modified", explore_rule="uniform", exploit_score="policy")
    shaper = LegibilityShaper(agent.options, sample=True, seed=1)
    policy = agent.policy(shaper=shaper)
    assert policy.module[3] is shaper and policy.module[4].options.explore_rule == "uniform"
    assert "module.3.sample_state" in policy.state_dict()
    before = shaper.sample_state.clone()
    env.rollout(5, policy, break_when_any_done=False)
    assert not torch.equal(shaper.sample_state, before)  # it drew
