"""Goal-conditioned Q-networks: heads per goal, the target goal's head, the policy with a network in it,
and the all-goals loss's TD target."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from agents import agent_env
from legiq_torch import CellFeatures
from legiq_torch.dqn_loss import AllGoalsDQNLoss
from legiq_torch.networks import GoalHeadsMLP, TargetGoalSelect, goal_q_module


def test_goal_heads_shape_is_goals_by_actions():
    net = GoalHeadsMLP(num_features=7, num_goals=3, hidden=(5,))
    assert net(torch.zeros(2, 6, 7)).shape == (2, 6, 3, 4)


def test_goal_heads_rejects_zero_goals():
    with pytest.raises(ValueError, match="num_goals"):
        GoalHeadsMLP(num_features=7, num_goals=0)


def test_target_goal_select_takes_the_target_head_and_head_zero_without_target():
    values = torch.arange(2 * 2 * 4, dtype=torch.float32).view(2, 2, 4)  # run b, goal g: 8b + 4g + a
    chosen = TargetGoalSelect()(values, torch.tensor([-1, 1]))
    assert chosen.tolist() == [[0.0, 1.0, 2.0, 3.0], [12.0, 13.0, 14.0, 15.0]]


def test_network_in_the_policy_writes_both_value_keys():
    env, agent = agent_env("modified", runs=4, size=3)
    env = env.append_transform(CellFeatures(3, 1))
    q = goal_q_module(CellFeatures(3, 1).num_features, agent.num_goals, hidden=(8,))
    rollout = env.rollout(6, agent.policy(q_module=q), break_when_any_done=False)
    assert rollout["goal_action_value"].shape == (4, 6, 2, 4)
    assert rollout["action_value"].shape == (4, 6, 4)


class _Fixed(nn.Module):
    """Values ``[*, G=2, A=4]`` read from the first feature: ``q(s, g, a) = scale * f0 * (g + 1) * (a + 1)``."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, features):
        base = features[..., :1, None] * self.scale  # [*, 1, 1]
        return base * torch.tensor([1.0, 2.0])[:, None] * torch.tensor([1.0, 2.0, 3.0, 4.0])


def test_all_goals_target_bootstraps_every_head_unless_terminated():
    heads = TensorDictModule(_Fixed(), in_keys=["cell_features"], out_keys=["goal_action_value"])
    loss = AllGoalsDQNLoss(heads, gamma=0.5, loss_function="l2")
    batch = TensorDict(
        cell_features=torch.tensor([[1.0], [1.0]]),
        action=torch.tensor([0, 0]),
        next=TensorDict(
            cell_features=torch.tensor([[4.0], [4.0]]),
            goal_reward=torch.tensor([[0.0, 0.0], [10.0, 0.0]]),
            terminated=torch.tensor([[False], [True]]),
            batch_size=[2],
        ),
        batch_size=[2],
    )
    # Row 0: y_g = 0 + 0.5 * max_a 4 (g + 1)(a + 1) = 0.5 * 16 (g + 1) = [8, 16]; Q(a=0) = [1, 2] -> errors [-7, -14].
    # Row 1 entered goal 0 (terminated): y = [10, 0], Q = [1, 2] -> errors [-9, 2].
    out = loss(batch)
    assert out["td_error"].tolist() == [[-7.0, -14.0], [-9.0, 2.0]]
    assert out["loss"].item() == pytest.approx((49 + 196 + 81 + 4) / 4)  # mean of (Q - y)^2


def test_double_dqn_takes_the_online_argmax_valued_by_the_target():
    heads = TensorDictModule(_Fixed(), in_keys=["cell_features"], out_keys=["goal_action_value"])
    loss = AllGoalsDQNLoss(heads, gamma=0.5, loss_function="l2", double_dqn=True)
    with torch.no_grad():
        loss.target_value_network_params["module", "scale"].fill_(-1.0)  # the target network's values flip sign
    batch = TensorDict(
        cell_features=torch.tensor([[1.0]]),
        action=torch.tensor([0]),
        next=TensorDict(cell_features=torch.tensor([[2.0]]), goal_reward=torch.zeros(1, 2),
                        terminated=torch.tensor([[False]]), batch_size=[1]),
        batch_size=[1],
    )
    # The online argmax at s' is a = 3; the target values it -2 (g + 1) 4, so y = 0.5 * [-8, -16] = [-4, -8]
    # and Q(s, a=0) = [1, 2] -> errors [5, 10]. (Plain DQN would take the target's own max, at a = 0:
    # y = 0.5 * [-2, -4] -> errors [2, 4].)
    assert loss(batch)["td_error"].tolist() == [[5.0, 10.0]]


def test_loss_rejects_unknown_loss_function():
    with pytest.raises(ValueError, match="loss_function"):
        AllGoalsDQNLoss(goal_q_module(3, 2, (4,))[0], gamma=0.9, loss_function="huber")
