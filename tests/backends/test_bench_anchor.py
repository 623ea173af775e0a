"""The bench's speed anchor (plain Q-learning, compiled): its update, written out on a 2 x 2 grid, its
exploration's determinism and its step budget."""

from __future__ import annotations

import numpy as np

from legiq_torch.backends.bench_anchor import anchor_q_learning, grid_moves

NO_LIMIT = 1 << 40


def test_grid_moves_stay_put_at_the_border_and_before_a_wall():
    # 3 x 3, a wall at the centre (4): from 1 down is blocked, from 3 right is blocked; actions right, down, left, up
    moves = grid_moves(3, frozenset({4}))
    assert moves[1].tolist() == [2, 1, 0, 1]
    assert moves[3].tolist() == [3, 6, 3, 0]
    assert moves[8].tolist() == [8, 8, 7, 5]


def test_greedy_runs_update_q_as_written_out():
    # 2 x 2, start 0, goal 1 (right of it); epsilon 0: ties go to action 0 (right), which enters the goal.
    # Q(0, right) = Q + alpha * (10 - Q), alpha 0.5, no bootstrap from a goal:
    #   episode 0: 0 + 0.5 * 10 = 5;  episode 1: 5 + 0.5 * 5 = 7.5;  episode 2: 7.5 + 0.5 * 2.5 = 8.75
    q, steps = anchor_q_learning(grid_moves(2, frozenset()), (1,), 0, runs=1, episodes=3, max_steps=5, alpha=0.5,
                                 gamma=0.9, epsilon_start=0.0, decay=0.0, step_limit=NO_LIMIT, seed=0, threads=1)
    expected = np.zeros((1, 4, 4), np.float32)
    expected[0, 0, 0] = 8.75
    np.testing.assert_array_equal(q, expected)
    assert steps.tolist() == [3]


def test_a_step_that_enters_no_goal_bootstraps_from_the_next_cells_best():
    # 3 x 3, start 0, goal 2, epsilon 0: right, right (0 -> 1 -> 2), two steps an episode; alpha 0.5, gamma 0.9.
    #   episode 0: Q(0, R) = 0 + 0.5 * (0.9 * 0 - 0) = 0;          Q(1, R) = 0 + 0.5 * 10 = 5
    #   episode 1: Q(0, R) = 0 + 0.5 * (0.9 * 5 - 0) = 2.25;       Q(1, R) = 5 + 0.5 * 5 = 7.5
    #   episode 2: Q(0, R) = 2.25 + 0.5 * (0.9 * 7.5 - 2.25) = 4.5; Q(1, R) = 7.5 + 0.5 * 2.5 = 8.75
    q, steps = anchor_q_learning(grid_moves(3, frozenset()), (2,), 0, runs=2, episodes=3, max_steps=4, alpha=0.5,
                                 gamma=0.9, epsilon_start=0.0, decay=0.0, step_limit=NO_LIMIT, seed=0, threads=1)
    assert q[:, 0, 0].tolist() == [4.5, 4.5] and q[:, 1, 0].tolist() == [8.75, 8.75]
    assert np.count_nonzero(q) == 4 and steps.tolist() == [6, 6]


def test_exploring_runs_are_deterministic_whatever_the_thread_count_and_stop_at_the_budget():
    args = dict(episodes=50, max_steps=20, alpha=0.7, gamma=0.85, epsilon_start=0.7, decay=0.0, seed=3)
    moves = grid_moves(5, frozenset())
    one = anchor_q_learning(moves, (20, 24), 2, runs=9, step_limit=NO_LIMIT, threads=1, **args)
    two = anchor_q_learning(moves, (20, 24), 2, runs=9, step_limit=NO_LIMIT, threads=2, **args)
    np.testing.assert_array_equal(one[0], two[0])
    np.testing.assert_array_equal(one[1], two[1])
    assert len({tuple(q.ravel()) for q in one[0]}) == 9  # each run its own stream
    assert one[0][:, 20 - 5, 1].max() > 0  # a goal was found from above it (down into 20) and learnt
    _, capped = anchor_q_learning(moves, (20, 24), 2, runs=9, step_limit=37, threads=2, **args)
    assert capped.tolist() == [37] * 9


def test_random_ties_draw_among_the_tied_actions_and_leave_a_strict_best_alone():
    # 1 x 3 row, start 1 (the middle), goals 0 and 2; epsilon 0, so every move is greedy. From zero tables
    # every action ties: right (1 -> 2) and left (1 -> 0) enter a goal, down and up stay. With ties to the
    # first action every run goes right at once; with random ties the runs spread over the four actions, and
    # an action once rewarded (Q = 5 > 0) is then taken for good.
    moves = np.array([[1, 0, 0, 0], [2, 1, 0, 1], [2, 2, 1, 2]], np.int32)  # right, down, left, up on 1 x 3
    args = dict(episodes=4, max_steps=3, alpha=0.5, gamma=0.9, epsilon_start=0.0, decay=0.0, step_limit=NO_LIMIT,
                seed=5, threads=1)
    first, _ = anchor_q_learning(moves, (0, 2), 1, runs=64, **args)
    assert (first[:, 1, 0] == 5.0 + 2.5 + 1.25 + 0.625).all() and (first[:, 1, 1:] == 0).all()
    drawn, steps = anchor_q_learning(moves, (0, 2), 1, runs=64, random_ties=True, **args)
    rewarded = drawn[:, 1] > 0  # [runs, 4] the actions that entered a goal
    assert rewarded[:, 0].any() and rewarded[:, 2].any()  # some runs went right, others left
    assert (rewarded.sum(axis=1) == 1).all()  # once rewarded, the strict best is kept
    assert (steps >= 4).all() and (steps > 4).any()  # some first episodes stayed put a step or more first
