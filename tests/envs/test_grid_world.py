"""``GridWorldEnv`` and the ``grid_step`` kernel (docs/algorithms.md section 1)."""

from __future__ import annotations

import re

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs

from legiq_torch import PAPER_SIZES, PAPER_TASKS, GridParams, GridWorldEnv, grid_step, load_task, paper_task
from support import ANY_GOALS, goals_task

# Every paper layout, then the layouts with more goals (support.ANY_GOALS after its G = 2 classic).
KERNEL_LAYOUTS = [f"{name}_{size}" for name in PAPER_TASKS for size in PAPER_SIZES] + list(ANY_GOALS[1:])


def step_from(env, cells, actions):
    """One ``env.step`` from chosen cells (the cell travels in the tensordict)."""
    td = env.reset()
    td["observation"] = torch.as_tensor(cells, dtype=torch.int64)
    td["action"] = torch.as_tensor(actions)
    return env.step(td)["next"]


# --------------------------------------------------------------------------- specs


@pytest.mark.parametrize("layout", ["between_5", *ANY_GOALS[1:]])
@pytest.mark.parametrize("batch_size", [1, 7])
def test_check_env_specs_passes_for_single_task(batch_size, layout):
    env = GridWorldEnv(goals_task(layout), batch_size=batch_size)
    assert env.batch_size == torch.Size([batch_size])
    check_env_specs(env, seed=0)


def test_check_env_specs_passes_for_mixed_task_batch():
    tasks = [paper_task(name, 5) for name in PAPER_TASKS]
    env = GridWorldEnv(tasks, batch_size=6, task_id=[0, 1, 2, 2, 1, 0])
    check_env_specs(env, seed=0)
    # Each element starts at its own task's start (classic 2, behind 0, between 12).
    assert env.reset()["observation"].tolist() == [2, 0, 12, 12, 0, 2]


def test_mixed_task_batch_default_task_id_interleaves_tasks():
    tasks = [paper_task(name, 3) for name in PAPER_TASKS]
    env = GridWorldEnv(tasks, batch_size=5)
    assert env.params.task_id.tolist() == [0, 1, 2, 0, 1]
    assert env.reset()["observation"].tolist() == [1, 0, 4, 1, 0]


def test_mixed_task_batch_of_different_sizes_is_rejected():
    with pytest.raises(ValueError, match=r"same size and goal count"):
        GridWorldEnv([paper_task("classic", 3), paper_task("classic", 5)], batch_size=2)


def test_bad_task_id_is_rejected():
    with pytest.raises(ValueError, match=r"task_id: expected values in \[0, 0\]"):
        GridWorldEnv(paper_task("classic", 3), batch_size=2, task_id=[0, 1])
    with pytest.raises(ValueError, match=r"task_id: expected 3 entries"):
        GridWorldEnv(paper_task("classic", 3), batch_size=3, task_id=[0, 0])


@pytest.mark.parametrize("batch_size", [1, 4])
def test_check_env_specs_passes_with_a_step_limit(batch_size):
    env = GridWorldEnv(paper_task("classic", 3), batch_size=batch_size, max_steps=25)
    check_env_specs(env, seed=0)


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_bad_step_limit_is_rejected_by_name(bad):
    with pytest.raises(ValueError, match=r"max_steps: expected an integer >= 1 or None"):
        GridWorldEnv(paper_task("classic", 3), 2, max_steps=bad)


def test_three_goal_user_task_env_specs_pass(write_layout):
    task = load_task(write_layout("S..G\n....\nG...\n...G\n"))
    env = GridWorldEnv(task, batch_size=3)
    check_env_specs(env, seed=0)
    nxt = step_from(env, [2, 4, 14], [3, 1, 3])
    assert nxt["goal_id"].tolist() == [0, 1, 2]
    assert nxt["reward"].flatten().tolist() == [10.0, 10.0, 10.0]


# --------------------------------------------------------------------------- batch shapes


