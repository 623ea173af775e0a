"""The agents' step rule: one batched action choice and one batched learning
update, as functions of ``(params, tables, inputs)``.

This is the single implementation of both algorithms' step (docs/algorithms.md
sections 2 and 3); :func:`action_scores` is the choice before its last comparison,
which the policy shaping from human feedback (:mod:`legiq_torch.core.advised_choice`)
reshapes. The learners' fast loop calls :func:`choose_action` and :func:`learn` directly;
the TorchRL path calls the same pieces, one per policy module
(:mod:`legiq_torch.agents.policy_modules`), and :func:`learn` from
:class:`~legiq_torch.agents.update.TabularUpdate`. In the style of gymnax, the static
:class:`StepParams` live apart from the :class:`Tables` the agent learns, and
the per-episode :class:`EpisodeContext` is an input and an output; whoever owns
the loop keeps it (the fast loop in tensors, TorchRL in the tensordict).

The tables are written in place, like an optimiser's step, so that a step
costs no copy of them.

Shapes: ``B`` runs, ``A`` actions, ``G`` goals, ``Gq`` Q-tables, ``S`` cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch

from legiq_torch.core.tables import (
    BatchIndex,
    choose_targets,
    propagate_distances,
    record_feedback,
    relax_distances,
    update_q_tables,
)
from legiq_torch.core.scores import (
    ShapingOptions,
    exploit_scores,
    explore_or_exploit,
    explore_scores,
    legibility_inputs,
    q_values,
    uniform_explore_scores,
)
from legiq_torch.core.random_streams import Draws


@dataclass(frozen=True)
class StepParams:
    """What the step rule reads besides the tables; fixed for a batch.

    Attributes:
        modified: the legibility-shaped algorithm (else the original).
        alpha: learning rate.
        gamma: discount factor.
        relaxed: the ``distances="relaxed"`` option (exact distances on the seen graph).
        episodes: episodes per learning run; runs that have completed them are frozen.
        options: the shaping options (scalars, or ``[B]`` tensors per run).
        index: the batch's flat-table offsets.
        epsilon: ``[V, E + 1]`` float64 exploration rate per schedule and episode.
        epsilon_rows: ``[B]`` flat offset of each run's schedule in ``epsilon``.
        log_prior: ``[G + 1]`` ``log P(E)`` for ``0 .. G`` known goals.
    """

    modified: bool
    alpha: float
    gamma: float
    relaxed: bool
    episodes: int
    options: ShapingOptions
    index: BatchIndex
    epsilon: torch.Tensor
    epsilon_rows: torch.Tensor
    log_prior: torch.Tensor


class Tables(NamedTuple):
    """What the agent learns (written in place by :func:`learn`)."""

    q: torch.Tensor  # [B, Gq, S, A]
    feedback: torch.Tensor  # [B, S, A] int64, -1 unknown
    distances: torch.Tensor  # [B, G, S], inf unknown
    known: torch.Tensor  # [B, G] bool
    episode: torch.Tensor  # [B] int64 episodes completed
    clock: torch.Tensor  # [B] int64 steps learned from


class EpisodeContext(NamedTuple):
    """What the action choice remembers within an episode."""

    target: torch.Tensor  # [B] int64 the episode's target goal E, -1 none
    known: torch.Tensor  # [B, G] bool goals known at the episode's first step
    start: torch.Tensor  # [B] int64 the episode's first cell S'


class Decision(NamedTuple):
    """One batched action choice."""

    action: torch.Tensor  # [B] int64
    explore: torch.Tensor  # [B] bool
    active: torch.Tensor  # [B] bool, runs still learning
    num_known: torch.Tensor  # [B] goals known at the episode's start


def active_runs(params: StepParams, tables: Tables) -> torch.Tensor:
    """``[B]`` bool: the runs that have not completed their episodes."""
    return tables.episode < params.episodes


def begin_step(
    params: StepParams,
    tables: Tables,
    context: EpisodeContext,
    cell: torch.Tensor,
    step: torch.Tensor,
    goal_keys: torch.Tensor,
    active: torch.Tensor,
) -> EpisodeContext:
    """The context of the step: at an active run's first step (``step == 0``)
    the episode starts from ``cell``, with the goals known now and (modified
    algorithm) a target drawn among them by ``goal_keys`` ``[B, G]``."""
    starting = (step == 0) & active
    target = choose_targets(context.target, tables.known, goal_keys, starting) if params.modified else context.target
    if context.known is tables.known:
        # The fast loop learns after every step, so the goals known at an episode's
        # start are the tables' own throughout it, and its starts are fixed cells.
        return EpisodeContext(target, context.known, context.start)
    known = torch.where(starting[:, None], tables.known, context.known)
    return EpisodeContext(target, known, torch.where(starting, cell, context.start))


def epsilon_now(params: StepParams, tables: Tables) -> torch.Tensor:
    """``[B]`` float64 ``epsilon_e``, the exploration rate of each run's episode ``e``."""
    return params.epsilon.take(params.epsilon_rows + tables.episode)


def exploring(params: StepParams, tables: Tables, explore_uniform: torch.Tensor) -> torch.Tensor:
    """``[B]`` bool: the step explores, ``u < epsilon_e`` for the run's episode ``e``."""
    return explore_uniform < epsilon_now(params, tables)


