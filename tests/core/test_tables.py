"""The update rules of docs/algorithms.md sections 2-3 by hand, through the learner's one step rule.

Hand scenarios use classic 3 (start 1, goal 0 at 6, goal 1 at 8):

    0 1 2
    3 4 5
    6 7 8
"""

from __future__ import annotations

import math
import random

import pytest
import torch

from legiq_torch import paper_task
from support import bfs_over_known
from legiq_torch.core.tables import AgentState, BatchIndex, choose_targets, relax_distances
from legiq_torch.core.config import LearnerConfig
from legiq_torch.agents.learners import make_learner

INF = math.inf
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


# --------------------------------------------------------------------------- initial state


def test_initial_state_is_fresh_agents_at_the_start():
    state = AgentState.initial(2, 2, 9, 2, torch.tensor([1, 4]), dtype=torch.float64)
    assert state.q.shape == (2, 2, 9, 4) and state.q.dtype == torch.float64 and not state.q.any()
    assert (state.feedback == -1).all() and state.feedback.dtype == torch.int64
    assert torch.isinf(state.distances).all() and state.distances.dtype == torch.float64
    assert not state.known.any() and (state.target == -1).all()
    assert state.cell.tolist() == [1, 4]
    assert (state.visit_clock == -1).all()
    assert state.batch_size == 2


# --------------------------------------------------------------------------- Q-learning update


def _q_learner(algorithm):
    """Three runs on classic 3 with hand-set Q; run 2 has finished its episodes (inactive)."""
    cfg = LearnerConfig(algorithm=algorithm, episodes=100, max_steps=100, dtype="float64")
    learner = make_learner(paper_task("classic", 3), cfg, 3)
    q = learner.state.q
    q[:, :, 8, :] = 5.0  # a goal cell's row: must never be bootstrapped from (terminal)
    q[:, 0, 4, :] = torch.tensor([1.0, 2.0, 3.0, 4.0], dtype=torch.float64)
    if q.shape[1] > 1:
        q[:, 1, 4, :] = torch.tensor([0.5, 0.0, 0.0, 0.0], dtype=torch.float64)
        q[:, :, 7, RIGHT] = 2.0
    learner.cell.copy_(torch.tensor([7, 1, 1]))
    learner.state.episode[2] = 100
    return learner


def _observe(learner, actions, next_cells, goal_ids):
    learner.observe(torch.tensor(actions), torch.tensor(next_cells), torch.tensor(goal_ids))


def test_original_q_update_rewards_any_goal_and_does_not_bootstrap_at_termination():
    learner = _q_learner("original")
    before = learner.state.q.clone()
    # run 0: 7 -right-> 8 (goal 1): Q = 0 + 0.7 (10 + 0) = 7.0 (not 0.7 (10 + 0.85 * 5) = 9.975).
    # run 1: 1 -down-> 4: Q = 0 + 0.7 (0 + 0.85 * max(1, 2, 3, 4)) = 0.7 * 3.4 = 2.38.
    # run 2: inactive, unchanged.
    _observe(learner, [RIGHT, DOWN, DOWN], [8, 4, 4], [1, -1, -1])
    q = learner.state.q
    assert q[0, 0, 7, RIGHT].item() == pytest.approx(7.0, abs=1e-12)
    assert q[1, 0, 1, DOWN].item() == pytest.approx(2.38, abs=1e-12)
    assert q[2, 0, 1, DOWN].item() == 0.0
    # Nothing else moved: of 3 runs x 36 entries, exactly the two updated ones differ.
    assert (q != before).sum().item() == 2


def test_original_q_update_also_rewards_goal_zero():
    learner = _q_learner("original")
    learner.cell.copy_(torch.tensor([7, 3, 1]))
    # 7 -left-> 6 and 3 -down-> 6 (goal 0): 0.7 * 10 = 7.0 each.
    _observe(learner, [LEFT, DOWN, DOWN], [6, 6, 4], [0, 0, -1])
    assert learner.state.q[0, 0, 7, LEFT].item() == pytest.approx(7.0, abs=1e-12)
    assert learner.state.q[1, 0, 3, DOWN].item() == pytest.approx(7.0, abs=1e-12)


