"""Run ids: the index of each learning run's random stream, packed from its size, task and run number.

A run's stream is ``(seed, run_id)`` (:func:`~legiq_torch.core.stream_words.run_key`); the
experiment gives run ``r`` of a task the same id in every configuration, so configurations are
compared on the same seeds. :func:`check_run_ids` asks, before any work, that every run of a spec
gets an id of its own (the paper's specs use a few hundred of the 2**20 run numbers). Torch-free,
so the console commands check a spec's range before they load torch.
"""

from __future__ import annotations

from legiq_torch.core.layout_files import PAPER_TASKS

# The bits of a run id: size (8), task index (4), run (20).
_RUN_ID_FIELDS = (("size", 8), ("task_index", 4), ("run", 20))


def run_id(task_index: int, size: int, run: int) -> int:
    """The stream index of run ``run`` of task ``task_index`` at ``size`` (< 2**32),
    packed as size (8 bits), task index (4 bits) and run (20 bits).

    Raises:
        ValueError: a value does not fit its bits (two runs would share a stream).

    Examples:
        >>> hex(run_id(2, 9, 5))
        '0x9200005'
    """
    values = {"size": size, "task_index": task_index, "run": run}
    for name, bits in _RUN_ID_FIELDS:
        if not 0 <= values[name] < 1 << bits:
            raise ValueError(f"run_id: {name} must be in [0, {1 << bits}) to get a stream of its own, got {values[name]}")
    return (size << 24) | (task_index << 20) | run


def task_indices(tasks: tuple[str, ...]) -> list[int]:
    """The task index of each of ``tasks`` in its runs' ids: a paper's task keeps its own
    (its place in ``PAPER_TASKS``) in any spec, another takes ``len(PAPER_TASKS)`` plus its place in ``tasks``.

    Examples:
        >>> task_indices(("between", "corners", "classic"))
        [2, 4, 0]
    """
    return [PAPER_TASKS.index(name) if name in PAPER_TASKS else len(PAPER_TASKS) + i for i, name in enumerate(tasks)]


def check_run_ids(tasks: tuple[str, ...], sizes: tuple[int, ...], runs: int, what: str = "runs") -> None:
    """Raises a one-line ``ValueError`` unless runs ``0 .. runs - 1`` of every task and size get a run id
    (a random stream) of their own: a task index below 16, a size below 256 and fewer than 2**20 runs per
    task (``what`` names the run count in the message). Asked before any work, not at the loop that overflows.

    Examples:
        >>> check_run_ids(("classic",), (9,), 2**20 + 1, "runs")
        Traceback (most recent call last):
        ValueError: runs: 1048577 runs per task and size do not fit the run ids' 20-bit run index (at most 1048576)
    """
    fields = dict(_RUN_ID_FIELDS)
    for name, index in zip(tasks, task_indices(tasks)):
        if index >= 1 << fields["task_index"]:
            raise ValueError(f"tasks: task {name!r} would take task index {index}, past the run ids' 4-bit index "
                             f"(the paper's tasks 0 to 2, another task 3 plus its place in tasks); run at most "
                             f"{(1 << fields['task_index']) - len(PAPER_TASKS)} tasks at once")
    for size in sizes:
        if size >= 1 << fields["size"]:
            raise ValueError(f"sizes: expected sizes below {1 << fields['size']} (the run ids' 8-bit size), got {size}")
    if runs > 1 << fields["run"]:
        raise ValueError(f"{what}: {runs} runs per task and size do not fit the run ids' "
                         f"{fields['run']}-bit run index (at most {1 << fields['run']})")
