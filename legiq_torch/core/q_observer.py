"""The Q-observer: the goal posterior of an observer who knows the agent's per-goal Q (docs/algorithms.md section 7).

Beside the distance-based observer of the metrics (:meth:`~legiq_torch.core.tasks.Task.observer_posterior`),
this observer infers the goal from the agent's own goal-conditioned values, as in
policy-regularisation work on legibility (Persiani & Hellström, 2022): each goal's
policy is the softmax of its Q row at temperature ``tau_obs``,

    pi_g(a | s) = softmax_a(Q_g(s, .) / tau_obs)[a],
    P(g | s, a) ∝ P(g) * pi_g(a | s),
    P(g | s_0 a_0 ... s_t a_t) ∝ P(g) * prod_{k <= t} pi_g(a_k | s_k),

over the goals the agent knows (a uniform prior over them by default). All in log
space, pure functions of tensors. ``tau_obs`` is a shared real ``> 0`` (the shape
of a registry option, ``observer_temperature``; :func:`check_observer_temperature`
is its check). With no known goal the observer has no hypothesis: every entry is
``-inf`` (every probability 0, summing to 0, never NaN).

Shapes: ``G`` goals, ``A`` actions, ``T`` steps, ``...`` any batch.

Examples:
    >>> q = torch.tensor([[0.0, 1.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]], dtype=torch.float64)  # [G, A]
    >>> post = step_log_posterior(goal_log_policy(q, 1.0), torch.tensor([True, True])).exp()
    >>> post[:, 2]  # action 2 (left) is goal 0's: e / (1 + e)
    tensor([0.7311, 0.2689], dtype=torch.float64)
"""

from __future__ import annotations

import math

import torch

from legiq_torch.core.options import check_real

# The default observer temperature: the softmax of Q itself.
OBSERVER_TEMPERATURE = 1.0


def check_observer_temperature(tau_obs: float) -> float:
    """``tau_obs`` as a ``float`` if it is a finite real ``> 0``; a one-line ``ValueError`` otherwise."""
    return check_real("tau_obs", tau_obs, 0.0, low_open=True)


def goal_log_policy(goal_q: torch.Tensor, tau_obs: float = OBSERVER_TEMPERATURE) -> torch.Tensor:
    """``[..., G, A]`` ``log pi_g(a | s) = log_softmax_a(Q_g(s, .) / tau_obs)`` from the goals' Q rows ``[..., G, A]``.

    Non-finite Q values give NaN (the agents' modules check them first).
    """
    tau_obs = check_observer_temperature(tau_obs)
    if goal_q.dim() < 2 or goal_q.shape[-1] < 1:
        raise ValueError(f"goal_q: expected Q rows [..., G, A] with A >= 1, got shape {tuple(goal_q.shape)}")
    return torch.log_softmax(goal_q / tau_obs, dim=-1)


def _normalize_known(log_joint: torch.Tensor, known: torch.Tensor, dim: int) -> torch.Tensor:
    """``log_joint`` normalised over the ``known`` entries of ``dim``; ``-inf`` elsewhere, and everywhere
    along ``dim`` where no entry is known or every known one is ``-inf``."""
    masked = torch.where(known, log_joint, -math.inf)
    total = torch.logsumexp(masked, dim=dim, keepdim=True)
    return torch.where(torch.isneginf(total), -math.inf, masked - total)


def _check_goals(name: str, mask: torch.Tensor, num_goals: int, dtype: torch.dtype | None = None) -> None:
    if mask.dim() < 1 or mask.shape[-1] != num_goals or (dtype is not None and mask.dtype != dtype):
        kind = "bool " if dtype is torch.bool else ""
        raise ValueError(f"{name}: expected a {kind}tensor [..., {num_goals}] (one entry per goal), "
                         f"got {mask.dtype} of shape {tuple(mask.shape)}")


