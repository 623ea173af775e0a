"""Action-choice rules as pure functions: Q lookup, legibility inputs, the
legibility-shaped exploit score, the prioritised explore score, epsilon.

These are the single implementation of DESIGN.md sections 2-3's action choice;
:mod:`legiq_torch.modules` wraps each as a TorchRL module and the learners'
fast loop calls them directly. Scores are compared with exact ties broken by
random keys (:func:`legiq_torch.kernels.tie_break_argmax`).

Shapes: ``B`` runs, ``A`` actions, ``G`` goals, ``S`` cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import torch

from .kernels import legibility_known, log_legibility_all, log_squash, select_goal

# Explore priorities (DESIGN.md section 3): unknown feedback first, then an
# unknown distance, then the least legible action. Legibility log-scores are
# bounded by a few thousand, so these levels sit strictly above them.
_UNKNOWN_FEEDBACK = 2.0e30
_UNKNOWN_DISTANCE = 1.0e30


@dataclass(frozen=True)
class ShapingOptions:
    """The legibility shaper's options (DESIGN.md section 3).

    Attributes:
        normalize: divide the score by its sum over the known goals (Dragan et al.).
        q_squash: ``"logistic"`` ``1/(1+e^-q)`` or ``"paper"`` ``1/(1+e^q)``.
        unknown_score: ``"prior"`` (Algorithm 1) or ``"prior_times_q"``.
        min_goals: known goals from which legibility shapes the exploit choice.
    """

    normalize: bool = False
    q_squash: str = "logistic"
    unknown_score: str = "prior"
    min_goals: int = 2


class LegibilityInputs(NamedTuple):
    """What the shaper and explorer need besides Q, for each action."""

    next_cells: torch.Tensor  # [B, A] F[s, a], -1 unknown
    feedback_known: torch.Tensor  # [B, A] bool
    log_legibility: torch.Tensor  # [B, A] log L(F[s, a], E); meaningless where not legibility_known
    legibility_known: torch.Tensor  # [B, A] bool, F[s, a] and D[E, F[s, a]] known and a target set


def q_values(q: torch.Tensor, cell: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """``[B, A]`` ``Q[goal, cell, :]`` of each run (table 0 when ``Gq == 1`` or no goal)."""
    batch, num_tables, num_states, num_actions = q.shape
    table = goal.clamp(min=0) if num_tables > 1 else torch.zeros_like(goal)
    rows = (torch.arange(batch, device=q.device) * num_tables + table) * num_states + cell
    return q.view(-1, num_actions)[rows]


def distances_at(distances: torch.Tensor, cells: torch.Tensor) -> torch.Tensor:
    """``[B, G, K]`` ``D[g, cells[b, k]]`` from ``distances`` ``[B, G, S]`` and ``cells`` ``[B, K]``."""
    return distances.gather(2, cells[:, None, :].expand(-1, distances.shape[1], -1))


def agent_legibility(
    distances: torch.Tensor,
    known: torch.Tensor,
    next_cell: torch.Tensor,
    steps_taken: torch.Tensor,
    start: torch.Tensor,
    normalize: bool,
) -> torch.Tensor:
    """``[B, G]`` the agent's own legibility ``L(x, g)`` of the cell ``x`` it entered.

    The section 3 score with the agent's tables at decision time, for each
    goal ``g``: ``P(g) = 1 / |known|`` where ``D[g, x]`` is unknown (the
    Algorithm 1 default), ``nan`` for goals the agent does not know.
    """
    dist_next = distances_at(distances, next_cell[:, None])  # [B, G, 1]
    dist_start = distances_at(distances, start[:, None]).squeeze(2)
    score = log_legibility_all(steps_taken + 1, dist_next, dist_start, known, normalize).squeeze(2).exp()
    prior = 1.0 / known.sum(dim=1, keepdim=True).clamp(min=1).to(score.dtype)
    score = torch.where(torch.isfinite(dist_next.squeeze(2)), score, prior)
    return torch.where(known, score, math.nan)


def legibility_inputs(
    feedback: torch.Tensor,
    distances: torch.Tensor,
    known: torch.Tensor,
    target: torch.Tensor,
    cell: torch.Tensor,
    steps_taken: torch.Tensor,
    start: torch.Tensor,
    normalize: bool,
) -> LegibilityInputs:
    """Legibility of each action's known next state, from the agent's own tables.

    Args:
        feedback: ``[B, S, A]`` F.
        distances: ``[B, G, S]`` D.
        known: ``[B, G]`` bool.
        target: ``[B]`` E (``-1`` none).
        cell: ``[B]`` the current cell s.
        steps_taken: ``[B]`` t, so the candidate is reached at step ``t + 1``.
        start: ``[B]`` the start cell S'.
        normalize: the ``normalize`` option.
    """
    batch, num_goals, num_states = distances.shape
    next_cells = feedback.view(batch * num_states, -1)[torch.arange(batch, device=cell.device) * num_states + cell]
    feedback_known = next_cells >= 0
    dist_next = torch.where(feedback_known[:, None, :], distances_at(distances, next_cells.clamp(min=0)), math.inf)
    dist_start = distances_at(distances, start[:, None]).squeeze(2)  # [B, G]
    log_leg = select_goal(log_legibility_all(steps_taken + 1, dist_next, dist_start, known, normalize), target)
    own = select_goal(dist_next, target)
    return LegibilityInputs(next_cells, feedback_known, log_leg, legibility_known(own, target))


def exploit_scores(
    action_value: torch.Tensor,
    inputs: LegibilityInputs,
    num_known: torch.Tensor,
    options: ShapingOptions,
) -> torch.Tensor:
    """``[B, A]`` exploit scores of the modified algorithm (higher is better).

    With ``num_known >= min_goals``: ``log(L(x, E) * squash(Q))`` where the
    legibility is known, else ``log P(E)`` (or ``log(P(E) * squash(Q))``):
    Algorithm 1, in log space. With fewer known goals: ``Q`` itself (plain
    greedy), and all zeros while no goal is known (a uniform random action).
    """
    log_squashed = log_squash(action_value, options.q_squash)
    log_prior = -num_known.clamp(min=1).to(action_value.dtype).log()[:, None]  # [B, 1]
    default = log_prior + log_squashed if options.unknown_score == "prior_times_q" else log_prior.expand_as(action_value)
    shaped = torch.where(inputs.legibility_known, inputs.log_legibility + log_squashed, default)
    greedy = torch.where((num_known > 0)[:, None], action_value, 0.0)
    return torch.where((num_known >= options.min_goals)[:, None], shaped, greedy)


def explore_scores(inputs: LegibilityInputs, has_target: torch.Tensor) -> torch.Tensor:
    """``[B, A]`` explore scores of the modified algorithm (highest wins, ties at random).

    Unknown feedback first; with no target, otherwise uniform; else an unknown
    distance; else the **least** legible action (``-log L``).
    """
    least_legible = torch.where(inputs.legibility_known, -inputs.log_legibility, _UNKNOWN_DISTANCE)
    ranked = torch.where(has_target[:, None], least_legible, 0.0)
    return torch.where(inputs.feedback_known, ranked, _UNKNOWN_FEEDBACK)


def epsilon(episode: torch.Tensor, epsilon_start: float, decay: float) -> torch.Tensor:
    """``[B]`` float64 ``epsilon_start * exp(-decay * episode)`` (episode 0-based)."""
    return epsilon_start * torch.exp(-decay * episode.to(torch.float64))