@pytest.mark.parametrize("batch_size", [(), (1,), (2, 3), torch.Size([4])], ids=str)
def test_any_batch_shape_passes_check_env_specs(batch_size):
    env = GridWorldEnv(paper_task("classic", 3), batch_size=batch_size, max_steps=5)
    assert env.batch_size == torch.Size(batch_size)
    check_env_specs(env, seed=0)
    rollout = env.rollout(12, break_when_any_done=False)
    assert rollout.batch_size == (*batch_size, 12)
    assert rollout["next", "step_count"].shape == (*batch_size, 12, 1)
    assert rollout["next", "goal_reward"].shape == (*batch_size, 12, 2)


def test_a_batchless_env_steps_as_one_element_of_a_batch():
    one, batch = GridWorldEnv(paper_task("between", 5), ()), GridWorldEnv(paper_task("between", 5), 1)
    assert one.reset()["observation"].shape == () and one.reset()["step_count"].shape == (1,)
    for action in range(4):
        nxt = step_from(one, 12, action)
        assert nxt.batch_size == ()
        assert (nxt.unsqueeze(0) == step_from(batch, [12], [action])).all()


def test_a_two_dimensional_batch_steps_each_grid_by_its_task():
    tasks = [paper_task(name, 5) for name in PAPER_TASKS]
    env = GridWorldEnv(tasks, (2, 3))
    assert env.reset()["observation"].tolist() == [[2, 0, 12], [2, 0, 12]]
    assert env.reset()["task_id"].tolist() == [[0, 1, 2], [0, 1, 2]]
    nxt = step_from(env, [[12] * 3, [12] * 3], [[0, 1, 2], [3, 0, 1]])
    assert nxt["observation"].tolist() == [[7, 17, 11], [13, 7, 17]]


@pytest.mark.parametrize("bad", [2.0, "4", True, (2, None)])
def test_a_batch_size_that_is_no_shape_is_a_type_error(bad):
    with pytest.raises(TypeError, match=r"batch_size: expected \(\), an int or a sequence of ints, got "):
        GridWorldEnv(paper_task("classic", 3), bad)


@pytest.mark.parametrize("bad", [0, (2, 0)])
def test_an_empty_batch_dimension_is_a_value_error(bad):
    with pytest.raises(ValueError, match=r"batch_size: expected dimensions >= 1, got "):
        GridWorldEnv(paper_task("classic", 3), bad)


# --------------------------------------------------------------------------- dynamics


def test_reset_puts_every_element_on_the_start_with_no_goal():
    env = GridWorldEnv(paper_task("classic", 5), batch_size=3)
    td = env.reset()
    assert td["observation"].tolist() == [2, 2, 2]
    assert td["goal_id"].tolist() == [-1, -1, -1]
    assert not td["done"].any() and not td["terminated"].any() and not td["truncated"].any()


def test_moves_up_down_left_right_from_centre():
    env = GridWorldEnv(paper_task("between", 5), batch_size=4)
    nxt = step_from(env, [12, 12, 12, 12], [0, 1, 2, 3])
    # (2, 2) -> (1, 2), (3, 2), (2, 1), (2, 3).
    assert nxt["observation"].tolist() == [7, 17, 11, 13]
    assert nxt["reward"].flatten().tolist() == [0.0, 0.0, 0.0, 0.0]
    assert nxt["goal_id"].tolist() == [-1, -1, -1, -1]
    assert not nxt["terminated"].any() and not nxt["done"].any() and not nxt["truncated"].any()


def test_off_grid_moves_leave_agent_in_place():
    env = GridWorldEnv(paper_task("between", 5), batch_size=4)
    # (0, 4) up, (0, 4) right, (4, 0) down, (4, 0) left: all off the grid.
    nxt = step_from(env, [4, 4, 20, 20], [0, 3, 1, 2])
    assert nxt["observation"].tolist() == [4, 4, 20, 20]
    assert nxt["reward"].flatten().tolist() == [0.0] * 4
    assert nxt["goal_id"].tolist() == [-1] * 4


