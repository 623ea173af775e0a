"""``AllGoalsDQNLoss``: one DQN loss over every goal's head per transition.

The neural form of the modified algorithm's rule that every goal's Q-table
learns from every step (Kaelbling's all-goals update): for a transition
``(s, a, s')`` each head ``g`` of a goal-conditioned network
(:mod:`legiq_torch.deep.networks`) regresses on its own TD(0) target

    ``y_g = r_g + gamma * (1 - terminated) * max_a' Q_target(s', g, a')``

with ``r_g`` = ``("next", "goal_reward")[g]`` (``+10`` in the column of the
goal entered) and ``terminated`` the env's flag: entering **any** goal ends
the episode, so no head bootstraps past it. With ``double_dqn`` the next
action is the online network's ``argmax`` and its value the target network's
(van Hasselt et al., 2016).

**Why not TorchRL's** ``DQNLoss``: it regresses one ``action_value`` per
transition. Applying it per head needs the goal axis as a batch axis, i.e. the
network run once per goal (or on features tiled ``G`` times), where one forward
pass gives all ``G`` heads. So this loss is a TorchRL ``LossModule`` built from
TorchRL's parts instead: ``convert_to_functional`` (online and target
parameters, so ``SoftUpdate``/``HardUpdate`` drive the target network),
``td0_return_estimate`` (the TD target over ``[*, G]``) and ``distance_loss``.

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from legiq_torch.deep.networks import goal_q_module
    >>> torch.manual_seed(0) is not None
    True
    >>> heads = goal_q_module(num_features=5, num_goals=2, hidden=(8,))[0]
    >>> loss = AllGoalsDQNLoss(heads, gamma=0.85)
    >>> batch = TensorDict(cell_features=torch.rand(6, 5), action=torch.zeros(6, dtype=torch.int64),
    ...     next=TensorDict(cell_features=torch.rand(6, 5), goal_reward=torch.zeros(6, 2),
    ...                     terminated=torch.zeros(6, 1, dtype=torch.bool), batch_size=[6]), batch_size=[6])
    >>> out = loss(batch)
    >>> out["loss"].shape, out["td_error"].shape
    (torch.Size([]), torch.Size([6, 2]))
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule
from torchrl.objectives import DQNLoss, LossModule, distance_loss
from torchrl.objectives.value.functional import td0_return_estimate

from legiq_torch.core.options import check_real
from legiq_torch.deep.settings import LOSS_FUNCTIONS, check_choice


def seed_means(loss: torch.Tensor, seeds: int) -> torch.Tensor:
    """``[S]`` each seed's mean of ``loss`` ``[S * n, *]`` (seed-major rows).

    Examples:
        >>> seed_means(torch.tensor([1.0, 3.0, 10.0, 20.0]), seeds=2).tolist()  # (1+3)/2, (10+20)/2
        [2.0, 15.0]
    """
    return loss.reshape(seeds, -1).mean(-1)


class AllGoalsDQNLoss(LossModule):
    """The all-goals DQN loss of a network writing ``goal_action_value`` ``[*, G, A]``.

    Args:
        value_network: the ``TensorDictModule`` of the goal heads (``goal_q_module(...)[0]``).
        gamma: the discount factor.
        loss_function: ``"l2"``, ``"l1"`` or ``"smooth_l1"`` (TorchRL's ``distance_loss``).
        double_dqn: the next action from the online network, its value from the target network.
        seeds: the seeds the network batches (:class:`~legiq_torch.deep.networks.SeedBatchedMLP`): rows are
            seed-major and the loss is the sum over seeds of each seed's mean, so each seed's gradient is
            the one it would have alone.

    Reads ``action``, the network's inputs and, under ``"next"``, its inputs,
    ``goal_reward`` ``[*, G]`` and ``terminated`` ``[*, 1]``. Returns
    ``loss`` (the mean over transitions and goals, summed over seeds), ``seed_loss`` ``[S]`` (each
    seed's mean) and ``td_error`` ``[*, G]``.
    """

    # The functional parameters convert_to_functional creates (annotated, as TorchRL's losses do).
    value_network: TensorDictModule
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(
        self, value_network: TensorDictModule, gamma: float, loss_function: str = "smooth_l1", double_dqn: bool = False,
        seeds: int = 1,
    ) -> None:
        super().__init__()
        check_choice("loss_function", loss_function, LOSS_FUNCTIONS)
        self.gamma = check_real("gamma", gamma, 0.0, 1.0)
        self.loss_function, self.double_dqn, self.seeds = loss_function, double_dqn, seeds
        self.value_key = value_network.out_keys[0]
        self.convert_to_functional(value_network, "value_network", create_target_params=True)
        self.value_network_in_keys = list(value_network.in_keys)

    def _values(self, tensordict: TensorDictBase, params) -> torch.Tensor:
        """``[*, G, A]`` the network's values on ``tensordict`` with ``params``."""
        inputs = tensordict.select(*self.value_network_in_keys).clone(False)
        with params.to_module(self.value_network):
            return self.value_network(inputs).get(self.value_key)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        values = self._values(tensordict, self.value_network_params)  # [*, G, A]
        action = tensordict.get("action").long()  # [*]
        index = action[..., None, None].expand(*action.shape, values.shape[-2], 1)
        chosen = values.gather(-1, index).squeeze(-1)  # [*, G]
        after = tensordict.get("next")
        with torch.no_grad():
            next_target = self._values(after, self.target_value_network_params)  # [*, G, A]
            if self.double_dqn:
                next_action = self._values(after, self.value_network_params.data).argmax(-1, keepdim=True)
                next_value = next_target.gather(-1, next_action).squeeze(-1)
            else:
                next_value = next_target.amax(-1)
            reward = after.get("goal_reward").to(next_value.dtype)  # [*, G]
            terminated = after.get("terminated").reshape(*action.shape, 1).expand_as(reward)
            target = td0_return_estimate(self.gamma, next_value, reward, terminated)
        per_seed = seed_means(distance_loss(chosen, target, self.loss_function), self.seeds)  # [S]
        return TensorDict(loss=per_seed.sum(), seed_loss=per_seed, td_error=(chosen - target).detach(), batch_size=[])


class MemberDQNLoss(DQNLoss):
    """TorchRL's ``DQNLoss`` over the members of a seed-batched network (member-major rows).

    ``DQNLoss`` runs with ``reduction="none"``; ``loss`` is the sum over the
    ``members`` of each member's mean (a scalar, as TorchRL's trainers expect)
    and ``seed_loss`` ``[M]`` each member's mean, so each member's gradient is
    the one it would have alone. Other arguments are ``DQNLoss``'s.
    """

    def __init__(self, *args, members: int = 1, **kwargs) -> None:
        super().__init__(*args, reduction="none", **kwargs)
        self.members = members

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        out = super().forward(tensordict)
        per_member = seed_means(out.get("loss"), self.members)  # [M]
        return TensorDict(loss=per_member.sum(), seed_loss=per_member, batch_size=[])

