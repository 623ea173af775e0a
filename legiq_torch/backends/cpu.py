"""The compiled CPU backend: each learning run as one compiled loop (numba).

The fast loop of :meth:`~legiq_torch.agents.learners.TabularLearner.run` steps all
runs together, about 150 small torch ops per batched step; at the paper's
batch sizes that is dispatcher overhead, not arithmetic. Here the same step
rule runs per run in machine code: a run's tables (a few KB) stay in L1 and a
step is a few dozen scalar operations. Runs are independent, so the loop over
runs is split over ``threads`` threads (``TabularLearner.run(threads=...)``,
default :func:`threads`: every core numba sees; Python threads, as the kernel
releases the GIL). numba's own threading layers were measured and rejected:
its OpenMP runtime, once launched, slowed torch's CPU kernels in the same
process about sixfold, and a ``parallel=True`` build of this kernel (numba
0.68, any layer) lost the per-run scalar write-backs at the end of
:func:`run_one`.

:func:`run_one`, one run's whole loop, is the step rule of both compiled
backends: this module's CPU loop and the GPU kernel of
:mod:`legiq_torch.backends.cuda`, for which numba compiles the same function.

It reads and writes the learner's torch tables in place through ``.numpy()``
views and writes the same per-step records as the torch loop, with the same
decisions:

* the counter-based streams of :mod:`legiq_torch.core.random_streams` (the draws
  of a run's step ``k`` are hashed from its key and ``k``, the run's clock);
* per-run epsilon schedules and per-run shaping options;
* the tie rule of :func:`~legiq_torch.core.legibility.tie_break_argmax`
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

from legiq_torch.core.config import BACKENDS
from legiq_torch.core.grid import GOAL_REWARD
from legiq_torch.core.legibility import TIE_TOLERANCE
from legiq_torch.core.scores import _UNKNOWN_DISTANCE, _UNKNOWN_FEEDBACK
from legiq_torch.core.tasks import NUM_ACTIONS

try:
    import numba
    from numba import njit
    from numba.core.extending import overload
except ImportError:  # the optional extra "compiled" is not installed
    numba = None

_SOFTPLUS_THRESHOLD = 20.0  # torch's softplus returns x itself above it
_MASK32 = 0xFFFFFFFF
_threads: int | None = None  # set_threads; None: numba's thread count


def threads() -> int:
    """The threads the compiled CPU loop uses by default: :func:`set_threads`'s count, else
    every core numba sees (``numba.config.NUMBA_NUM_THREADS``: the CPU count unless the
    ``NUMBA_NUM_THREADS`` environment variable says otherwise)."""
    if _threads is not None:
        return _threads
    return numba.config.NUMBA_NUM_THREADS if numba is not None else os.cpu_count() or 1


def thread_count(count: int | None) -> int:
    """``count`` checked (an integer >= 1), or :func:`threads` for ``None``.

    Raises:
        ValueError: ``count`` is not an integer >= 1.

    Examples:
        >>> thread_count(2)
        2
    """
    if count is None:
        return threads()
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"threads: expected an integer >= 1, got {count!r}")
    return count


def set_threads(count: int) -> None:
    """Sets :func:`threads` (``count >= 1``).

    Examples:
        >>> previous = threads(); set_threads(1); threads()
        1
        >>> set_threads(previous)
    """
    global _threads
    _threads = thread_count(count)


def available() -> bool:
    """Whether numba imports (the ``compiled`` extra)."""
    return numba is not None


def cuda_available() -> bool:
    """Whether the ``cuda`` backend can run: numba's CUDA target imports and finds a GPU
    (or its simulator is on). Imports ``numba.cuda`` (about 0.1 s), so only asked for
    when a backend on a GPU is wanted."""
    if numba is None:
        return False
    try:
        from legiq_torch.backends import cuda as compiled_cuda
    except ImportError:  # a numba without its CUDA target
        return False
    return compiled_cuda.available()


def select_backend(backend: str, device: torch.device | str) -> str:
    """The backend that runs: ``"torch"``, ``"compiled"`` or ``"cuda"``.

    ``"auto"`` picks ``"compiled"`` on the CPU when numba imports, ``"cuda"`` on a CUDA
    device when numba's CUDA target finds the GPU, else ``"torch"``. ``"cuda"`` also
    runs CPU learners under numba's CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``, tests).

    Raises:
        ValueError: an unknown name, or a backend that cannot run on ``device`` here.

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
        if device.type == "cpu":
            return "compiled" if available() else "torch"
        return "cuda" if device.type == "cuda" and cuda_available() else "torch"
    if backend == "compiled":
        if not available():
            raise ValueError("backend='compiled' needs numba: pip install 'legiq-torch[compiled]' (or pip install numba)")
        if device.type != "cpu":
            raise ValueError(f"backend='compiled' runs on the CPU, got device {str(device)!r}; use backend='cuda'")
    if backend == "cuda":
        if not cuda_available():
            raise ValueError("backend='cuda' needs numba's CUDA target and a GPU: pip install 'legiq-torch[gpu]'")
        simulated = numba.config.ENABLE_CUDASIM
        if device.type != "cuda" and not simulated:
            raise ValueError(f"backend='cuda' runs on a CUDA device, got device {str(device)!r}; "
                             "use backend='compiled' on the CPU")
    return backend


