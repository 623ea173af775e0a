"""``potential_dqn``: the goal-conditioned DQN learning from legibility-shaped rewards.

The third legible agent, beside the ``dqn`` baseline and ``legible_dqn``
(:mod:`legiq_torch.dqn`). Its legibility comes from the reward, with no policy
shaping. It is legible DQN's network, loss and tabular bookkeeping, trained on
goal rewards shaped by :class:`~legiq_torch.potential_shaping.LegibilityPotentialShaping`
(potential-based shaping, Ng, Harada and Russell 1999, with the observer's
posterior from the agent's own ``D`` as the potential). It acts greedily on
its target goal's head and explores uniformly at the paper's per-episode
epsilon: the original algorithm's choice rule on the modified agent's
episode context (per-goal heads and a target goal).

:func:`make_potential_dqn` has the signature of :func:`~legiq_torch.dqn.make_agent`
without the agent's name, so an agent registry can hold it beside the others.

Examples:
    >>> from legiq_torch import paper_task
    >>> from legiq_torch.config import paper_config
    >>> from legiq_torch.dqn import DQNConfig
    >>> agent = make_potential_dqn(paper_task("classic", 3), paper_config("modified", 3), DQNConfig(hidden=(8,)),
    ...                            seed=0, envs=2)
    >>> agent.name, [type(m).__name__ for m in agent.policy.module][2:]
    ('potential_dqn', ['TensorDictModule', 'GreedyExploit', 'UniformExplorer', 'ExploreOrExploit'])
"""

from __future__ import annotations

from .config import LearnerConfig
from .dqn import DQNAgent, DQNConfig, make_agent
from .kernels import GOAL_REWARD
from .modules import AgentPolicy, EpisodeContextModule, ExploreOrExploit, GreedyExploit, UniformExplorer
from .potential_shaping import LegibilityPotentialShaping
from .tasks import Task

NAME = "potential_dqn"


def make_potential_dqn(
    task: Task, config: LearnerConfig, dqn: DQNConfig, seed: int, envs: int, weight: float = GOAL_REWARD
) -> DQNAgent:
    """Builds ``potential_dqn`` on ``envs`` grids of ``task``.

    Args:
        task, config, dqn, seed, envs: as for :func:`~legiq_torch.dqn.make_agent`.
        weight: the potential's scale in reward units
            (:class:`~legiq_torch.potential_shaping.LegibilityPotentialShaping`).
    """
    built = make_agent(task, config, dqn, "legible_dqn", seed, envs)
    tabular = built.tabular
    # Legible DQN's goal heads and their target-goal selection (the modules writing these keys).
    heads, head_of_target = (next(m for m in built.policy.module if key in m.out_keys)
                             for key in ("goal_action_value", "action_value"))
    built.env.append_transform(LegibilityPotentialShaping(tabular, dqn.gamma, weight))
    policy = AgentPolicy(tabular, heads, EpisodeContextModule(tabular), head_of_target, GreedyExploit(),
                         UniformExplorer(), ExploreOrExploit())
    return DQNAgent(NAME, tabular, built.env, policy, built.loss, None)
