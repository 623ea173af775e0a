"""The compiled step rule's decisions (numba): the action scores of a run's step, the tie rule, the
streams' hash, and the rounded product every backend's arithmetic uses.

:mod:`legiq_torch.backends.cpu_kernel`'s loops call these for each step, on the CPU and (compiled
for numba's CUDA target) on a GPU:

* :func:`score_actions`: :func:`legiq_torch.core.scores.exploit_scores` or
  :func:`~legiq_torch.core.scores.explore_scores` (modified), the epsilon-greedy rule (original),
  with log-space legibility, the normalised score, both exploit scores (``"paper"`` and
  ``"policy"``) at any ``beta`` and ``tau`` and both explore rules;
* :func:`pick`: the tie rule of :func:`~legiq_torch.core.legibility.tie_break_argmax`;
* :func:`word`: a word of the counter-based streams of :mod:`legiq_torch.core.random_streams`.
"""

from __future__ import annotations

import math

from numba import njit
from numba.core.extending import overload

from legiq_torch.core.stream_words import MASK32, mix32_int


def rounded_product(a, b):
    """``a * b`` rounded to the type, never fused with a following add (kernels only).

    The CPU code generator never fuses without fast-math; the GPU's does unless told,
    which would change the last bit of a Q update: :mod:`legiq_torch.backends.cuda`
    overloads this with the round-to-nearest product intrinsics.
    """
    return a * b


@overload(rounded_product, target="generic")
def _rounded_product_generic(a, b):
    return lambda a, b: a * b


# max and min as Python's builtins define them (the first of equal values); numba's CUDA
# target of numba 0.68 cannot type the two-argument builtins in a kernel.
@njit(cache=True, _nrt=False)
def larger(a, b):
    """``max(a, b)`` as Python's builtin: ``a`` where they are equal."""
    return b if b > a else a

@njit(cache=True, _nrt=False)
def smaller(a, b):
    """``min(a, b)`` as Python's builtin: ``a`` where they are equal."""
    return b if b < a else a

# The streams' hash: the core's own function, compiled (on an int64 holding a 32-bit word, whose
# products with the 32-bit multipliers fit in 64 bits).
_mix32 = njit(cache=True, inline="always")(mix32_int)

@njit(cache=True, inline="always", _nrt=False)
def word(key, counter):
    """Word ``counter`` (``k * slots + slot``) of the stream with ``key``, as :func:`draw_words`."""
    return _mix32(_mix32(counter & MASK32) ^ key)

@njit(cache=True, inline="always", _nrt=False)
def _softplus(x, threshold):
    return x if x > threshold else math.log1p(math.exp(x))

@njit(cache=True, inline="always", _nrt=False)
def _log_legibility(x, t, here, start, normalize, prior, distances, known, counts, zero, inf):
    """``log L(x, E)`` of the cell ``x`` with ``D[E, x]`` known (target ``E = here``), as
    :func:`legiq_torch.core.scores.legibility_inputs` scores it: the section 3 score, or with
    ``normalize`` its share over the known goals."""
    gain_target = distances[here, start] - distances[here, x]
    if not normalize:
        return (gain_target - counts[t + 1]) + prior
    # -logsumexp over the usable goals of gain_g - gain_E, as torch.logsumexp computes it
    top = -inf
    for g in range(known.shape[0]):
        if known[g] and distances[g, x] != inf:
            top = larger(top, (distances[g, start] - distances[g, x]) - gain_target)
    total = zero
    for g in range(known.shape[0]):
        if known[g] and distances[g, x] != inf:
            total += math.exp(((distances[g, start] - distances[g, x]) - gain_target) - top)
    return -(math.log(total) + top)

