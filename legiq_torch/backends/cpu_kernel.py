"""The compiled step rule (numba): :func:`run_one`, one learning run's whole loop, and its helpers.

The fast loop of :meth:`~legiq_torch.agents.learners.TabularLearner.run` steps all
runs together, about 150 small torch ops per batched step; at the paper's
batch sizes that is dispatcher overhead, not arithmetic. Here the same step
rule runs per run in machine code: a run's tables (a few KB) stay in L1 and a
step is a few dozen scalar operations.

:func:`run_one` is the step rule of both compiled backends: the CPU loop of
:mod:`legiq_torch.backends.cpu` and the GPU kernel of :mod:`legiq_torch.backends.cuda`,
for which numba compiles the same function. :func:`run_kernel` runs either
launcher's two passes (learning, then the records of finished runs). Both take
arrays: the tuple ``(tables, statics, flags, outputs)`` that
:func:`legiq_torch.agents.kernel_inputs.kernel_arguments` gathers from a learner
(its torch tensors, read and written in place), never the learner.

It writes the same per-step records as the torch loop, with the same decisions:

* the counter-based streams of :mod:`legiq_torch.core.random_streams` (the draws
  of a run's step ``k`` are hashed from its key and ``k``, the run's clock, with
  the core's own :func:`~legiq_torch.core.stream_words.mix32_int`, compiled);
* per-run epsilon schedules and per-run shaping options;
* the tie rule of :func:`~legiq_torch.core.legibility.tie_break_argmax`
  (``TIE_TOLERANCE``, largest key wins, the first on equal keys);
* log-space legibility, the normalised score, both exploit scores (``"paper"``
  and ``"policy"``) at any ``beta`` and ``tau``, both explore rules,
  ``distances="paper"`` and ``"relaxed"``, both algorithms, any number of goals.

Equivalence: in float64 the tables and records are bitwise equal to the torch
loop's and to the plain-Python reference's (tested). Score arithmetic is done
in the tables' dtype; transcendental functions (``softplus``, ``logsumexp``)
come from the C library instead of torch's vectorised ones, which can differ
in the last bit, far below ``TIE_TOLERANCE`` in float64. In float32 the
tolerance is below the type's resolution, so a last-bit difference can flip a
near-tie: float32 results are statistically equivalent to the torch loop's,
not bitwise (tested: most runs identical, the rest within sampling noise).

Importing this module imports numba (the ``compiled`` extra): the learners import
it only when a compiled backend runs.
"""

from __future__ import annotations

import math
import time

from numba import njit
from numba.core.extending import overload

from legiq_torch.core.stream_words import MASK32, mix32_int
from legiq_torch.core.tasks import NUM_ACTIONS


def as_arrays(arguments: tuple, as_array) -> tuple:
    """``arguments`` (``(tables, statics, flags, outputs)`` of torch tensors and flags) with each
    tensor mapped by ``as_array`` to a launcher's array type: ``Tensor.numpy`` on the CPU,
    ``numba.cuda.as_cuda_array`` on a GPU (views either way: the kernel writes the tables in place)."""
    tables, statics, flags, (record, ints, gains) = arguments
    return (tuple(map(as_array, tables)), tuple(map(as_array, statics)), flags,
            (record, as_array(ints), as_array(gains)))


