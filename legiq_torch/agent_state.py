"""The agents' tables as batched tensors, and the rules that update them.

One :class:`AgentState` holds ``B`` independent learning runs. The update
functions implement DESIGN.md sections 2 and 3 over the whole batch at once,
masked by ``active`` (runs that have finished their episodes stay frozen);
none synchronises with the host except :func:`relax_distances`, which iterates
to a fixed point.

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
    known_at_start: torch.Tensor  # [B] int64 goals known when the current episode began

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
            known_at_start=zeros.clone(),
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
    """Precomputed row offsets into the flattened tables of a batch.

    Attributes:
        cell_rows: ``[B]`` ``b * S``, rows of ``[B * S, ...]`` views.
        goal_rows: ``[B]`` ``b * G``, rows of ``distances.view(-1, S)``.
        q_rows: ``[B, Gq]`` ``(b * Gq + g) * S``, first row of each table in ``q.view(-1, A)``.
    """

    cell_rows: torch.Tensor
    goal_rows: torch.Tensor
    q_rows: torch.Tensor

    @classmethod
    def build(cls, state: AgentState) -> "BatchIndex":
        batch, num_tables, num_states, _ = state.q.shape
        runs = torch.arange(batch, device=state.q.device)
        tables = torch.arange(num_tables, device=state.q.device)
        return cls(
            cell_rows=runs * num_states,
            goal_rows=runs * state.known.shape[1],
            q_rows=(runs[:, None] * num_tables + tables) * num_states,
        )


def choose_targets(state: AgentState, goal_keys: torch.Tensor, starting: torch.Tensor, pick_target: bool) -> None:
    """At an episode's first step (``starting`` [B]), notes the goals known and,
    with ``pick_target``, makes the target the known goal with the largest key
    (uniform among the known goals), or -1 while none is known."""
    if pick_target:
        pick = torch.where(state.known, goal_keys, -1).argmax(dim=1)
        pick = torch.where(state.known.any(dim=1), pick, -1)
        state.target = torch.where(starting, pick, state.target)
    state.known_at_start = torch.where(starting, state.known.sum(dim=1), state.known_at_start)


def update_q_tables(
    state: AgentState,
    action: torch.Tensor,
    next_cell: torch.Tensor,
    goal_id: torch.Tensor,
    active: torch.Tensor,
    alpha: float,
    gamma: float,
    index: BatchIndex,
) -> None:
    """The Q-learning update of every table at ``(cell, action)``.

    With ``Gq = G`` tables, table ``g`` is rewarded for entering goal ``g``;
    with one table, for entering any goal. Entering any goal terminates.
    """
    rows = index.q_rows
    num_tables = state.q.shape[1]
    flat = state.q.view(-1)
    entered = goal_id >= 0
    if num_tables > 1:
        hit = goal_id[:, None] == torch.arange(num_tables, device=goal_id.device)  # [B, G]
    else:
        hit = entered[:, None]  # [B, 1]
    reward = hit.to(state.q.dtype) * GOAL_REWARD
    next_best = state.q.view(-1, NUM_ACTIONS)[rows + next_cell[:, None]].amax(dim=-1)  # [B, Gq]
    next_best = torch.where(entered[:, None], 0.0, next_best)
    at = (rows + state.cell[:, None]) * NUM_ACTIONS + action[:, None]  # [B, Gq]
    current = flat[at]
    updated = current + alpha * (reward + gamma * next_best - current)
    flat[at] = torch.where(active[:, None], updated, current)


def record_feedback(
    state: AgentState, action: torch.Tensor, next_cell: torch.Tensor, active: torch.Tensor, index: BatchIndex
) -> None:
    """``F[cell, action] = next_cell``."""
    flat = state.feedback.view(-1)
    at = (index.cell_rows + state.cell) * NUM_ACTIONS + action
    flat[at] = torch.where(active, next_cell, flat[at])


def propagate_distances(
    state: AgentState,
    next_cell: torch.Tensor,
    goal_id: torch.Tensor,
    active: torch.Tensor,
    index: BatchIndex,
) -> None:
    """Forward then backward propagation of the optimal-steps table, and ``known``.

    The current cell first joins the episode's path (``visit_clock``). Forward: for each goal known before this step with ``D[g, cell]`` known
    and ``D[g, next]`` unknown, ``D[g, next] = D[g, cell] + 1``. Then, on
    entering goal ``g``, it becomes known and backward propagation runs over
    the episode's path (see the module's note).
    """
    path = state.visit_clock.view(-1)
    path_at = index.cell_rows + state.cell
    path[path_at] = torch.where(active, state.clock, path[path_at])
    goal_rows = index.goal_rows
    dist = state.distances
    here = dist.gather(2, state.cell[:, None, None].expand(-1, dist.shape[1], 1))  # [B, G, 1]
    there_index = next_cell[:, None, None].expand(-1, dist.shape[1], 1)
    there = dist.gather(2, there_index)
    grow = state.known[:, :, None] & torch.isfinite(here) & torch.isinf(there) & active[:, None, None]
    dist.scatter_(2, there_index, torch.where(grow, here + 1.0, there))

    entered = (goal_id >= 0) & active
    goal = goal_id.clamp(min=0)
    known_flat = state.known.view(-1)
    known_flat[goal_rows + goal] = known_flat[goal_rows + goal] | entered
    arrival = state.clock + 1  # the clock at which the agent stands on next_cell
    visited = state.visit_clock >= state.episode_start[:, None]  # [B, S] cells on this episode's path
    steps_left = torch.where(visited, (arrival[:, None] - state.visit_clock).to(dist.dtype), math.inf)
    steps_left.scatter_(1, next_cell[:, None], 0.0)
    rows = dist.view(-1, dist.shape[2])
    old = rows[goal_rows + goal]  # [B, S]
    rows[goal_rows + goal] = torch.where(entered[:, None], torch.minimum(old, steps_left), old)


def relax_distances(state: AgentState) -> None:
    """``D[g, s] = min(D[g, s], 1 + min_a D[g, F[s, a]])`` over the known
    transitions until nothing changes (the ``relaxed`` distances option)."""
    dist = state.distances  # [B, G, S]
    batch, num_goals, num_states = dist.shape
    seen = state.feedback >= 0  # [B, S, A]
    index = state.feedback.clamp(min=0).view(batch, 1, num_states * NUM_ACTIONS).expand(-1, num_goals, -1)
    while True:
        via = dist.gather(2, index).view(batch, num_goals, num_states, NUM_ACTIONS)
        via = torch.where(seen[:, None], via, math.inf).amin(dim=-1) + 1.0
        relaxed = torch.minimum(dist, via)
        if torch.equal(relaxed, dist):
            return
        dist.copy_(relaxed)


def advance_episode(
    state: AgentState,
    next_cell: torch.Tensor,
    done: torch.Tensor,
    active: torch.Tensor,
    start: torch.Tensor,
) -> None:
    """Moves every active run to ``next_cell`` and starts a new episode where ``done``."""
    tick = active.to(torch.int64)
    ended = done & active
    state.clock = state.clock + tick
    state.episode = state.episode + ended.to(torch.int64)
    state.step = torch.where(ended, 0, state.step + tick)
    state.episode_start = torch.where(ended, state.clock, state.episode_start)
    state.cell = torch.where(ended, start, torch.where(active, next_cell, state.cell))
