"""The compiled CPU backend: each learning run as one compiled loop (numba), the runs split over threads.

:func:`run_compiled` launches :func:`~legiq_torch.backends.cpu_kernel.run_one`, the
compiled step rule, on the CPU. Runs are independent, so the loop over runs is split
over ``threads`` threads (``TabularLearner.run(threads=...)``, default
:func:`~legiq_torch.backends.selection.threads`: every core numba sees; Python
threads, as the kernel releases the GIL: :func:`over_threads`). numba's own threading
layers were measured and rejected: its OpenMP runtime, once launched, slowed torch's
CPU kernels in the same process about sixfold, and a ``parallel=True`` build of this
kernel (numba 0.68, any layer) lost the per-run scalar write-backs at the end of
:func:`~legiq_torch.backends.cpu_kernel.run_one`.

It takes the kernel's arguments, the learner's torch tables among them, and reads and
writes them in place through ``.numpy()`` views (no copies). Select it with
``TabularLearner.run(backend="compiled")`` (or ``"auto"``). Importing this module
imports numba (the ``compiled`` extra).
"""

from __future__ import annotations

import threading

import numpy as np
import torch

from legiq_torch.backends.numba_environment import prepare_numba

prepare_numba()  # before numba loads and the kernels are decorated: a bad NUMBA_NUM_THREADS, a broken cache
from numba import njit  # noqa: E402

from legiq_torch.backends.cpu_kernel import run_kernel, run_one  # noqa: E402
from legiq_torch.backends.selection import thread_count  # noqa: E402


def run_compiled(arguments: tuple, limit: int, sync_every: int, threads: int | None = None) -> tuple[int, float]:
    """:func:`~legiq_torch.backends.cpu_kernel.run_kernel` on the CPU, the runs split over
    ``threads`` threads (default :func:`~legiq_torch.backends.selection.threads`); the
    results do not depend on the count.

    Args:
        arguments: ``(tables, statics, flags, outputs)`` of CPU tensors, as
            :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments` gathers them.
        limit: the most batched steps, as :func:`~legiq_torch.backends.cpu_kernel.run_kernel`'s.
        sync_every: the torch loop's check interval, as
            :func:`~legiq_torch.backends.cpu_kernel.run_kernel`'s.
        threads: the CPU threads.

    Returns:
        ``(K, wall_seconds)``.
    """
    batch, count = arguments[0][0].shape[0], thread_count(threads)  # the runs of q [B, Gq, S, A]

    def launch(arrays, limit_: int, learning: bool) -> None:
        over_threads(batch, count, lambda first, last: _runs(first, last, *arrays, limit_, learning))

    return run_kernel(arguments, limit, sync_every, torch.Tensor.numpy, launch)


def over_threads(items: int, count: int, work) -> None:
    """``work(first, last)`` over ``range(items)`` split into ``count`` contiguous shares (at most one
    per item): the first on the calling thread, each other on a Python thread of its own; ``work`` is a
    compiled kernel that releases the GIL. A worker's exception is raised here once every share is done.

    The calling thread's own share needs no thread start: a pool's threads, each waiting for the GIL the
    caller held, began their shares up to 3 ms late (B = 1,024 on classic 9: a third of the loop).

    Examples:
        >>> shares = []
        >>> over_threads(5, 2, lambda first, last: shares.append((first, last)))
        >>> sorted(shares)
        [(0, 2), (2, 5)]
    """
    count = max(1, min(count, items))
    bounds = [items * i // count for i in range(count + 1)]
    errors: list[BaseException] = []

    def share(i: int) -> None:
        try:
            work(bounds[i], bounds[i + 1])
        except BaseException as error:  # noqa: BLE001 -- raised on the calling thread below
            errors.append(error)

    workers = [threading.Thread(target=share, args=(i,), daemon=True) for i in range(1, count)]
    for worker in workers:
        worker.start()
    try:
        work(bounds[0], bounds[1])
    finally:
        for worker in workers:
            worker.join()
    if errors:
        raise errors[0]


@njit(cache=True, nogil=True)
def _runs(first, last, tables, statics, flags, outputs, limit, learning):
    """:func:`~legiq_torch.backends.cpu_kernel.run_one` for runs ``first .. last - 1``: one CPU thread's share."""
    scores = np.empty((3, 4), tables[0].dtype)  # run_one's scores and frozen scores
    path = np.empty((flags[3], 4), np.int32)  # [max_steps, 4] an episode's steps
    path_gains = np.empty((flags[3], 1, tables[3].shape[1]), np.float32)  # [max_steps, 1, G] and their gains
    for b in range(first, last):
        run_one(b, tables, statics, flags, outputs, limit, learning, (scores[0], scores[1:], path, path_gains))
