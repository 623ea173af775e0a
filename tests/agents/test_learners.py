"""The learners as black boxes: ties, convergence to Q*, distances, determinism,
batch independence, records and the epsilon schedule (docs/algorithms.md sections 2-3).

Equivalence with the plain-Python reference is tests/testing/test_learner_matches_oracle.py.
"""

from __future__ import annotations

import math
from dataclasses import fields

import pytest
import torch

from legiq_torch import LayoutError, Task, paper_task, parse_layout
from support import ANY_GOALS, bfs_over_known, goals_task
from legiq_torch.core.tables import AgentState
from legiq_torch.core.config import LearnerConfig, paper_config
from legiq_torch.agents.learners import LegibleQLearner, OriginalQLearner, make_learner
from legiq_torch.agents.record_buffers import RECORD_FIELDS
from legiq_torch.agents.update import TabularUpdate
from legiq_torch.backends import selection
from legiq_torch.core.scores import ShapingOptions

INF = math.inf
ALGORITHMS = ["original", "modified"]
STATE_FIELDS = [f.name for f in fields(AgentState)]
# What a run learns; `target` and `visit_clock` are checked separately (see test_finished_runs_...).
LEARNED_FIELDS = ["q", "feedback", "distances", "known", "cell", "step", "episode", "clock", "episode_start"]


def _cfg(algorithm, size=3, **overrides):
    return paper_config(algorithm, size, dtype="float64", **overrides)


def _non_goal(task):
    mask = torch.ones(task.num_states, dtype=torch.bool)
    mask[list(task.goals)] = False
    return mask


# --------------------------------------------------------------------------- ties at random


def test_original_greedy_choice_on_an_all_zero_table_is_uniform_over_actions():
    # epsilon 0: every first step is greedy on Q = 0, a four-way tie. 400 runs: about 100 per action
    # (binomial sd = sqrt(400 * 1/4 * 3/4) = 8.7; 70..130 is beyond 3 sd). "Always up" would give [400, 0, 0, 0].
    cfg = LearnerConfig(algorithm="original", episodes=1, max_steps=1, epsilon_start=0.0)
    result = OriginalQLearner(paper_task("classic", 3), cfg, runs=400, seed=0).run(progress=False)
    assert not result.records["explore"][0].any()
    counts = torch.bincount(result.records["action"][0].long(), minlength=4).tolist()
    assert all(70 <= c <= 130 for c in counts), counts


def test_modified_exploit_with_no_goal_known_is_uniform_over_actions():
    # No goal known: the exploit score is all zeros, so the action is uniformly random too.
    cfg = LearnerConfig(algorithm="modified", episodes=1, max_steps=1, epsilon_start=0.0)
    result = LegibleQLearner(paper_task("classic", 3), cfg, runs=400, seed=1).run(progress=False)
    assert (result.records["target_goal"][0] == -1).all()
    counts = torch.bincount(result.records["action"][0].long(), minlength=4).tolist()
    assert all(70 <= c <= 130 for c in counts), counts


def test_greedy_ties_break_differently_across_runs_and_steps():
    # Over a run's first few greedy steps on a still-zero table, several different actions occur.
    cfg = LearnerConfig(algorithm="original", episodes=1, max_steps=8, epsilon_start=0.0)
    result = OriginalQLearner(paper_task("between", 5), cfg, runs=4, seed=3).run(progress=False)
    for b in range(4):
        taken = result.records["active"][:, b]
        assert len(set(result.records["action"][taken, b].tolist())) >= 2


# --------------------------------------------------------------------------- convergence to Q*


def optimal_q(task, gamma=0.85, reward=10.0, sweeps=100):
    """Q* by value iteration: Q*(s, a) = 10 if s' = T(s, a) is a goal, else gamma * max_a' Q*(s', a')."""
    q = [[0.0] * 4 for _ in range(task.num_states)]
    for _ in range(sweeps):
        new = [[0.0] * 4 for _ in range(task.num_states)]
        for s in range(task.num_states):
            if s in task.goals:
                continue  # terminal: never acted from
            for a in range(4):
                x = task.next_cell(s, a)
                new[s][a] = reward if x in task.goals else gamma * max(q[x])
        q = new
    return torch.tensor(q, dtype=torch.float64)


def test_value_iteration_hand_values_on_classic_3():
    # One step from a goal: 10; two: 0.85 * 10 = 8.5; three: 0.85 * 8.5 = 7.225; four: 6.14125.
    q = optimal_q(paper_task("classic", 3))
    assert q[7].tolist() == [7.225, 8.5, 10.0, 10.0]  # 7 = (2,1): up -> 4, down -> stays, left/right -> goals
    assert q[1].tolist() == [pytest.approx(6.14125), 7.225, 7.225, 7.225]  # up stays at 1 (3 steps), 0.85 * 7.225
    assert q[3].tolist() == [7.225, 10.0, 8.5, 7.225]