def kernel_arguments(learner, ints: torch.Tensor | None, gains: torch.Tensor | None, as_array) -> tuple:
    """``(tables, statics, flags, outputs)``: :func:`run_one`'s inputs for the runs of ``learner``.

    ``tables`` are views of the learner's state (the kernel writes them in place),
    ``statics`` its grids, streams, schedules, options and constants, ``flags``
    ``(modified, relaxed, episodes, max_steps)``, ``outputs`` ``(record, ints, gains)``.
    ``as_array`` maps a tensor on the learner's device to the kernel's array type:
    ``Tensor.numpy`` on the CPU, ``numba.cuda.as_cuda_array`` on a GPU (no copies of
    the tables either way).

    Args:
        learner: a fresh :class:`~legiq_torch.agents.learners.TabularLearner`.
        ints: ``[limit, B, len(RECORD_FIELDS)]`` int16/int32 buffer, or ``None`` (no records).
        gains: ``[limit, B, G]`` float32 buffer, or ``None``.
        as_array: ``torch.Tensor -> array``.
    """
    state, params, cfg, agent = learner.state, learner.params, learner.config, learner.agent
    if NUM_ACTIONS != 4:
        raise NotImplementedError(f"the compiled kernel is written for 4 actions, got NUM_ACTIONS = {NUM_ACTIONS}")
    tables = tuple(as_array(getattr(state, name)) for name in (
        "q", "feedback", "distances", "known", "target", "cell", "step", "episode", "clock", "episode_start",
        "visit_clock"))
    dtype, device, batch = state.q.dtype, state.q.device, state.batch_size
    options = agent.options

    def per_run(value, dtype_) -> torch.Tensor:  # [B]
        return torch.as_tensor(value).to(device=device, dtype=dtype_).expand(batch).contiguous()

    options_arrays = (
        per_run(options.normalize, torch.bool),
        per_run(options.q_squash if isinstance(options.q_squash, torch.Tensor) else options.q_squash == "paper",
                torch.bool),
        per_run(options.unknown_score if isinstance(options.unknown_score, torch.Tensor)
                else options.unknown_score == "prior_times_q", torch.bool),
        per_run(options.min_goals, torch.int64),
    )
    # Every float constant in the tables' dtype, so float32 tables get float32 arithmetic.
    constants = torch.tensor([GOAL_REWARD, 0.0, cfg.alpha, cfg.gamma, TIE_TOLERANCE, _UNKNOWN_DISTANCE,
                              _UNKNOWN_FEEDBACK, _SOFTPLUS_THRESHOLD, 1.0, math.inf], dtype=dtype, device=device)
    counts = torch.arange(cfg.max_steps + 2, dtype=dtype, device=device)  # whole numbers 0 .. max_steps + 1
    statics = tuple(as_array(tensor) for tensor in (
        params.transitions,
        params.goal_index,
        params.start,
        params.row_offset,
        agent.decision_stream().keys.to(torch.int64) & _MASK32,
        agent.epsilon.flatten(),
        agent.epsilon_rows,
        agent.log_prior,
        *options_arrays,
        constants,
        counts,
    ))
    record = ints is not None
    if not record:  # never written (one element, not none: a GPU array view needs memory behind it)
        ints = torch.zeros((1, 1, 1), dtype=torch.int16, device=device)
        gains = torch.zeros((1, 1, 1), dtype=torch.float32, device=device)
    flags = (learner.modified, cfg.distances == "relaxed", cfg.episodes, cfg.max_steps)
    return tables, statics, flags, (record, as_array(ints), as_array(gains))