@njit(cache=True, inline="always", _nrt=False)
def _log_softmax(values, tau, scores):
    """``scores`` ``[4]`` ``= log_softmax(values / tau)`` of ``values`` ``[4]``, as
    :func:`legiq_torch.core.legibility.log_softmax` computes it: ``v - logsumexp(v)``, the
    log-sum-exp folded left by ``logaddexp(x, y) = max(x, y) + log1p(exp(-|x - y|))``."""
    for a in range(4):
        scores[a] = values[a] / tau
    total = scores[0]
    for a in range(1, 4):
        total = larger(total, scores[a]) + math.log1p(math.exp(-abs(total - scores[a])))
    for a in range(4):
        scores[a] = scores[a] - total

@njit(cache=True, inline="always", _nrt=False)
def score_actions(s, t, goal, num_known, explore, modified, q, feedback, distances, known, start,
                   log_prior, options, constants, counts, scores):
    """The action scores (highest wins) of one run (its tables ``q [Gq, S, 4]``, ``feedback [S, 4]``,
    ``distances [G, S]``, ``known [G]``) in cell ``s`` at episode step ``t``, into ``scores`` ``[4]``:
    :func:`legiq_torch.core.scores.exploit_scores` or :func:`~legiq_torch.core.scores.explore_scores`
    (modified), the epsilon-greedy rule (original). ``options`` are the run's ``(normalize,
    paper_squash, times_q, min_goals, policy, uniform, beta, tau)``, the shaping options as
    :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments` encodes them."""
    _, zero, _, _, _, far, unseen, threshold, _, inf = constants
    normalize, paper_squash, times_q, min_goals, policy, uniform, beta, tau = options
    if not modified or (explore and uniform):  # the original's rule; explore_rule="uniform" explores as it does
        for a in range(4):
            scores[a] = zero if explore else q[0, s, a]
        return
    prior = log_prior[num_known]
    here = larger(goal, 0)
    shaped = not explore and num_known >= min_goals
    if shaped and policy:
        _log_softmax(q[here, s], tau, scores)
    for a in range(4):
        x = feedback[s, a]
        computable = x >= 0 and distances[here, larger(x, 0)] != inf and goal >= 0
        legibility = zero
        if computable:
            legibility = _log_legibility(x, t, here, start, normalize, prior, distances, known, counts, zero, inf)
        if explore:
            if x < 0:
                scores[a] = unseen
            elif goal < 0:
                scores[a] = zero
            else:
                scores[a] = -legibility if computable else far
        elif shaped:
            weighted = rounded_product(beta, legibility if computable else prior)  # beta * l_a
            if policy:
                scores[a] = scores[a] + weighted
            else:
                scaled = q[here, s, a] / tau
                squashed = -_softplus(scaled if paper_squash else -scaled, threshold)
                scores[a] = weighted + squashed if computable or times_q else weighted
        else:
            scores[a] = q[here, s, a] if num_known > 0 else zero

@njit(cache=True, inline="always", _nrt=False)
def pick(score0, score1, score2, score3, tolerance, key, base):
    """:func:`legiq_torch.core.legibility.tie_break_argmax`: the best of the four actions' scores, ties
    within ``tolerance`` to the largest key (words ``base + 1 .. base + 4`` of the stream). Scalars, not an
    array: they stay in registers."""
    floor = larger(larger(score0, score1), larger(score2, score3)) - tolerance
    tied0, tied1, tied2, tied3 = score0 >= floor, score1 >= floor, score2 >= floor, score3 >= floor
    action = 3 if tied3 else (2 if tied2 else (1 if tied1 else 0))  # the one within tolerance, if one
    if int(tied0) + int(tied1) + int(tied2) + int(tied3) > 1:  # the tie-break keys are hashed only when they decide
        best = -1
        if tied0:
            best, action = word(key, base + 1), 0
        if tied1:
            drawn = word(key, base + 2)
            if drawn > best:
                best, action = drawn, 1
        if tied2:
            drawn = word(key, base + 3)
            if drawn > best:
                best, action = drawn, 2
        if tied3 and word(key, base + 4) > best:
            action = 3
    return action