def test_per_goal_q_update_rewards_only_the_entered_goals_table_and_terminates_every_table():
    learner = _q_learner("modified")
    # run 0: 7 -right-> 8 = goal 1, both tables start at Q[7, right] = 2:
    #   table 1: 2 + 0.7 (10 - 2) = 7.6; table 0: 2 + 0.7 (0 + 0 - 2) = 0.6 (terminal for every table,
    #   although table 0's row at 8 holds 5).
    # run 1: 1 -down-> 4: table 0: 0.7 * 0.85 * 4 = 2.38; table 1: 0.7 * 0.85 * 0.5 = 0.2975.
    _observe(learner, [RIGHT, DOWN, DOWN], [8, 4, 4], [1, -1, -1])
    q = learner.state.q
    assert q[0, 1, 7, RIGHT].item() == pytest.approx(7.6, abs=1e-12)
    assert q[0, 0, 7, RIGHT].item() == pytest.approx(0.6, abs=1e-12)
    assert q[1, 0, 1, DOWN].item() == pytest.approx(2.38, abs=1e-12)
    assert q[1, 1, 1, DOWN].item() == pytest.approx(0.2975, abs=1e-12)
    assert q[2, :, 1, DOWN].tolist() == [0.0, 0.0]


def test_per_goal_q_update_entering_goal_zero_rewards_table_zero():
    learner = _q_learner("modified")
    learner.cell.copy_(torch.tensor([7, 7, 7]))
    learner.state.episode[2] = 0
    # 7 -left-> 6 = goal 0: table 0: 0 + 0.7 * 10 = 7.0; table 1: 0 (terminal, no reward).
    _observe(learner, [LEFT] * 3, [6] * 3, [0] * 3)
    assert learner.state.q[:, 0, 7, LEFT].tolist() == [pytest.approx(7.0, abs=1e-12)] * 3
    assert learner.state.q[:, 1, 7, LEFT].tolist() == [0.0] * 3


# --------------------------------------------------------------------------- feedback, distances, episodes


class Walker:
    """Moves one run of a learner on classic 3 by hand, through the learner's own update (observe)."""

    def __init__(self, relaxed=False, algorithm="modified"):
        self.task = paper_task("classic", 3)
        cfg = LearnerConfig(algorithm=algorithm, episodes=100, max_steps=100, dtype="float64",
                            distances="relaxed" if relaxed else "paper")
        self.learner = make_learner(self.task, cfg, 1)
        self.state = self.learner.state

    def move(self, action):
        nxt = self.task.next_cell(self.state.cell.item(), action)
        goal = self.task.goals.index(nxt) if nxt in self.task.goals else -1
        _observe(self.learner, [action], [nxt], [goal])

    def d(self, goal):
        return self.state.distances[0, goal].tolist()


def test_backward_propagation_uses_the_latest_visit_of_each_cell():
    w = Walker()
    # Episode 0: 1 -down-> 4 -left-> 3 -right-> 4 -down-> 7 -left-> 6 (goal 0), T = 5.
    # D[0, s_t] = T - t at the latest visit: 1: 5 - 0 = 5; 4: 5 - 3 = 2 (not 5 - 1 = 4); 3: 5 - 2 = 3; 7: 1; 6: 0.
    for a in (DOWN, LEFT, RIGHT, DOWN, LEFT):
        w.move(a)
    assert w.d(0) == [INF, 5, INF, 3, 2, INF, 0, 1, INF]
    assert w.d(1) == [INF] * 9  # goal 1 unknown
    assert w.state.known.tolist() == [[True, False]]
    assert (w.state.episode.item(), w.state.step.item(), w.state.cell.item(), w.state.clock.item()) == (1, 0, 1, 5)
    assert w.state.feedback[0, 4].tolist() == [-1, 7, 3, -1]  # from 4: left -> 3 (t=1), down -> 7 (t=3)
    assert w.state.feedback[0, 3].tolist() == [-1, -1, -1, 4]  # from 3: right -> 4


def test_forward_propagation_fills_only_unknown_distances_then_backward_takes_the_minimum():
    w = Walker()
    for a in (DOWN, LEFT, RIGHT, DOWN, LEFT):  # episode 0 as above: D[0] = [inf, 5, inf, 3, 2, inf, 0, 1, inf]
        w.move(a)
    # Episode 1: 1 -right-> 2 -down-> 5 -left-> 4 -right-> 5 -down-> 8 (goal 1), T = 5.
    # Forward for goal 0: 1 -> 2: D[0, 2] = 5 + 1 = 6; 2 -> 5: D[0, 5] = 7; 5 -> 4: 4 known (2), no change;
    # 4 -> 5: 5 known (7), kept although 2 + 1 = 3 is shorter; 5 -> 8: D[0, 8] = 8.
    # Backward for goal 1 (unknown before, so no forward for it): 1 at t=0 -> 5, 2 at t=1 -> 4,
    # 5 latest at t=4 -> 1, 4 at t=3 -> 2, 8 -> 0. Cells 3, 7 were visited only in episode 0: untouched.
    for a in (RIGHT, DOWN, LEFT, RIGHT, DOWN):
        w.move(a)
    # (D[0, 8], goal 1's own cell: see test_forward_propagation_into_another_goal_follows_the_paper_rule...)
    assert w.d(0)[:8] == [INF, 5, 6, 3, 2, 7, 0, 1]
    assert w.d(1) == [INF, 5, 4, INF, 2, 1, INF, INF, 0]
    assert w.state.known.tolist() == [[True, True]]
    assert (w.state.episode.item(), w.state.clock.item(), w.state.episode_start.item()) == (2, 10, 10)


