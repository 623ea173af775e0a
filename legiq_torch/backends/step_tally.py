"""One taken step added to a run's metrics tally (numba): the arithmetic the compiled metrics walk
(:mod:`legiq_torch.backends.metrics_walk`, over step records) and the compiled learning loop
(:mod:`legiq_torch.backends.cpu_kernel`, streaming, without records) share, so that both give the
same sums bit for bit.

A tally is the tuple ``(sums [3, 5, B], counts [3, 5, B], goals [B, E], episode_steps [B, E],
grid_sums [2, B, S], grid_counts [4, B, S], episode_sums [B, E], episode_counts [B, E])``, the arrays
of :class:`legiq_torch.results.metrics.StepTally`; :func:`tally_step` adds one step of column ``c``
to six of them (the episodes' goals and lengths are their callers'), in step order.

Like every kernel here, these compile without numba's reference counting (``_nrt=False``): they
allocate nothing, and counting the references of the arrays they take and index made the walk
over an N = 51 run's steps 15x slower (0.09 s against 0.006 s, measured).
"""

from __future__ import annotations

import math

import numpy as np

from legiq_torch.backends.numba_environment import prepare_numba

prepare_numba()  # before numba loads and the kernels are decorated: a bad NUMBA_NUM_THREADS, a broken cache
from numba import njit  # noqa: E402


@njit(cache=True, _nrt=False)
def agent_score(gains, k, c, goal, steps_next, normalize, log_prior):
    """:func:`legiq_torch.core.scores.agent_legibility` of one step for ``goal``, from the step's
    ``gains[k, c]`` ``[G]`` (``gains`` float32 ``[steps, columns, G]``, as recorded: nan or inf for a goal
    unknown to the agent)."""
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


@njit(cache=True, inline="always", _nrt=False)
def _add(sums, counts, reading, mask, column, value):
    sums[reading, mask, column] += value
    counts[reading, mask, column] += 1.0


@njit(cache=True, inline="always", _nrt=False)
def tally_step(sums, counts, grid_sums, grid_counts, episode_sums, episode_counts, c, e, gstar, target, row, cell,
               steps_next, explore, known, gains, k, column, posterior, normalize, log_prior):
    """Adds one taken step of column ``c`` (episode ``e``, which ended in goal ``gstar``, -1 none) to
    the tally's arrays: the step entered ``cell`` (row ``row`` of ``posterior`` ``[cells of every grid, G]``,
    float64) at episode step ``steps_next - 1``, with the episode's ``target`` goal (-1 none),
    ``explore``, ``known`` goals and the step's ``gains[k, column]`` (:func:`agent_score`); ``normalize``
    and ``log_prior``
    ``[G + 1]`` (float64) are the agent's score's."""
    num_goals = posterior.shape[1]
    ended = gstar >= 0
    observer = posterior[row, gstar] if ended else math.nan
    aim = target if target >= 0 else gstar
    on_target = posterior[row, aim] if aim >= 0 else 1.0 / num_goals
    agent = agent_score(gains, k, column, gstar, steps_next, normalize, log_prior) if ended else math.nan
    for reading in range(3):
        value = observer if reading == 0 else (on_target if reading == 1 else agent)
        if math.isnan(value):
            continue
        if explore:
            _add(sums, counts, reading, 3, c, value)
        else:
            if known == num_goals:
                _add(sums, counts, reading, 0, c, value)
            if known == 1:
                _add(sums, counts, reading, 1, c, value)
            _add(sums, counts, reading, 2, c, value)
        _add(sums, counts, reading, 4, c, value)
    phase = 1 if explore else 0
    grid_counts[2 + phase, c, cell] += 1.0
    if ended:
        grid_sums[phase, c, cell] += observer
        grid_counts[phase, c, cell] += 1.0
        if not explore:
            episode_sums[c, e] += observer
            episode_counts[c, e] += 1.0
