"""Env transforms of the agents: the episode's path, online learning, and cell features.

* :class:`EpisodePath` keeps what an episode has visited, ``start_cell`` and
  ``episode_visits``, the way TorchRL's ``StepCounter`` keeps ``step_count``:
  set at each reset of a run (``_reset`` masks honoured), advanced on each step,
  whoever chooses the actions;
* :class:`OnlineUpdate` makes the agent learn from every step the env takes;
* :class:`CellFeatures` writes a float encoding of the cell and the task, for
  networks that read the observation.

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

from .agent_state import mark_visit
from .update import TabularUpdate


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
    (:class:`~legiq_torch.update.TabularUpdate` on each transition).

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


class CellFeatures(Transform):
    """``cell_features`` ``[*, S + 2 + T]`` float: the one-hot cell, its
    ``(row, column) / (N - 1)`` coordinates in ``[0, 1]``, and the one-hot
    ``task_id``, for a network that reads the observation.

    Args:
        size: ``N``, the grid side (``S = N * N``).
        num_tasks: ``T``, the tasks of the env's batch (``GridWorldEnv.params.tasks``).
        out_key: where to write.

    Examples:
        >>> from legiq_torch import GridWorldEnv, paper_task
        >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=1).append_transform(CellFeatures(3, 1))
        >>> env.reset()["cell_features"].tolist()  # cell 1 = (0, 1) of a 3x3 grid, task 0
        [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0]]
    """

    def __init__(self, size: int, num_tasks: int = 1, out_key: str = "cell_features") -> None:
        super().__init__(in_keys=["observation", "task_id"], out_keys=[out_key])
        if size < 2 or num_tasks < 1:
            raise ValueError(f"size, num_tasks: expected a side >= 2 and >= 1 task, got {size}, {num_tasks}")
        self.size, self.num_tasks = size, num_tasks

    @property
    def num_features(self) -> int:
        return self.size * self.size + 2 + self.num_tasks

    def encode(self, cell: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """``[*, S + 2 + T]`` the features of ``cell`` ``[*]`` in task ``task`` ``[*]``."""
        num_states = self.size * self.size
        coords = torch.stack([cell // self.size, cell % self.size], dim=-1).to(torch.float32) / (self.size - 1)
        one_hot = torch.nn.functional.one_hot(cell, num_states).to(torch.float32)
        task_hot = torch.nn.functional.one_hot(task, self.num_tasks).to(torch.float32)
        return torch.cat([one_hot, coords, task_hot], dim=-1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        features = self.encode(next_tensordict.get("observation"), next_tensordict.get("task_id"))
        next_tensordict.set(self.out_keys[0], features)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, self.num_features)
        observation_spec[self.out_keys[0]] = Unbounded(shape=shape, dtype=torch.float32, device=observation_spec.device)
        return observation_spec
