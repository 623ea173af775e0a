"""The compiled metrics walk (numba): one pass over a batch's step records that tallies each run's
legibility sums, the compiled twin of :func:`legiq_torch.results.metrics.vectorized_tally`, as
:mod:`legiq_torch.backends.cpu_kernel` is the compiled twin of the torch step rule.

:func:`~legiq_torch.results.metrics.compiled_tally` gathers the arrays and calls
:func:`walk_over_threads`; the sums are the vectorised tally's bit for bit, but the agent
reading's ``exp``/``log`` (the C library's, not torch's), tested in ``tests/results/``.
"""

from __future__ import annotations

import math

import numpy as np

from legiq_torch.backends.numba_environment import prepare_numba

prepare_numba()  # before numba loads and the kernels are decorated: a bad NUMBA_NUM_THREADS, a broken cache
from numba import njit  # noqa: E402

from legiq_torch.backends.cpu import over_threads  # noqa: E402
from legiq_torch.backends.selection import threads  # noqa: E402


def walk_over_threads(runs: int, columns: tuple, gains: np.ndarray, statics: tuple, outputs: tuple) -> None:
    """:func:`walk_records` over the ``runs`` columns, split over the compiled loop's threads; writes ``outputs``."""
    over_threads(runs, threads(), lambda first, last: walk_records(first, last, *columns, gains, *statics, *outputs))


@njit(cache=True, inline="always")
def _add(sums, counts, reading, mask, column, value):
    sums[reading, mask, column] += value
    counts[reading, mask, column] += 1.0

@njit(cache=True)
def _agent_score(gains, k, c, goal, steps_next, normalize, log_prior):
    """:func:`legiq_torch.core.scores.agent_legibility` of one recorded step for ``goal``."""
    num_goals = gains.shape[2]
    known = 0
    for g in range(num_goals):
        value = np.float64(gains[k, c, g])
        if not math.isnan(value) and value != math.inf:
            known += 1
    own = np.float64(gains[k, c, goal])
    if math.isnan(own) or own == math.inf:
        return math.nan  # the goal was unknown to the agent
    prior = log_prior[known]
    if own == -math.inf:
        return math.exp(prior)
    if not normalize:
        return math.exp((own - steps_next) + prior)
    top = -math.inf  # -logsumexp over the usable goals of gain_g - gain_goal, as torch.logsumexp
    for g in range(num_goals):
        value = np.float64(gains[k, c, g])
        if not math.isnan(value) and abs(value) != math.inf:
            top = max(top, value - own)
    total = 0.0
    for g in range(num_goals):
        value = np.float64(gains[k, c, g])
        if not math.isnan(value) and abs(value) != math.inf:
            total += math.exp((value - own) - top)
    return math.exp(-(math.log(total) + top))

@njit(cache=True, nogil=True)
def walk_records(first, last, active, episode, step, next_cell, explore, known, target, entered, run, gains,
                   posterior, row_offset, normalize, log_prior, sums, counts, goals, episode_steps,
                   grid_sums, grid_counts, episode_sums, episode_counts):
    """The tally of columns ``first .. last - 1`` (:func:`~legiq_torch.results.metrics.compiled_tally`), a column at a time: its episodes'
    goals, then its steps' scores added in step order (the compiled loop writes each run's steps
    together, :meth:`~legiq_torch.agents.learners.TabularLearner.run`)."""
    num_steps, num_goals = active.shape[0], posterior.shape[1]
    chance = 1.0 / num_goals
    for c in range(first, last):
        for k in range(num_steps):
            if active[k, c]:
                e = episode[k, c]
                if e < 0 or e >= goals.shape[1] or next_cell[k, c] < 0 or next_cell[k, c] >= grid_counts.shape[2]:
                    raise IndexError("run_metrics: a taken step's episode or cell lies outside the learner's")
                episode_steps[c, e] += 1.0
                goals[c, e] = max(goals[c, e], entered[k, c])
        for k in range(num_steps):
            if not active[k, c]:
                continue
            gstar = goals[c, episode[k, c]]
            ended = gstar >= 0
            b = run[k, c]
            row = row_offset[b] + next_cell[k, c]
            observer = posterior[row, gstar] if ended else math.nan
            aim = target[k, c] if target[k, c] >= 0 else gstar
            on_target = posterior[row, aim] if aim >= 0 else chance
            agent = _agent_score(gains, k, c, gstar, step[k, c] + 1, normalize[b], log_prior) if ended else math.nan
            x, n = explore[k, c], known[k, c]
            for reading in range(3):
                value = observer if reading == 0 else (on_target if reading == 1 else agent)
                if math.isnan(value):
                    continue
                if x:
                    _add(sums, counts, reading, 3, c, value)
                else:
                    if n == num_goals:
                        _add(sums, counts, reading, 0, c, value)
                    if n == 1:
                        _add(sums, counts, reading, 1, c, value)
                    _add(sums, counts, reading, 2, c, value)
                _add(sums, counts, reading, 4, c, value)
            cell = next_cell[k, c]
            phase = 1 if x else 0
            grid_counts[2 + phase, c, cell] += 1.0
            if ended:
                grid_sums[phase, c, cell] += observer
                grid_counts[phase, c, cell] += 1.0
                if not x:
                    episode_sums[c, episode[k, c]] += observer
                    episode_counts[c, episode[k, c]] += 1.0
