"""The legibility arithmetic as pure tensor functions: the paper's score of a cell,
its normalised form, the squash of Q, the log-softmax of Q, and the argmax whose ties the
random keys break.

Nothing here holds state or knows TorchRL; the exploit and explore scores
(:mod:`legiq_torch.core.scores`) and the metrics call the same code.

Shapes: ``B`` runs, ``A`` actions, ``G`` goals.
"""

from __future__ import annotations

import math

import torch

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
    """``log`` of the policy-shaping squash of Q: ``logistic`` ``1/(1+e^-q)``, ``paper`` ``1/(1+e^q)``.

    Written as ``-softplus(-q)`` (``-softplus(q)``), the same function as
    ``logsigmoid``: torch 2.13's CPU ``logsigmoid`` takes about a millisecond on
    a ``[150, 4]`` tensor with two intra-op threads (2 us with one), which would
    dominate the step.
    """
    return -torch.nn.functional.softplus(-q if mode == "logistic" else q)


def log_squash_per_run(q: torch.Tensor, paper: torch.Tensor) -> torch.Tensor:
    """:func:`log_squash` of ``q`` ``[B, A]`` with the mode of each run: ``paper`` ``[B]`` bool."""
    return -torch.nn.functional.softplus(torch.where(paper[:, None], q, -q))


def log_softmax(values: torch.Tensor) -> torch.Tensor:
    """``[B, A]`` ``log_softmax`` of ``values`` ``[B, A]`` over the last axis, as
    ``values - logsumexp(values)`` with the log-sum-exp folded left over the actions by
    ``logaddexp`` (``logaddexp(x, y) = max(x, y) + log1p(exp(-|x - y|))``).

    Not ``torch.log_softmax``: torch 2.13's CPU ``log_softmax`` (and ``exp``, ``log``, from
    about 150 rows) hand even a ``[3, 4]`` tensor to the intra-op thread pool, which took
    about 20 ms a call with two threads on a loaded machine (2 us with one);
    ``torch.logaddexp`` never does.

    Examples:
        >>> log_softmax(torch.tensor([[0.0, 0.0, math.log(2.0), 0.0]])).exp()
        tensor([[0.2000, 0.2000, 0.4000, 0.2000]])
    """
    total = values[:, 0]  # [B] log-sum-exp of the actions so far
    for a in range(1, values.shape[1]):
        total = torch.logaddexp(total, values[:, a])
    return values - total[:, None]


def log_legibility(gain_target: torch.Tensor, steps_next: torch.Tensor, log_prior: torch.Tensor) -> torch.Tensor:
    """``log L(x, E)`` of candidate next states ``x`` (docs/algorithms.md section 3).

    ``L(x, E) = exp(-(t+1) - D[E, x]) / exp(-D[E, S']) * P(E)``, written with
    the whole-number ``gain = D[E, S'] - D[E, x]`` as ``exp(gain - (t+1)) * P(E)``
    and computed in log space, so late steps of long episodes do not underflow.

    Args:
        gain_target: ``[B, K]`` ``D[E, S'] - D[E, x_k]`` (``-inf`` where ``D[E, x]`` is unknown).
        steps_next: ``[B]`` the step ``t + 1`` at which ``x`` is reached.
        log_prior: ``[B]`` ``log P(E) = -log |known goals|``.

    Examples:
        >>> # classic 5: both goals known, 6 steps from the start; one step down
        >>> # (t + 1 = 1) reaches a cell 5 from goal 0: L = exp(6 - 5 - 1) / 2
        >>> log_legibility(torch.tensor([[1.0]]), torch.tensor([1]), torch.tensor([-math.log(2)])).exp()
        tensor([[0.5000]])
    """
    return gain_target - steps_next[:, None] + log_prior[:, None]


def log_legibility_normalized(gain: torch.Tensor, gain_target: torch.Tensor, usable: torch.Tensor) -> torch.Tensor:
    """``log(L(x, E) / sum_g L(x, g))``, the Dragan-normalised score (option ``normalize``).

    With ``gain_g = D[g, S'] - D[g, x]`` the ratio is
    ``1 / sum_g exp(gain_g - gain_E)`` (``t`` and ``P`` cancel); computed from
    these exact whole-number differences, so equal ratios are equal floats.

    Args:
        gain: ``[B, G, K]`` ``gain_g`` for every goal.
        gain_target: ``[B, K]`` ``gain_E``.
        usable: ``[B, G, K]`` bool, goals known with ``D[g, x]`` known (the sum's terms).
    """
    return -torch.logsumexp(torch.where(usable, gain - gain_target[:, None, :], -math.inf), dim=1)
