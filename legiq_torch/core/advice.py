"""Policy shaping from human feedback (Griffith et al., 2013, "Advise") as pure tensor functions:
the probability that an action is optimal given its labels, the feedback policy, the simulated
teacher's optimal actions and its labels (docs/advise.md).

A teacher labels a state-action pair ``(s, a)`` "right" or "wrong"; the agent keeps
``delta[s, a] = #right - #wrong``. With ``C`` the teacher's consistency (the probability that a
label is correct), the labels make ``a`` optimal with probability

    P(a optimal | delta) = C^delta / (C^delta + (1 - C)^delta)

and the feedback policy is that probability normalised over the actions. Here the labels are
called *advice*: the project's ``feedback`` is the transition table ``F`` of
docs/algorithms.md section 3.

The advice table is ``[B, T, S, A]`` int64 counts: ``T = 1`` row for the original algorithm (one
Q-table, rewarded by any goal: a label judges the action towards the nearest goal) and ``T = G``
for the modified algorithm (a label judges the action towards the episode's target goal and is
kept in that goal's row).

Shapes: ``B`` runs, ``T`` advice rows, ``G`` goals, ``S`` cells, ``A`` actions.
"""

from __future__ import annotations

import torch

from legiq_torch.core.tasks import Task


def advice_rows(modified: bool, num_goals: int) -> int:
    """``T``, the advice table's rows: one per goal for the modified algorithm, one for the original."""
    return num_goals if modified else 1


def optimal_probability(delta: torch.Tensor, consistency: float | torch.Tensor) -> torch.Tensor:
    """``P(a optimal | delta) = C^delta / (C^delta + (1 - C)^delta)`` of each entry of ``delta``.

    Computed as ``1 / (1 + ((1 - C) / C)^delta)``, the same ratio, which holds at ``C = 1``
    (``0^0 = 1``): an action labelled right more often than wrong is optimal, one labelled
    wrong more often is not, an unlabelled one has ``1/2``; at ``C = 1/2`` every action has ``1/2``.

    Args:
        delta: ``[B, ..., A]`` integer ``#right - #wrong``.
        consistency: ``C`` in ``(0, 1]``, or ``[B]`` float64 one per run.

    Examples:
        >>> optimal_probability(torch.tensor([[2, 0, -1]]), 0.8)  # 0.64 / (0.64 + 0.04), 1/2, 0.2 / (0.2 + 0.8)
        tensor([[0.9412, 0.5000, 0.2000]], dtype=torch.float64)
    """
    if isinstance(consistency, torch.Tensor):
        consistency = consistency.to(torch.float64).view(-1, *([1] * (delta.dim() - 1)))
    ratio = torch.as_tensor((1.0 - consistency) / consistency, dtype=torch.float64)
    return 1.0 / (1.0 + ratio.pow(delta.to(torch.float64)))


def advice_policy(delta: torch.Tensor, consistency: float | torch.Tensor) -> torch.Tensor:
    """``[B, ..., A]`` the feedback policy: :func:`optimal_probability` normalised over the last axis.

    Where every action's probability is 0 (``C = 1`` and every action labelled wrong on balance)
    the labels rank no action above another, and the policy is uniform.

    Examples:
        >>> advice_policy(torch.tensor([[2, 0, -1, 0]]), 0.8)  # [0.9412, 0.5, 0.2, 0.5] / 2.1412
        tensor([[0.4396, 0.2335, 0.0934, 0.2335]], dtype=torch.float64)
    """
    probability = optimal_probability(delta, consistency)
    total = probability.sum(dim=-1, keepdim=True)
    return torch.where(total > 0, probability / total.clamp(min=torch.finfo(torch.float64).tiny),
                       1.0 / delta.shape[-1])


def optimal_actions(task: Task) -> torch.Tensor:
    """``[G + 1, S, A]`` bool, the simulated teacher's optimal actions from the task's exact distances
    ``V_g`` (:attr:`~legiq_torch.core.tasks.Task.distances`): row ``g < G`` the actions ``a`` whose next
    cell is one step nearer goal ``g`` (``V_g(next) = V_g(s) - 1``), row ``G`` those one step nearer the
    nearest goal (``min_g V_g``, the original algorithm's optimum: every goal rewards it alike). A goal's
    own cell, and cells from which the goal cannot be reached, have no optimal action.

    Examples:
        >>> from legiq_torch.core.tasks import parse_layout
        >>> optimal_actions(parse_layout("G.S\\n...\\n..G"))[:, 2].int()  # from the start: up, down, left, right
        tensor([[0, 0, 1, 0],
                [0, 1, 0, 0],
                [0, 1, 1, 0]], dtype=torch.int32)
    """
    distances = task.distances.to(torch.float64)  # [G, S]
    rows = torch.cat([distances, distances.amin(dim=0, keepdim=True)])  # [G + 1, S]
    after = rows[:, task.transitions()]  # [G + 1, S, A] V of each action's next cell
    here = rows[:, :, None]
    return (after == here - 1) & torch.isfinite(here) & (here > 0)


def advice_at(advice: torch.Tensor, row: torch.Tensor, cell: torch.Tensor) -> torch.Tensor:
    """``[B, A]`` ``advice[b, row_b, cell_b, :]`` of each run, of a ``[B, T, S, A]`` table (the advice, or
    the teacher's optimal actions), ``row`` ``[B]`` clamped to a row where ``-1``."""
    runs, rows, num_states, num_actions = advice.shape
    flat_row = (torch.arange(runs, device=advice.device) * rows + row.clamp(min=0)) * num_states + cell
    return advice.view(-1, num_actions).index_select(0, flat_row)


def record_advice(advice: torch.Tensor, row: torch.Tensor, cell: torch.Tensor, action: torch.Tensor,
                  right: torch.Tensor, given: torch.Tensor) -> None:
    """Adds the labels of one batched step to ``advice`` ``[B, T, S, A]`` in place:
    ``delta[b, row_b, cell_b, action_b] += 1`` where ``right`` ``[B]``, ``-= 1`` where not,
    for the runs ``given`` ``[B]`` bool that got a label (their ``row`` ``[B]`` ``>= 0``)."""
    runs, rows, num_states, num_actions = advice.shape
    flat = ((torch.arange(runs, device=advice.device) * rows + row.clamp(min=0)) * num_states + cell) * num_actions
    label = torch.where(right, 1, -1) * given
    advice.view(-1).index_add_(0, flat + action, label.to(advice.dtype))


def teacher_labels(optimal: torch.Tensor, correct_uniform: torch.Tensor,
                   consistency: float | torch.Tensor) -> torch.Tensor:
    """``[B]`` bool, the simulated teacher's labels ("right") of the actions taken: whether each is
    optimal (``optimal`` ``[B]`` bool, from :func:`optimal_actions`), flipped where the label is
    wrong, ``correct_uniform >= C`` (``correct_uniform`` ``[B]`` in ``[0, 1)``, ``C`` a float or ``[B]``)."""
    return optimal ^ (correct_uniform >= consistency)