@pytest.mark.slow
def test_original_learner_with_full_exploration_converges_to_optimal_q():
    # epsilon = 1 throughout: every (s, a) is tried over and over; constant alpha on a deterministic
    # grid converges to the fixed point Q*, truncation (25 steps) bootstraps as if the episode went on.
    task = paper_task("classic", 3)
    cfg = LearnerConfig(algorithm="original", episodes=600, max_steps=25, epsilon_start=1.0, decay=0.0,
                        dtype="float64")
    learner = OriginalQLearner(task, cfg, runs=3, seed=2)
    learner.run(record=False, progress=False)
    want = optimal_q(task)
    free = _non_goal(task)
    for b in range(3):
        error = (learner.state.q[b, 0, free] - want[free]).abs().max().item()
        assert error < 1e-4, (b, error)
    assert not learner.state.q[:, 0, ~free].any()  # goal rows are never updated


# --------------------------------------------------------------------------- optimal-steps tables


@pytest.mark.slow
@pytest.mark.parametrize("name, size", [("classic", 3), ("classic", 5), ("between", 5)])
def test_relaxed_distances_are_a_fixed_point_no_longer_than_the_known_graphs_paths(name, size):
    # The original learner never acts on D, so both distance options see the same trajectories.
    task = paper_task(name, size)
    learners = {}
    for mode in ("paper", "relaxed"):
        learners[mode] = OriginalQLearner(task, _cfg("original", size, distances=mode), runs=6, seed=3)
        learners[mode].run(record=False, tally=True, progress=False)  # the tally reads (so tracks) the model
    relaxed, paper = learners["relaxed"].state, learners["paper"].state
    assert torch.equal(relaxed.feedback, paper.feedback) and torch.equal(relaxed.known, paper.known)
    free = _non_goal(task)
    for b in range(6):
        feedback = relaxed.feedback[b].tolist()
        for g, goal_cell in enumerate(task.goals):
            if not relaxed.known[b, g]:
                assert torch.isinf(relaxed.distances[b, g]).all()
                continue
            d = relaxed.distances[b, g]
            bfs = torch.tensor(bfs_over_known(feedback, goal_cell, task.num_states), dtype=torch.float64)
            assert d[goal_cell].item() == 0.0
            # Relaxation found every observed path: D <= BFS over F everywhere.
            assert (d <= bfs).all(), (b, g)
            # Fixed point: D[g, s] <= 1 + D[g, F[s, a]] for every observed move.
            for s in range(task.num_states):
                for x in feedback[s]:
                    if x >= 0:
                        assert d[s] <= 1 + d[x], (b, g, s, x)
            # Both options only ever hold lengths of real paths: never below the true steps.
            true = task.distances[g]
            assert (d[free] >= true[free]).all() and (paper.distances[b, g, free] >= true[free]).all(), (b, g)


@pytest.mark.slow
def test_relaxed_distances_equal_the_true_distances_once_every_move_is_known():
    # With epsilon 1 for 150 episodes every move from every non-goal cell of classic 3 is observed, so
    # the BFS over F is the true BFS, and relaxation must reach it exactly on every non-goal cell.
    task = paper_task("classic", 3)
    cfg = LearnerConfig(algorithm="original", episodes=150, max_steps=25, epsilon_start=1.0, decay=0.0,
                        dtype="float64", distances="relaxed")
    learner = OriginalQLearner(task, cfg, runs=6, seed=4)
    learner.run(record=False, tally=True, progress=False)  # the tally reads (so tracks) the original's model
    free = _non_goal(task)
    assert (learner.state.feedback[:, free] >= 0).all()
    assert learner.state.known.all()
    for b in range(6):
        feedback = learner.state.feedback[b].tolist()
        for g, goal_cell in enumerate(task.goals):
            bfs = torch.tensor(bfs_over_known(feedback, goal_cell, 9), dtype=torch.float64)
            assert torch.equal(bfs[free], task.distances[g, free])
            assert torch.equal(learner.state.distances[b, g, free], task.distances[g, free]), (b, g)


@pytest.mark.slow
def test_paper_distances_are_upper_bounds_that_relaxation_tightens():
    # Early in learning the propagated estimates overshoot the truth somewhere; relaxed ones over the
    # same trajectories (original learner) are strictly closer to it in total.
    task = paper_task("classic", 5)
    states = {}
    for mode in ("paper", "relaxed"):
        learner = OriginalQLearner(task, _cfg("original", 5, episodes=30, distances=mode), runs=8, seed=6)
        learner.run(record=False, tally=True, progress=False)  # the tally reads (so tracks) the model
        states[mode] = learner.state
    free = _non_goal(task)
    both = torch.isfinite(states["paper"].distances) & torch.isfinite(states["relaxed"].distances) & free
    true = task.distances[None].expand_as(both)
    excess = {m: (states[m].distances - true)[both].sum().item() for m in states}
    assert excess["paper"] > 0
    assert excess["relaxed"] < excess["paper"]