class ActionScores(NamedTuple):
    """What one batched action choice compares: the explore draw and the two scores."""

    explore: torch.Tensor  # [B] bool, the step explores (u < epsilon_e)
    explore_score: torch.Tensor  # [B, A]
    exploit_score: torch.Tensor  # [B, A]
    active: torch.Tensor  # [B] bool, runs still learning
    num_known: torch.Tensor  # [B] goals known at the episode's start


def action_scores(
    params: StepParams,
    tables: Tables,
    context: EpisodeContext,
    cell: torch.Tensor,
    step: torch.Tensor,
    draws: Draws,
) -> tuple[EpisodeContext, ActionScores]:
    """The scores of every run's action choice at ``cell`` ``[B]``, episode step ``step`` ``[B]``.

    The composition of the policy modules, in their order: the episode context
    and the explore draw, ``Q[E, cell]``, the legibility features, the shaped
    exploit and the explore scores of option ``explore_rule`` (modified) or greedy
    and uniform scores (original).
    """
    active = active_runs(params, tables)
    context = begin_step(params, tables, context, cell, step, draws.goal_keys, active)
    explore = exploring(params, tables, draws.explore_uniform)
    action_value = q_values(tables.q, cell, context.target, params.index)
    num_known = context.known.sum(dim=1)
    if params.modified:
        log_prior = params.log_prior.index_select(0, num_known)
        inputs = legibility_inputs(
            tables.feedback, tables.distances, context.known, context.target, cell, step, context.start,
            log_prior, params.options.normalize, params.index, params.options.legibility_score,
        )
        exploit = exploit_scores(action_value, inputs, num_known, log_prior, params.options)
        explore_score = explore_scores(inputs, context.target >= 0, params.options.explore_rule)
    else:
        exploit, explore_score = action_value, uniform_explore_scores(action_value)
    return context, ActionScores(explore, explore_score, exploit, active, num_known)


def choose_action(
    params: StepParams,
    tables: Tables,
    context: EpisodeContext,
    cell: torch.Tensor,
    step: torch.Tensor,
    draws: Draws,
) -> tuple[EpisodeContext, Decision]:
    """The action of every run at ``cell`` ``[B]``, episode step ``step`` ``[B]``:
    the :func:`action_scores` and the epsilon choice between them."""
    context, scores = action_scores(params, tables, context, cell, step, draws)
    action = explore_or_exploit(scores.explore, scores.explore_score, scores.exploit_score, draws.action_keys)
    return context, Decision(action, scores.explore, scores.active, scores.num_known)


def learn(
    params: StepParams,
    tables: Tables,
    cell: torch.Tensor,
    action: torch.Tensor,
    next_cell: torch.Tensor,
    goal_id: torch.Tensor,
    table_reward: torch.Tensor,
    terminated: torch.Tensor,
    done: torch.Tensor,
    path: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    active: torch.Tensor | None = None,
    model: bool = True,
) -> torch.Tensor:
    """Applies one batched transition ``(cell, action) -> next_cell`` to the tables.

    Args:
        goal_id: ``[B]`` the goal entered, ``-1`` none.
        table_reward: ``[B, Gq]`` each Q-table's reward: each goal's own
            (:func:`~legiq_torch.core.grid.goal_rewards`, the env's ``goal_reward``)
            for the modified algorithm's per-goal tables, the task's
            (:func:`~legiq_torch.core.grid.goal_reward`, the env's ``reward``) for the
            original's single table.
        terminated: ``[B]`` bool, a goal was entered (no bootstrap).
        done: ``[B]`` bool, the episode ended (terminated or truncated).
        path: ``(visits [B, S], stamp [B], first_stamp [B])``, the episode's
            path with the current cell marked with this step's ``stamp`` (see
            :mod:`legiq_torch.core.tables`).
        active: ``[B]`` the runs still learning, when the caller has them
            (:func:`active_runs`).
        model: also track the agent's model of the grid (``F``, ``D``, the known goals). The modified
            algorithm learns from it; the original learns from ``Q`` alone, and its fast loop leaves
            the model out where no records or tally read it.

    Returns:
        ``[B]`` bool, the runs whose episode ended at this step (and that learned from it).
    """
    if not model and params.modified:
        raise ValueError("model: the modified algorithm learns from its model of the grid, got model=False")
    index = params.index
    active = active_runs(params, tables) if active is None else active
    goal_hit = goal_id[:, None] == index.goal_range  # [B, G]
    update_q_tables(tables.q, cell, action, next_cell, table_reward, terminated, active, params.alpha, params.gamma, index)
    if not model:
        return _advance(tables, done, active)
    new_transition = record_feedback(tables.feedback, cell, action, next_cell, active, index)
    visits, stamp, first_stamp = path
    propagate_distances(
        tables.distances, tables.known, cell, next_cell, goal_hit, terminated, active,
        visits, stamp, first_stamp, index, forward=not params.relaxed,
    )
    if params.relaxed:
        relax_distances(tables.distances, tables.feedback, new_transition | (terminated & active), index)
    return _advance(tables, done, active)


def _advance(tables: Tables, done: torch.Tensor, active: torch.Tensor) -> torch.Tensor:
    """The counters after a transition: each ``active`` run's clock, and its episode where it is ``done``;
    ``[B]`` bool, the runs whose episode ended."""
    ended = done & active
    tables.clock.add_(active)
    tables.episode.add_(ended)
    return ended
