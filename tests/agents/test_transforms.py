"""The agents' env transforms: the episode's path and the cell features."""

from __future__ import annotations

import torch
from torchrl.envs.utils import check_env_specs

from legiq_torch import GridWorldEnv, OriginalAgent, paper_config, paper_task
from legiq_torch.envs.transforms import CellFeatures
from legiq_torch.agents.transforms import EpisodePath

def test_cell_features_encode_cell_coordinates_and_task_and_pass_the_spec_check():
    tasks = [paper_task(n, 3) for n in ("classic", "behind", "between")]
    env = GridWorldEnv(tasks, 3, max_steps=25).append_transform(CellFeatures(3, num_tasks=3))
    check_env_specs(env, seed=0)
    features = env.reset()["cell_features"]  # starts 1 = (0, 1), 0 = (0, 0), 4 = (1, 1)
    assert features.shape == (3, 9 + 2 + 3)
    assert features[:, :9].argmax(-1).tolist() == [1, 0, 4]
    assert features[:, 9:11].tolist() == [[0.0, 0.5], [0.0, 0.0], [0.5, 0.5]]
    assert features[:, 11:].tolist() == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def test_episode_path_marks_each_cell_left_with_its_step_and_resets_only_masked_runs():
    # classic 3, start 1. Run 0: down (1 -> 4), right (4 -> 5); run 1: left (1 -> 0), down (0 -> 3).
    env = GridWorldEnv(paper_task("classic", 3), 2, max_steps=25).append_transform(EpisodePath(9))
    td = env.reset()
    assert td["start_cell"].tolist() == [1, 1] and (td["episode_visits"] == -1).all()
    for actions in ([1, 2], [3, 1]):
        td["action"] = torch.tensor(actions)
        td = env.step_mdp(env.step(td))
    # Visits: run 0 left 1 at step 0 and 4 at step 1; run 1 left 1 at step 0 and 0 at step 1.
    assert td["episode_visits"].tolist() == [[-1, 0, -1, -1, 1, -1, -1, -1, -1], [1, 0, -1, -1, -1, -1, -1, -1, -1]]
    td["_reset"] = torch.tensor([False, True])
    after = env.reset(td)
    assert after["observation"].tolist() == [5, 1] and after["step_count"].flatten().tolist() == [2, 0]
    assert after["episode_visits"][0].tolist() == [-1, 0, -1, -1, 1, -1, -1, -1, -1]  # run 0 kept its path
    assert (after["episode_visits"][1] == -1).all() and after["start_cell"].tolist() == [1, 1]


def test_online_update_learns_from_whatever_acts_in_its_env():
    # check_env_specs steps the env with random actions: with OnlineUpdate the agent learns
    # from them (and only then); every transition it records is a real move.
    task = paper_task("classic", 3)
    env = GridWorldEnv(task, 2, max_steps=25)
    agent = OriginalAgent.from_env(env, paper_config("original", 3))
    learning = env.append_transform(agent.env_transforms(online_update=True))
    learning.rollout(30, break_when_any_done=False)
    assert agent.clock.tolist() == [30, 30]
    seen = agent.feedback >= 0
    assert torch.equal(agent.feedback[seen], task.transitions().expand_as(agent.feedback)[seen])