def run_kernel(learner, ints: torch.Tensor | None, gains: torch.Tensor | None, limit: int, sync_every: int,
               as_array, launch) -> tuple[int, float]:
    """Runs every run of ``learner`` to the end of its episodes (or ``limit`` steps) with a
    backend's ``launch`` of :func:`run_one` over all runs.

    Mutates ``learner.state`` in place and fills the record buffers as the
    torch loop does, so the returned ``K`` (batched steps) equals its.

    Args:
        learner: a fresh :class:`~legiq_torch.agents.learners.TabularLearner`.
        ints: ``[limit, B, len(RECORD_FIELDS)]`` int16/int32 buffer, or ``None`` (no records).
        gains: ``[limit, B, G]`` float32 buffer, or ``None``.
        limit: the most batched steps.
        sync_every: the torch loop's check interval; ``K`` is rounded up to it
            as that loop's is (rows past a run's end record its frozen state).
        as_array: as :func:`kernel_arguments`'.
        launch: ``(arguments, limit, learning) -> None``, returning when every run is done.

    Returns:
        ``(K, wall_seconds)``.
    """
    arguments = kernel_arguments(learner, ints, gains, as_array)
    began = time.perf_counter()
    launch(arguments, limit, True)
    steps = int(learner.state.clock.max())  # the longest run's clock
    steps = min(limit, -(-steps // sync_every) * sync_every)
    if ints is not None:
        launch(arguments, steps, False)
    wall = time.perf_counter() - began
    learner.agent.decision_step.fill_(steps)
    return steps, wall


def run_compiled(learner, ints: torch.Tensor | None, gains: torch.Tensor | None, limit: int, sync_every: int,
                 threads: int | None = None) -> tuple[int, float]:
    """:func:`run_kernel` on the CPU, the runs split over ``threads`` threads
    (default :func:`threads`); the results do not depend on the count.

    Examples:
        >>> from legiq_torch import paper_task
        >>> from legiq_torch.core.config import paper_config
        >>> from legiq_torch.agents.learners import make_learner
        >>> learner = make_learner(paper_task("classic", 3), paper_config("original", 3, episodes=2), 2)
        >>> run_compiled(learner, None, None, limit=500, sync_every=64, threads=2)[0] > 0
        True
    """
    batch, count = learner.state.batch_size, thread_count(threads)

    def launch(arguments, limit_: int, learning: bool) -> None:
        over_threads(batch, count, lambda first, last: _runs(first, last, *arguments, limit_, learning))

    return run_kernel(learner, ints, gains, limit, sync_every, torch.Tensor.numpy, launch)


def over_threads(items: int, count: int, work) -> None:
    """``work(first, last)`` over ``range(items)`` split into ``count`` contiguous shares (at most one
    per item), each on its own Python thread; ``work`` is a compiled kernel that releases the GIL.

    Examples:
        >>> shares = []
        >>> over_threads(5, 2, lambda first, last: shares.append((first, last)))
        >>> sorted(shares)
        [(0, 2), (2, 5)]
    """
    count = max(1, min(count, items))
    bounds = [items * i // count for i in range(count + 1)]
    if count == 1:
        work(0, items)
        return
    with ThreadPoolExecutor(count) as pool:
        list(pool.map(lambda i: work(bounds[i], bounds[i + 1]), range(count)))


def rounded_product(a, b):
    """``a * b`` rounded to the type, never fused with a following add (kernels only).

    The CPU code generator never fuses without fast-math; the GPU's does unless told,
    which would change the last bit of a Q update: :mod:`legiq_torch.backends.cuda`
    overloads this with the round-to-nearest product intrinsics.
    """
    return a * b


if numba is not None:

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

    @njit(cache=True, inline="always")
    def _mix32(x):
        """:func:`legiq_torch.core.stream_words.mix32_int` on an int64 holding a 32-bit word."""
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
        :func:`legiq_torch.core.scores.exploit_scores` or :func:`~legiq_torch.core.scores.explore_scores`
        (modified), the epsilon-greedy rule (original)."""
        num_goals = known.shape[0]
        _, zero, _, _, _, far, unseen, threshold, _, inf = constants
        if not modified:
            for a in range(4):
                scores[a] = zero if explore else q[0, s, a]
        else:
            prior = log_prior[num_known]
            here = _larger(goal, 0)
            from_start = distances[here, start]
            for a in range(4):
                x = feedback[s, a]
                seen = x >= 0
                dist_next = distances[here, _larger(x, 0)]
                computable = seen and dist_next != inf and goal >= 0
                legibility = zero
                if computable:
                    gain_target = from_start - dist_next
                    if normalize:
                        # -logsumexp over the usable goals of gain_g - gain_E, as torch.logsumexp computes it
                        top = -inf
                        for g in range(num_goals):
                            if known[g] and distances[g, x] != inf:
                                top = _larger(top, (distances[g, start] - distances[g, x]) - gain_target)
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

        The step rule of every backend that compiles it: the CPU loop :func:`_runs` and the
        GPU kernel of :mod:`legiq_torch.backends.cuda` (numba compiles this one function for
        either target). ``tables``, ``statics``, ``flags`` and ``outputs`` are
        :func:`kernel_arguments`'; ``scores`` ``[4]`` and ``frozen`` ``[2, 4]`` (a finished
        run's exploit and explore scores) are scratch. The run's scalars live in locals for
        the whole loop (written back at its end), so that the compiler need not reload them
        after every table store."""
        q, feedback, distances, known, target, cell, step, episode, clock, episode_start, visit_clock = tables
        (transitions, goal_index, start, row_offset, keys, epsilon, epsilon_rows, log_prior, normalize, paper_squash,
         times_q, min_goals, constants, counts) = statics
        modified, relaxed, episodes, max_steps = flags
        record, ints, gains = outputs
        num_actions, num_goals = q.shape[3], known.shape[1]
        slots = 1 + num_actions + num_goals
        constants = (constants[0], constants[1], constants[2], constants[3], constants[4], constants[5],
                     constants[6], constants[7], constants[8], constants[9])  # scalars: never reloaded
        q_b, feedback_b, distances_b, known_b, visit_b = q[b], feedback[b], distances[b], known[b], visit_clock[b]
        key, home, offset, eps_row = keys[b], start[b], row_offset[b], epsilon_rows[b]
        normalize_b, paper_b, times_q_b, min_goals_b = normalize[b], paper_squash[b], times_q[b], min_goals[b]
        s, t, e, k, began, goal = cell[b], step[b], episode[b], clock[b], episode_start[b], target[b]
        num_known = 0
        for g in range(num_goals):
            if known_b[g]:
                num_known += 1
        if not learning and k < limit:  # a finished run's scores are the same at every step
            for which in range(2):
                _score_actions(s, t, goal, num_known, which == 1, modified, q_b, feedback_b, distances_b, known_b,
                               home, log_prior, normalize_b, paper_b, times_q_b, min_goals_b, constants, counts,
                               frozen[which])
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

    @njit(cache=True, nogil=True)
    def _runs(first, last, tables, statics, flags, outputs, limit, learning):
        """:func:`run_one` for runs ``first .. last - 1``: one CPU thread's share."""
        scratch = np.empty((3, 4), tables[0].dtype)  # run_one's scores and frozen scores
        for b in range(first, last):
            run_one(b, tables, statics, flags, outputs, limit, learning, scratch[0], scratch[1:])