@pytest.mark.slow
@pytest.mark.parametrize("distances", ["paper", "relaxed"])
def test_masked_updates_for_other_devices_equal_the_cpu_compaction(distances):
    # On the CPU backward propagation and relaxation work on the runs that changed only; on other
    # devices the same rules run as masked updates of every run. Forcing the masked path on the CPU
    # must give the same tables.
    from dataclasses import replace

    task = paper_task("between", 5)
    cfg = _cfg("modified", 5, episodes=30, distances=distances)
    compact = make_learner(task, cfg, 6, seed=2)
    masked = make_learner(task, cfg, 6, seed=2)
    params = masked.agent.step_params()
    assert params.index.compact
    masked.agent._cache["params"] = replace(params, index=replace(params.index, compact=False))
    compact.run(record=False, progress=False)
    masked.run(record=False, progress=False)
    for name in STATE_FIELDS:
        assert torch.equal(getattr(compact.state, name), getattr(masked.state, name)), name
    assert compact.state.known.all()  # backward propagation really ran


# --------------------------------------------------------------------------- determinism


@pytest.mark.slow
@pytest.mark.parametrize("layout", ANY_GOALS)
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_same_seed_gives_bitwise_identical_tables_and_records(algorithm, layout):
    task = goals_task(layout)
    results = [make_learner(task, _cfg(algorithm, 5, episodes=20), 4, seed=7).run(progress=False) for _ in range(2)]
    for name in STATE_FIELDS:
        assert torch.equal(getattr(results[0].state, name), getattr(results[1].state, name)), name
    for key in RECORD_FIELDS:
        assert torch.equal(results[0].records[key], results[1].records[key]), key


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_different_seed_gives_different_tables(algorithm):
    task = paper_task("classic", 5)
    a = make_learner(task, _cfg(algorithm, 5, episodes=20), 4, seed=7)
    b = make_learner(task, _cfg(algorithm, 5, episodes=20), 4, seed=8)
    a.run(record=False, progress=False)
    b.run(record=False, progress=False)
    for run in range(4):
        assert not torch.equal(a.state.q[run], b.state.q[run]), run


def test_runs_of_one_batch_differ_from_each_other():
    learner = make_learner(paper_task("classic", 5), _cfg("modified", 5, episodes=20), 4, seed=7)
    learner.run(record=False, progress=False)
    q = learner.state.q
    assert all(not torch.equal(q[i], q[j]) for i in range(4) for j in range(i + 1, 4))


# --------------------------------------------------------------------------- batch independence


def _assert_batch_equals_singles(tasks, cfg, runs, seed, task_id=None, fields_to_check=LEARNED_FIELDS):
    batch = make_learner(tasks, cfg, runs, seed=seed, task_id=task_id)
    result = batch.run(progress=False)
    for i in range(runs):
        task = tasks if task_id is None else tasks[task_id[i]]
        single = make_learner(task, cfg, 1, seed=seed, run_ids=[i])
        single_result = single.run(progress=False)
        for name in fields_to_check:
            assert torch.equal(getattr(batch.state, name)[i : i + 1], getattr(single.state, name)), (i, name)
        taken = result.records["active"][:, i]
        single_taken = single_result.records["active"][:, 0]
        for key in ("action", "explore", "cell", "target_goal", "goal_entered"):
            assert torch.equal(result.records[key][taken, i], single_result.records[key][single_taken, 0]), (i, key)


@pytest.mark.slow
@pytest.mark.parametrize("layout", ANY_GOALS)
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_batch_of_runs_equals_batches_of_one_run(algorithm, layout):
    _assert_batch_equals_singles(goals_task(layout), _cfg(algorithm, 5, episodes=15), 4, seed=9)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_mixed_task_batch_equals_single_task_batches_of_one(algorithm):
    tasks = [paper_task(name, 3) for name in ("classic", "behind", "between")]
    _assert_batch_equals_singles(tasks, _cfg(algorithm, 3, episodes=20), 6, seed=10, task_id=[2, 0, 1, 1, 0, 2])


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_finished_runs_state_does_not_depend_on_their_batch(algorithm):
    # After its last episode a run is frozen, whatever its batch-mates still do: its whole saved
    # state (target goal and path clock included) equals that of the same run learning alone.
    cfg = _cfg(algorithm, 3, episodes=10)
    task = paper_task("classic", 3)
    batch = make_learner(task, cfg, 16, seed=1)
    batch.run(record=False, tally=True, progress=False)  # the tally: the original's model tracked too
    for i in range(16):
        single = make_learner(task, cfg, 1, seed=1, run_ids=[i])
        single.run(record=False, tally=True, progress=False)
        for name in STATE_FIELDS:
            assert torch.equal(getattr(batch.state, name)[i : i + 1], getattr(single.state, name)), (i, name)


