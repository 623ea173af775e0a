"""``potential_dqn``: the goal-conditioned DQN learning from legibility-shaped rewards.

The third legible agent, beside the ``dqn`` baseline and ``legible_dqn``
(:mod:`legiq_torch.deep.training`). Its legibility comes from the reward, with no policy
shaping. It is legible DQN's network, loss and tabular bookkeeping, trained on
goal rewards shaped by :class:`~legiq_torch.deep.potential_shaping.LegibilityPotentialShaping`
(potential-based shaping, Ng, Harada and Russell 1999, with the observer's
posterior from the agent's own ``D`` as the potential). It acts greedily on
its target goal's head and explores uniformly at the paper's per-episode
epsilon: the original algorithm's choice rule on the modified agent's
episode context (per-goal heads and a target goal).

:func:`with_potential_shaping` turns a built legible DQN agent into it. This
module does not import :mod:`legiq_torch.deep.training`, so an agent registry there can
hold ``lambda ...: with_potential_shaping(<legible DQN agent>, gamma)``.

Examples:
    >>> from legiq_torch import paper_task
    >>> from legiq_torch.core.config import paper_config
    >>> from legiq_torch.deep.settings import DQNConfig
    >>> from legiq_torch.deep.training import make_agent
    >>> dqn = DQNConfig(hidden=(8,))
    >>> legible = make_agent(paper_task("classic", 3), paper_config("modified", 3), dqn, "legible_dqn", seeds=(0,), envs=2)
    >>> agent = with_potential_shaping(legible, dqn.gamma)
    >>> agent.name, [type(m).__name__ for m in agent.policy.module][2:]
    ('potential_dqn', ['TensorDictModule', 'GreedyExploit', 'UniformExplorer', 'ExploreOrExploit'])
"""

from __future__ import annotations

from dataclasses import replace

from legiq_torch.core.grid import GOAL_REWARD
from legiq_torch.agents.policy_modules import (
    AgentPolicy,
    EpisodeContextModule,
    ExploreOrExploit,
    GreedyExploit,
    UniformExplorer,
)
from legiq_torch.deep.potential_shaping import LegibilityPotentialShaping
from legiq_torch.deep.settings import POTENTIAL_DQN



def with_potential_shaping(legible, gamma: float, weight: float = GOAL_REWARD):
    """``potential_dqn`` from a legible DQN agent (a :class:`~legiq_torch.deep.training.DQNAgent`
    named ``"legible_dqn"``), which it takes over: its env gains the shaping
    transform, its network, loss and tables are kept, and the policy becomes
    greedy on the target goal's head with uniform exploration.

    Args:
        legible: the legible DQN agent.
        gamma: its loss's discount (the shaping's ``gamma``).
        weight: the potential's scale in reward units
            (:class:`~legiq_torch.deep.potential_shaping.LegibilityPotentialShaping`).
    """
    if legible.name != "legible_dqn":
        raise ValueError(f"legible: expected a legible_dqn agent to shape, got {legible.name!r}")
    tabular = legible.tabular
    # Legible DQN's goal heads and their target-goal selection (the modules writing these keys).
    heads, head_of_target = (next(m for m in legible.policy.module if key in m.out_keys)
                             for key in ("goal_action_value", "action_value"))
    legible.env.append_transform(LegibilityPotentialShaping(tabular, gamma, weight))
    policy = AgentPolicy(tabular, heads, EpisodeContextModule(tabular), head_of_target, GreedyExploit(),
                         UniformExplorer(), ExploreOrExploit())
    return replace(legible, name=POTENTIAL_DQN, policy=policy)
