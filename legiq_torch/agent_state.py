"""The agents' tables as batched tensors, and the rules that update them.

One :class:`AgentState` holds ``B`` independent learning runs. The update
functions implement DESIGN.md sections 2 and 3 over the whole batch at once,
masked by ``active`` (runs that have finished their episodes stay frozen);
none synchronises with the host except :func:`relax_distances`, which iterates
to a fixed point, and backward propagation on the CPU, which works on the runs
that entered a goal only (a compaction that costs nothing there; on other
devices it is a masked update of every run, with the same result).

Tables are read and written through flat ``take``/``put_`` with the offsets of
a :class:`BatchIndex`, computed once per batch.

The episode's path, needed for backward propagation, is kept as
``visit_clock[b, s]``: the run's step clock at its latest visit of ``s`` in
the episode. Entering goal ``g`` at episode step ``T`` sets
``D[g, s] = min(D[g, s], T - tau)`` for every visited ``s``, and the latest
visit ``tau`` gives the smallest ``T - tau``, so this equals replaying the
path state by state, at ``O(S)`` cost per run instead of ``O(T)``.

Examples:
    >>> state = AgentState.initial(batch=2, num_q_tables=2, num_states=9, num_goals=2, start=torch.tensor([1, 1]))
    >>> state.q.shape, state.distances.shape
    (torch.Size([2, 2, 9, 4]), torch.Size([2, 2, 9]))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
from tensordict import TensorDict

from .kernels import GOAL_REWARD
from .tasks import NUM_ACTIONS


@dataclass
class AgentState:
    """The learning state of ``B`` runs (all tensors share the leading batch axis)."""

    q: torch.Tensor  # [B, Gq, S, A] Q-tables: Gq = G per-goal tables (modified) or 1 (original)
    feedback: torch.Tensor  # [B, S, A] int64 next cell observed for (s, a); -1 unknown
    distances: torch.Tensor  # [B, G, S] optimal-steps estimates D[g, s]; inf unknown
    known: torch.Tensor  # [B, G] bool, goals visited so far
    target: torch.Tensor  # [B] int64 the episode's target goal; -1 none
    cell: torch.Tensor  # [B] int64 the current cell
    step: torch.Tensor  # [B] int64 steps taken in the current episode (t)
    episode: torch.Tensor  # [B] int64 index of the current episode (episodes completed)
    clock: torch.Tensor  # [B] int64 steps taken since learning began (k)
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

    def to_tensordict(self) -> TensorDict:
        """The state as a ``TensorDict`` with ``batch_size=[B]`` (for saving)."""
        return TensorDict({f.name: getattr(self, f.name) for f in fields(self)}, batch_size=[self.batch_size])

    @classmethod
    def from_tensordict(cls, td: TensorDict) -> "AgentState":
        """Inverse of :meth:`to_tensordict`."""
        return cls(**{f.name: td.get(f.name).clone() for f in fields(cls)})

    def save(self, path) -> None:
        """Saves the state to ``path`` (a ``torch.save`` file)."""
        torch.save(self.to_tensordict().to_dict(), path)

    @classmethod
    def load(cls, path, device: torch.device | str = "cpu") -> "AgentState":
        """Loads a state written by :meth:`save`."""
        data = torch.load(path, map_location=device, weights_only=True)
        return cls(**{f.name: data[f.name] for f in fields(cls)})


@dataclass(frozen=True)
class BatchIndex:
    """Precomputed offsets into the flattened tables of a batch.

    Attributes:
        cell_rows: ``[B]`` ``b * S``: row of cell 0 of run ``b`` in ``[B * S, ...]`` views.
        goal_rows: ``[B]`` ``b * G``: row of goal 0 of run ``b`` in ``distances.view(-1, S)``.
        goal_cells: ``[B, G]`` ``(b * G + g) * S``: offset of ``D[b, g, 0]`` in the flat D.
        q_rows: ``[B, Gq]`` ``(b * Gq + g) * S``: row of ``Q[b, g, 0]`` in ``q.view(-1, A)``.
        start_cells: ``[B, G]`` flat offset of ``D[b, g, start_b]`` (``goal_cells + start``).
        goal_range: ``[G]`` ``0 .. G-1``.
        compact: backward propagation works on the runs that entered a goal only (CPU).
    """

    cell_rows: torch.Tensor
    goal_rows: torch.Tensor
    goal_cells: torch.Tensor
    q_rows: torch.Tensor
    start_cells: torch.Tensor
    goal_range: torch.Tensor
    compact: bool

    @classmethod
    def build(cls, state: AgentState, start: torch.Tensor | None = None) -> "BatchIndex":
        """The offsets of ``state``'s batch; ``start`` ``[B]`` defaults to the current cells."""
        batch, num_tables, num_states, _ = state.q.shape
        num_goals = state.known.shape[1]
        device = state.q.device
        runs = torch.arange(batch, device=device)
        goals = torch.arange(num_goals, device=device)
        goal_cells = (runs[:, None] * num_goals + goals) * num_states
        start = state.cell if start is None else start.to(device)
        return cls(
            cell_rows=runs * num_states,
            goal_rows=runs * num_goals,
            goal_cells=goal_cells,
            q_rows=(runs[:, None] * num_tables + torch.arange(num_tables, device=device)) * num_states,
            start_cells=goal_cells + start[:, None],
            goal_range=goals,
            compact=device.type == "cpu",
        )