def run_kernel(arguments: tuple, limit: int, sync_every: int, as_array, launch) -> tuple[int, float]:
    """Runs every run of ``arguments`` to the end of its episodes (or ``limit`` steps) with a
    backend's ``launch`` of :func:`run_one` over all runs.

    Writes the tables of ``arguments`` in place and fills its record buffers as the torch
    loop does, so the returned ``K`` (batched steps) equals its.

    Args:
        arguments: ``(tables, statics, flags, outputs)``, as
            :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments` gathers them.
        limit: the most batched steps.
        sync_every: the torch loop's check interval; ``K`` is rounded up to it
            as that loop's is (rows past a run's end record its frozen state).
        as_array: ``torch.Tensor -> array``, as :func:`as_arrays`'.
        launch: ``(arrays, limit, learning) -> None``, returning when every run is done.

    Returns:
        ``(K, wall_seconds)``.
    """
    if NUM_ACTIONS != 4:
        raise NotImplementedError(f"the compiled kernel is written for 4 actions, got NUM_ACTIONS = {NUM_ACTIONS}")
    tables, _, _, (record, _, _) = arguments
    clock = tables[8]  # [B] the runs' clocks
    arrays = as_arrays(arguments, as_array)
    began = time.perf_counter()
    launch(arrays, limit, True)
    steps = int(clock.max())  # the longest run's clock
    steps = min(limit, -(-steps // sync_every) * sync_every)
    if record:
        launch(arrays, steps, False)
    return steps, time.perf_counter() - began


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
@njit(cache=True)
def _larger(a, b):
    return b if b > a else a

@njit(cache=True)
def _smaller(a, b):
    return b if b < a else a

# The streams' hash: the core's own function, compiled (on an int64 holding a 32-bit word, whose
# products with the 32-bit multipliers fit in 64 bits).
_mix32 = njit(cache=True, inline="always")(mix32_int)

@njit(cache=True, inline="always")
def _word(key, counter):
    """Word ``counter`` (``k * slots + slot``) of the stream with ``key``, as :func:`draw_words`."""
    return _mix32(_mix32(counter & MASK32) ^ key)

@njit(cache=True, inline="always")
def _softplus(x, threshold):
    return x if x > threshold else math.log1p(math.exp(x))

@njit(cache=True, inline="always")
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
            top = _larger(top, (distances[g, start] - distances[g, x]) - gain_target)
    total = zero
    for g in range(known.shape[0]):
        if known[g] and distances[g, x] != inf:
            total += math.exp(((distances[g, start] - distances[g, x]) - gain_target) - top)
    return -(math.log(total) + top)

@njit(cache=True, inline="always")
def _log_softmax(values, tau, scores):
    """``scores`` ``[4]`` ``= log_softmax(values / tau)`` of ``values`` ``[4]``, as
    :func:`legiq_torch.core.legibility.log_softmax` computes it: ``v - logsumexp(v)``, the
    log-sum-exp folded left by ``logaddexp(x, y) = max(x, y) + log1p(exp(-|x - y|))``."""
    for a in range(4):
        scores[a] = values[a] / tau
    total = scores[0]
    for a in range(1, 4):
        total = _larger(total, scores[a]) + math.log1p(math.exp(-abs(total - scores[a])))
    for a in range(4):
        scores[a] = scores[a] - total

@njit(cache=True, inline="always")
def _score_actions(s, t, goal, num_known, explore, modified, q, feedback, distances, known, start,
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
    here = _larger(goal, 0)
    shaped = not explore and num_known >= min_goals
    if shaped and policy:
        _log_softmax(q[here, s], tau, scores)
    for a in range(4):
        x = feedback[s, a]
        computable = x >= 0 and distances[here, _larger(x, 0)] != inf and goal >= 0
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

@njit(cache=True, inline="always")
def _pick(scores, tolerance, key, base):
    """:func:`legiq_torch.core.legibility.tie_break_argmax`: the best of ``scores`` ``[4]``, ties within
    ``tolerance`` to the largest key (words ``base + 1 .. base + 4`` of the stream)."""
    floor = _larger(_larger(scores[0], scores[1]), _larger(scores[2], scores[3])) - tolerance
    action, ties = 0, 0
    for a in range(4):
        if scores[a] >= floor:
            action, ties = a, ties + 1
    if ties > 1:  # the tie-break keys are hashed only when they decide
        best = -1
        for a in range(4):
            if scores[a] >= floor:
                word = _word(key, base + 1 + a)
                if word > best:
                    action, best = a, word
    return action

@njit(cache=True, inline="always")
def _observe(s, action, next_cell, goal_id, clock, episode_start, modified, relaxed, q, feedback, distances,
             known, visit_clock, constants, counts):
    """Every table update of one run's step ``(s, action) -> next_cell`` at its ``clock``."""
    num_tables, num_states, num_actions = q.shape[0], q.shape[1], q.shape[2]
    num_goals = known.shape[0]
    reward, zero, alpha, gamma, _, _, _, _, one, inf = constants
    entered = goal_id >= 0
    for g in range(num_tables):
        hit = goal_id == g if modified else entered
        next_best = zero
        if not entered:
            next_best = q[g, next_cell, 0]
            for a in range(1, num_actions):
                next_best = _larger(next_best, q[g, next_cell, a])
        current = q[g, s, action]
        learned = (reward if hit else zero) + rounded_product(gamma, next_best)
        q[g, s, action] = current + rounded_product(alpha, learned - current)
    new_transition = feedback[s, action] < 0
    feedback[s, action] = next_cell
    visit_clock[s] = clock
    if not relaxed:
        for g in range(num_goals):
            here = distances[g, s]
            if known[g] and here != inf and distances[g, next_cell] == inf:
                distances[g, next_cell] = here + one
    if entered:
        known[goal_id] = True
        for x in range(num_states):
            if x == next_cell:
                left = counts[0]
            elif visit_clock[x] >= episode_start:
                left = counts[clock + 1 - visit_clock[x]]
            else:
                continue
            if left < distances[goal_id, x]:
                distances[goal_id, x] = left
    if relaxed and (new_transition or entered):
        _relax(feedback, distances, known, one)

@njit(cache=True)
def _relax(feedback, distances, known, one):
    """``D[g, s] = min(D[g, s], 1 + min_a D[g, F[s, a]])`` to the fixed point (any sweep
    order reaches the same one: the least path length plus ``D`` at the path's end)."""
    num_goals, num_states, num_actions = distances.shape[0], distances.shape[1], feedback.shape[1]
    for g in range(num_goals):
        if not known[g]:
            continue  # an unknown goal's row is all inf
        changed = True
        while changed:
            changed = False
            for s in range(num_states):
                best = distances[g, s]
                for a in range(num_actions):
                    x = feedback[s, a]
                    if x >= 0:
                        best = _smaller(best, distances[g, x] + one)
                if best < distances[g, s]:
                    distances[g, s] = best
                    changed = True

@njit(cache=True)
def run_one(b, tables, statics, flags, outputs, limit, learning, scores, frozen):
    """Run ``b`` up to batched step ``limit``: to the end of its episodes when ``learning``,
    else (records only) its frozen state's decisions from its clock on.

    The step rule of every backend that compiles it: the CPU loop of :mod:`legiq_torch.backends.cpu` and the
    GPU kernel of :mod:`legiq_torch.backends.cuda` (numba compiles this one function for
    either target). ``tables``, ``statics``, ``flags`` and ``outputs`` are
    :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments`' as the launcher's arrays;
    ``scores`` ``[4]`` and ``frozen`` ``[2, 4]`` (a finished
    run's exploit and explore scores) are scratch. The run's scalars live in locals for
    the whole loop (written back at its end), so that the compiler need not reload them
    after every table store. That is why it stays one function of about 70 lines, over the
    project's 60: split into calls, the loop's state would pass through memory each step."""
    q, feedback, distances, known, target, cell, step, episode, clock, episode_start, visit_clock = tables
    (transitions, goal_index, start, row_offset, keys, epsilon, epsilon_rows, log_prior, normalize, paper_squash,
     times_q, min_goals, constants, counts, policy, uniform, weight, temperature) = statics
    modified, relaxed, episodes, max_steps = flags
    record, ints, gains = outputs
    num_actions, num_goals = q.shape[3], known.shape[1]
    slots = 1 + num_actions + num_goals
    constants = (constants[0], constants[1], constants[2], constants[3], constants[4], constants[5],
                 constants[6], constants[7], constants[8], constants[9])  # scalars: never reloaded
    q_b, feedback_b, distances_b, known_b, visit_b = q[b], feedback[b], distances[b], known[b], visit_clock[b]
    key, home, offset, eps_row = keys[b], start[b], row_offset[b], epsilon_rows[b]
    options = (normalize[b], paper_squash[b], times_q[b], min_goals[b], policy[b], uniform[b], weight[b],
               temperature[b])
    s, t, e, k, began, goal = cell[b], step[b], episode[b], clock[b], episode_start[b], target[b]
    num_known = 0
    for g in range(num_goals):
        if known_b[g]:
            num_known += 1
    if not learning and k < limit:  # a finished run's scores are the same at every step
        for which in range(2):
            _score_actions(s, t, goal, num_known, which == 1, modified, q_b, feedback_b, distances_b, known_b,
                           home, log_prior, options, constants, counts, frozen[which])
    while k < limit and (e < episodes or not learning):
        if modified and learning and t == 0:  # a new episode's target: the known goal with the largest key
            goal, best = -1, -1
            for g in range(num_goals):
                if known_b[g]:
                    word = _word(key, k * slots + 1 + num_actions + g)
                    if word > best:
                        goal, best = g, word
        explore = _word(key, k * slots) / 4294967296.0 < epsilon[eps_row + e]
        if learning:
            _score_actions(s, t, goal, num_known, explore, modified, q_b, feedback_b, distances_b, known_b,
                           home, log_prior, options, constants, counts, scores)
        action = _pick(scores if learning else frozen[int(explore)], constants[4], key, k * slots)
        next_cell = transitions[(offset + s) * num_actions + action]
        goal_id = goal_index[offset + next_cell]
        if record:
            row = ints[k, b]
            row[0], row[1], row[2], row[3], row[4] = learning, e, t, s, action
            row[5], row[6], row[7], row[8], row[9] = explore, goal, num_known, next_cell, goal_id
            for g in range(num_goals):
                gains[k, b, g] = distances_b[g, home] - distances_b[g, next_cell]
        k += 1
        if not learning:
            continue
        if goal_id >= 0 and not known_b[goal_id]:
            num_known += 1
        _observe(s, action, next_cell, goal_id, k - 1, began, modified, relaxed, q_b, feedback_b,
                 distances_b, known_b, visit_b, constants, counts)
        if goal_id >= 0 or t + 1 >= max_steps:
            e, t, began, s = e + 1, 0, k, home
        else:
            t, s = t + 1, next_cell
    if learning:
        cell[b], step[b], episode[b], clock[b], episode_start[b], target[b] = s, t, e, k, began, goal
