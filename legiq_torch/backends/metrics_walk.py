"""The compiled metrics walk (numba): one pass over a batch's step records that tallies each run's
legibility sums, the compiled twin of :func:`legiq_torch.results.metrics.vectorized_tally`, as
:mod:`legiq_torch.backends.cpu_kernel` is the compiled twin of the torch step rule.

:func:`~legiq_torch.results.metrics.compiled_tally` gathers the arrays and calls
:func:`walk_over_threads`; the sums are the vectorised tally's bit for bit, but the agent
reading's ``exp``/``log`` (the C library's, not torch's), tested in ``tests/results/``.
"""

from __future__ import annotations

import numpy as np

from legiq_torch.backends.numba_environment import prepare_numba

prepare_numba()  # before numba loads and the kernels are decorated: a bad NUMBA_NUM_THREADS, a broken cache
from numba import njit  # noqa: E402

from legiq_torch.backends.cpu import over_threads  # noqa: E402
from legiq_torch.backends.selection import threads  # noqa: E402
from legiq_torch.backends.step_tally import tally_step  # noqa: E402


def walk_over_threads(runs: int, columns: tuple, gains: np.ndarray, statics: tuple, outputs: tuple) -> None:
    """:func:`walk_records` over the ``runs`` columns, split over the compiled loop's threads; writes ``outputs``."""
    over_threads(runs, threads(), lambda first, last: walk_records(first, last, *columns, gains, *statics, *outputs))


@njit(cache=True, nogil=True, _nrt=False)
def walk_records(first, last, active, episode, step, next_cell, explore, known, target, entered, run, gains,
                   posterior, row_offset, normalize, log_prior, sums, counts, goals, episode_steps,
                   grid_sums, grid_counts, episode_sums, episode_counts):
    """The tally of columns ``first .. last - 1`` (:func:`~legiq_torch.results.metrics.compiled_tally`), a column at a time: its episodes'
    goals, then its steps added in step order by :func:`~legiq_torch.backends.step_tally.tally_step` (the
    compiled loop writes each run's steps together, :meth:`~legiq_torch.agents.learners.TabularLearner.run`)."""
    num_steps = active.shape[0]
    for c in range(first, last):
        for k in range(num_steps):
            if active[k, c]:
                e = episode[k, c]
                if e < 0 or e >= goals.shape[1] or next_cell[k, c] < 0 or next_cell[k, c] >= grid_counts.shape[2]:
                    raise IndexError("run_metrics: a taken step's episode or cell lies outside the learner's")
                episode_steps[c, e] += 1.0
                goals[c, e] = max(goals[c, e], entered[k, c])
        for k in range(num_steps):
            if active[k, c]:
                e = episode[k, c]
                b = run[k, c]
                tally_step(sums, counts, grid_sums, grid_counts, episode_sums, episode_counts, c, e, goals[c, e],
                           target[k, c], row_offset[b] + next_cell[k, c], next_cell[k, c],
                           step[k, c] + 1, explore[k, c], known[k, c], gains, k, c, posterior, normalize[b],
                           log_prior)