def test_wall_bumps_leave_agent_in_place(detour_task):
    env = GridWorldEnv(detour_task, batch_size=4)
    # Walls 4, 5, 6 (row 1, columns 0..2).
    # 0 down -> wall 4; 9 up -> wall 5; 7 left -> wall 6; 7 up -> 3 (free, not a wall).
    nxt = step_from(env, [0, 9, 7, 7], [1, 0, 2, 0])
    assert nxt["observation"].tolist() == [0, 9, 7, 3]
    assert nxt["goal_id"].tolist() == [-1] * 4


def test_entering_a_goal_gives_reward_10_terminates_and_names_the_goal():
    env = GridWorldEnv(paper_task("between", 5), batch_size=5)
    # 1 left -> goal 0 (cell 0); 5 up -> goal 0; 23 right -> goal 1 (24); 19 down -> goal 1;
    # 6 up -> 1 (no goal).
    nxt = step_from(env, [1, 5, 23, 19, 6], [2, 0, 3, 1, 0])
    assert nxt["observation"].tolist() == [0, 0, 24, 24, 1]
    assert nxt["goal_id"].tolist() == [0, 0, 1, 1, -1]
    assert nxt["reward"].flatten().tolist() == [10.0, 10.0, 10.0, 10.0, 0.0]
    assert nxt["terminated"].flatten().tolist() == [True, True, True, True, False]
    assert nxt["done"].flatten().tolist() == [True, True, True, True, False]
    assert not nxt["truncated"].any()
    assert nxt["reward"].dtype == torch.float32 and nxt["reward"].shape == (5, 1)


def test_behind_goal_ids_follow_reading_order():
    env = GridWorldEnv(paper_task("behind", 3), batch_size=2)
    # Goal 0 at (2, 1) = 7, goal 1 at (2, 2) = 8.
    nxt = step_from(env, [4, 5], [1, 1])
    assert nxt["observation"].tolist() == [7, 8]
    assert nxt["goal_id"].tolist() == [0, 1]


def test_step_limit_truncates_exactly_at_max_steps_without_goal():
    env = GridWorldEnv(paper_task("classic", 3), batch_size=1, max_steps=3)
    td = env.reset()
    flags = []
    for _ in range(3):  # "up" at the top row: stays on the start
        td["action"] = torch.tensor([0])
        td = env.step(td)
        flags.append((td["next", "step_count"].item(), td["next", "truncated"].item(), td["next", "done"].item()))
        td = td["next"]
    assert flags == [(1, False, False), (2, False, False), (3, True, True)]
    assert td["terminated"].item() is False and td["goal_id"].item() == -1


def test_goal_on_the_last_allowed_step_terminates_and_is_not_truncated():
    # Start 1: left, down, down enters goal 0 on step 3 = max_steps: the episode
    # ended in the goal (kernels.episode_end), so it is terminated, not truncated.
    env = GridWorldEnv(paper_task("classic", 3), batch_size=1, max_steps=3)
    td = env.reset()
    for action in (2, 1, 1):
        td["action"] = torch.tensor([action])
        td = env.step(td)["next"]
    assert td["observation"].item() == 6
    assert td["goal_id"].item() == 0 and td["reward"].item() == 10.0
    assert td["terminated"].item() is True and td["done"].item() is True
    assert td["truncated"].item() is False


# --------------------------------------------------------------------------- rollouts and auto-reset