# --------------------------------------------------------------------------- records


# Goals within 4 steps of the start, so that the short limit ends episodes both ways (edge4goals_5's are 5+ away).
@pytest.mark.parametrize("layout", ["classic_3", "ring3goals_5", "ring4goals_5", "ring6goals_5"])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("max_steps", [25, 4])
def test_records_are_consistent_step_by_step(algorithm, max_steps, layout):
    task = goals_task(layout)
    cfg = _cfg(algorithm, 3, episodes=30, max_steps=max_steps)
    runs = 6
    result = make_learner(task, cfg, runs, seed=12).run(progress=False)
    records = result.records
    k = result.steps
    for key in RECORD_FIELDS + ("reward",):
        assert key in records.keys() and records[key].shape == (k, runs), key
    assert records["legibility_gain"].shape == (k, runs, task.num_goals)
    assert records["active"].dtype == torch.bool and records["explore"].dtype == torch.bool
    reasons = set()
    for b in range(runs):
        rec = {key: records[key][:, b].tolist() for key in RECORD_FIELDS + ("reward",)}
        active = rec["active"]
        n = sum(active)
        assert active == [True] * n + [False] * (k - n)  # active is a prefix: frozen once finished
        assert n == result.state.clock[b].item()
        entered, episodes_done = set(), 0
        for t in range(n):
            state, action, nxt, goal = rec["cell"][t], rec["action"][t], rec["next_cell"][t], rec["goal_entered"][t]
            assert nxt == task.next_cell(state, action)
            assert goal == (task.goals.index(nxt) if nxt in task.goals else -1)
            assert rec["reward"][t] == (10.0 if goal >= 0 else 0.0)
            assert rec["known_goals"][t] == len(entered)  # goals entered so far, non-decreasing
            if t == 0:
                assert (rec["episode"][t], rec["step"][t], state) == (0, 0, task.start)
            else:
                ended = rec["goal_entered"][t - 1] >= 0 or rec["step"][t - 1] == max_steps - 1
                if ended:
                    reasons.add("goal" if rec["goal_entered"][t - 1] >= 0 else "limit")
                    assert (rec["episode"][t], rec["step"][t], state) == (rec["episode"][t - 1] + 1, 0, task.start)
                else:
                    assert rec["episode"][t] == rec["episode"][t - 1]
                    assert rec["step"][t] == rec["step"][t - 1] + 1 and state == rec["next_cell"][t - 1]
                    assert rec["target_goal"][t] == rec["target_goal"][t - 1]  # fixed within an episode
            target = rec["target_goal"][t]
            if algorithm == "original":
                assert target == -1
            elif rec["step"][t] == 0:
                # A known goal at the episode's start, or -1 while none is known.
                assert (target == -1) if not entered else (target in entered)
            assert rec["step"][t] < max_steps
            if goal >= 0:
                entered.add(goal)
            if goal >= 0 or rec["step"][t] == max_steps - 1:
                episodes_done += 1
        assert episodes_done == cfg.episodes
        assert rec["episode"][n - 1] == cfg.episodes - 1
        assert all(e == cfg.episodes for e in rec["episode"][n:])  # frozen after the last episode
    if max_steps == 4:
        assert reasons == {"goal", "limit"}  # both ways of ending an episode were exercised


@pytest.mark.parametrize("layout", ["classic_3", *ANY_GOALS[1:]])
def test_modified_records_pick_every_goal_as_a_target(layout):
    task = goals_task(layout)
    result = make_learner(task, _cfg("modified", 3), 8, seed=13).run(progress=False)
    taken = result.records["active"]
    targets = result.records["target_goal"][taken]
    assert set(targets.tolist()) == {-1, *range(task.num_goals)}


def test_result_counts_steps():
    result = make_learner(paper_task("classic", 3), _cfg("original", 3, episodes=5), 3, seed=1).run(progress=False)
    assert result.agent_steps == int(result.records["active"].sum())
    assert result.steps == result.records.batch_size[0]


def test_run_after_every_run_has_finished_raises():
    learner = make_learner(paper_task("classic", 3), _cfg("original", 3, episodes=2), 1)
    learner.run(record=False, progress=False)
    with pytest.raises(RuntimeError, match="already completed"):
        learner.run(progress=False)
    with pytest.raises(RuntimeError, match="already completed"):
        learner.run_rollout()


