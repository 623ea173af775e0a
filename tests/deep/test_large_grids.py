"""The large grids on a frame budget: the late window written out by hand, coordinate features
through make_agent, the settings' checks and a small section."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest
import torch
from tensordict import TensorDict

from legiq_torch import paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.core.grid import GridParams
from legiq_torch.deep.large_grids import LargeGridSettings, large_grids, late_window
from legiq_torch.deep.settings import DQNConfig
from legiq_torch.deep.training import make_agent

P = 1.0 / (1.0 + math.exp(-2.0))  # a posterior of classic 3 (tests/deep/test_greedy_evaluation.py)


def _records() -> TensorDict:
    """One run of classic 3 (start 1, goals 6 and 8), step limit 3, 10 frames:
    episode 0 rows 0-2 truncated (1 -> 2 -> 1 -> 2); episode 1 rows 3-5: 1 -> 0 -> 3 -> 6, goal 0;
    episode 2 rows 6-8: 1 -> 4 -> 5 -> 8, goal 1; episode 3 row 9, cut by the budget."""
    episode = [0, 0, 0, 1, 1, 1, 2, 2, 2, 3]
    step = [0, 1, 2, 0, 1, 2, 0, 1, 2, 0]
    next_cell = [2, 1, 2, 0, 3, 6, 4, 5, 8, 2]
    goal = [-1, -1, -1, -1, -1, 0, -1, -1, 1, -1]
    column = lambda values: torch.tensor(values)[:, None]  # noqa: E731  [K, B = 1]
    return TensorDict(active=torch.ones(10, 1, dtype=torch.bool), episode=column(episode), step=column(step),
                      next_cell=column(next_cell), goal_entered=column(goal), batch_size=[10, 1])


def test_the_late_window_holds_the_episodes_that_end_in_the_last_fifth_of_the_frames():
    params = GridParams.build(paper_task("classic", 3), 1)
    late = late_window(_records(), params, max_steps=3)
    # the window starts at row ceil(10 * 0.8) = 8: episode 2 alone ends there (10 in goal 1). Its cells
    # for goal 1: x = 4, V = (2, 2), logits (1, 1): 1/2; x = 5, V = (3, 1): 1 / (1 + e^-2); x = 8: 1
    assert late["reward"].tolist() == [10.0] and late["episodes"].tolist() == [3]
    assert late["observer_legibility"].tolist() == pytest.approx([(0.5 + P + 1.0) / 3])
    wide = late_window(_records(), params, max_steps=3, window=0.8)  # from row 2: episodes 0, 1 and 2
    assert wide["reward"].tolist() == pytest.approx([20.0 / 3])
    # episode 1's cells for goal 0: x = 0 and x = 3 give 1 / (1 + e^-2), x = 6 gives 1; the truncated one none
    assert wide["observer_legibility"].tolist() == pytest.approx([(P + P + 1.0 + 0.5 + P + 1.0) / 6])


def test_coordinate_features_reach_the_network_of_either_agent():
    dqn = DQNConfig(hidden=(8,), features="coordinates")
    for agent in ("dqn", "legible_dqn"):
        built = make_agent(paper_task("classic", 3), paper_config("modified", 3), dqn, agent, seeds=(0,), envs=2)
        rollout = built.env.rollout(3, built.policy, break_when_any_done=False)
        assert rollout["cell_features"].shape == (2, 3, 2 + 1)  # (row, column) / (N - 1) and the one task


@pytest.mark.parametrize("settings, message", [
    (dict(features="pixels"), "features: expected one of one_hot_and_coordinates, coordinates, got 'pixels'"),
])
def test_a_bad_feature_encoding_is_refused_by_the_dqn_config(settings, message):
    with pytest.raises(ValueError, match=message):
        DQNConfig(**settings)


@pytest.mark.parametrize("settings, message", [
    (dict(frames=0), "frames: expected an integer >= 1"),
    (dict(seeds=0), "seeds: expected an integer >= 1"),
    (dict(agents=("dqn", "ppo")), "agents: expected some of dqn, legible_dqn"),
    (dict(workers=-1), "workers: expected an integer >= 0"),
])
def test_bad_settings_are_refused_by_name(settings, message):
    with pytest.raises(ValueError, match=message):
        LargeGridSettings(**settings)


def _without_times(row: dict) -> str:
    return json.dumps({k: v for k, v in row.items() if k != "wall_seconds"}, sort_keys=True)  # NaN equal to NaN


@pytest.mark.slow
def test_a_small_section_reports_every_agent_on_the_same_frame_budget_whatever_the_workers():
    settings = LargeGridSettings(sizes=(5,), tasks=("classic", "between"), seeds=2, frames=200, workers=1,
                                 dqn=DQNConfig(hidden=(16,), learning_starts=32, features="coordinates"))
    section = large_grids(settings)
    assert [(r["agent"], r["size"], r["frames"], r["runs"]) for r in section["rows"]] == [
        ("dqn", 5, 200, 4), ("legible_dqn", 5, 200, 4), ("modified", 5, 200, 4)]
    for row in section["rows"]:
        assert 0.0 <= row["found_both_goals"] <= 1.0 and row["wall_seconds"] > 0
        assert set(row["by_task"]) == {"classic", "between"} and row["by_task"]["classic"]["runs"] == 2
        assert row["episodes"] >= 200 / 50  # at most 50 steps an episode at N = 5
    assert section["settings"]["dqn"]["features"] == "coordinates" and section["workers"] == 1
    in_workers = large_grids(replace(settings, agents=("legible_dqn",), workers=2))  # 2 rows, one per worker
    assert in_workers["workers"] == 2
    assert [_without_times(r) for r in in_workers["rows"]] == [_without_times(r) for r in section["rows"][1:]]
