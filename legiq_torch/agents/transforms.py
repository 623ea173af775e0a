"""Env transforms of the agents: the episode's path and online learning.

* :class:`EpisodePath` keeps what an episode has visited, ``start_cell`` and
  ``episode_visits``, the way TorchRL's ``StepCounter`` keeps ``step_count``:
  set at each reset of a run (``_reset`` masks honoured), advanced on each step,
  whoever chooses the actions;
* :class:`OnlineUpdate` makes the agent learn from every step the env takes.

Examples:
    >>> from legiq_torch import GridWorldEnv, paper_task
    >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=2, max_steps=25)
    >>> env = env.append_transform(EpisodePath(num_states=9))
    >>> td = env.rand_step(env.reset())
    >>> td["next", "episode_visits"][0].tolist()
    [-1, 0, -1, -1, -1, -1, -1, -1, -1]
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from legiq_torch.core.tables import mark_visit
from legiq_torch.agents.update import TabularUpdate


class EpisodePath(Transform):
    """``start_cell`` ``[*]`` (the episode's first cell) and ``episode_visits``
    ``[*, S]`` (the episode step of the latest visit of each cell it has left,
    ``-1`` never): the path that backward propagation needs.

    On reset a run's ``start_cell`` is its reset observation and its visits are
    cleared; on a step, ``("next", "episode_visits")`` marks the cell left with
    the step's ``step_count``.

    Args:
        num_states: ``S``, the grid's cells.
    """

    def __init__(self, num_states: int) -> None:
        super().__init__(in_keys=["observation", "step_count"], out_keys=["start_cell", "episode_visits"])
        self.num_states = num_states

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        batch = tensordict_reset.batch_size
        cell = tensordict_reset.get("observation")
        fresh = torch.full((*batch, self.num_states), -1, dtype=torch.int64, device=cell.device)
        reset = tensordict.get("_reset", None) if tensordict is not None else None
        previous = tensordict.get("episode_visits", None) if tensordict is not None else None
        if reset is None or previous is None:
            start, visits = cell.clone(), fresh
        else:
            reset = reset.reshape(batch)
            start = torch.where(reset, cell, tensordict.get("start_cell"))
            visits = torch.where(reset[..., None], fresh, previous)
        tensordict_reset.set("start_cell", start)
        tensordict_reset.set("episode_visits", visits)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        visits = tensordict.get("episode_visits")
        flat = visits.reshape(-1, self.num_states).clone()
        mark_visit(flat, tensordict.get("observation").reshape(-1), tensordict.get("step_count").reshape(-1))
        next_tensordict.set("episode_visits", flat.reshape(visits.shape))
        next_tensordict.set("start_cell", tensordict.get("start_cell"))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape, device = observation_spec.shape, observation_spec.device
        observation_spec["start_cell"] = observation_spec["observation"].clone()
        observation_spec["episode_visits"] = Unbounded(shape=(*shape, self.num_states), dtype=torch.int64, device=device)
        return observation_spec


class OnlineUpdate(Transform):
    """Makes ``agent`` learn from every step of the env it is appended to
    (:class:`~legiq_torch.agents.update.TabularUpdate` on each transition).

    Put it after :class:`EpisodePath` (it reads ``("next", "episode_visits")``).
    It learns from whatever acts, the agent's policy or another.
    """

    def __init__(self, agent) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self.update = TabularUpdate(agent)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self.update.learn_step(tensordict, next_tensordict)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset
