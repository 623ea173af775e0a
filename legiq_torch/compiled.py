"""The compiled CPU backend: each learning run as one compiled loop (numba).

The fast loop of :meth:`~legiq_torch.learners.TabularLearner.run` steps all
runs together, about 150 small torch ops per batched step; at the paper's
batch sizes that is dispatcher overhead, not arithmetic. Here the same step
rule runs per run in machine code: a run's tables (a few KB) stay in L1 and a
step is a few dozen scalar operations. Runs are independent, so the loop over
runs is split over :func:`threads` threads (Python threads: the kernel
releases the GIL; the experiment's worker processes set 1). numba's own
threading layer is never started: its OpenMP runtime, once launched, was
measured to slow torch's CPU kernels in the same process about sixfold.

It reads and writes the learner's torch tables in place through ``.numpy()``
views and writes the same per-step records as the torch loop, with the same
decisions:

* the counter-based streams of :mod:`legiq_torch.random_streams` (the draws
  of a run's step ``k`` are hashed from its key and ``k``, the run's clock);
* per-run epsilon schedules and per-run shaping options;
* the tie rule of :func:`~legiq_torch.kernels.tie_break_argmax`
  (``TIE_TOLERANCE``, largest key wins, the first on equal keys);
* log-space legibility, the normalised score, ``distances="paper"`` and
  ``"relaxed"``, both algorithms, any number of goals.

Equivalence: in float64 the tables and records are bitwise equal to the torch
loop's and to the plain-Python reference's (tested). Score arithmetic is done
in the tables' dtype; transcendental functions (``softplus``, ``logsumexp``)
come from the C library instead of torch's vectorised ones, which can differ
in the last bit, far below ``TIE_TOLERANCE`` in float64. In float32 the
tolerance is below the type's resolution, so a last-bit difference can flip a
near-tie: float32 results are statistically equivalent to the torch loop's,
not bitwise (tested: most runs identical, the rest within sampling noise).

Select it with ``TabularLearner.run(backend="compiled")`` (or ``"auto"``).
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from .config import BACKENDS
from .kernels import GOAL_REWARD, TIE_TOLERANCE
from .policy import _UNKNOWN_DISTANCE, _UNKNOWN_FEEDBACK
from .tasks import NUM_ACTIONS

try:
    import numba
    from numba import njit
except ImportError:  # the optional extra "compiled" is not installed
    numba = None

_SOFTPLUS_THRESHOLD = 20.0  # torch's softplus returns x itself above it
_MASK32 = 0xFFFFFFFF
_threads: int | None = None  # set_threads; None: one per CPU core


def threads() -> int:
    """The threads the compiled loops use (default: one per CPU core)."""
    return _threads or os.cpu_count() or 1


def set_threads(count: int) -> None:
    """Sets :func:`threads` (``count >= 1``).

    Examples:
        >>> previous = threads(); set_threads(1); threads()
        1
        >>> set_threads(previous)
    """
    global _threads
    if count < 1:
        raise ValueError(f"threads: expected an integer >= 1, got {count}")
    _threads = count


def available() -> bool:
    """Whether numba imports (the ``compiled`` extra)."""
    return numba is not None


def select_backend(backend: str, device: torch.device | str) -> str:
    """The backend that runs: ``"torch"`` or ``"compiled"``.

    ``"auto"`` picks ``"compiled"`` on the CPU when numba imports, else ``"torch"``.

    Raises:
        ValueError: an unknown name, or ``"compiled"`` off the CPU or without numba.

    Examples:
        >>> select_backend("torch", torch.device("cpu"))
        'torch'
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    try:
        device = torch.device(device)
    except RuntimeError:
        raise ValueError(f"device: expected a torch device such as 'cpu' or 'cuda', got {device!r}") from None
    if backend == "auto":
        return "compiled" if available() and device.type == "cpu" else "torch"
    if backend == "compiled":
        if not available():
            raise ValueError("backend='compiled' needs numba: pip install 'legiq-torch[compiled]' (or pip install numba)")
        if device.type != "cpu":
            raise ValueError(f"backend='compiled' runs on the CPU, got device {str(device)!r}; use backend='torch'")
    return backend