def test_relaxed_distances_shorten_propagated_estimates_over_observed_moves():
    w = Walker(relaxed=True)
    for a in (DOWN, LEFT, RIGHT, DOWN, LEFT):
        w.move(a)
    # Same episode 0, but the observed move 1 -> 4 relaxes D[0, 1] = 1 + D[0, 4] = 3 (backward gave 5).
    assert w.d(0) == [INF, 3, INF, 3, 2, INF, 0, 1, INF]
    # Relaxed distances are exact on the seen graph, so no forward propagation:
    w.move(RIGHT)  # 1 -> 2: nothing is known to lead from 2 to goal 0, D[0, 2] stays inf
    w.move(DOWN)  # 2 -> 5: likewise D[0, 5] (the paper's forward rule would write 4 and 5)
    assert w.d(0) == [INF, 3, INF, 3, 2, INF, 0, 1, INF]
    w.move(LEFT)  # 5 -> 4 observed: D[0, 5] = 1 + D[0, 4] = 3, then over 2 -> 5: D[0, 2] = 4
    assert w.d(0) == [INF, 3, 4, 3, 2, 3, 0, 1, INF]
    w.move(RIGHT)  # 4 -> 5
    w.move(DOWN)  # 5 -> 8 = goal 1
    # Goal 1, backward: [inf, 5, 4, inf, 2, 1, inf, inf, 0]; relaxed over observed moves: 1 -> 4 gives
    # D[1, 1] = 3, 2 -> 5 gives D[1, 2] = 2, 3 -> 4 gives D[1, 3] = 3. Cells 0 (never left), 6 and 7
    # (7 only led to 6, which has no moves) stay unknown.
    assert w.d(1) == [INF, 3, 2, 3, 2, 1, INF, INF, 0]
    # No move out of goal 1's cell 8 was seen: D[0, 8] stays inf.
    assert w.d(0) == [INF, 3, 4, 3, 2, 3, 0, 1, INF]


def test_forward_propagation_into_another_goal_follows_the_paper_rule_but_relaxed_stays_exact():
    # Episode 0 ends in goal 0 (cell 6); episode 1 walks 1 -> 2 -> 5 -> 8 into goal 1.
    # From cell 8 goal 0 cannot be reached (the episode ends there: true V_0(8) = inf).
    for relaxed in (False, True):
        w = Walker(relaxed=relaxed)
        for a in (DOWN, LEFT, RIGHT, DOWN, LEFT):
            w.move(a)
        for a in (RIGHT, DOWN, DOWN):
            w.move(a)
        assert w.task.distances[0, 8].item() == INF
        if relaxed:
            # exact distances on the seen graph: no move out of cell 8 was ever seen
            assert w.d(0)[8] == INF
        else:
            # The forward rule of docs/algorithms.md section 3 writes D[0, 8] = D[0, 5] + 1 on the move 5 -> 8
            assert w.d(0)[8] == w.d(0)[5] + 1


def test_a_step_starts_a_new_episode_where_one_ended_and_freezes_inactive_runs():
    cfg = LearnerConfig(algorithm="original", episodes=5, max_steps=8, dtype="float64")
    learner = make_learner(paper_task("classic", 3), cfg, 3)
    learner.cell.copy_(torch.tensor([4, 5, 3]))
    learner.step.copy_(torch.tensor([2, 7, 3]))
    learner.agent.clock.copy_(torch.tensor([10, 20, 30]))
    learner.agent.episode.copy_(torch.tensor([0, 0, 5]))  # run 2 has completed its 5 episodes
    # run 0: 4 -down-> 7, step 3 of 8: continues; run 1: 5 -left-> 4 is its 8th step: truncated, back to
    # the start 1 with a new episode starting at clock 21; run 2: inactive, frozen.
    learner.observe(torch.tensor([DOWN, LEFT, UP]), torch.tensor([7, 4, 0]), torch.tensor([-1, -1, -1]))
    assert learner.cell.tolist() == [7, 1, 3]
    assert learner.step.tolist() == [3, 0, 3]
    assert learner.agent.episode.tolist() == [0, 1, 5]
    assert learner.agent.clock.tolist() == [11, 21, 30]
    assert learner.episode_start.tolist() == [0, 21, 0]


