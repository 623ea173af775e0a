"""The step rule's action choice shaped by human feedback (Advise, docs/advise.md): the agent's own
policy multiplied by the feedback policy of :func:`~legiq_torch.core.advice.advice_policy`.

* **original** (epsilon-greedy): its policy is ``pi_Q(a) = eps / A + (1 - eps) * [a greedy] / n``
  (``n`` greedy actions, ties as the step rule's); the action is drawn from
  ``pi(a) ∝ pi_Q(a) * pi_F(a)``, as a mixture: the explore part ``eps * pi_F(a) / A`` and the
  exploit part ``(1 - eps) * [a greedy] * pi_F(a) / n``; the step explores where the draw falls in
  the first.
* **modified**: its exploit choice is the argmax of the legibility-shaped score (a log score,
  Algorithm 1's ``log(L * squash(Q))``); with advice it is the argmax of that score plus
  ``log pi_F(a)`` (the product of the two in log space); its explore step (the least legible
  action) is left as it is.

Where a run's state has no advice (every ``delta`` of its row is 0, so ``pi_F`` is uniform) the
choice is the step rule's own, with its own draws, bit for bit.

Shapes: ``B`` runs, ``T`` advice rows, ``S`` cells, ``A`` actions.
"""

from __future__ import annotations

import torch

from legiq_torch.core.advice import advice_at, advice_policy
from legiq_torch.core.legibility import TIE_TOLERANCE
from legiq_torch.core.random_streams import Draws
from legiq_torch.core.scores import explore_or_exploit
from legiq_torch.core.step_rule import (
    Decision,
    EpisodeContext,
    StepParams,
    Tables,
    action_scores,
    epsilon_now,
)

# The advice stream's slots per step (a second word stream of each run, beside its decision stream):
# whether the teacher labels the step, whether its label is correct, the mixture's part and action.
ADVICE_SLOTS = ("label_given", "label_correct", "mixture_part", "mixture_action")
LABEL_GIVEN, LABEL_CORRECT, MIXTURE_PART, MIXTURE_ACTION = range(len(ADVICE_SLOTS))


def sample_weights(weights: torch.Tensor, uniform: torch.Tensor) -> torch.Tensor:
    """``[B]`` an action drawn with probability ``weights[b, a] / sum_a weights[b, a]`` (``weights``
    ``[B, A]`` >= 0 with a positive sum) by the inverse distribution function at ``uniform`` ``[B]``
    in ``[0, 1)``: the first action whose cumulative weight exceeds ``uniform * total``.

    Examples:
        >>> sample_weights(torch.tensor([[0.0, 1.0, 0.0, 3.0]]), torch.tensor([0.25]))  # 0.25 * 4 = 1: not < 1
        tensor([3])
    """
    cumulative = weights.cumsum(dim=1)
    above = (cumulative > uniform[:, None] * cumulative[:, -1:]) & (weights > 0)
    return above.to(torch.int8).argmax(dim=1)


def advised_epsilon_greedy(epsilon: torch.Tensor, greedy_score: torch.Tensor, policy: torch.Tensor,
                           part_uniform: torch.Tensor, action_uniform: torch.Tensor
                           ) -> tuple[torch.Tensor, torch.Tensor]:
    """``(action [B], explore [B] bool)`` drawn from ``pi(a) ∝ pi_Q(a) * pi_F(a)`` for the epsilon-greedy
    ``pi_Q`` of ``epsilon`` ``[B]`` and ``greedy_score`` ``[B, A]`` (greedy: within the tie tolerance of
    its maximum) and the feedback policy ``policy`` ``[B, A]``.

    The mixture's explore part weighs ``eps * mean_a pi_F(a)``, its exploit part
    ``(1 - eps) * sum_{a greedy} pi_F(a) / n``; ``part_uniform`` picks the part (explore where
    ``u * (w_explore + w_exploit) < w_explore``, or where the exploit part weighs 0), ``action_uniform``
    the action within it (:func:`sample_weights`).
    """
    greedy = greedy_score >= greedy_score.amax(dim=1, keepdim=True) - TIE_TOLERANCE  # [B, A]
    exploit_weights = torch.where(greedy, policy, 0.0) / greedy.sum(dim=1, keepdim=True)
    weight_explore = epsilon * policy.mean(dim=1)
    weight_exploit = (1.0 - epsilon) * exploit_weights.sum(dim=1)
    explore = (part_uniform * (weight_explore + weight_exploit) < weight_explore) | (weight_exploit <= 0)
    action = sample_weights(torch.where(explore[:, None], policy, exploit_weights), action_uniform)
    return action, explore


def advised_exploit_score(exploit_score: torch.Tensor, policy: torch.Tensor) -> torch.Tensor:
    """``[B, A]`` the modified algorithm's exploit score times the feedback policy, in log space:
    ``exploit_score + log pi_F`` (``-inf`` where ``pi_F`` is 0: an action the teacher ruled out)."""
    return exploit_score + policy.log()


def advice_row(params: StepParams, target: torch.Tensor) -> torch.Tensor:
    """``[B]`` the advice row of each run's step: the episode's target (``-1`` none) for the modified
    algorithm, row 0 for the original."""
    return target if params.modified else torch.zeros_like(target)


def choose_advised_action(
    params: StepParams,
    tables: Tables,
    context: EpisodeContext,
    cell: torch.Tensor,
    step: torch.Tensor,
    draws: Draws,
    advice: torch.Tensor,
    consistency: float | torch.Tensor,
    advice_uniforms: torch.Tensor,
) -> tuple[EpisodeContext, Decision]:
    """The step rule's :func:`~legiq_torch.core.step_rule.choose_action` shaped by ``advice``
    ``[B, T, S, A]`` (the module docstring says how), with the consistency ``C`` the agent assumes
    (a float or ``[B]``) and ``advice_uniforms`` ``[B, len(ADVICE_SLOTS)]`` the step's advice draws."""
    context, scores = action_scores(params, tables, context, cell, step, draws)
    row = advice_row(params, context.target)
    delta = advice_at(advice, row, cell)  # [B, A]
    advised = (delta != 0).any(dim=1) & (row >= 0)  # [B] pi_F is not uniform
    policy = advice_policy(delta, consistency)
    explore, exploit = scores.explore, scores.exploit_score
    if params.modified:
        exploit = torch.where(advised[:, None], advised_exploit_score(exploit, policy), exploit)
        action = explore_or_exploit(explore, scores.explore_score, exploit, draws.action_keys)
    else:
        plain = explore_or_exploit(explore, scores.explore_score, exploit, draws.action_keys)
        shaped, shaped_explore = advised_epsilon_greedy(epsilon_now(params, tables), exploit, policy,
                                                        advice_uniforms[:, MIXTURE_PART],
                                                        advice_uniforms[:, MIXTURE_ACTION])
        action = torch.where(advised, shaped, plain)
        explore = torch.where(advised, shaped_explore, explore)
    return context, Decision(action, explore, scores.active, scores.num_known)