def choose_targets(state: AgentState, goal_keys: torch.Tensor, starting: torch.Tensor, num_known: torch.Tensor) -> None:
    """At an episode's first step (``starting`` [B]) the target becomes the
    known goal with the largest key (uniform among the known goals), or -1
    while none is known."""
    pick = torch.where(state.known, goal_keys, -1).argmax(dim=1)
    pick = torch.where(starting & (num_known > 0), pick, -1)
    state.target = torch.where(starting, pick, state.target)


def update_q_tables(
    state: AgentState,
    action: torch.Tensor,
    next_cell: torch.Tensor,
    hit: torch.Tensor,
    entered: torch.Tensor,
    active: torch.Tensor,
    alpha: float,
    gamma: float,
    index: BatchIndex,
) -> None:
    """The Q-learning update of every table at ``(cell, action)``.

    ``hit`` is ``[B, Gq]``: table ``g`` is rewarded (``+10``) where it is set
    (goal ``g`` entered, per-goal tables; any goal, the single table).
    Entering any goal (``entered`` [B]) terminates.
    """
    num_actions = state.q.shape[-1]
    next_rows = index.q_rows + next_cell[:, None]  # [B, Gq]
    next_best = state.q.view(-1, num_actions).index_select(0, next_rows.flatten()).amax(dim=1).view_as(next_rows)
    next_best = next_best.masked_fill(entered[:, None], 0.0)
    at = (index.q_rows + state.cell[:, None]) * num_actions + action[:, None]  # [B, Gq] flat offsets
    current = state.q.take(at)
    reward = torch.where(hit, GOAL_REWARD, 0.0)
    updated = current + alpha * (reward + gamma * next_best - current)
    state.q.put_(at, torch.where(active[:, None], updated, current))


def record_feedback(
    state: AgentState, action: torch.Tensor, next_cell: torch.Tensor, active: torch.Tensor, index: BatchIndex
) -> torch.Tensor:
    """``F[cell, action] = next_cell``; returns ``[B]`` bool, where the transition is new."""
    at = (index.cell_rows + state.cell) * NUM_ACTIONS + action
    old = state.feedback.take(at)
    state.feedback.put_(at, torch.where(active, next_cell, old))
    return (old < 0) & active