@pytest.mark.parametrize("name,size", [("classic", 3), ("classic", 5)])
def test_rollout_auto_resets_to_start_and_truncates_at_25(name, size):
    task = paper_task(name, size)
    max_steps, batch = 25, 8
    env = GridWorldEnv(task, batch, max_steps=max_steps)
    env.set_seed(0)
    ro = env.rollout(200, break_when_any_done=False)
    assert ro.batch_size == (batch, 200)
    nxt = ro["next"]
    done = nxt["done"].squeeze(-1)
    terminated = nxt["terminated"].squeeze(-1)
    truncated = nxt["truncated"].squeeze(-1)
    count = nxt["step_count"].squeeze(-1)
    goal = nxt["goal_id"]

    assert (ro["observation"][:, 0] == task.start).all()
    assert (ro["step_count"][:, 0] == 0).all()
    # After every done step the next observation is the start and the count restarts.
    after_done = ro["observation"][:, 1:][done[:, :-1]]
    assert (after_done == task.start).all()
    assert (ro["step_count"][:, 1:].squeeze(-1)[done[:, :-1]] == 0).all()
    # Otherwise the next observation is the cell just reached, and the count goes on.
    assert (ro["observation"][:, 1:][~done[:, :-1]] == nxt["observation"][:, :-1][~done[:, :-1]]).all()
    assert (count == ro["step_count"].squeeze(-1) + 1).all()
    # Step limit and flags.
    assert count.max() <= max_steps
    assert (truncated == ((count == max_steps) & ~terminated)).all()
    assert (terminated == (goal >= 0)).all()
    assert (done == (terminated | truncated)).all()
    assert ((nxt["reward"].squeeze(-1) == 10.0) == terminated).all()
    assert ((truncated & ~terminated) == ((count == max_steps) & (goal == -1))).all()
    # Goal cells only ever appear as the last state of an episode.
    assert not torch.isin(ro["observation"], torch.tensor(task.goals)).any()
    # The fixed seed yields both kinds of episode end, so the checks above bite.
    assert terminated.any()
    assert (truncated & ~terminated).any()


def test_rollout_mixed_batch_each_element_resets_to_its_own_start():
    tasks = [paper_task(name, 5) for name in PAPER_TASKS]
    env = GridWorldEnv(tasks, batch_size=6, max_steps=10)
    env.set_seed(1)
    ro = env.rollout(60, break_when_any_done=False)
    starts = torch.tensor([t.start for t in tasks])[torch.arange(6) % 3]
    done = ro["next", "done"].squeeze(-1)[:, :-1]
    after = ro["observation"][:, 1:]
    assert done.any()
    assert (after[done] == starts[:, None].expand_as(after)[done]).all()


# --------------------------------------------------------------------------- partial resets


def test_partial_reset_resets_only_masked_elements():
    env = GridWorldEnv(paper_task("classic", 3), batch_size=3)
    nxt = step_from(env, [1, 1, 1], [1, 1, 3])
    assert nxt["observation"].tolist() == [4, 4, 2]
    for mask, expected in (([True, False, False], [1, 4, 2]), ([False, True, True], [4, 1, 1])):
        td = nxt.clone()  # reset also updates the tensordict it is given
        td["_reset"] = torch.tensor(mask).unsqueeze(-1)
        out = env.reset(td)
        assert out["observation"].tolist() == expected
        assert out["goal_id"].tolist() == [-1, -1, -1]


@pytest.mark.parametrize("mask_shape", [(3,), (3, 1)], ids=["[B]", "[B, 1]"])
def test_partial_reset_resets_only_masked_counts(mask_shape):
    env = GridWorldEnv(paper_task("classic", 3), batch_size=3, max_steps=5)
    td = env.reset()
    td["action"] = torch.tensor([1, 1, 3])
    td = env.step(td)["next"]
    td["action"] = torch.tensor([2, 0, 0])
    td = env.step(td)["next"]
    assert td["observation"].tolist() == [3, 1, 2]
    assert td["step_count"].flatten().tolist() == [2, 2, 2]
    one = td.clone()
    one["_reset"] = torch.tensor([False, True, False]).reshape(mask_shape)
    out = env.reset(one)
    assert out["observation"].tolist() == [3, 1, 2]
    assert out["step_count"].flatten().tolist() == [2, 0, 2]
    two = td.clone()
    two["_reset"] = torch.tensor([True, False, True]).reshape(mask_shape)
    out = env.reset(two)
    assert out["observation"].tolist() == [1, 1, 1]
    assert out["step_count"].flatten().tolist() == [0, 2, 0]


# --------------------------------------------------------------------------- collector


