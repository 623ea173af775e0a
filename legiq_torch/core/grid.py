"""The grid's dynamics as pure tensor functions: moves, goal rewards, episode ends.

Nothing here holds state or knows TorchRL. Every function maps batched tensors
to batched tensors with no host-device synchronisation, so the TorchRL
environment, the policy modules and the learners' fast loop all call the same
code (gymnax style: parameters, :class:`GridParams`, live apart from state).

Shapes: ``B`` runs, ``T`` tasks, ``S`` cells, ``A`` actions, ``G`` goals.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Sequence

import torch

from legiq_torch.core.tasks import NUM_ACTIONS, Task


@dataclass(frozen=True)
class GridParams:
    """The static tensors of a batch of grids of one size and goal count.

    Attributes:
        tasks: the tasks, task ``i`` at index ``i``.
        task_id: ``[B]`` int64, the task of each batch element.
        transitions: ``[T * S * A]`` int64 flat table of next cells.
        goal_index: ``[T * S]`` int64, the goal ``g`` at each cell or ``-1``.
        start: ``[B]`` int64 start cell of each batch element.
        row_offset: ``[B]`` int64, ``task_id * S`` (index into flat ``[T, S]`` tables).
        observer_posterior: ``[T * S, G]`` float observer legibility per cell.
    """

    tasks: tuple[Task, ...]
    task_id: torch.Tensor
    transitions: torch.Tensor
    goal_index: torch.Tensor
    start: torch.Tensor
    row_offset: torch.Tensor
    observer_posterior: torch.Tensor

    @property
    def batch_size(self) -> int:
        return self.task_id.shape[0]

    def to(self, device: torch.device | str) -> "GridParams":
        """The same tables on ``device``."""
        moved = {f.name: getattr(self, f.name).to(device) for f in fields(self) if f.name != "tasks"}
        return replace(self, **moved)

    @property
    def size(self) -> int:
        return self.tasks[0].size

    @property
    def num_states(self) -> int:
        return self.tasks[0].num_states

    @property
    def num_goals(self) -> int:
        return self.tasks[0].num_goals

    @staticmethod
    def build(
        tasks: Task | Sequence[Task],
        batch_size: int,
        task_id: torch.Tensor | Sequence[int] | None = None,
        device: torch.device | str = "cpu",
    ) -> "GridParams":
        """Precomputes the tables for ``batch_size`` grids.

        Args:
            tasks: one task, or several of the same size and goal count.
            batch_size: ``B``.
            task_id: the task of each element; by default element ``b`` gets
                task ``b % T`` (so ``B = 3 * R`` over three tasks interleaves them).
            device: where the tables live.

        Raises:
            ValueError: tasks of different sizes or goal counts, a bad ``task_id``.
        """
        tasks = (tasks,) if isinstance(tasks, Task) else tuple(tasks)
        if not tasks:
            raise ValueError("tasks: expected at least one Task, got none")
        if batch_size < 1:
            raise ValueError(f"batch_size: expected an integer >= 1, got {batch_size}")
        shapes = {(t.size, t.num_goals) for t in tasks}
        if len(shapes) != 1:
            raise ValueError(
                f"tasks: every task of a batch needs the same size and goal count, got (size, goals) {sorted(shapes)}"
            )
        if task_id is None:
            task_id = torch.arange(batch_size) % len(tasks)
        task_id = torch.as_tensor(task_id, dtype=torch.int64).flatten().cpu()
        if task_id.shape != (batch_size,):
            raise ValueError(f"task_id: expected {batch_size} entries, got shape {tuple(task_id.shape)}")
        if task_id.numel() and (task_id.min() < 0 or task_id.max() >= len(tasks)):
            raise ValueError(f"task_id: expected values in [0, {len(tasks) - 1}], got {task_id.unique().tolist()}")
        num_states = tasks[0].num_states
        goal_index = torch.full((len(tasks), num_states), -1, dtype=torch.int64)
        for i, task in enumerate(tasks):
            goal_index[i, list(task.goals)] = torch.arange(task.num_goals)
        transitions = torch.stack([t.transitions() for t in tasks])  # [T, S, A]
        starts = torch.tensor([t.start for t in tasks], dtype=torch.int64)
        posterior = torch.stack([t.observer_posterior() for t in tasks])  # [T, S, G]
        device = torch.device(device)
        return GridParams(
            tasks=tasks,
            task_id=task_id.to(device),
            transitions=transitions.flatten().to(device),
            goal_index=goal_index.flatten().to(device),
            start=starts[task_id].to(device),
            row_offset=(task_id * num_states).to(device),
            observer_posterior=posterior.flatten(0, 1).to(device),
        )


def grid_step(params: GridParams, cell: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """One move of every grid: ``(cell [B], action [B]) -> (next_cell [B], goal_id [B])``.

    ``goal_id`` is the goal entered, ``-1`` for none. Reward and termination
    follow from it: ``+10`` and terminated exactly when ``goal_id >= 0``.
    """
    next_cell = params.transitions.take((params.row_offset + cell) * NUM_ACTIONS + action)
    return next_cell, params.goal_index.take(params.row_offset + next_cell)


GOAL_REWARD = 10.0


def goal_rewards(goal_id: torch.Tensor, num_goals: int) -> torch.Tensor:
    """``[B, G]`` the reward of each goal's task for entering ``goal_id`` ``[B]``:
    ``+10`` in the column of the goal entered, 0 elsewhere (all 0 for ``-1``).
    The plain reward, from any goal, is their sum over ``G`` (:func:`goal_reward`).

    Examples:
        >>> goal_rewards(torch.tensor([1, -1]), 2)
        tensor([[ 0., 10.],
                [ 0.,  0.]])
    """
    hit = goal_id[:, None] == torch.arange(num_goals, device=goal_id.device)
    return torch.where(hit, GOAL_REWARD, 0.0)


def goal_reward(goal_id: torch.Tensor) -> torch.Tensor:
    """``[B, 1]`` the task's reward for entering ``goal_id`` ``[B]``: ``+10`` for any goal
    (the sum of :func:`goal_rewards`).

    Examples:
        >>> goal_reward(torch.tensor([1, -1]))
        tensor([[10.],
                [ 0.]])
    """
    return torch.where(goal_id >= 0, GOAL_REWARD, 0.0)[:, None]


def episode_end(
    goal_id: torch.Tensor, steps_taken: torch.Tensor, max_steps: int | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """The episode-end rule: ``(terminated, truncated)`` ``[B]`` bool after a move.

    An episode terminates when it enters a goal (``goal_id >= 0``) and is
    truncated when it has taken ``max_steps`` steps (``steps_taken``, counted
    after the move) without entering one; a goal entered on the last allowed
    step terminates and is not truncated. ``max_steps=None``: no limit. The
    TorchRL env and the learners' fast loop both end episodes here.

    Examples:
        >>> episode_end(torch.tensor([-1, 0, -1]), torch.tensor([25, 25, 3]), 25)
        (tensor([False,  True, False]), tensor([ True, False, False]))
    """
    terminated = goal_id >= 0
    if max_steps is None:
        return terminated, torch.zeros_like(terminated)
    return terminated, (steps_taken >= max_steps) & ~terminated