@pytest.mark.parametrize("sync_every", [0, -1, 1.5])
def test_bad_sync_every_is_rejected_by_name(sync_every):
    learner = make_learner(paper_task("classic", 3), _cfg("original", 3, episodes=2), 1)
    with pytest.raises(ValueError, match="sync_every"):
        learner.run(progress=False, sync_every=sync_every)


def _learner_buffers(learner):
    return {name: value.clone() for name, value in learner.state_dict().items()}


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_checkpoint_after_half_the_episodes_resumes_bitwise(algorithm):
    # 20 episodes of at most 25 steps: after 150 batched steps every run is part-way
    # (some mid-episode). The state_dict is saved, loaded into a fresh learner built
    # with the same arguments, and that learner finishes: tables, counters, the
    # decision stream's position and the records equal those of one uninterrupted run.
    import io

    task, cfg = paper_task("between", 5), _cfg(algorithm, 5, episodes=20, max_steps=25)
    whole = make_learner(task, cfg, 5, seed=4)
    whole_result = whole.run(progress=False)
    first = make_learner(task, cfg, 5, seed=4)
    first_result = first.run(progress=False, max_batched_steps=150)
    episodes = first.agent.episode
    assert bool((episodes > 0).all()) and bool((episodes < 20).all()) and bool((first.step > 0).any())
    saved = io.BytesIO()
    torch.save(first.state_dict(), saved)
    saved.seek(0)
    resumed = make_learner(task, cfg, 5, seed=4)
    resumed.load_state_dict(torch.load(saved, weights_only=True))
    rest = resumed.run(progress=False)
    assert int(resumed.agent.decision_step) == whole_result.steps == first_result.steps + rest.steps
    for name, value in _learner_buffers(whole).items():
        assert torch.equal(resumed.state_dict()[name], value), name
    for key in RECORD_FIELDS:
        joined = torch.cat([first_result.records[key], rest.records[key]])
        assert torch.equal(joined, whole_result.records[key]), key


def test_state_dict_holds_the_tables_counters_and_episode_context():
    learner = make_learner(paper_task("classic", 3), _cfg("modified", 3), 2)
    keys = set(learner.state_dict())
    expected = {"agent." + n for n in ("q", "feedback", "distances", "known", "episode", "clock", "decision_step",
                                       "run_ids", "task_signature")}  # the runs' tasks, checked when a state is loaded
    expected |= {"agent.model_tracked", "target", "cell", "step", "episode_start", "visit_clock"}
    assert keys == expected


def test_a_state_saved_without_model_tracked_loads_as_tracked():
    learner = make_learner(paper_task("classic", 3), _cfg("original", 3), 2)
    saved = learner.state_dict()
    del saved["agent.model_tracked"]  # a state saved before the flag was kept
    learner.agent.model_tracked.fill_(False)
    learner.load_state_dict(saved)
    assert bool(learner.agent.model_tracked)


def _untracked(algorithm="original", episodes=20, runs=2):
    learner = make_learner(paper_task("classic", 3), _cfg(algorithm, 3, episodes=episodes), runs, seed=1)
    learner.run(record=False, progress=False, max_batched_steps=30)
    return learner


def test_an_untracked_flag_travels_with_the_learners_and_the_agents_state_and_a_partial_load_keeps_it():
    untracked = _untracked()
    for load in (lambda fresh: fresh.load_state_dict(untracked.state_dict()),
                 lambda fresh: fresh.agent.load_state_dict(untracked.agent.state_dict())):
        fresh = _untracked(runs=2)
        fresh.agent.model_tracked.fill_(True)
        load(fresh)
        assert not bool(fresh.agent.model_tracked)
        with pytest.raises(RuntimeError, match="was not tracked"):
            fresh.run(progress=False)
    fresh = _untracked()
    fresh.load_state_dict({"agent.q": fresh.agent.q.clone()}, strict=False)  # a partial load: the flag stays
    assert not bool(fresh.agent.model_tracked)


# --------------------------------------------------------------------------- the original's model of the grid

_MODEL_FIELDS = ("feedback", "distances", "known", "visit_clock")


