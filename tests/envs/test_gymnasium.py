"""``GridGymEnv``: the grid tasks as Gymnasium envs, their ``legiq/`` ids, Gymnasium's own
checker, TorchRL's ``GymEnv`` over them, and the one grid rule they share with ``GridWorldEnv``."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from torchrl.envs import GymEnv
from torchrl.envs.utils import check_env_specs

from legiq_torch import PAPER_SIZES, PAPER_TASKS, GridWorldEnv, OriginalAgent, TabularUpdate, load_task, paper_config
from legiq_torch.core.layout_files import available_sizes, layout_names
from legiq_torch.core.tasks import layout_task
from legiq_torch.envs.gymnasium_env import GridGymEnv, env_id, register_envs

LAYOUT_IDS = [env_id(name, size) for name in layout_names() for size in available_sizes(name)]


def checked(env):
    """Gymnasium's ``check_env`` on ``env`` with every warning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("name", LAYOUT_IDS)
def test_every_layout_id_passes_gymnasiums_check_env(name):
    checked(gymnasium.make(name))


def test_the_papers_tasks_and_sizes_are_registered_with_the_papers_step_limits():
    assert register_envs() == sorted([*LAYOUT_IDS, "legiq/grid-v0"])
    for name in PAPER_TASKS:
        for size in PAPER_SIZES:
            env = gymnasium.make(f"legiq/{name}-{size}-v0").unwrapped
            assert env.task == layout_task(name, size)
            assert env.observation_space == gymnasium.spaces.Discrete(size * size)
            assert env.action_space == gymnasium.spaces.Discrete(4)
            assert env.max_steps == paper_config("modified", size).max_steps


def test_any_layout_by_name_or_a_users_task_through_the_generic_id(write_layout):
    checked(gymnasium.make("legiq/grid-v0", task="ring4goals", size=9))
    task = load_task(write_layout("S..G\n....\nG...\n...G\n"))
    env = gymnasium.make("legiq/grid-v0", task=task, max_steps=None)
    checked(env)
    assert env.unwrapped.max_steps is None and env.observation_space.n == 16


def test_the_module_colon_id_form_imports_and_registers_on_the_way():
    code = ("import gymnasium; env = gymnasium.make('legiq_torch.envs.gymnasium_env:legiq/classic-9-v0'); "
            "print(env.reset(seed=0)[0], env.spec.id)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["4", "legiq/classic-9-v0"]


@pytest.mark.parametrize("name, size", [("classic", 3), ("behind", 5), ("between", 9), ("ring4goals", 9)])
def test_the_gym_env_follows_the_grid_world_env_step_for_step(name, size):
    task = layout_task(name, size)
    grid = GridWorldEnv(task, (), max_steps=paper_config("original", size).max_steps)
    grid.set_seed(size)
    rollout = grid.rollout(4 * grid.max_steps, break_when_any_done=False)
    gym = gymnasium.make(env_id(name, size))
    observation, info = gym.reset(seed=0)
    assert (observation, info) == (task.start, {"goal_id": -1})
    for step in rollout:
        nxt = step["next"]
        observation, reward, terminated, truncated, info = gym.step(int(step["action"]))
        assert (observation, reward, terminated, truncated, info["goal_id"]) == (
            nxt["observation"].item(), nxt["reward"].item(), nxt["terminated"].item(), nxt["truncated"].item(),
            nxt["goal_id"].item(),
        )
        if terminated or truncated:
            observation, info = gym.reset()
    assert rollout["next", "done"].sum() >= 2  # episodes ended and the gym env was reset


def test_torchrls_gym_env_wraps_it_and_the_agent_learns_from_its_transitions():
    env = GymEnv("legiq/classic-9-v0", categorical_action_encoding=True)
    check_env_specs(env, seed=0)
    assert env.batch_size == () and env.observation_spec["observation"].space.n == 81
    env.set_seed(0)
    rollout = env.rollout(300, break_when_any_done=False)
    assert rollout["next", "truncated"].any()  # the grid's step limit, 100 at size 9
    actions = iter(rollout["action"])
    grid = GridWorldEnv(layout_task("classic", 9), (), max_steps=100)
    same = grid.rollout(300, lambda td: td.set("action", next(actions)), break_when_any_done=False)
    for key in ("observation", ("next", "observation"), ("next", "reward"), ("next", "terminated")):
        assert torch.equal(rollout[key], same[key]), key
    agents = [OriginalAgent(paper_config("original", 9), (), 81, 2) for _ in range(2)]
    TabularUpdate(agents[0]).learn_transitions(rollout)
    TabularUpdate(agents[1]).learn_transitions(same)
    assert torch.equal(agents[0].q, agents[1].q) and torch.equal(agents[0].feedback, agents[1].feedback)
    assert (agents[0].feedback >= 0).sum() > 20


def test_one_hot_gym_env_specs_pass_too():
    check_env_specs(GymEnv("legiq/between-5-v0"), seed=0)


def test_bad_arguments_and_actions_are_one_line_errors():
    with pytest.raises(TypeError, match=r"size: a layout name \('classic'\) needs the grid's size, got none"):
        GridGymEnv("classic")
    with pytest.raises(ValueError, match=r"max_steps: expected 'paper', an integer >= 1 or None, got 0"):
        GridGymEnv("classic", 3, max_steps=0)
    with pytest.raises(ValueError, match=r"size: expected the task's size 3 or None, got 5"):
        GridGymEnv(layout_task("classic", 3), 5)
    env = GridGymEnv("classic", 3)
    with pytest.raises(RuntimeError, match=r"step: the episode has not begun; call reset\(\) first"):
        env.step(0)
    env.reset()
    with pytest.raises(ValueError, match=r"action: expected an integer in 0\.\.3 \(up, down, left, right\), got 4"):
        env.step(4)


def test_the_package_imports_without_gymnasium_and_the_gym_env_says_what_is_missing():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "import legiq_torch, legiq_torch.envs; from legiq_torch import GridWorldEnv, paper_task\n"
            "GridWorldEnv(paper_task('classic', 3), ()).rollout(3)\n"
            "try:\n    legiq_torch.envs.GridGymEnv\nexcept ModuleNotFoundError as error:\n    print(error)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == ("gymnasium: not installed, and legiq_torch.envs.gymnasium_env needs it; "
                                   "pip install 'legiq-torch[gymnasium]'")
