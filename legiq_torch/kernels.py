"""Pure tensor functions: the grid's dynamics and the legibility arithmetic.

Nothing here holds state or knows TorchRL. Every function maps batched tensors
to batched tensors with no host-device synchronisation, so the TorchRL
environment, the policy modules and the learners' fast loop all call the same
code (gymnax style: parameters, :class:`GridParams`, live apart from state).

Shapes: ``B`` runs, ``T`` tasks, ``S`` cells, ``A`` actions, ``G`` goals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import torch

from .tasks import NUM_ACTIONS, Task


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
    next_cell = params.transitions[(params.row_offset + cell) * NUM_ACTIONS + action]
    return next_cell, params.goal_index[params.row_offset + next_cell]


GOAL_REWARD = 10.0


# Scores within this distance of the maximum tie. Q-values and log-scores
# that differ only by float noise (two updates that are equal in exact
# arithmetic, a logsigmoid that saturates differently in another library) are
# treated as equal and the random keys decide, so no choice hangs on rounding.
TIE_TOLERANCE = 1e-9


def tie_break_argmax(scores: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
    """``argmax`` over the last axis with ties broken by the largest key.

    ``scores`` and ``keys`` are ``[..., A]``; among the entries within
    ``TIE_TOLERANCE`` of the maximum, the one with the largest key wins (the
    first on equal keys). With random keys this is a uniform choice among the
    maximisers.

    Examples:
        >>> tie_break_argmax(torch.tensor([[0., 0., 1., 1.]]), torch.tensor([[9, 9, 1, 2]]))
        tensor([3])
    """
    best = scores >= scores.amax(dim=-1, keepdim=True) - TIE_TOLERANCE
    return torch.where(best, keys, -1).argmax(dim=-1)


def log_squash(q: torch.Tensor, mode: str) -> torch.Tensor:
    """``log`` of the policy-shaping squash of Q: ``logistic`` ``1/(1+e^-q)``, ``paper`` ``1/(1+e^q)``."""
    return torch.nn.functional.logsigmoid(q if mode == "logistic" else -q)


def log_legibility_all(
    steps_next: torch.Tensor,
    dist_next: torch.Tensor,
    dist_start: torch.Tensor,
    known: torch.Tensor,
    normalize: bool,
) -> torch.Tensor:
    """``log L(x, g)`` of candidate next states for every goal, DESIGN.md section 3.

    ``L(x, E) = exp(-(t+1) - D[E, x]) / exp(-D[E, S']) * P(E)`` with
    ``P(E) = 1 / |known|``; ``normalize`` divides by the same expression summed
    over the known goals (Dragan et al.), where the prior cancels. Computed in
    log space so that late steps of long episodes do not underflow.

    Args:
        steps_next: ``[B]`` the step index ``t + 1`` at which ``x`` is reached.
        dist_next: ``[B, G, K]`` ``D[g, x_k]`` for ``K`` candidates (``inf`` unknown).
        dist_start: ``[B, G]`` ``D[g, S']``.
        known: ``[B, G]`` bool, the goals visited so far.
        normalize: the ``normalize`` option.

    Returns:
        ``[B, G, K]``; ``-inf`` (or ``nan`` when normalising) where ``D[g, x]`` is unknown.

    Examples:
        >>> # classic 5, both goals known at distance 8 from the start; after one
        >>> # step down, x is 7 from both: log L = 8 - 1 - 7 - log 2
        >>> d_next = torch.tensor([[[7.0], [7.0]]]); d_start = torch.tensor([[8.0, 8.0]])
        >>> log_legibility_all(torch.tensor([1]), d_next, d_start, torch.tensor([[True, True]]), False).exp()
        tensor([[[0.5000],
                 [0.5000]]])
    """
    if normalize:
        # log(L(x, g) / sum_h L(x, h)) = -logsumexp_h(gain_h - gain_g) with the
        # whole-number gain_h = D[h, S'] - D[h, x]: computed from these exact
        # differences so that equal ratios give equal floats (exact ties).
        gain = dist_start.unsqueeze(-1) - dist_next  # [B, G, K]
        diff = gain.unsqueeze(1) - gain.unsqueeze(2)  # [B, G (g), G (h), K]
        usable = known[:, None, :, None] & torch.isfinite(dist_next).unsqueeze(1)
        return -torch.logsumexp(torch.where(usable, diff, -math.inf), dim=2)
    logits = dist_start.unsqueeze(-1) - steps_next[:, None, None] - dist_next  # [B, G, K]
    return logits - known.sum(dim=1).clamp(min=1).to(logits.dtype).log()[:, None, None]


def select_goal(per_goal: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """``[B, K]`` row ``goal[b]`` of ``per_goal`` ``[B, G, K]`` (row 0 where ``goal < 0``)."""
    index = goal.clamp(min=0)[:, None, None].expand(-1, 1, per_goal.shape[2])
    return per_goal.gather(1, index).squeeze(1)


def legibility_known(dist_next_target: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``[B, K]`` bool: where ``L(x, E)`` is computable (a target, and ``D[E, x]`` known)."""
    return torch.isfinite(dist_next_target) & (target >= 0).unsqueeze(-1)
