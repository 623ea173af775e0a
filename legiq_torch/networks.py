"""Goal-conditioned Q-networks (UVFA-style): one head of action values per goal.

A universal value function approximator (Schaul et al., 2015) gives a value
for every goal; here an MLP over :class:`~legiq_torch.transforms.CellFeatures`
has ``G * A`` outputs, read as ``G`` heads of ``A`` action values. It is the
neural form of the modified algorithm's per-goal Q-tables:

* :func:`goal_heads` writes ``goal_action_value`` ``[*, G, A]`` (what the
  all-goals loss of :mod:`legiq_torch.dqn` trains);
* :func:`target_goal_value` writes ``action_value`` ``[*, A]``, the head of the
  episode's ``target_goal``: goal 0's head while the target is ``-1`` (no goal
  known yet), the same choice as the Q-table lookup
  (:func:`legiq_torch.policy.q_values` clamps the goal to 0);
* :func:`goal_q_module` chains both as a ``TensorDictSequential``, the
  ``q_module`` of :meth:`legiq_torch.agent.TabularAgent.policy`.

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> torch.manual_seed(0) is not None
    True
    >>> q = goal_q_module(num_features=12, num_goals=2, hidden=(8,))
    >>> td = q(TensorDict(cell_features=torch.zeros(3, 12), target_goal=torch.tensor([-1, 0, 1]), batch_size=[3]))
    >>> td["goal_action_value"].shape, td["action_value"].shape
    (torch.Size([3, 2, 4]), torch.Size([3, 4]))
    >>> bool((td["action_value"][2] == td["goal_action_value"][2, 1]).all())
    True
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MLP

from .tasks import NUM_ACTIONS


class GoalHeadsMLP(nn.Module):
    """An MLP from cell features ``[*, F]`` to ``G`` heads of action values ``[*, G, A]``.

    Args:
        num_features: ``F``, the width of the features.
        num_goals: ``G``.
        num_actions: ``A``.
        hidden: the widths of the hidden layers.
    """

    def __init__(
        self, num_features: int, num_goals: int, num_actions: int = NUM_ACTIONS, hidden: Sequence[int] = (64, 64)
    ) -> None:
        super().__init__()
        if num_features < 1 or num_goals < 1 or num_actions < 1:
            raise ValueError(
                f"num_features, num_goals, num_actions: expected >= 1 each, got {num_features}, {num_goals}, {num_actions}"
            )
        self.num_goals, self.num_actions = num_goals, num_actions
        self.body = MLP(in_features=num_features, out_features=num_goals * num_actions, num_cells=list(hidden))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.body(features).unflatten(-1, (self.num_goals, self.num_actions))


class TargetGoalSelect(nn.Module):
    """``[*, A]`` the head of ``target`` ``[*]`` from ``[*, G, A]`` (head 0 where ``target < 0``)."""

    def forward(self, goal_action_value: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        index = target.clamp(min=0).long()[..., None, None].expand(*target.shape, 1, goal_action_value.shape[-1])
        return goal_action_value.gather(-2, index).squeeze(-2)


def goal_heads(network: nn.Module, in_key: str = "cell_features") -> TensorDictModule:
    """``network`` (features → ``[*, G, A]``) reading ``in_key``, writing ``goal_action_value``."""
    return TensorDictModule(network, in_keys=[in_key], out_keys=["goal_action_value"])


def target_goal_value() -> TensorDictModule:
    """Writes ``action_value`` ``[*, A]``: the ``goal_action_value`` head of ``target_goal``."""
    return TensorDictModule(TargetGoalSelect(), in_keys=["goal_action_value", "target_goal"], out_keys=["action_value"])


def goal_q_module(
    num_features: int, num_goals: int, hidden: Sequence[int] = (64, 64), in_key: str = "cell_features"
) -> TensorDictSequential:
    """A goal-conditioned Q-network: :func:`goal_heads` over a :class:`GoalHeadsMLP`, then
    :func:`target_goal_value`; ``module[0]`` is the network the all-goals loss trains."""
    return TensorDictSequential(goal_heads(GoalHeadsMLP(num_features, num_goals, hidden=hidden), in_key), target_goal_value())