@pytest.mark.parametrize("backend", ["torch", "compiled"])
def test_an_original_run_without_records_or_tally_learns_q_alone_and_leaves_its_model_as_it_was(backend):
    # The original learns from Q alone; with neither records nor a tally nothing reads its model of the grid
    # (F, D, known goals, visit clock), so no backend tracks it: those tables keep a fresh learner's values
    # (-1, inf, False, -1), while Q, the counters and the episode context are those of a run that tracks it.
    task, cfg = paper_task("between", 5), _cfg("original", 5, episodes=30)
    lean, full = (make_learner(task, cfg, 4, seed=6) for _ in range(2))
    lean.run(record=False, progress=False, backend=backend)
    full.run(record=False, tally=True, progress=False, backend=backend)
    fresh = make_learner(task, cfg, 4, seed=6)
    for name in _MODEL_FIELDS:
        assert torch.equal(getattr(lean.state, name), getattr(fresh.state, name)), name
    assert bool(full.agent.known.all()) and not bool(lean.agent.model_tracked) and bool(full.agent.model_tracked)
    for name in set(STATE_FIELDS) - set(_MODEL_FIELDS):
        assert torch.equal(getattr(lean.state, name), getattr(full.state, name)), name


def test_an_untracked_original_model_is_the_same_on_the_torch_and_compiled_loops():
    task, cfg = paper_task("classic", 5), _cfg("original", 5, episodes=25)
    torch_loop, compiled = (make_learner(task, cfg, 3, seed=2) for _ in range(2))
    torch_loop.run(record=False, progress=False, backend="torch")
    compiled.run(record=False, progress=False, backend="compiled")
    for name in STATE_FIELDS:
        assert torch.equal(getattr(torch_loop.state, name), getattr(compiled.state, name)), name


@pytest.mark.parametrize("asked", [dict(record=True), dict(record=[1]), dict(record=False, tally=True)])
def test_records_or_a_tally_after_an_untracked_original_run_are_refused(asked):
    learner = _untracked()
    with pytest.raises(RuntimeError, match="model of the grid .* was not tracked"):
        learner.run(progress=False, **asked)
    learner.run(record=False, progress=False)  # learning on without them is fine


def test_learning_on_from_an_untracked_model_is_refused_and_acting_or_finished_runs_are_not():
    learner = _untracked()
    zeros = torch.zeros(2, dtype=torch.int64)
    for learn_on in (learner.run_rollout, lambda: learner.observe(zeros, zeros + 1, zeros - 1)):
        with pytest.raises(RuntimeError, match="was not tracked"):
            learn_on()
    rollout = learner.make_env(online_update=False).rollout(5, learner.policy(), break_when_any_done=False)
    assert rollout.batch_size == torch.Size([2, 5])  # the trained Q acts; nothing reads the model
    with pytest.raises(RuntimeError, match="the update: .* was not tracked"):
        learner.agent.update(rollout)
    with pytest.raises(RuntimeError, match="learn_transitions: .* was not tracked"):
        TabularUpdate(learner.agent).learn_transitions(rollout)
    learner.run(record=False, progress=False)  # every run finished: it learns no more, so the update may run
    learner.agent.update(learner.make_env().rollout(5, learner.policy(), break_when_any_done=False))


def test_a_refused_run_leaves_the_model_tracked():
    learner = make_learner(paper_task("classic", 3), _cfg("original", 3, episodes=20), 2, seed=1)
    learner.run(record=True, progress=False, max_batched_steps=10)
    with pytest.raises(ValueError, match="starts fresh learners only"):
        learner.run(record=False, progress=False, backend="compiled")
    assert bool(learner.agent.model_tracked)
    learner.run(record=True, progress=False)


@pytest.mark.parametrize("backend", ["torch", "compiled"])
def test_records_of_some_runs_track_every_runs_model_and_keep_those_runs_rows(backend):
    # record=[2, 0] keeps the rows of runs 0 and 2 (in batch order), and the model of all four runs is tracked,
    # as record=True tracks it; the torch loop keeps the rows of the listed runs only (it wrote all four before)
    task, cfg = paper_task("classic", 5), _cfg("original", 5, episodes=15)
    some, every = (make_learner(task, cfg, 4, seed=3) for _ in range(2))
    part = some.run(record=[2, 0], progress=False, backend=backend)
    whole = every.run(record=True, progress=False, backend=backend)
    for name in STATE_FIELDS:
        assert torch.equal(getattr(some.state, name), getattr(every.state, name)), name
    for key in RECORD_FIELDS:
        assert torch.equal(part.records[key], whole.records[key][:, [0, 2]]), key


def test_a_modified_run_without_records_or_tally_still_tracks_its_model():
    learner = make_learner(paper_task("classic", 3), _cfg("modified", 3), 2, seed=1)
    learner.run(record=False, progress=False)
    assert bool(learner.agent.model_tracked) and bool(learner.agent.known.any())


def test_the_modified_step_rule_refuses_to_learn_without_its_model():
    from legiq_torch.core.step_rule import learn

    learner = make_learner(paper_task("classic", 3), _cfg("modified", 3), 1)
    zeros = torch.zeros(1, dtype=torch.int64)
    with pytest.raises(ValueError, match="model=False"):
        learn(learner.agent.step_params(), learner.agent.tables(), zeros, zeros, zeros, zeros - 1,
              torch.zeros(1, 2), zeros.bool(), zeros.bool(), (learner.visit_clock, zeros, zeros), model=False)


