"""The rules that update the agents' tables, as functions of batched tensors.

The tables of ``B`` runs are ``q`` ``[B, Gq, S, A]``, ``feedback`` ``[B, S, A]``,
``distances`` ``[B, G, S]`` and ``known`` ``[B, G]``; they belong to a
:class:`~legiq_torch.agents.tabular_agent.TabularAgent` (as buffers) and every function here
writes them in place, like an optimiser's step, masked by ``active`` (runs that
have finished their episodes stay frozen). None synchronises with the host
except :func:`relax_distances`, which iterates to a fixed point, and backward
propagation on the CPU, which works on the runs that entered a goal only (a
compaction that costs nothing there; on other devices it is a masked update of
every run, with the same result).

Tables are read and written through flat ``take``/``put_`` with the offsets of
a :class:`BatchIndex`, computed once per batch.

**The episode's path.** Backward propagation needs the cells of the episode so
far. They are kept as ``visits[b, s]``: a *stamp* of the run's latest visit of
``s``, from any counter that grows by one per step within an episode, and
``first_stamp[b]``, the stamp of the episode's first step (visits older than it
belong to earlier episodes). The TorchRL path stamps with the episode step
``t`` (its ``episode_visits`` are reset to ``-1`` at every reset, so
``first_stamp = 0``); the fast loop stamps with the run's step clock, so it
never has to clear the table. Entering goal ``g`` from a cell stamped ``T - 1``
(so ``T`` on the goal cell) sets ``D[g, s] = min(D[g, s], T - tau_s)`` for every visited ``s``, and the
latest visit ``tau_s`` gives the smallest ``T - tau_s``, so this equals
replaying the path state by state, at ``O(S)`` cost per run instead of ``O(T)``.

:class:`AgentState` is the fast loop's view of one batch: the tables plus the
episode context and the grid's cell.

Examples:
    >>> state = AgentState.initial(batch=2, num_q_tables=2, num_states=9, num_goals=2, start=torch.tensor([1, 1]))
    >>> state.q.shape, state.distances.shape
    (torch.Size([2, 2, 9, 4]), torch.Size([2, 2, 9]))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from legiq_torch.core.tasks import NUM_ACTIONS


@dataclass
class AgentState:
    """The fast loop's state of ``B`` runs (all tensors share the leading batch axis).

    ``q``, ``feedback``, ``distances``, ``known``, ``episode`` and ``clock`` are
    the agent's (the learned tables and counters); the rest is the episode
    context that the TorchRL path keeps in the tensordict instead.
    """

    q: torch.Tensor  # [B, Gq, S, A] Q-tables: Gq = G per-goal tables (modified) or 1 (original)
    feedback: torch.Tensor  # [B, S, A] int64 next cell observed for (s, a); -1 unknown
    distances: torch.Tensor  # [B, G, S] optimal-steps estimates D[g, s]; inf unknown
    known: torch.Tensor  # [B, G] bool, goals visited so far
    target: torch.Tensor  # [B] int64 the episode's target goal; -1 none
    cell: torch.Tensor  # [B] int64 the current cell
    step: torch.Tensor  # [B] int64 steps taken in the current episode (t)
    episode: torch.Tensor  # [B] int64 index of the current episode (episodes completed)
    clock: torch.Tensor  # [B] int64 steps learned from since learning began
    episode_start: torch.Tensor  # [B] int64 clock at the current episode's first step
    visit_clock: torch.Tensor  # [B, S] int64 clock of the latest visit of each cell; -1 never

    @classmethod
    def initial(
        cls,
        batch: int,
        num_q_tables: int,
        num_states: int,
        num_goals: int,
        start: torch.Tensor,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
    ) -> "AgentState":
        """Fresh agents: zero Q, nothing known, at ``start`` ([B] cells)."""
        long = dict(dtype=torch.int64, device=device)
        zeros = torch.zeros(batch, **long)
        return cls(
            q=torch.zeros(batch, num_q_tables, num_states, NUM_ACTIONS, dtype=dtype, device=device),
            feedback=torch.full((batch, num_states, NUM_ACTIONS), -1, **long),
            distances=torch.full((batch, num_goals, num_states), math.inf, dtype=dtype, device=device),
            known=torch.zeros(batch, num_goals, dtype=torch.bool, device=device),
            target=torch.full((batch,), -1, **long),
            cell=start.to(device=device, dtype=torch.int64).clone(),
            step=zeros.clone(),
            episode=zeros.clone(),
            clock=zeros.clone(),
            episode_start=zeros.clone(),
            visit_clock=torch.full((batch, num_states), -1, **long),
        )

    @property
    def batch_size(self) -> int:
        return self.q.shape[0]


# The AgentState fields each algorithm needs per run. Plain Q-learning (the original) keeps its
# Q-table, the cell it is in, the episode's step (its step limit) and the episode (its epsilon);
# the modified adds the per-goal Q-tables, F, D, the known goals, the target and the clocks that
# date the episode's visits for backward propagation. The rest of a batch's state is the
# harness's, shared by both (the original carries F, D and the clocks for the metrics only).
NEEDED_FIELDS = {
    "original": ("q", "cell", "step", "episode"),
    "modified": ("q", "feedback", "distances", "known", "target", "cell", "step", "episode", "clock",
                 "episode_start", "visit_clock"),
}


def needed_state_bytes(algorithm: str, num_states: int, num_goals: int,
                       dtype: torch.dtype | str = torch.float32) -> int:
    """The bytes per run of the tables and counters ``algorithm`` needs (:data:`NEEDED_FIELDS`),
    with the shapes and dtypes of :meth:`AgentState.initial` (tables in ``dtype``, or its name
    as a results document records it, ``"float32"``): the memory
    the paper's "much more memory intensive than a regular Q-learning algorithm" compares.

    Examples:
        >>> needed_state_bytes("original", 9, 2)  # Q 9 x 4 float32 and 3 int64 counters
        168
        >>> needed_state_bytes("modified", 9, 2)  # + Q 2 x 9 x 4, F 9 x 4 int64, D 2 x 9, ...
        770
    """
    if algorithm not in NEEDED_FIELDS:
        raise ValueError(f"algorithm: expected one of {', '.join(NEEDED_FIELDS)}, got {algorithm!r}")
    tables = num_goals if algorithm == "modified" else 1
    dtype = getattr(torch, dtype) if isinstance(dtype, str) else dtype
    state = AgentState.initial(1, tables, num_states, num_goals, torch.zeros(1, dtype=torch.int64), dtype)
    return sum(getattr(state, name).nbytes for name in NEEDED_FIELDS[algorithm])


@dataclass(frozen=True)
class BatchIndex:
    """Precomputed offsets into the flattened tables of a batch.

    Attributes:
        cell_rows: ``[B]`` ``b * S``: row of cell 0 of run ``b`` in ``[B * S, ...]`` views.
        goal_rows: ``[B]`` ``b * G``: row of goal 0 of run ``b`` in ``distances.view(-1, S)``.
        goal_cells: ``[B, G]`` ``(b * G + g) * S``: offset of ``D[b, g, 0]`` in the flat D.
        q_rows: ``[B, Gq]`` ``(b * Gq + g) * S``: row of ``Q[b, g, 0]`` in ``q.view(-1, A)``.
        goal_range: ``[G]`` ``0 .. G-1``.
        compact: backward propagation works on the runs that entered a goal only (CPU).
    """

    cell_rows: torch.Tensor
    goal_rows: torch.Tensor
    goal_cells: torch.Tensor
    q_rows: torch.Tensor
    goal_range: torch.Tensor
    compact: bool

    @classmethod
    def build(
        cls, batch: int, num_q_tables: int, num_states: int, num_goals: int, device: torch.device | str = "cpu"
    ) -> "BatchIndex":
        """The offsets of a batch of ``batch`` runs with tables of these sizes."""
        device = torch.device(device)
        runs = torch.arange(batch, device=device)
        goals = torch.arange(num_goals, device=device)
        return cls(
            cell_rows=runs * num_states,
            goal_rows=runs * num_goals,
            goal_cells=(runs[:, None] * num_goals + goals) * num_states,
            q_rows=(runs[:, None] * num_q_tables + torch.arange(num_q_tables, device=device)) * num_states,
            goal_range=goals,
            compact=device.type == "cpu",
        )


def choose_targets(
    target: torch.Tensor, known: torch.Tensor, goal_keys: torch.Tensor, starting: torch.Tensor
) -> torch.Tensor:
    """``[B]`` the episode's target goal: at an episode's first step (``starting``
    ``[B]``) the known goal with the largest key (uniform among the known goals),
    or ``-1`` while none is known; elsewhere ``target`` unchanged."""
    pick = torch.where(known, goal_keys, -1).argmax(dim=1)
    pick = torch.where(known.any(dim=1), pick, -1)
    return torch.where(starting, pick, target)


def update_q_tables(
    q: torch.Tensor,
    cell: torch.Tensor,
    action: torch.Tensor,
    next_cell: torch.Tensor,
    reward: torch.Tensor,
    terminated: torch.Tensor,
    active: torch.Tensor,
    alpha: float,
    gamma: float,
    index: BatchIndex,
) -> None:
    """The Q-learning update of every table at ``(cell, action)``, in place.

    ``reward`` is ``[B, Gq]``: table ``g``'s reward (per-goal tables: the goal's
    own reward; the single table: the reward of any goal). Entering any goal
    (``terminated`` ``[B]``) ends the episode, so no table bootstraps there.
    """
    num_actions = q.shape[-1]
    next_rows = index.q_rows + next_cell[:, None]  # [B, Gq]
    next_best = q.view(-1, num_actions).index_select(0, next_rows.flatten()).amax(dim=1).view_as(next_rows)
    next_best = next_best.masked_fill(terminated[:, None], 0.0)
    at = (index.q_rows + cell[:, None]) * num_actions + action[:, None]  # [B, Gq] flat offsets
    current = q.take(at)
    updated = current + alpha * (reward.to(q.dtype) + gamma * next_best - current)
    q.put_(at, torch.where(active[:, None], updated, current))


def record_feedback(
    feedback: torch.Tensor,
    cell: torch.Tensor,
    action: torch.Tensor,
    next_cell: torch.Tensor,
    active: torch.Tensor,
    index: BatchIndex,
) -> torch.Tensor:
    """``F[cell, action] = next_cell`` in place; returns ``[B]`` bool, where the transition is new."""
    at = (index.cell_rows + cell) * NUM_ACTIONS + action
    old = feedback.take(at)
    feedback.put_(at, torch.where(active, next_cell, old))
    return (old < 0) & active


def mark_visit(visits: torch.Tensor, cell: torch.Tensor, stamp: torch.Tensor, active: torch.Tensor | None = None) -> None:
    """``visits[b, cell[b]] = stamp[b]`` in place (for the ``active`` runs only, when
    given): the episode's path ``[B, S]``, see the module's note."""
    at = cell[:, None]
    if active is not None:
        stamp = torch.where(active, stamp, visits.gather(1, at).squeeze(1))
    visits.scatter_(1, at, stamp[:, None])


def propagate_distances(
    distances: torch.Tensor,
    known: torch.Tensor,
    cell: torch.Tensor,
    next_cell: torch.Tensor,
    goal_hit: torch.Tensor,
    entered: torch.Tensor,
    active: torch.Tensor,
    visits: torch.Tensor,
    stamp: torch.Tensor,
    first_stamp: torch.Tensor,
    index: BatchIndex,
    forward: bool = True,
) -> None:
    """Forward then backward propagation of the optimal-steps table, and ``known``, in place.

    Forward (with ``forward``): for each goal known before this step with
    ``D[g, cell]`` known and ``D[g, next]`` unknown, ``D[g, next] = D[g, cell] + 1``.
    Then a goal entered (``goal_hit`` ``[B, G]``) becomes known and backward
    propagation runs over the episode's path: ``visits`` ``[B, S]`` (the current
    cell marked with this step's ``stamp`` ``[B]``; the goal cell's is one more)
    and ``first_stamp`` ``[B]``, that of the episode's first step (the module's note).
    """
    if forward:
        here_at = index.goal_cells + cell[:, None]  # [B, G]
        there_at = index.goal_cells + next_cell[:, None]
        here = distances.take(here_at)
        there = distances.take(there_at)
        grow = known & torch.isfinite(here) & torch.isinf(there) & active[:, None]
        distances.put_(there_at, torch.where(grow, here + 1.0, there))
    arrived = entered & active
    known |= goal_hit & arrived[:, None]
    path = (visits, stamp, first_stamp)
    if index.compact:
        runs = arrived.nonzero().squeeze(1)
        if runs.numel():
            _propagate_backward(distances, next_cell, goal_hit, path, runs, None, index)
    else:
        everyone = torch.arange(arrived.shape[0], device=arrived.device)
        _propagate_backward(distances, next_cell, goal_hit, path, everyone, arrived, index)


def _propagate_backward(
    distances: torch.Tensor,
    next_cell: torch.Tensor,
    goal_hit: torch.Tensor,
    path: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    runs: torch.Tensor,
    arrived: torch.Tensor | None,
    index: BatchIndex,
) -> None:
    """``D[g, s] = min(D[g, s], T - tau)`` along the path, for the ``[n]`` ``runs``
    (only those where ``arrived`` when it is given)."""
    visits, stamp, first_stamp = path
    visit = visits.index_select(0, runs)  # [n, S]
    arrival = stamp.index_select(0, runs) + 1  # the stamp on the goal cell
    on_path = visit >= first_stamp.index_select(0, runs)[:, None]
    steps_left = torch.where(on_path, (arrival[:, None] - visit).to(distances.dtype), math.inf)
    steps_left.scatter_(1, next_cell.index_select(0, runs)[:, None], 0.0)
    goal = goal_hit.index_select(0, runs).to(torch.int64).argmax(dim=1)
    rows = distances.view(-1, distances.shape[2])
    row_at = index.goal_rows.index_select(0, runs) + goal
    old = rows.index_select(0, row_at)
    new = torch.minimum(old, steps_left)
    if arrived is not None:
        new = torch.where(arrived[:, None], new, old)
    rows.index_copy_(0, row_at, new)


def relax_distances(distances: torch.Tensor, feedback: torch.Tensor, changed: torch.Tensor, index: BatchIndex) -> None:
    """``D[g, s] = min(D[g, s], 1 + min_a D[g, F[s, a]])`` over the known
    transitions until nothing changes (the ``relaxed`` distances option), in place.

    Only the runs whose tables ``changed`` (``[B]`` bool: a new transition in
    ``F`` or a backward propagation) can have left the fixed point of their
    previous step, so only those are relaxed (compacted on the CPU, masked
    elsewhere).
    """
    if index.compact:
        runs = changed.nonzero().squeeze(1)
        if not runs.numel():
            return
        dist = distances.index_select(0, runs)  # [n, G, S]
        seen_feedback = feedback.index_select(0, runs)
    else:
        dist, seen_feedback = distances.clone(), feedback
    count, num_goals, num_states = dist.shape
    seen = (seen_feedback >= 0)[:, None]  # [n, 1, S, A]
    via_index = seen_feedback.clamp(min=0).view(count, 1, -1).expand(-1, num_goals, -1)
    while True:
        via = dist.gather(2, via_index).view(count, num_goals, num_states, NUM_ACTIONS)
        relaxed = torch.minimum(dist, torch.where(seen, via, math.inf).amin(dim=-1) + 1.0)
        if torch.equal(relaxed, dist):
            break
        dist = relaxed
    if index.compact:
        distances.index_copy_(0, runs, dist)
    else:
        distances.copy_(torch.where(changed[:, None, None], dist, distances))