def run_compiled(learner, ints: torch.Tensor | None, gains: torch.Tensor | None, limit: int, sync_every: int):
    """Runs every run of ``learner`` to the end of its episodes (or ``limit`` steps).

    Mutates ``learner.state`` in place and fills the record buffers as the
    torch loop does, so the returned ``K`` (batched steps) equals its.

    Args:
        learner: a fresh :class:`~legiq_torch.learners.TabularLearner` on the CPU.
        ints: ``[limit, B, len(RECORD_FIELDS)]`` int16/int32 buffer, or ``None`` (no records).
        gains: ``[limit, B, G]`` float32 buffer, or ``None``.
        limit: the most batched steps.
        sync_every: the torch loop's check interval; ``K`` is rounded up to it
            as that loop's is (rows past a run's end record its frozen state).

    Returns:
        ``(K, wall_seconds)``.
    """
    state, params, cfg = learner.state, learner.params, learner.config
    if NUM_ACTIONS != 4:
        raise NotImplementedError(f"the compiled kernel is written for 4 actions, got NUM_ACTIONS = {NUM_ACTIONS}")
    tables = tuple(getattr(state, name).numpy() for name in (  # views: the kernel writes the learner's buffers
        "q", "feedback", "distances", "known", "target", "cell", "step", "episode", "clock", "episode_start",
        "visit_clock"))
    dtype = tables[0].dtype
    batch = state.batch_size
    agent = learner.agent
    options = agent.options

    def per_run(value, dtype_):
        return np.ascontiguousarray(torch.as_tensor(value).expand(batch).cpu().numpy().astype(dtype_))

    options_arrays = (
        per_run(options.normalize, np.bool_),
        per_run(options.q_squash if isinstance(options.q_squash, torch.Tensor) else options.q_squash == "paper", np.bool_),
        per_run(options.unknown_score if isinstance(options.unknown_score, torch.Tensor)
                else options.unknown_score == "prior_times_q", np.bool_),
        per_run(options.min_goals, np.int64),
    )
    # Every float constant in the tables' dtype, so float32 tables get float32 arithmetic.
    constants = np.array([GOAL_REWARD, 0.0, cfg.alpha, cfg.gamma, TIE_TOLERANCE, _UNKNOWN_DISTANCE,
                          _UNKNOWN_FEEDBACK, _SOFTPLUS_THRESHOLD, 1.0, math.inf], dtype=dtype)
    counts = np.arange(cfg.max_steps + 2, dtype=dtype)  # whole numbers 0 .. max_steps + 1 in the dtype
    statics = (
        params.transitions.numpy(),
        params.goal_index.numpy(),
        params.start.numpy(),
        params.row_offset.numpy(),
        agent.decision_stream().keys.numpy().astype(np.int64) & _MASK32,
        agent.epsilon.flatten().numpy(),
        agent.epsilon_rows.numpy(),
        agent.log_prior.numpy(),
        *options_arrays,
        constants,
        counts,
    )
    record = ints is not None
    ints_view = ints.numpy() if record else np.zeros((0, 0, 0), np.int16)  # never written
    gains_view = gains.numpy() if record else np.zeros((0, 0, 0), np.float32)
    flags = (learner.modified, cfg.distances == "relaxed", cfg.episodes, cfg.max_steps)
    count = max(1, min(threads(), batch))
    bounds = [batch * i // count for i in range(count + 1)]
    began = time.perf_counter()

    def call(steps: int, learning: bool) -> None:
        def part(i: int) -> None:
            _runs(*tables, *statics, *flags, bounds[i], bounds[i + 1], steps, learning, record, ints_view, gains_view)

        if count == 1:
            part(0)
            return
        with ThreadPoolExecutor(count) as pool:  # the kernel releases the GIL
            list(pool.map(part, range(count)))

    call(limit, True)
    steps = int(tables[8].max())  # the longest run's clock
    steps = min(limit, -(-steps // sync_every) * sync_every)
    if record:
        call(steps, False)
    wall = time.perf_counter() - began
    agent.decision_step.fill_(steps)
    return steps, wall



if numba is not None:

    @njit(cache=True, inline="always")
    def _mix32(x):
        """:func:`legiq_torch.random_streams.mix32_int` on an int64 holding a 32-bit word."""
        x ^= x >> 16
        x = (x * 0x21F0AAAD) & 0xFFFFFFFF
        x ^= x >> 15
        x = (x * 0x735A2D97) & 0xFFFFFFFF
        return x ^ (x >> 15)

    @njit(cache=True, inline="always")
    def _word(key, counter):
        """Word ``counter`` (``k * slots + slot``) of the stream with ``key``, as :func:`draw_words`."""
        return _mix32(_mix32(counter & 0xFFFFFFFF) ^ key)

    @njit(cache=True, inline="always")
    def _softplus(x, threshold):
        return x if x > threshold else math.log1p(math.exp(x))

    @njit(cache=True, inline="always")
    def _score_actions(s, t, goal, num_known, explore, modified, q, feedback, distances, known, start,
                       log_prior, normalize, paper_squash, times_q, min_goals, constants, counts, scores):
        """The action scores (highest wins) of one run (its tables ``q [Gq, S, 4]``, ``feedback [S, 4]``,
        ``distances [G, S]``, ``known [G]``) in cell ``s`` at episode step ``t``, into ``scores`` ``[4]``:
        :func:`legiq_torch.policy.exploit_scores` or :func:`~legiq_torch.policy.explore_scores`
        (modified), the epsilon-greedy rule (original)."""
        num_goals = known.shape[0]
        _, zero, _, _, _, far, unseen, threshold, _, inf = constants
        if not modified:
            for a in range(4):
                scores[a] = zero if explore else q[0, s, a]
        else:
            prior = log_prior[num_known]
            here = max(goal, 0)
            from_start = distances[here, start]
            for a in range(4):
                x = feedback[s, a]
                seen = x >= 0
                dist_next = distances[here, max(x, 0)]
                computable = seen and dist_next != inf and goal >= 0
                legibility = zero
                if computable:
                    gain_target = from_start - dist_next
                    if normalize:
                        # -logsumexp over the usable goals of gain_g - gain_E, as torch.logsumexp computes it
                        top = -inf
                        for g in range(num_goals):
                            if known[g] and distances[g, x] != inf:
                                top = max(top, (distances[g, start] - distances[g, x]) - gain_target)
                        total = zero
                        for g in range(num_goals):
                            if known[g] and distances[g, x] != inf:
                                total += math.exp(((distances[g, start] - distances[g, x]) - gain_target) - top)
                        legibility = -(math.log(total) + top)
                    else:
                        legibility = (gain_target - counts[t + 1]) + prior
                if explore:
                    if not seen:
                        scores[a] = unseen
                    elif goal < 0:
                        scores[a] = zero
                    else:
                        scores[a] = -legibility if computable else far
                else:
                    value = q[here, s, a]
                    if num_known >= min_goals:
                        squashed = -_softplus(value if paper_squash else -value, threshold)
                        if computable:
                            scores[a] = legibility + squashed
                        else:
                            scores[a] = prior + squashed if times_q else prior
                    else:
                        scores[a] = value if num_known > 0 else zero

    @njit(cache=True, inline="always")
    def _pick(scores, tolerance, key, base):
        """:func:`legiq_torch.kernels.tie_break_argmax`: the best of ``scores`` ``[4]``, ties within
        ``tolerance`` to the largest key (words ``base + 1 .. base + 4`` of the stream)."""
        floor = max(max(scores[0], scores[1]), max(scores[2], scores[3])) - tolerance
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
                    next_best = max(next_best, q[g, next_cell, a])
            current = q[g, s, action]
            q[g, s, action] = current + alpha * (((reward if hit else zero) + gamma * next_best) - current)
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
                            best = min(best, distances[g, x] + one)
                    if best < distances[g, s]:
                        distances[g, s] = best
                        changed = True

    @njit(cache=True, nogil=True)
    def _runs(q, feedback, distances, known, target, cell, step, episode, clock, episode_start, visit_clock,
              transitions, goal_index, start, row_offset, keys, epsilon, epsilon_rows, log_prior, normalize,
              paper_squash, times_q, min_goals, constants, counts, modified, relaxed, episodes, max_steps,
              first, last, limit, learning, record, ints, gains):
        """Runs ``first .. last - 1`` up to batched step ``limit``: to the end of their episodes when
        ``learning``, else (records only) their frozen state's decisions from their clock on.

        A run's scalars live in locals for the whole loop (written back at its end), so that
        the compiler need not reload them after every table store."""
        num_actions, num_goals = q.shape[3], known.shape[1]
        slots = 1 + num_actions + num_goals
        scores = np.empty(4, q.dtype)
        frozen = np.empty((2, 4), q.dtype)  # a finished run's exploit and explore scores
        constants = (constants[0], constants[1], constants[2], constants[3], constants[4], constants[5],
                     constants[6], constants[7], constants[8], constants[9])  # scalars: never reloaded
        for b in range(first, last):
            q_b, feedback_b, distances_b, known_b, visit_b = q[b], feedback[b], distances[b], known[b], visit_clock[b]
            key, home, offset, eps_row = keys[b], start[b], row_offset[b], epsilon_rows[b]
            normalize_b, paper_b, times_q_b, min_goals_b = normalize[b], paper_squash[b], times_q[b], min_goals[b]
            s, t, e, k, began, goal = cell[b], step[b], episode[b], clock[b], episode_start[b], target[b]
            num_known = 0
            for g in range(num_goals):
                if known_b[g]:
                    num_known += 1
            if not learning and k < limit:  # a finished run's scores are the same at every step
                for explore in (False, True):
                    _score_actions(s, t, goal, num_known, explore, modified, q_b, feedback_b, distances_b, known_b,
                                   home, log_prior, normalize_b, paper_b, times_q_b, min_goals_b, constants, counts,
                                   frozen[int(explore)])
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
                                   home, log_prior, normalize_b, paper_b, times_q_b, min_goals_b, constants, counts,
                                   scores)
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

