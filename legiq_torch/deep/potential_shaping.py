"""Potential-based reward shaping with the observer's posterior as the potential.

A third way to legibility, beside the paper's policy shaping: shape the
*reward* instead of the action choice. Ng, Harada and Russell (1999, "Policy
invariance under reward transformations: theory and application to reward
shaping", ICML) show that adding

    ``F(s, s') = gamma * Phi(s') - Phi(s)``

to the reward, for any potential ``Phi`` of the state (with ``Phi = 0`` at
terminal states), leaves the optimal policies unchanged. Shaping only changes
how the agent learns: the extra reward equals initialising Q at ``Phi``
(Wiewiora, 2003), so moves toward high-potential cells are taken first while
the values are still being learned.

The potential here is the observer's posterior of each goal after the path
``S' -> s``, computed from the agent's **own** optimal-steps table ``D``, the
Dragan-Srinivasa posterior of docs/algorithms.md section 3 (option
``normalize``):

    ``Phi_g(s) = exp(gain_g) / sum_h exp(gain_h)``,  ``gain_h = D[h, S'] - D[h, s]``,

over the goals ``h`` the episode knows whose ``D[h, S']`` and ``D[h, s]`` are
finite (``Phi_g = 0`` for any other goal). Goal ``g``'s reward becomes
``r_g + weight * (gamma * Phi_g(s') * (1 - terminated) - Phi_g(s))``: each
head of the all-goals loss (:class:`~legiq_torch.deep.losses.AllGoalsDQNLoss`)
is shaped toward the cells where the observer believes its own goal. The
``weight`` scales the potential into reward units; it defaults to the goal
reward, so a certain posterior is worth one goal.

:class:`LegibilityPotentialShaping` is a TorchRL ``Transform`` that rewrites
``("next", "goal_reward")``; the task's ``("next", "reward")`` (what the
metrics and ``RewardSum`` read) is left unshaped. Because the optimal policy is
unchanged, any legibility gain is a learning-time effect, and it shrinks as
Q converges.

Examples:
    >>> from legiq_torch import GridWorldEnv, LegibleAgent, paper_task
    >>> from legiq_torch.core.config import paper_config
    >>> task = paper_task("classic", 3)  # .S. / ... / G.G
    >>> agent = LegibleAgent.from_env(GridWorldEnv(task, batch_size=1), paper_config("modified", 3))
    >>> _ = agent.distances.copy_(task.distances[None])  # the true distances, both goals known
    >>> potential = observer_potential(agent, torch.ones(1, 2, dtype=torch.bool), torch.tensor([1]), torch.tensor([3]))
    >>> [round(p, 4) for p in potential[0].tolist()]  # cell 3 after start 1: gains 3 - 1 = 2 and 3 - 3 = 0
    [0.8808, 0.1192]
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

from legiq_torch.core.grid import GOAL_REWARD
from legiq_torch.core.legibility import log_legibility_normalized
from legiq_torch.core.options import check_real


def observer_potential(agent, known: torch.Tensor, start: torch.Tensor, cell: torch.Tensor) -> torch.Tensor:
    """``[R, G]`` ``Phi_g(cell)``: the posterior of each goal after ``start -> cell`` from the agent's ``D``.

    Args:
        agent: the tabular agent whose ``distances`` ``[R, G, S]`` give ``D``.
        known: ``[R, G]`` bool, the goals the episode knows.
        start: ``[R]`` the episode's start cell ``S'``.
        cell: ``[R]`` the cell ``s``.
    """
    distances = agent.distances  # [R, G, S]
    num_goals = distances.shape[1]
    at = torch.stack([start, cell], dim=1)[:, None, :].expand(-1, num_goals, 2)
    start_distance, cell_distance = distances.gather(2, at).unbind(-1)  # [R, G] each
    gain = (start_distance - cell_distance)[:, :, None].expand(-1, -1, num_goals)  # [R, h, g]
    usable = known & torch.isfinite(start_distance) & torch.isfinite(cell_distance)  # [R, G]
    safe_gain = torch.where(usable[:, :, None], gain, 0.0)
    log_posterior = log_legibility_normalized(safe_gain, safe_gain[:, :, 0], usable[:, :, None].expand_as(gain))
    return torch.where(usable, log_posterior.exp(), 0.0)


class LegibilityPotentialShaping(Transform):
    """Adds ``weight * (gamma * Phi_g(s') * (1 - terminated) - Phi_g(s))`` to
    ``("next", "goal_reward")`` ``[*, G]`` on every step (:func:`observer_potential`).

    Put it after the agent's transforms (it reads ``start_cell`` and ``known_goals``).

    Args:
        agent: the tabular agent whose optimal-steps table gives the potential
            (read at each step, so the potential follows what it has learned).
        gamma: the discount of the loss the shaped reward trains, in ``[0, 1]``.
        weight: the scale of the potential in reward units, ``>= 0``.
    """

    def __init__(self, agent, gamma: float, weight: float = GOAL_REWARD) -> None:
        super().__init__(in_keys=["observation", "start_cell", "known_goals"], out_keys=[])
        object.__setattr__(self, "agent", agent)  # the agent's tables belong to its policy
        self.gamma = check_real("gamma", gamma, 0.0, 1.0)
        self.weight = check_real("weight", weight, 0.0)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        agent = self.agent
        runs, goals = agent.runs, agent.num_goals
        known = tensordict.get("known_goals").reshape(runs, goals)
        start = tensordict.get("start_cell").reshape(runs)
        before = observer_potential(agent, known, start, tensordict.get("observation").reshape(runs))
        after = observer_potential(agent, known, start, next_tensordict.get("observation").reshape(runs))
        alive = ~next_tensordict.get("terminated").reshape(runs, 1)
        shaping = self.weight * (self.gamma * torch.where(alive, after, 0.0) - before)  # [R, G]
        reward = next_tensordict.get("goal_reward")
        next_tensordict.set("goal_reward", reward + shaping.reshape(reward.shape).to(reward.dtype))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset
