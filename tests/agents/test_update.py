"""Learning from TorchRL transitions (TabularUpdate, OnlineUpdate): only legal moves after resets,
and the fast loop's tables from rollouts and collectors."""

from __future__ import annotations

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer

from support_agents import ALGORITHMS, agent_env, assert_same_tables, config, small_learner
from legiq_torch import GridWorldEnv, OriginalAgent, TabularAgent, TabularUpdate, paper_task
from legiq_torch.agents.learners import make_learner
from legiq_torch.core.step_rule import learn
from support import ANY_GOALS, goals_task

def replay_into_state(task, cfg, rollouts, runs, seed):
    """The fast loop's state fed the rollouts' transitions through the step rule, with a
    fresh episode after each ``env.reset()`` (the fast loop's bookkeeping of the path)."""
    learner = make_learner(task, cfg, runs, seed=seed)
    agent = learner.agent
    params, tables = agent.step_params(), agent.tables()
    for rollout in rollouts:
        visits = torch.full((runs, task.num_states), -1)
        for t in range(rollout.batch_size[1]):
            td = rollout[:, t]
            cell, nxt = td["observation"], td["next"]
            visits.masked_fill_((td["step_count"].squeeze(-1) == 0)[:, None], -1)
            visits.scatter_(1, cell[:, None], td["step_count"])
            learn(params, tables, cell, td["action"], nxt["observation"], nxt["goal_id"], nxt["goal_reward"] if cfg.algorithm == "modified" else nxt["reward"],
                  nxt["terminated"].squeeze(-1), nxt["done"].squeeze(-1),
                  (visits, td["step_count"].squeeze(-1), torch.zeros(runs, dtype=torch.int64)))
    return agent


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_two_rollouts_with_a_reset_between_learn_only_legal_moves_and_the_fast_loops_tables(algorithm):
    # The old TorchRL path kept the learner's own cell across env.reset(): F then recorded
    # impossible moves. Now the cell is the env's observation, so every F entry is a real move.
    task = paper_task("classic", 5)
    cfg = config(algorithm, 5, episodes=50)
    env = GridWorldEnv(task, 3, max_steps=cfg.max_steps)
    agent = TabularAgent.from_env(env, cfg, seed=8)
    env = env.append_transform(agent.env_transforms())
    policy = agent.policy()
    first = env.rollout(7, policy, break_when_any_done=False)  # stops mid-episode
    agent.update(first)
    env.reset()
    second = env.rollout(120, policy, break_when_any_done=False)
    agent.update(second)
    assert (second["observation"][:, 0] == task.start).all()
    transitions = task.transitions()  # [S, A] the real next cells
    seen = agent.feedback >= 0
    assert seen.sum() > 20
    assert torch.equal(agent.feedback[seen], transitions.expand_as(agent.feedback)[seen])
    replayed = replay_into_state(task, cfg, [first, second], 3, seed=8)
    assert_same_tables(agent, replayed)


@pytest.mark.parametrize("layout", ["classic_3", *ANY_GOALS[1:]])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_online_rollout_learns_the_same_tables_and_actions_as_the_fast_loop(algorithm, layout):
    fast = small_learner(algorithm, task=goals_task(layout))
    result = fast.run(progress=False)
    rolled = small_learner(algorithm, task=goals_task(layout))
    rollout = rolled.run_rollout()
    assert_same_tables(fast.agent, rolled.agent)
    assert not (rolled.agent.episode < 12).any()
    records = result.records
    active = records["active"].T  # [B, K]
    k = result.steps
    assert rollout.batch_size[1] >= k
    assert torch.equal(rollout["action"][:, :k][active], records["action"].T[active].long())
    assert torch.equal(rollout["explore"][:, :k][active], records["explore"].T[active])
    assert torch.equal(rollout["observation"][:, :k][active], records["cell"].T[active].long())
    assert torch.equal(rollout["target_goal"][:, :k][active], records["target_goal"].T[active].long())


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_collector_batches_then_update_learn_the_fast_loops_tables(algorithm):
    # One env step per collector batch, the update after each batch: the same online
    # learning as the fast loop, with acting and learning apart. The update always tracks the
    # agent's model of the grid, the fast loop where records or a tally read it (the original's).
    fast = small_learner(algorithm)
    fast.run(record=False, tally=True, progress=False)
    learner = small_learner(algorithm)
    agent = learner.agent
    collector = Collector(learner.make_env(online_update=False), agent.policy(), frames_per_batch=4,
                          total_frames=-1, auto_register_policy_transforms=False)
    batches = 0
    try:
        for batch in collector:
            batches += 1
            agent.update(batch)
            if not (agent.episode < 12).any():
                break
            assert batches < 5000, "the collector never finished the runs' episodes"
    finally:
        collector.shutdown()
    assert_same_tables(fast.agent, agent)


@pytest.mark.slow
@pytest.mark.parametrize("score", ["progress", "posterior_ratio"])
def test_online_rollout_with_a_direction_aware_score_learns_the_fast_loops_tables(score):
    # The TorchRL modules (LegibilityFeatures) and the fast loop share the policy functions.
    task = paper_task("classic", 5)
    fast = small_learner("modified", runs=3, episodes=30, task=task, legibility_score=score)
    fast.run(record=False, progress=False)
    rolled = small_learner("modified", runs=3, episodes=30, task=task, legibility_score=score)
    rolled.run_rollout()
    assert_same_tables(fast.agent, rolled.agent)
    assert fast.agent.known.all(dim=1).any()  # a run that shaped with both goals known


def test_online_rollout_on_a_mixed_task_batch_matches_the_fast_loop():
    tasks = [paper_task(n, 3) for n in ("classic", "behind", "between")]
    cfg = config("modified", episodes=8)
    fast = make_learner(tasks, cfg, 6, seed=2, task_id=[2, 0, 1, 1, 0, 2])
    fast.run(record=False, progress=False)
    rolled = make_learner(tasks, cfg, 6, seed=2, task_id=[2, 0, 1, 1, 0, 2])
    rolled.run_rollout()
    assert_same_tables(fast.agent, rolled.agent)


def test_update_of_transitions_without_the_agents_transforms_says_what_is_missing():
    env = GridWorldEnv(paper_task("classic", 3), 2, max_steps=25)
    agent = OriginalAgent.from_env(env, config("original"))
    with pytest.raises(KeyError, match="episode_visits"):
        agent.update(env.rollout(3))
    with pytest.raises(ValueError, match=r"transitions: expected batch shape \(2,\)"):
        TabularUpdate(agent)(env.rollout(3).reshape(-1))


# --------------------------------------------------------------------------- batch shapes and replay buffers


def batchless_agent_env(algorithm, seed=3):
    env = GridWorldEnv(paper_task("classic", 3), (), max_steps=25)
    agent = TabularAgent.from_env(env, config(algorithm, episodes=1000), seed=seed)
    return env.append_transform(agent.env_transforms()), agent


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_agent_on_a_batchless_env_holds_one_run_and_learns_as_on_a_one_element_batch(algorithm):
    env, agent = batchless_agent_env(algorithm)
    batch_env, batch_agent = agent_env(algorithm, runs=1, seed=3, episodes=1000)
    assert agent.runs == 1 and agent.batch_shape == ()
    rollout = env.rollout(80, agent.policy(), break_when_any_done=False)
    batch_rollout = batch_env.rollout(80, batch_agent.policy(), break_when_any_done=False)
    assert rollout.batch_size == (80,) and rollout["action"].shape == (80,)
    assert torch.equal(rollout["action"], batch_rollout["action"][0])
    agent.update(rollout)
    batch_agent.update(batch_rollout)
    assert_same_tables(agent, batch_agent)


def replay_sample(env, steps=300, size=64, run=False):
    """A ReplayBuffer sample of ``size`` random transitions of ``env`` (flattened), with each
    transition's run under ``"run"`` when asked."""
    env.set_seed(0)
    rollout = env.rollout(steps, break_when_any_done=False)
    if run:
        rollout["run"] = torch.arange(env.batch_size.numel()).reshape(*env.batch_size, 1).expand(rollout.batch_size)
    buffer = ReplayBuffer(storage=LazyTensorStorage(rollout.numel()), batch_size=size)
    buffer.extend(rollout.reshape(-1))
    torch.manual_seed(1)
    return buffer.sample()


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_replay_buffer_sample_updates_q_and_f_as_its_transitions_one_by_one(algorithm):
    env, agent = batchless_agent_env(algorithm)
    _, one_by_one = batchless_agent_env(algorithm)
    sample = replay_sample(env)
    TabularUpdate(agent).learn_transitions(sample)
    for transition in sample:  # the full rule, one transition at a time
        one_by_one.update(transition)
    assert (agent.feedback >= 0).sum() > 10 and (agent.q != 0).any()
    for name in ("q", "feedback", "clock"):
        assert torch.equal(getattr(agent, name), getattr(one_by_one, name)), name
    assert torch.isinf(agent.distances).all() and not agent.known.any() and agent.episode.item() == 0


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_flattened_sample_of_several_runs_updates_each_run_as_its_own_transitions_in_order(algorithm):
    env, agent = agent_env(algorithm, runs=3, episodes=1000)
    sample = replay_sample(env, run=True)
    TabularUpdate(agent).learn_transitions(sample, run=sample["run"])
    for r in range(3):
        _, alone = batchless_agent_env(algorithm)
        for transition in sample[sample["run"] == r]:
            alone.update(transition)
        for name in ("q", "feedback", "clock"):
            assert torch.equal(getattr(agent, name)[r], getattr(alone, name)[0]), (r, name)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_learn_transitions_of_a_rollout_equals_the_full_update_on_q_and_f(algorithm):
    env, agent = agent_env(algorithm, runs=3, episodes=1000)
    _, full = agent_env(algorithm, runs=3, episodes=1000)
    rollout = env.rollout(60, break_when_any_done=False)  # [3, 60]: each run by its position
    TabularUpdate(agent).learn_transitions(rollout)
    full.update(rollout)
    for name in ("q", "feedback", "clock"):
        assert torch.equal(getattr(agent, name), getattr(full, name)), name


def test_learn_transitions_leaves_finished_runs_frozen():
    env, agent = agent_env("original", runs=2, episodes=1)
    agent.episode.copy_(torch.tensor([1, 0]))
    TabularUpdate(agent).learn_transitions(env.rollout(20, break_when_any_done=False))
    assert agent.clock.tolist() == [0, 20] and (agent.feedback[0] < 0).all()


def test_the_full_update_of_a_flattened_sample_says_which_rules_need_trajectories():
    env, agent = agent_env("original", runs=2)
    with pytest.raises(ValueError, match=r"D and the episode counters need whole episodes in order, "
                                         r"learn_transitions\(transitions, run\) updates Q and F"):
        agent.update(replay_sample(env))


def test_learn_transitions_of_several_runs_needs_each_transitions_run():
    env, agent = agent_env("original", runs=2)
    sample = replay_sample(env, size=5)
    update = TabularUpdate(agent)
    with pytest.raises(ValueError, match=r"run: transitions of shape \(5,\) for an agent of 2 runs \(2,\) need"):
        update.learn_transitions(sample)
    with pytest.raises(ValueError, match=r"run: expected run indices in \[0, 1\], got \[2\]"):
        update.learn_transitions(sample, run=torch.full((5,), 2))
    with pytest.raises(ValueError, match=r"run: expected integer run indices of shape \(5,\), got torch.float32"):
        update.learn_transitions(sample, run=torch.zeros(5))


def test_learn_transitions_names_a_missing_key_and_a_cell_out_of_range():
    env, agent = batchless_agent_env("original")
    sample = replay_sample(env, size=4)
    with pytest.raises(KeyError, match=r"\('next', 'reward'\): a transition needs it; collect with a GridWorldEnv"):
        TabularUpdate(agent).learn_transitions(sample.exclude(("next", "reward")))
    sample["observation"][0] = 9
    with pytest.raises(ValueError, match=r"observation: expected integers in 0\.\.8, got torch.int64 values"):
        TabularUpdate(agent).learn_transitions(sample)