def test_collector_collects_batches_of_expected_shape():
    env = GridWorldEnv(paper_task("classic", 5), batch_size=4, max_steps=25)
    collector = Collector(env, None, frames_per_batch=20, total_frames=60)
    try:
        batches = list(collector)
    finally:
        collector.shutdown()
    assert len(batches) == 3
    for batch in batches:
        assert batch.batch_size == (4, 5)
        assert batch["observation"].shape == (4, 5)
        assert batch["action"].shape == (4, 5)
        assert batch["next", "reward"].shape == (4, 5, 1)
        assert ((batch["action"] >= 0) & (batch["action"] < 4)).all()
        assert (batch["next", "step_count"] <= 25).all()
    # The collector carries the episode on across batches: step counts go on.
    last_count = batches[0]["next", "step_count"][:, -1, 0]
    last_done = batches[0]["next", "done"][:, -1, 0]
    expected = torch.where(last_done, 0, last_count)
    assert torch.equal(batches[1]["step_count"][:, 0, 0], expected)


# --------------------------------------------------------------------------- bad actions


@pytest.mark.parametrize("bare", [True, False], ids=["no_limit", "step_limit"])
@pytest.mark.parametrize("bad", [4, -1, 7])
def test_out_of_range_action_raises_value_error(bad, bare):
    task = paper_task("classic", 3)
    env = GridWorldEnv(task, 2) if bare else GridWorldEnv(task, 2, max_steps=5)
    td = env.reset()
    td["action"] = torch.tensor([0, bad])
    with pytest.raises(ValueError, match=rf"action: expected values in 0\.\.3 \(up, down, left, right\), got \[{bad}\]"):
        env.step(td)


def test_float_action_raises_value_error():
    env = GridWorldEnv(paper_task("classic", 3), 2)
    td = env.reset()
    td["action"] = torch.tensor([0.0, 1.0])
    with pytest.raises(ValueError, match=r"action: expected an integer tensor of actions in 0\.\.3, got dtype torch\.float32"):
        env.step(td)


@pytest.mark.parametrize("shape", [(2, 1), (2, 2)])
def test_wrongly_shaped_action_raises_value_error(shape):
    env = GridWorldEnv(paper_task("classic", 3), 2)
    td = env.reset()
    td["action"] = torch.zeros(shape, dtype=torch.int64)
    with pytest.raises(ValueError, match=rf"action: expected shape \(2,\), got {re.escape(str(shape))}"):
        env.step(td)


def test_small_integer_action_dtypes_are_accepted():
    env = GridWorldEnv(paper_task("between", 5), 4)
    for dtype in (torch.int32, torch.uint8):
        nxt = step_from(env, [12, 12, 12, 12], torch.tensor([0, 1, 2, 3], dtype=dtype))
        assert nxt["observation"].tolist() == [7, 17, 11, 13]


# --------------------------------------------------------------------------- seeding


def random_rollout(env, seed, steps=40):
    env.set_seed(seed)
    return env.rollout(steps, break_when_any_done=False)


def test_same_seed_gives_identical_rollouts():
    env = GridWorldEnv(paper_task("between", 5), batch_size=5, max_steps=50)
    first = random_rollout(env, 123)
    second = random_rollout(env, 123)
    assert (first == second).all()
    assert torch.equal(first["action"], second["action"])


def test_different_seed_gives_different_rollouts():
    env = GridWorldEnv(paper_task("between", 5), batch_size=5, max_steps=50)
    first = random_rollout(env, 123)
    other = random_rollout(env, 124)
    assert not torch.equal(first["action"], other["action"])


# --------------------------------------------------------------------------- devices


def test_cpu_device_rollout():
    env = GridWorldEnv(paper_task("classic", 3), batch_size=3, max_steps=25, device="cpu")
    assert env.device == torch.device("cpu")
    ro = env.rollout(30, break_when_any_done=False)
    assert ro.device == torch.device("cpu")
    assert ro["next", "observation"].device == torch.device("cpu")
    assert env.params.transitions.device == torch.device("cpu")


def replay_on_cpu(task, rollout, max_steps):
    """Replays a rollout's actions on a CPU env; returns the next observations and goal ids."""
    env = GridWorldEnv(task, batch_size=rollout.batch_size[0], max_steps=max_steps, device="cpu")
    td = env.reset()
    cells, goals = [], []
    for t in range(rollout.batch_size[1]):
        td["action"] = rollout["action"][:, t].cpu()
        stepped, td = env.step_and_maybe_reset(td)
        cells.append(stepped["next", "observation"])
        goals.append(stepped["next", "goal_id"])
    return torch.stack(cells, 1), torch.stack(goals, 1)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA is not available on this machine")
def test_cuda_device_rollout_matches_cpu():
    task = paper_task("classic", 5)
    env = GridWorldEnv(task, batch_size=4, max_steps=25, device="cuda")
    assert env.device.type == "cuda"
    check_env_specs(env, seed=0)
    ro = env.rollout(30, break_when_any_done=False)
    assert ro["next", "observation"].device.type == "cuda"
    assert env.params.transitions.device.type == "cuda"
    cells, goals = replay_on_cpu(task, ro, max_steps=25)
    assert torch.equal(cells, ro["next", "observation"].cpu())
    assert torch.equal(goals, ro["next", "goal_id"].cpu())


def test_replaying_a_rollouts_actions_reproduces_it():
    # The CPU half of the CUDA check above, so its replay logic is tested everywhere.
    task = paper_task("classic", 5)
    env = GridWorldEnv(task, batch_size=4, max_steps=25)
    env.set_seed(3)
    ro = env.rollout(60, break_when_any_done=False)
    assert ro["next", "done"].any()
    cells, goals = replay_on_cpu(task, ro, max_steps=25)
    assert torch.equal(cells, ro["next", "observation"])
    assert torch.equal(goals, ro["next", "goal_id"])


# --------------------------------------------------------------------------- kernel


def all_cells_and_actions(num_states):
    cells = torch.arange(num_states).repeat_interleave(4)
    actions = torch.arange(4).repeat(num_states)
    return cells, actions


def expected_step(task, cells, actions):
    nxt = [task.next_cell(int(s), int(a)) for s, a in zip(cells, actions)]
    goal = [task.goals.index(n) if n in task.goals else -1 for n in nxt]
    return nxt, goal


@pytest.mark.parametrize("layout", KERNEL_LAYOUTS)
def test_grid_step_matches_next_cell_for_every_cell_and_action(layout):
    task = goals_task(layout)
    cells, actions = all_cells_and_actions(task.num_states)
    params = GridParams.build(task, batch_size=cells.numel())
    nxt, goal = grid_step(params, cells, actions)
    assert (nxt.tolist(), goal.tolist()) == expected_step(task, cells, actions)


def test_grid_step_matches_next_cell_with_walls(detour_task):
    cells, actions = all_cells_and_actions(detour_task.num_states)
    params = GridParams.build(detour_task, batch_size=cells.numel())
    nxt, goal = grid_step(params, cells, actions)
    assert (nxt.tolist(), goal.tolist()) == expected_step(detour_task, cells, actions)


@pytest.mark.parametrize("size", PAPER_SIZES)
def test_grid_step_mixed_task_batch_uses_each_elements_task(size):
    tasks = [paper_task(name, size) for name in PAPER_TASKS]
    cells, actions = all_cells_and_actions(size * size)
    n = cells.numel()
    task_id = torch.arange(3).repeat_interleave(n)
    params = GridParams.build(tasks, batch_size=3 * n, task_id=task_id)
    nxt, goal = grid_step(params, cells.repeat(3), actions.repeat(3))
    for i, task in enumerate(tasks):
        exp_next, exp_goal = expected_step(task, cells, actions)
        assert nxt[i * n : (i + 1) * n].tolist() == exp_next
        assert goal[i * n : (i + 1) * n].tolist() == exp_goal


@pytest.mark.parametrize("layout", KERNEL_LAYOUTS)
def test_env_step_uses_the_grid_step_kernel(layout):
    task = goals_task(layout)
    cells, actions = all_cells_and_actions(task.num_states)
    env = GridWorldEnv(task, batch_size=cells.numel())
    out = step_from(env, cells, actions)
    nxt, goal = grid_step(env.params, cells, actions)
    assert torch.equal(out["observation"], nxt)
    assert torch.equal(out["goal_id"], goal)
    assert torch.equal(out["terminated"].squeeze(-1), goal >= 0)
    assert torch.equal(out["reward"].squeeze(-1), (goal >= 0).float() * 10.0)