def propagate_distances(
    state: AgentState,
    next_cell: torch.Tensor,
    goal_hit: torch.Tensor,
    entered: torch.Tensor,
    active: torch.Tensor,
    index: BatchIndex,
    forward: bool = True,
) -> None:
    """Forward then backward propagation of the optimal-steps table, and ``known``.

    The current cell joins the episode's path (``visit_clock``). Forward (with
    ``forward``): for each goal known before this step with ``D[g, cell]``
    known and ``D[g, next]`` unknown, ``D[g, next] = D[g, cell] + 1``. Then a
    goal entered (``goal_hit`` ``[B, G]``) becomes known and backward
    propagation runs over the episode's path (see the module's note).
    """
    path_at = index.cell_rows + state.cell
    state.visit_clock.put_(path_at, torch.where(active, state.clock, state.visit_clock.take(path_at)))
    if forward:
        here_at = index.goal_cells + state.cell[:, None]  # [B, G]
        there_at = index.goal_cells + next_cell[:, None]
        here = state.distances.take(here_at)
        there = state.distances.take(there_at)
        grow = state.known & torch.isfinite(here) & torch.isinf(there) & active[:, None]
        state.distances.put_(there_at, torch.where(grow, here + 1.0, there))
    arrived = entered & active
    state.known |= goal_hit & arrived[:, None]
    if index.compact:
        runs = arrived.nonzero().squeeze(1)
        if runs.numel():
            _propagate_backward(state, next_cell, goal_hit, runs, None, index)
    else:
        _propagate_backward(state, next_cell, goal_hit, torch.arange(arrived.shape[0], device=arrived.device), arrived, index)


def _propagate_backward(
    state: AgentState,
    next_cell: torch.Tensor,
    goal_hit: torch.Tensor,
    runs: torch.Tensor,
    arrived: torch.Tensor | None,
    index: BatchIndex,
) -> None:
    """``D[g, s] = min(D[g, s], T - tau)`` along the path, for the ``[n]`` ``runs``
    (only those where ``arrived`` when it is given)."""
    visit = state.visit_clock.index_select(0, runs)  # [n, S]
    arrival = state.clock.index_select(0, runs) + 1  # the clock on the goal cell
    on_path = visit >= state.episode_start.index_select(0, runs)[:, None]
    steps_left = torch.where(on_path, (arrival[:, None] - visit).to(state.distances.dtype), math.inf)
    steps_left.scatter_(1, next_cell.index_select(0, runs)[:, None], 0.0)
    goal = goal_hit.index_select(0, runs).to(torch.int64).argmax(dim=1)
    rows = state.distances.view(-1, state.distances.shape[2])
    row_at = index.goal_rows.index_select(0, runs) + goal
    old = rows.index_select(0, row_at)
    new = torch.minimum(old, steps_left)
    if arrived is not None:
        new = torch.where(arrived[:, None], new, old)
    rows.index_copy_(0, row_at, new)


def relax_distances(state: AgentState, changed: torch.Tensor, index: BatchIndex) -> None:
    """``D[g, s] = min(D[g, s], 1 + min_a D[g, F[s, a]])`` over the known
    transitions until nothing changes (the ``relaxed`` distances option).

    Only the runs whose tables ``changed`` (``[B]`` bool: a new transition in
    ``F`` or a backward propagation) can have left the fixed point of their
    previous step, so only those are relaxed (compacted on the CPU, masked
    elsewhere).
    """
    if index.compact:
        runs = changed.nonzero().squeeze(1)
        if not runs.numel():
            return
        dist = state.distances.index_select(0, runs)  # [n, G, S]
        feedback = state.feedback.index_select(0, runs)
    else:
        dist, feedback = state.distances.clone(), state.feedback
    count, num_goals, num_states = dist.shape
    seen = (feedback >= 0)[:, None]  # [n, 1, S, A]
    via_index = feedback.clamp(min=0).view(count, 1, -1).expand(-1, num_goals, -1)
    while True:
        via = dist.gather(2, via_index).view(count, num_goals, num_states, NUM_ACTIONS)
        relaxed = torch.minimum(dist, torch.where(seen, via, math.inf).amin(dim=-1) + 1.0)
        if torch.equal(relaxed, dist):
            break
        dist = relaxed
    if index.compact:
        state.distances.index_copy_(0, runs, dist)
    else:
        state.distances.copy_(torch.where(changed[:, None, None], dist, state.distances))


def advance_episode(
    state: AgentState,
    next_cell: torch.Tensor,
    done: torch.Tensor,
    active: torch.Tensor,
    start: torch.Tensor,
) -> None:
    """Moves every active run to ``next_cell`` and starts a new episode where ``done``."""
    ended = done & active
    state.clock = state.clock + active
    state.episode = state.episode + ended
    state.step = torch.where(ended, 0, state.step + active)
    state.episode_start = torch.where(ended, state.clock, state.episode_start)
    state.cell = torch.where(ended, start, torch.where(active, next_cell, state.cell))
