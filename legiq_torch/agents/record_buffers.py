"""What a fast-loop run records: the per-step integer fields (:data:`RECORD_FIELDS`), which runs keep
them (:func:`recorded_runs`) and the buffers the loops write them into (:func:`record_buffers`).

Examples:
    >>> from legiq_torch import paper_config, paper_task
    >>> from legiq_torch.core.grid import GridParams
    >>> params = GridParams.build(paper_task("classic", 3), 4)
    >>> ints, gains = record_buffers(params, paper_config("original", 3), 10, True, 2)
    >>> tuple(ints.shape), ints.dtype, tuple(gains.shape), ints.stride(1) > ints.stride(0)  # [K, R] views, run-major
    ((10, 2, 10), torch.int16, (10, 2, 2), True)
"""

from __future__ import annotations

from typing import Sequence

import torch

from legiq_torch.core.config import LearnerConfig
from legiq_torch.core.grid import GridParams

# Integer per-step record fields, in the column order of the packed buffer.
RECORD_FIELDS = (
    "active",  # the run took this step (False once it finished its episodes)
    "episode",  # episode index, 0-based
    "step",  # step within the episode, 0-based
    "cell",  # cell before the step
    "action",
    "explore",  # 1 if the step explored
    "target_goal",  # the episode's target goal, -1 none (always -1 for the original)
    "known_goals",  # number of goals known at the step (constant within an episode)
    "next_cell",  # cell after the move
    "goal_entered",  # goal entered, -1 none (reward is 10 exactly when >= 0)
)


def recorded_runs(record: bool | Sequence[int], batch: int) -> torch.Tensor:
    """``[R]`` the batch indices whose records :meth:`~legiq_torch.agents.learners.TabularLearner.run`
    keeps for its ``record``.

    Examples:
        >>> recorded_runs(True, 3).tolist(), recorded_runs(False, 3).tolist(), recorded_runs([2, 0], 3).tolist()
        ([0, 1, 2], [], [0, 2])
    """
    if isinstance(record, bool):
        return torch.arange(batch) if record else torch.zeros(0, dtype=torch.int64)
    runs = sorted({int(r) for r in record})
    if runs and not 0 <= runs[0] <= runs[-1] < batch:
        raise ValueError(f"record: expected run indices in 0 .. {batch - 1}, got {list(record)!r}")
    return torch.tensor(runs, dtype=torch.int64)


def record_buffers(grid: GridParams, config: LearnerConfig, limit: int, run_major: bool,
                   runs: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The record buffers of ``runs`` runs of ``limit`` batched steps on ``grid``'s device: ``ints``
    ``[limit, runs, len(RECORD_FIELDS)]`` (int16 where every field fits, else int32) and ``gains``
    ``[limit, runs, G]`` float32; ``[K, R]`` views either way, of run-major storage where ``run_major``
    (the CPU kernel writes one run's steps at a time, so each run's steps lie together in memory
    there), else of one row per batched step (the torch loop's and the GPU's)."""
    # Every field fits 16 bits while cells, episodes and steps stay below 2**15.
    small = max(grid.num_states, config.episodes, config.max_steps) < 1 << 15
    dtype = torch.int16 if small else torch.int32
    shapes = [(limit, runs, len(RECORD_FIELDS)), (limit, runs, grid.num_goals)]
    order = (1, 0, 2) if run_major else (0, 1, 2)
    device = grid.start.device
    ints, gains = (torch.empty([shape[i] for i in order], dtype=kind, device=device).permute(*order)
                   for shape, kind in zip(shapes, (dtype, torch.float32)))
    return ints, gains
