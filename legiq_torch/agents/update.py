"""``TabularUpdate``: the agents' learning step over TorchRL transitions.

TorchRL separates acting (the policy) from learning (a loss and an
optimiser); for the tabular agents the learning step is
:func:`legiq_torch.core.step_rule.learn`, and :class:`TabularUpdate` applies it to
transitions as TorchRL produces them: one step ``[*batch]`` (with its
``"next"``), or a trajectory batch ``[*batch, T]`` from ``env.rollout`` or a
collector, applied in time order.

Examples:
    >>> from legiq_torch import OriginalAgent, GridWorldEnv, paper_config, paper_task
    >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=2, max_steps=25)
    >>> agent = OriginalAgent.from_env(env, paper_config("original", 3))
    >>> env = env.append_transform(agent.env_transforms())
    >>> TabularUpdate(agent)(env.rollout(30, agent.policy(), break_when_any_done=False))
    >>> agent.clock.tolist()  # transitions learned from, per run
    [30, 30]
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from legiq_torch.core.step_rule import learn
from legiq_torch.agents.checks import cells_in_grid, finite, require, same_task

if TYPE_CHECKING:
    from tensordict import TensorDictBase

# What one transition must carry (written by GridWorldEnv and EpisodePath).
_ROOT_KEYS = ("observation", "action", "step_count")
_NEXT_KEYS = ("observation", "goal_id", "terminated", "done", "episode_visits")


class TabularUpdate:
    """Applies transitions to ``agent``'s tables (in place).

    Args:
        agent: an :class:`~legiq_torch.agents.tabular_agent.OriginalAgent` or
            :class:`~legiq_torch.agents.tabular_agent.LegibleAgent`.
    """

    def __init__(self, agent) -> None:
        self.agent = agent

    def __call__(self, transitions: TensorDictBase) -> None:
        """Learns from ``transitions`` ``[*batch]`` or ``[*batch, T]`` (time last)."""
        batch = self.agent.batch_shape
        shape = transitions.batch_size
        if "next" not in transitions.keys():
            raise ValueError(
                f"transitions: expected a 'next' entry (what each step led to, as env.rollout and collectors give), "
                f"got keys {sorted(map(str, transitions.keys()))}"
            )
        if shape == batch:
            self.learn_step(transitions, transitions.get("next"))
        elif shape[:-1] == batch:
            for t in range(shape[-1]):
                step = transitions[..., t]
                self.learn_step(step, step.get("next"))
        else:
            raise ValueError(
                f"transitions: expected batch shape {tuple(batch)} or {tuple(batch)} + (T,) of the agent's env, "
                f"got {tuple(shape)}"
            )

    def learn_step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> None:
        """Learns from one step: ``tensordict`` before it, ``next_tensordict`` after."""
        agent = self.agent
        runs = agent.runs
        root = {key: _get(tensordict, key, "") for key in _ROOT_KEYS}
        after = {key: _get(next_tensordict, key, "next") for key in _NEXT_KEYS}
        # Each Q-table's reward: the per-goal tables learn each goal's own, the single table the task's.
        reward = _get(next_tensordict, "goal_reward" if agent.modified else "reward", "next")
        visits = after["episode_visits"].reshape(runs, -1)
        cell, next_cell = root["observation"].reshape(runs), after["observation"].reshape(runs)
        reward = reward.reshape(runs, -1)
        checks = [cells_in_grid("observation", cell, agent.num_states),
                  cells_in_grid("('next', 'observation')", next_cell, agent.num_states),
                  finite("('next', 'goal_reward')" if agent.modified else "('next', 'reward')", reward)]
        if agent.task_signature is not None:
            signature = _get(tensordict, "task_signature", "").reshape(runs)
            checks.append(same_task(signature, agent.task_signature, agent.num_states, agent.num_goals))
        require(checks)
        learn(
            agent.step_params(),
            agent.tables(),
            cell,
            root["action"].reshape(runs).long(),
            next_cell,
            after["goal_id"].reshape(runs),
            reward,
            after["terminated"].reshape(runs),
            after["done"].reshape(runs),
            (visits, root["step_count"].reshape(runs), torch.zeros_like(visits[:, 0])),
        )


def _get(tensordict: TensorDictBase, key: str, where: str) -> torch.Tensor:
    value = tensordict.get(key, None)
    if value is None:
        name = f"('next', {key!r})" if where else repr(key)
        raise KeyError(
            f"{name}: a transition needs it; collect with a GridWorldEnv and the agent's env transforms "
            "(env.append_transform(agent.env_transforms()))"
        )
    return value