def test_choose_targets_takes_the_known_goal_with_the_largest_key_at_episode_start():
    known = torch.tensor([[True, True], [True, True], [False, True], [False, False]])
    target = torch.tensor([9, 9, 9, 9])  # sentinel
    keys = torch.tensor([[5, 3], [1, 8], [100, 2], [7, 7]])
    # run 0: keys 5 > 3 -> goal 0; run 1: 8 > 1 -> goal 1; run 2: only goal 1 known (key 100 of goal 0 ignored);
    # run 3: nothing known -> -1.
    target = choose_targets(target, known, keys, torch.tensor([True] * 4))
    assert target.tolist() == [0, 1, 1, -1]
    # Mid-episode (not starting) the target stays.
    target = choose_targets(target, known, torch.tensor([[1, 5], [9, 1], [1, 1], [1, 1]]), torch.tensor([False] * 4))
    assert target.tolist() == [0, 1, 1, -1]


# --------------------------------------------------------------------------- relax_distances = BFS


def relax_everything(state):
    """Relaxes every run, through the compacted (CPU) and the masked (other devices) paths alike."""
    masked_distances = state.distances.clone()
    changed = torch.ones(state.batch_size, dtype=torch.bool)
    index = BatchIndex.build(state.batch_size, 2, state.distances.shape[2], 2)
    relax_distances(state.distances, state.feedback, changed, index)
    relax_distances(masked_distances, state.feedback, changed, BatchIndex(**{**index.__dict__, "compact": False}))
    assert torch.equal(state.distances, masked_distances)


def test_relax_distances_on_a_hand_built_graph_gives_its_bfs_distances():
    # Observed moves: 0->1, 1->4, 4->7, 7->6, 3->6, 2->5, 5->8, 4->5, 7->8.
    # To 6: 7, 3 -> 1; 4 -> 2; 1 -> 3; 0 -> 4; 2, 5 only lead to 8: inf; 8 has no moves: inf.
    # To 8: 5, 7 -> 1; 2, 4 -> 2; 1 -> 3; 0 -> 4; 3 only leads to 6: inf.
    state = AgentState.initial(1, 2, 9, 2, torch.tensor([1]), dtype=torch.float64)
    for s, a, x in [(0, RIGHT, 1), (1, DOWN, 4), (4, DOWN, 7), (7, LEFT, 6), (3, DOWN, 6), (2, DOWN, 5), (5, DOWN, 8),
                    (4, RIGHT, 5), (7, RIGHT, 8)]:
        state.feedback[0, s, a] = x
    state.distances[0, 0, 6] = 0.0
    state.distances[0, 1, 8] = 0.0
    relax_everything(state)
    assert state.distances[0, 0].tolist() == [4, 3, INF, 1, 2, INF, 0, 1, INF]
    assert state.distances[0, 1].tolist() == [4, 3, 2, INF, 2, 1, INF, 1, 0]


def test_relax_distances_never_raises_an_estimate():
    state = AgentState.initial(1, 2, 9, 2, torch.tensor([1]), dtype=torch.float64)
    state.feedback[0, 0, RIGHT] = 1
    state.feedback[0, 1, DOWN] = 4
    state.distances[0, 0] = torch.tensor([1.0, INF, INF, INF, 9.0, INF, 0.0, INF, INF], dtype=torch.float64)
    # 1 -> 4 gives D[0, 1] = 10, then 0 -> 1 would give 11 > 1: D[0, 0] keeps its propagated 1.
    relax_everything(state)
    assert state.distances[0, 0].tolist() == [1, 10, INF, INF, 9, INF, 0, INF, INF]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_relax_distances_matches_bfs_on_random_partial_graphs_of_classic_5(seed):
    # Each run observes a random 60% of the real moves of classic 5 (none out of a goal, which ends the episode).
    task = paper_task("classic", 5)
    rng = random.Random(seed)
    batch = 4
    state = AgentState.initial(batch, 2, 25, 2, torch.full((batch,), task.start), dtype=torch.float64)
    for b in range(batch):
        for s in range(25):
            if s in task.goals:
                continue
            for a in range(4):
                if rng.random() < 0.6:
                    state.feedback[b, s, a] = task.next_cell(s, a)
        for g, cell in enumerate(task.goals):
            state.distances[b, g, cell] = 0.0
    relax_everything(state)
    for b in range(batch):
        feedback = state.feedback[b].tolist()
        for g, cell in enumerate(task.goals):
            assert state.distances[b, g].tolist() == bfs_over_known(feedback, cell, 25), (b, g)