def step_log_posterior(
    log_policy: torch.Tensor, known: torch.Tensor, log_prior: torch.Tensor | None = None
) -> torch.Tensor:
    """``[..., G, A]`` ``log P(g | s, a)``: ``log P(g) + log pi_g(a | s)`` normalised over the known goals.

    Args:
        log_policy: ``[..., G, A]`` ``log pi_g(a | s)`` (:func:`goal_log_policy`).
        known: ``[..., G]`` bool, the goals the observer considers; the others get ``-inf``.
        log_prior: ``[..., G]`` ``log P(g)`` (normalised over the known goals here, so any
            scale will do); ``None``: uniform over the known goals.
    """
    if log_policy.dim() < 2:
        raise ValueError(f"log_policy: expected [..., G, A], got shape {tuple(log_policy.shape)}")
    num_goals = log_policy.shape[-2]
    _check_goals("known", known, num_goals, torch.bool)
    log_joint = log_policy
    if log_prior is not None:
        _check_goals("log_prior", log_prior, num_goals)
        log_joint = log_joint + log_prior[..., None]
    return _normalize_known(log_joint, known[..., None], dim=-2)


def taken_log_policy(log_policy: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``[..., G]`` ``log pi_g(a | s)`` of the taken ``action`` ``[...]`` from ``[..., G, A]``."""
    if action.shape != log_policy.shape[:-2]:
        raise ValueError(f"action: expected shape {tuple(log_policy.shape[:-2])} (the batch of the "
                         f"policies {tuple(log_policy.shape)}), got {tuple(action.shape)}")
    index = action.long()[..., None, None].expand(*action.shape, log_policy.shape[-2], 1)
    return log_policy.gather(-1, index).squeeze(-1)


def path_log_posterior(
    taken: torch.Tensor,
    known: torch.Tensor,
    first: torch.Tensor | None = None,
    log_prior: torch.Tensor | None = None,
) -> torch.Tensor:
    """``[T, ..., G]`` ``log P(g | path up to t)``: ``log P(g) + sum_{k <= t} log pi_g(a_k | s_k)``
    normalised over the known goals, the sum restarting at each episode's first step.

    The sum runs step by step (``T`` additions), so it is exactly the product of the steps.

    Args:
        taken: ``[T, ..., G]`` ``log pi_g(a_k | s_k)`` of the taken actions (:func:`taken_log_policy`).
        known: ``[T, ..., G]`` (or broadcastable, e.g. ``[..., G]``) bool, the goals considered at each step.
        first: ``[T, ...]`` bool, the steps that begin an episode (the path restarts there);
            ``None``: one path from step 0.
        log_prior: ``[..., G]`` (or ``[T, ..., G]``) ``log P(g)``; ``None``: uniform over the known goals.
    """
    if taken.dim() < 2:
        raise ValueError(f"taken: expected log-probabilities [T, ..., G], got shape {tuple(taken.shape)}")
    _check_goals("known", known, taken.shape[-1], torch.bool)
    if first is not None and (first.shape != taken.shape[:-1] or first.dtype != torch.bool):
        raise ValueError(f"first: expected a bool tensor {tuple(taken.shape[:-1])} (one flag a step), "
                         f"got {first.dtype} of shape {tuple(first.shape)}")
    total = torch.zeros_like(taken[0])  # [..., G]
    sums = []
    for t in range(taken.shape[0]):
        if first is not None:
            total = torch.where(first[t][..., None], 0.0, total)
        total = total + taken[t]
        sums.append(total)
    log_joint = torch.stack(sums)  # [T, ..., G]
    if log_prior is not None:
        _check_goals("log_prior", log_prior, taken.shape[-1])
        log_joint = log_joint + log_prior
    return _normalize_known(log_joint, known, dim=-1)


def goal_q_rows(q: torch.Tensor, cell: torch.Tensor, num_goals: int) -> torch.Tensor:
    """``[B, G, A]`` the Q rows ``Q[b, g, cell[b], :]`` of every goal, from per-goal tables ``q`` ``[B, G, S, A]``.

    The observer needs one table per goal (the modified agent's); the original agent's
    single table (``Gq = 1`` for ``G > 1`` goals) has no per-goal policies, so it is refused.
    """
    if q.dim() != 4 or q.shape[1] != num_goals:
        raise ValueError(f"q: the Q-observer needs one Q table per goal [B, {num_goals}, S, A], got shape "
                         f"{tuple(q.shape)} (the original agent's single table has no per-goal policies)")
    if cell.shape != q.shape[:1]:
        raise ValueError(f"cell: expected one cell per run, shape ({q.shape[0]},), got {tuple(cell.shape)}")
    index = cell.long()[:, None, None, None].expand(-1, num_goals, 1, q.shape[3])
    return q.gather(2, index).squeeze(2)
