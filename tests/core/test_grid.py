"""The pure kernels: the episode-end rule, per-goal rewards, the grid's tables on a device.
(``grid_step`` against each task's moves is in tests/envs/test_grid_world.py; the legibility arithmetic
in tests/core/test_scores.py.)"""

from __future__ import annotations

import pytest
import torch

from legiq_torch import GridParams, paper_task
from legiq_torch.core.grid import episode_end, goal_reward, goal_rewards


@pytest.mark.parametrize(
    "goal_id, steps, max_steps, terminated, truncated",
    [
        ([-1, -1, -1], [24, 25, 26], 25, [False, False, False], [False, True, True]),  # limit at step 25
        ([0, 1, -1], [25, 3, 1], 25, [True, True, False], [False, False, False]),  # a goal on the last step: terminated only
        ([-1, 0], [10**6, 10**6], None, [False, True], [False, False]),  # no limit
    ],
)
def test_episode_end_terminates_on_goals_and_truncates_at_the_limit_otherwise(goal_id, steps, max_steps, terminated, truncated):
    got = episode_end(torch.tensor(goal_id), torch.tensor(steps), max_steps)
    assert got[0].tolist() == terminated and got[1].tolist() == truncated


def test_goal_rewards_put_ten_in_the_entered_goals_column():
    # Three goals; entering goal 2, goal 0, none: [0, 0, 10], [10, 0, 0], [0, 0, 0].
    got = goal_rewards(torch.tensor([2, 0, -1]), 3)
    assert got.tolist() == [[0.0, 0.0, 10.0], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    assert goal_reward(torch.tensor([2, 0, -1])).tolist() == [[10.0], [10.0], [0.0]]  # the task's: their sum
    assert torch.equal(goal_reward(torch.tensor([2, 0, -1])), got.sum(dim=1, keepdim=True))


def test_grid_params_to_moves_every_table_and_keeps_the_tasks():
    params = GridParams.build(paper_task("classic", 3), 2)
    moved = params.to("meta")
    for name in ("task_id", "transitions", "goal_index", "start", "row_offset", "observer_posterior"):
        assert getattr(moved, name).device.type == "meta", name
    assert moved.tasks is params.tasks
