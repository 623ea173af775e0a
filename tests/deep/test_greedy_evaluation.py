"""Greedy evaluation episodes: return, observer legibility and reached target, written out by hand on classic 3."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict.nn import TensorDictModule

from legiq_torch import GridWorldEnv, paper_task
from legiq_torch.deep.greedy_evaluation import evaluation_summary, greedy_episodes, greedy_evaluation

# Classic 3: start 1 = (0, 1), goal 0 at cell 6 = (2, 0), goal 1 at cell 8 = (2, 2).
# Cell -> action: from 1 left (2) to 0, from 0 and 3 down (1): the path 1 -> 0 -> 3 -> 6, goal 0 in 3 steps.
LEFT_THEN_DOWN = torch.tensor([1, 2, 0, 1, 0, 0, 0, 0, 0])
# Observer posterior P(g0 | 1 -> x) = softmax_g(V_g(1) - V_g(x)), V_g(1) = 3 for both goals:
# x = 0: V = (2, 4), logits (1, -1): 1 / (1 + e^-2); x = 3: V = (1, 3), logits (2, 0): the same;
# x = 6, goal 0 itself (goal 1 unreachable through it): 1.
P = 1.0 / (1.0 + math.exp(-2.0))
PATH_LEGIBILITY = (P + P + 1.0) / 3.0  # 0.92053...


def _table_policy(table: torch.Tensor) -> TensorDictModule:
    return TensorDictModule(lambda cell: table[cell], in_keys=["observation"], out_keys=["action"])


def _env(grids=2, max_steps=5):
    return GridWorldEnv(paper_task("classic", 3), batch_size=grids, max_steps=max_steps)


def test_an_episode_into_a_goal_has_its_return_and_the_mean_posterior_of_its_cells():
    episode = greedy_episodes(_env(), _table_policy(LEFT_THEN_DOWN))
    assert episode["reward"].tolist() == [10.0, 10.0]
    assert episode["goal"].tolist() == [0, 0] and episode["target"].tolist() == [-1, -1]
    assert episode["observer_legibility"].tolist() == pytest.approx([PATH_LEGIBILITY] * 2)


def test_an_episode_that_ends_in_no_goal_scores_zero_reward_and_no_legibility():
    always_up = _table_policy(torch.zeros(9, dtype=torch.int64))  # from the top row: stays at the start
    episode = greedy_episodes(_env(max_steps=4), always_up)
    assert episode["reward"].tolist() == [0.0, 0.0] and episode["goal"].tolist() == [-1, -1]
    assert all(math.isnan(v) for v in episode["observer_legibility"].tolist())


def test_the_evaluation_averages_the_included_episodes_of_each_run():
    up, path = _table_policy(torch.zeros(9, dtype=torch.int64)), _table_policy(LEFT_THEN_DOWN)
    evaluation = greedy_evaluation(_env(), [(path, None), (up, torch.tensor([True, False]))])
    # run 0: the path (10) and the stuck episode (0); run 1: the path alone
    assert evaluation["episodes"].tolist() == [2, 1]
    assert evaluation["reward"].tolist() == [5.0, 10.0]
    assert evaluation["reached_target"].tolist() == [0.5, 1.0]  # no target: reached any goal
    assert evaluation["observer_legibility"].tolist() == pytest.approx([PATH_LEGIBILITY] * 2)  # the stuck one unscored
    summary = evaluation_summary(evaluation)
    assert summary["reward"]["mean"] == 7.5 and summary["reward"]["n"] == 2 and summary["episodes"] == 3


def test_an_env_without_a_step_limit_is_refused():
    with pytest.raises(ValueError, match="max_steps=None"):
        greedy_episodes(GridWorldEnv(paper_task("classic", 3), batch_size=1), _table_policy(LEFT_THEN_DOWN))