# --------------------------------------------------------------------------- per-goal reward, seeding, devices


def test_goal_reward_is_each_goals_own_reward_and_reward_their_sum():
    env = GridWorldEnv(paper_task("classic", 3), batch_size=3)
    # From 7: left enters goal 0 (cell 6), right enters goal 1 (cell 8); from 1 down reaches 4.
    nxt = step_from(env, [7, 7, 1], [2, 3, 1])
    assert nxt["goal_reward"].tolist() == [[10.0, 0.0], [0.0, 10.0], [0.0, 0.0]]
    assert nxt["reward"].flatten().tolist() == [10.0, 10.0, 0.0]
    assert nxt["task_id"].tolist() == [0, 0, 0]


@pytest.mark.parametrize("layout", ANY_GOALS)
def test_entering_each_goal_rewards_its_own_column_for_any_goal_count(layout):
    # One move into each goal g from a free neighbour: goal_reward is 10 in column g alone
    # (10 * identity over the G goals), reward 10, terminated; then a move from the start, no goal.
    task = goals_task(layout)
    moves = [next((s, a) for s in range(task.num_states) for a in range(4)
                  if s not in task.goals and task.next_cell(s, a) == goal) for goal in task.goals]
    moves.append(next((task.start, a) for a in range(4) if task.next_cell(task.start, a) not in task.goals))
    env = GridWorldEnv(task, batch_size=len(moves))
    nxt = step_from(env, [s for s, _ in moves], [a for _, a in moves])
    num_goals = task.num_goals
    assert nxt["goal_reward"].tolist() == (10.0 * torch.eye(num_goals + 1, num_goals)).tolist()
    assert nxt["goal_id"].tolist() == list(range(num_goals)) + [-1]
    assert nxt["reward"].flatten().tolist() == [10.0] * num_goals + [0.0]
    assert nxt["terminated"].flatten().tolist() == [True] * num_goals + [False]


def test_set_seed_seeds_the_envs_own_generator_not_torchs_global_one():
    env = GridWorldEnv(paper_task("classic", 5), batch_size=4, max_steps=25)
    global_state = torch.random.get_rng_state()
    env.set_seed(5)
    first = env.rollout(40, break_when_any_done=False)["action"]
    assert torch.equal(torch.random.get_rng_state(), global_state)
    env.set_seed(5)
    assert torch.equal(env.rollout(40, break_when_any_done=False)["action"], first)


def test_env_to_its_own_device_keeps_its_tables():
    env = GridWorldEnv(paper_task("classic", 3), batch_size=2, max_steps=25)
    assert env.to("cpu") is env and env.params.transitions.device.type == "cpu"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA is not available on this machine")
def test_env_to_cuda_moves_the_grid_tables_and_steps_there():
    env = GridWorldEnv(paper_task("classic", 3), batch_size=2, max_steps=25).to("cuda")
    assert env.params.transitions.device.type == "cuda"
    assert env.rollout(5)["next", "observation"].device.type == "cuda"


def test_the_env_writes_each_elements_task_signature_and_its_spec_holds_the_values():
    from legiq_torch.envs.grid_world import task_signature

    classic5, between5, classic3 = paper_task("classic", 5), paper_task("between", 5), paper_task("classic", 3)
    assert len({task_signature(t) for t in (classic5, between5, classic3)}) == 3
    assert task_signature(classic5) == task_signature(paper_task("classic", 5))  # a layout's, not an object's
    env = GridWorldEnv([classic5, between5], batch_size=3, max_steps=10)
    want = [task_signature(t) for t in (classic5, between5, classic5)]
    assert env.observation_spec["task_signature"].space.low.tolist() == want
    rollout = env.rollout(4, break_when_any_done=False)
    assert rollout["task_signature"][:, 0].tolist() == want and rollout["next", "task_signature"][:, -1].tolist() == want
    check_env_specs(env)