# --------------------------------------------------------------------------- epsilon schedule


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_explore_fraction_per_episode_follows_the_epsilon_schedule(algorithm):
    # epsilon_e = 0.7 exp(-0.05 e): 0.7 at e = 0, 0.4246 at e = 10, 0.0996 at e = 39. Each step explores
    # with probability epsilon_e independently of the past, so the pooled fraction of explore steps in
    # episode e estimates it; >= 1000 steps per episode give sd <= 0.016, the tolerance is 0.07.
    episodes, decay = 40, 0.05
    cfg = _cfg(algorithm, 3, episodes=episodes, decay=decay)
    result = make_learner(paper_task("classic", 3), cfg, 300, seed=14).run(progress=False)
    records = result.records
    taken = records["active"]
    episode = records["episode"][taken].long()
    explore = records["explore"][taken].double()
    steps = torch.bincount(episode, minlength=episodes)
    fraction = torch.bincount(episode, weights=explore, minlength=episodes) / steps
    want = 0.7 * torch.exp(-decay * torch.arange(episodes, dtype=torch.float64))
    assert (steps >= 900).all()
    assert (fraction - want).abs().max().item() < 0.07
    # The decay is visible: the first five episodes explore far more than the last five.
    assert fraction[:5].mean() - fraction[-5:].mean() > 0.4


def test_epsilon_zero_never_explores_and_one_always_does():
    task = paper_task("classic", 3)
    never = make_learner(task, LearnerConfig(algorithm="original", episodes=5, max_steps=10, epsilon_start=0.0), 4)
    always = make_learner(task, LearnerConfig(algorithm="modified", episodes=5, max_steps=10, epsilon_start=1.0), 4)
    r0, r1 = never.run(progress=False), always.run(progress=False)
    assert not r0.records["explore"][r0.records["active"]].any()
    assert r1.records["explore"][r1.records["active"]].all()


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_per_run_decays_equal_separate_batches_with_each_decay(algorithm):
    # One batch of 4 runs with decays (0, 0.3, 0, 0.3) equals, run for run, two
    # batches that each use one decay in their config (run ids kept).
    task, decays = paper_task("classic", 3), [0.0, 0.3, 0.0, 0.3]
    cfg = _cfg(algorithm, 3, episodes=12)
    mixed = make_learner(task, cfg, 4, seed=3, decays=decays)
    mixed.run(record=False, tally=True, progress=False)  # the tally: the original's model tracked too
    for decay in (0.0, 0.3):
        ids = [i for i, d in enumerate(decays) if d == decay]
        alone = make_learner(task, cfg.replace(decay=decay), len(ids), seed=3, run_ids=ids)
        alone.run(record=False, tally=True, progress=False)
        for name in LEARNED_FIELDS:
            assert torch.equal(getattr(mixed.state, name)[ids], getattr(alone.state, name)), (decay, name)


@pytest.mark.parametrize("decays", [[0.1], [0.1, -0.5], [0.1, math.inf]])
def test_bad_per_run_decays_are_rejected_by_name(decays):
    with pytest.raises(ValueError, match="decays"):
        make_learner(paper_task("classic", 3), _cfg("original"), 2, decays=decays)


# --------------------------------------------------------------------------- construction errors


@pytest.mark.parametrize("runs", [0, -1])
def test_learner_with_no_runs_raises_value_error_naming_runs(runs):
    with pytest.raises(ValueError, match=rf"^runs: expected an integer >= 1, got {runs}"):
        LegibleQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=runs)


def test_original_learner_rejects_a_modified_config():
    with pytest.raises(ValueError, match=r"^algorithm: OriginalQLearner runs 'original', got a config for 'modified'"):
        OriginalQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=2)


def test_legible_learner_rejects_an_original_config():
    with pytest.raises(ValueError, match=r"^algorithm: LegibleQLearner runs 'modified'"):
        LegibleQLearner(paper_task("classic", 3), paper_config("original", 3), runs=2)


def test_make_learner_picks_the_class_of_the_config():
    task = paper_task("classic", 3)
    assert type(make_learner(task, paper_config("original", 3), 1)) is OriginalQLearner
    assert type(make_learner(task, paper_config("modified", 3), 1)) is LegibleQLearner


def test_learner_run_ids_of_wrong_length_raise():
    with pytest.raises(ValueError, match=r"^run_ids: expected 3 entries"):
        OriginalQLearner(paper_task("classic", 3), paper_config("original", 3), runs=3, run_ids=[0, 1])


