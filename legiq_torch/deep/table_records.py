"""A DQN agent's collector batch applied to its tables, step by step, as the learners' fast loop records it.

:func:`record_and_learn` is the bookkeeping both trainings share (the library's
:class:`~legiq_torch.deep.training.SeedBatchedTrainer` and TorchRL's trainer through
:class:`~legiq_torch.deep.torchrl_trainer.TableLearningHook`): each step's record is taken from
the tables before the step, so :func:`legiq_torch.results.metrics.run_metrics` scores a DQN agent
as it scores a tabular learner.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from legiq_torch.agents.update import TabularUpdate
from legiq_torch.core.scores import legibility_gains


def record_and_learn(agent, batch: TensorDictBase) -> TensorDict:
    """Applies a collector batch ``[envs, T]`` to the tables of ``agent`` (a
    :class:`~legiq_torch.deep.training.DQNAgent`: its ``tabular`` agent and ``egreedy``
    module) in time order and returns its ``[T, envs]`` step records, each taken
    from the tables before its step (as the learners' fast loop records)."""
    tabular = agent.tabular
    update, index, episodes = TabularUpdate(tabular), tabular.step_params().index, tabular.config.episodes
    rows = []
    for t in range(batch.shape[-1]):
        step = batch[..., t]
        after = step.get("next")
        if agent.egreedy is None:
            explore = step.get("explore")
        else:  # an epsilon-greedy step explored if it left the greedy action
            explore = step.get("action") != step.get("action_value").argmax(dim=-1)
        start_cells = index.goal_cells + step.get("start_cell")[:, None]
        rows.append(TensorDict(
            run=torch.arange(tabular.runs),
            episode=tabular.episode.clone(),
            step=step.get("step_count").reshape(-1),
            explore=explore.reshape(-1),
            known_goals=tabular.known.sum(dim=1),
            cell=step.get("observation").reshape(-1),
            target_goal=step.get("target_goal", torch.full((tabular.runs,), -1)).reshape(-1),
            next_cell=after.get("observation"),
            goal_entered=after.get("goal_id"),
            active=tabular.episode < episodes,
            legibility_gain=legibility_gains(tabular.distances, start_cells, after.get("observation"), index),
            batch_size=[tabular.runs],
        ))
        update.learn_step(step, after)
    return torch.stack(rows)