def test_layout_without_goals_cannot_be_parsed():
    # G = 0: the parser refuses the layout, so no learner ever sees such a task.
    with pytest.raises(LayoutError, match=r"no goal 'G'; a layout has at least one"):
        parse_layout(".S.\n...\n...\n")


def test_learner_rejects_a_hand_built_task_without_goals():
    # Bypassing the parser: a Task with goals=() (distances [0, S]) still cannot run.
    task = Task("empty", 3, 1, (), frozenset(), torch.empty(0, 9, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"^tasks: expected tasks with at least one goal, got G = 0"):
        OriginalQLearner(task, paper_config("original", 3), runs=1)


@pytest.mark.parametrize("score", ["progress", "posterior_ratio"])
def test_compiled_loop_refuses_a_direction_aware_score_and_auto_runs_the_torch_loop(score, monkeypatch):
    cfg = paper_config("modified", 3, episodes=5, dtype="float64", legibility_score=score)
    learner = make_learner(paper_task("classic", 3), cfg, 2, seed=4)
    with pytest.raises(ValueError, match=rf"compiled loop scores the paper's legibility, got legibility_score='{score}'"):
        learner.run(progress=False, backend="compiled")
    monkeypatch.setattr(selection, "_warned", set())  # as in a process that has not warned yet
    with pytest.warns(UserWarning, match=rf"backend='auto' runs the torch loop: .* got legibility_score='{score}'"):
        auto = learner.run(progress=False, backend="auto")
    torch_loop = make_learner(paper_task("classic", 3), cfg, 2, seed=4)
    assert torch.equal(auto.records["action"], torch_loop.run(progress=False, backend="torch").records["action"])
    assert torch.equal(learner.state.q, torch_loop.state.q)


def test_compiled_loop_refuses_a_batch_that_mixes_legibility_scores():
    cfg = paper_config("modified", 3, episodes=5)
    shaping = ShapingOptions.per_run([ShapingOptions(), ShapingOptions(legibility_score="posterior_ratio")])
    learner = make_learner(paper_task("classic", 3), cfg, 2, shaping=shaping)
    with pytest.raises(ValueError, match=r"legibility_score=indices \[0, 2\] per run"):
        learner.run(progress=False, backend="compiled")


# --------------------------------------------------------------------------- exploit_score and explore_rule


# The torch loop takes about 5 s on these runs (the slow tier), the compiled loop a tenth of a second.
BACKENDS = [pytest.param("torch", marks=pytest.mark.slow), "compiled"]


def _run_records(cfg, backend, runs=6, seed=2, task=None):
    learner = make_learner(task or paper_task("classic", 5), cfg, runs, seed=seed)
    return learner, learner.run(progress=False, backend=backend)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("tau", [0.5, 1.0])
def test_the_policy_score_at_beta_zero_learns_as_the_greedy_exploit_bit_for_bit(tau, backend):
    # At beta = 0, log pi_leg = log_softmax(Q / tau) keeps the order of Q: the runs are those of min_goals = 3,
    # greedy on Q whatever the goals known (two here), step for step and table for table.
    policy = _cfg("modified", 5, episodes=40, exploit_score="policy", legibility_weight=0.0, q_temperature=tau)
    (left, left_result), (right, right_result) = (_run_records(c, backend) for c in (policy, policy.replace(
        exploit_score="paper", legibility_weight=1.0, q_temperature=1.0, min_goals=3)))
    for name in LEARNED_FIELDS:
        assert torch.equal(getattr(left.state, name), getattr(right.state, name)), name
    assert torch.equal(left_result.records["action"], right_result.records["action"])
    records = left_result.records
    shaped = records["active"] & ~records["explore"] & (records["known_goals"] >= 2)
    assert shaped.sum() > 500  # the score was live
    _, weighted = _run_records(policy.replace(legibility_weight=1.0), backend)
    assert not torch.equal(weighted.records["action"], records["action"])  # and beta = 1 changes the runs


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_uniform_explore_rule_takes_the_action_of_the_largest_key_as_the_original_explores(backend):
    # With every explore score equal, each explore step takes the action whose tie-break key is largest.
    def explore_actions(rule):
        learner, result = _run_records(_cfg("modified", 5, episodes=30, explore_rule=rule), backend, runs=4, seed=3)
        records, stream = result.records, learner.agent.decision_stream()
        keys = torch.stack([stream.draws(k).action_keys for k in range(result.steps)])  # [K, B, A]
        explored = records["active"] & records["explore"]
        return records["action"][explored].long(), keys.argmax(dim=2)[explored]

    taken, largest_key = explore_actions("uniform")
    assert len(taken) > 300 and torch.equal(taken, largest_key)
    taken, largest_key = explore_actions("least_legible")
    assert not torch.equal(taken, largest_key)  # the default explores otherwise
