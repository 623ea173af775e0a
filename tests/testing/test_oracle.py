"""Tests of the plain-Python reference learners (legiq_torch.testing.oracle).

Golden values are derived by hand in the comments. Grids are tiny; cells are
numbered r * N + c, e.g. classic 3 is

    0 1 2        start S = 1 (0, 1)
    3 4 5        goal 0 = 6 (2, 0), goal 1 = 8 (2, 2)
    6 7 8

Actions: 0 up, 1 down, 2 left, 3 right. Decisions are scripted: u = 0.0
explores (u < epsilon), u = 0.99 exploits; ``pick(a)`` gives action a the
largest key.
"""

from __future__ import annotations

import math
import random
import subprocess
import sys
from collections import deque
from dataclasses import dataclass, replace
from types import SimpleNamespace

import pytest

from legiq_torch.testing import oracle_config, oracle_step_rule
from support import bfs_over_known
from legiq_torch.core import config as core_config
from legiq_torch.core.config import paper_config
from legiq_torch.core.options import OPTIONS, check_options, option
from legiq_torch.core.stream_words import draw_words, run_key
from legiq_torch.testing.oracle import ReferenceConfig, reference_decisions, run_reference, run_reference_batch

INF = math.inf
EXPLORE = 0.0
EXPLOIT = 0.99
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def classic(n: int) -> SimpleNamespace:
    return SimpleNamespace(size=n, start=n // 2, goals=((n - 1) * n, n * n - 1), walls=frozenset())


def behind(n: int) -> SimpleNamespace:
    return SimpleNamespace(size=n, start=0, goals=((n - 1) * n + n - 2, n * n - 1), walls=frozenset())


def between(n: int) -> SimpleNamespace:
    return SimpleNamespace(size=n, start=(n // 2) * n + n // 2, goals=(0, n * n - 1), walls=frozenset())


def side_goals() -> SimpleNamespace:
    """3 x 3, start in the centre 4, goal 0 = 3 on its left, goal 1 = 5 on its right."""
    return SimpleNamespace(size=3, start=4, goals=(3, 5), walls=frozenset())


def pick(a: int) -> list[int]:
    keys = [0, 0, 0, 0]
    keys[a] = 1
    return keys


def scripted(steps, num_goals: int = 2):
    """decide(k) from a list of (u, action_keys[, goal_keys]); past the end: explore, zero keys."""
    calls = []

    def decide(k):
        calls.append(k)
        if k < len(steps):
            u, keys, *rest = steps[k]
            goal_keys = rest[0] if rest else [0] * num_goals
        else:
            u, keys, goal_keys = EXPLORE, [0, 0, 0, 0], [0] * num_goals
        return u, list(keys), list(goal_keys)

    decide.calls = calls
    return decide


def empty_q(n_states: int) -> list[list[float]]:
    return [[0.0] * 4 for _ in range(n_states)]


def bfs_distances(task) -> list[list[float]]:
    n = task.size
    out = []
    for goal in task.goals:
        dist = [INF] * (n * n)
        dist[goal] = 0.0
        queue = deque([goal])
        while queue:
            y = queue.popleft()
            r, c = divmod(y, n)
            for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                x = rr * n + cc
                if 0 <= rr < n and 0 <= cc < n and x not in task.walls and dist[x] == INF:
                    dist[x] = dist[y] + 1.0
                    queue.append(x)
        out.append(dist)
    return out


# --------------------------------------------------------------------------- original algorithm


def test_original_q_values_after_goal_step_and_one_step_later_are_exact():
    # Classic 3, all steps exploit. Episode 0 on an all-zero Q, ties chosen by keys:
    #   1 -down-> 4 -left-> 3 -down-> 6 (goal 0).
    #   Q[1][down] = 0 + 0.7 * (0 + 0.85 * max Q[4] = 0) = 0
    #   Q[4][left] = 0 + 0.7 * (0 + 0.85 * max Q[3] = 0) = 0
    #   Q[3][down] = 0 + 0.7 * (10 + 0 (terminated) - 0) = 7.0
    # Episode 1: 1 -down-> 4 (Q[4] still all 0, so Q[1][down] = 0),
    #   4 -left-> 3: Q[4][left] = 0 + 0.7 * (0 + 0.85 * max Q[3] = 7.0) = 4.165,
    #   at 3, Q[3] = [0, 7, 0, 0]: the argmax is down even with up holding the largest key;
    #   Q[3][down] = 7.0 + 0.7 * (10 - 7.0) = 9.1.
    steps = [
        (EXPLOIT, pick(DOWN)),
        (EXPLOIT, pick(LEFT)),
        (EXPLOIT, pick(DOWN)),
        (EXPLOIT, pick(DOWN)),
        (EXPLOIT, pick(LEFT)),
        (EXPLOIT, pick(UP)),
    ]
    decide = scripted(steps)
    run = run_reference(classic(3), ReferenceConfig("original", episodes=2, max_steps=25), decide)

    assert decide.calls == [0, 1, 2, 3, 4, 5]
    assert run.actions == [DOWN, LEFT, DOWN, DOWN, LEFT, DOWN]
    assert run.cells == [1, 4, 3, 1, 4, 3]
    assert run.next_cells == [4, 3, 6, 4, 3, 6]
    assert run.explore == [False] * 6
    assert run.targets == [-1] * 6
    assert run.goals_entered == [-1, -1, 0, -1, -1, 0]
    assert run.rewards == [0.0, 0.0, 10.0, 0.0, 0.0, 10.0]
    assert run.episodes == [0, 0, 0, 1, 1, 1]
    assert run.steps == [0, 1, 2, 0, 1, 2]
    assert run.known_counts == [0, 0, 0, 1, 1, 1]
    assert run.episode_returns == [10.0, 10.0]

    expected = empty_q(9)
    expected[3][DOWN] = 7.0 + 0.7 * ((10.0 + 0.85 * 0.0) - 7.0)  # 9.1
    expected[4][LEFT] = 0.0 + 0.7 * ((0.0 + 0.85 * 7.0) - 0.0)  # 4.165
    assert len(run.q) == 1
    assert run.q[0] == expected
    assert run.q[0][4][LEFT] == pytest.approx(4.165, abs=1e-12)
    assert run.q[0][3][DOWN] == pytest.approx(9.1, abs=1e-12)

    # Bookkeeping kept beside the original: F, and D[0] from backward propagation of
    # path 1, 4, 3, 6 (T = 3): D = 3, 2, 1, 0.
    feedback = [[-1] * 4 for _ in range(9)]
    feedback[1][DOWN], feedback[4][LEFT], feedback[3][DOWN] = 4, 3, 6
    assert run.feedback == feedback
    assert run.distances == [[INF, 3.0, INF, 1.0, 2.0, INF, 0.0, INF, INF], [INF] * 9]
    assert run.known == [True, False]


def test_original_first_goal_step_q_is_seven():
    # One step from 3 = (1, 0) down into goal 0 = 6: Q[3][down] = 0.7 * 10 = 7.0.
    task = SimpleNamespace(size=3, start=3, goals=(6, 8), walls=frozenset())
    run = run_reference(task, ReferenceConfig("original", episodes=1, max_steps=5), scripted([(EXPLORE, pick(DOWN))]))
    assert run.q[0][3] == [0.0, 7.0, 0.0, 0.0]
    assert run.distances[0][3] == 1.0 and run.distances[0][6] == 0.0


def test_q_update_of_a_blocked_move_reads_the_same_state_before_its_update():
    # Classic 3: episode 0 1 -down-> 4 -left-> 3 -down-> 6 gives Q[3][down] = 7.0.
    # Episode 1 from 1: down to 4, left to 3, then left twice into the wall (s' = s = 3):
    #   Q[3][left] = 0 + 0.7 * (0 + 0.85 * max Q[3] = 7.0 - 0) = 4.165
    #   Q[3][left] = 4.165 + 0.7 * (0.85 * 7.0 - 4.165) = 4.165 + 1.2495 = 5.4145
    steps = [(EXPLORE, pick(a)) for a in (DOWN, LEFT, DOWN, DOWN, LEFT, LEFT, LEFT)]
    run = run_reference(classic(3), ReferenceConfig("original", episodes=2, max_steps=4), scripted(steps))
    assert run.next_cells[4:] == [3, 3, 3]
    first = 0.0 + 0.7 * ((0.0 + 0.85 * 7.0) - 0.0)
    second = first + 0.7 * ((0.0 + 0.85 * 7.0) - first)
    assert run.q[0][3][LEFT] == second
    assert second == pytest.approx(5.4145, abs=1e-12)
    assert run.feedback[3][LEFT] == 3


@pytest.mark.parametrize("action", [UP, DOWN, LEFT, RIGHT])
def test_exploit_ties_on_an_all_zero_q_go_to_the_largest_key_not_always_up(action):
    run = run_reference(classic(3), ReferenceConfig("original", episodes=1, max_steps=1), scripted([(EXPLOIT, pick(action))]))
    assert run.actions == [action]
    assert run.explore == [False]


def test_equal_keys_break_to_the_lowest_action_index():
    # Q all zero: candidates are all four; keys [0, 7, 7, 0] tie down and left -> down (1).
    run = run_reference(classic(3), ReferenceConfig("original", episodes=1, max_steps=1), scripted([(EXPLOIT, [0, 7, 7, 0])]))
    assert run.actions == [DOWN]


def test_random_stream_exploit_ties_on_zero_q_pick_varied_actions():
    # With the real decision stream, the first exploiting step of each run (Q all zero
    # before any goal) must not always choose up.
    config = ReferenceConfig("original", episodes=1, max_steps=25)
    firsts = set()
    for run in run_reference_batch(classic(5), config, seed=1, run_ids=range(30)):
        exploit_steps = [i for i, x in enumerate(run.explore) if not x]
        if exploit_steps:
            firsts.add(run.actions[exploit_steps[0]])
    assert len(firsts) >= 3


def test_epsilon_decays_per_episode():
    # u = 0.5 every step. eps_0 = 0.7 > 0.5: explore; eps_1 = 0.7 * exp(-0.5) = 0.4246 < 0.5: exploit.
    config = ReferenceConfig("original", episodes=2, max_steps=1, decay=0.5)
    run = run_reference(classic(3), config, scripted([(0.5, pick(UP)), (0.5, pick(UP))]))
    assert run.explore == [True, False]
    # epsilon_start = 0.3: u = 0.5 never explores.
    config = ReferenceConfig("original", episodes=2, max_steps=1, epsilon_start=0.3)
    run = run_reference(classic(3), config, scripted([(0.5, pick(UP)), (0.5, pick(UP))]))
    assert run.explore == [False, False]


def test_truncated_episodes_count_steps_and_draw_k_across_episodes():
    # Up from the top row stays at 1; 3 episodes of max_steps = 2 without reward.
    decide = scripted([(EXPLORE, pick(UP))] * 6)
    run = run_reference(classic(3), ReferenceConfig("original", episodes=3, max_steps=2), decide)
    assert decide.calls == [0, 1, 2, 3, 4, 5]
    assert run.cells == [1] * 6 and run.next_cells == [1] * 6
    assert run.steps == [0, 1, 0, 1, 0, 1]
    assert run.episodes == [0, 0, 1, 1, 2, 2]
    assert run.episode_returns == [0.0, 0.0, 0.0]
    assert run.q == [empty_q(9)]
    assert run.feedback[1] == [1, -1, -1, -1]
    assert run.known == [False, False]
    assert run.distances == [[INF] * 9, [INF] * 9]


def test_walls_block_moves_like_the_grid_edge():
    # 3 x 3, wall at 4: from 1, down stays at 1.
    task = SimpleNamespace(size=3, start=1, goals=(6, 8), walls=frozenset({4}))
    run = run_reference(task, ReferenceConfig("original", episodes=1, max_steps=1), scripted([(EXPLORE, pick(DOWN))]))
    assert run.next_cells == [1]
    assert run.feedback[1][DOWN] == 1


# --------------------------------------------------------------------------- distances


def test_modified_backward_and_forward_propagation_give_exact_distances():
    # Classic 3, all steps explore (each chosen action is untried, so it is "by keys among U").
    # Episode 0: 1 -down-> 4 -left-> 3 -down-> 6 (goal 0): backward D0 = {1: 3, 4: 2, 3: 1, 6: 0}.
    # Episode 1: target 0 (the only known goal, though goal 1 has the larger key).
    #   At 1, U = {up, left, right}: keys [0, 9, 0, 5] -> right (down's 9 is not a candidate).
    #   1 -> 2: forward D0[2] = D0[1] + 1 = 4; 2 -down-> 5: D0[5] = 5; 5 -down-> 8 (goal 1): D0[8] = 6.
    #   Backward for goal 1 over 1, 2, 5, 8 (T = 3): D1 = {1: 3, 2: 2, 5: 1, 8: 0}.
    # Q: table 0 sees 10 only at 3 -down-> 6: Q0[3][down] = 7.0; table 1 only at 5 -down-> 8.
    steps = [
        (EXPLORE, pick(DOWN)),
        (EXPLORE, pick(LEFT)),
        (EXPLORE, pick(DOWN)),
        (EXPLORE, [0, 9, 0, 5], [0, 9]),
        (EXPLORE, pick(DOWN)),
        (EXPLORE, pick(DOWN)),
    ]
    run = run_reference(classic(3), ReferenceConfig("modified", episodes=2, max_steps=25), scripted(steps))
    assert run.actions == [DOWN, LEFT, DOWN, RIGHT, DOWN, DOWN]
    assert run.targets == [-1, -1, -1, 0, 0, 0]
    assert run.goals_entered == [-1, -1, 0, -1, -1, 1]
    assert run.known == [True, True]
    assert run.distances == [
        [INF, 3.0, 4.0, 1.0, 2.0, 5.0, 0.0, INF, 6.0],
        [INF, 3.0, 2.0, INF, INF, 1.0, INF, INF, 0.0],
    ]
    q0, q1 = empty_q(9), empty_q(9)
    q0[3][DOWN] = 7.0
    q1[5][DOWN] = 7.0
    assert run.q == [q0, q1]
    feedback = [[-1] * 4 for _ in range(9)]
    feedback[1][DOWN], feedback[4][LEFT], feedback[3][DOWN] = 4, 3, 6
    feedback[1][RIGHT], feedback[2][DOWN], feedback[5][DOWN] = 2, 5, 8
    assert run.feedback == feedback


# Classic 3, original algorithm (its choices ignore D), max_steps = 3, every step explores:
#   episode 0: 1 -left-> 0 -down-> 3 -right-> 4 (truncated): edges 1->0, 0->3, 3->4, no goal known;
#   episode 1: 1 -down-> 4 -down-> 7 -left-> 6 (goal 0): backward D0 = {1: 3, 4: 2, 7: 1, 6: 0};
#   episode 2: 1 -left-> 0 -down-> 3 -up-> 0 (truncated).
# paper:   episode 2 forward: D0[0] = D0[1] + 1 = 4, D0[3] = D0[0] + 1 = 5.
# relaxed: at the end of episode 1 the known edge 3->4 gives D0[3] = 1 + 2 = 3, then 0->3 gives
#          D0[0] = 4 (1->0 gives 1 + 4 = 5 > 3 for D0[1]); episode 2 changes nothing.
_RELAX_STEPS = [(EXPLORE, pick(a)) for a in (LEFT, DOWN, RIGHT, DOWN, DOWN, LEFT, LEFT, DOWN, UP)]


@pytest.mark.parametrize(
    ("distances", "expected"),
    [
        ("paper", [4.0, 3.0, INF, 5.0, 2.0, INF, 0.0, 1.0, INF]),
        ("relaxed", [4.0, 3.0, INF, 3.0, 2.0, INF, 0.0, 1.0, INF]),
    ],
)
def test_relaxed_distances_use_known_transitions_where_paper_propagation_overestimates(distances, expected):
    config = ReferenceConfig("original", episodes=3, max_steps=3, distances=distances)
    run = run_reference(classic(3), config, scripted(_RELAX_STEPS))
    assert run.actions == [LEFT, DOWN, RIGHT, DOWN, DOWN, LEFT, LEFT, DOWN, UP]
    assert run.episode_returns == [0.0, 10.0, 0.0]
    assert run.distances == [expected, [INF] * 9]


def test_relaxed_distances_after_the_goal_episode_already_include_unvisited_path_cells():
    # Stop after episode 1 of the scenario above: relaxed knows D0[3] = 3 and D0[0] = 4, paper neither.
    paper = run_reference(classic(3), ReferenceConfig("original", 2, 3, distances="paper"), scripted(_RELAX_STEPS))
    relaxed = run_reference(classic(3), ReferenceConfig("original", 2, 3, distances="relaxed"), scripted(_RELAX_STEPS))
    assert paper.distances[0] == [INF, 3.0, INF, INF, 2.0, INF, 0.0, 1.0, INF]
    assert relaxed.distances[0] == [4.0, 3.0, INF, 3.0, 2.0, INF, 0.0, 1.0, INF]


def _brute_relax(dist, feedback):
    changed = True
    while changed:
        changed = False
        for s, row in enumerate(feedback):
            for x in row:
                if x != -1 and 1.0 + dist[x] < dist[s]:
                    dist[s] = 1.0 + dist[x]
                    changed = True


def test_incremental_relaxation_matches_sweeping_until_nothing_changes():
    rng = random.Random(7)
    for _ in range(200):
        n_states = rng.randint(2, 12)
        feedback = [[rng.choice([-1, rng.randrange(n_states)]) for _ in range(4)] for _ in range(n_states)]
        dist = [rng.choice([INF, float(rng.randint(0, 9))]) for _ in range(n_states)]
        _brute_relax(dist, feedback)  # a fixed point, as before every step
        preds = [[] for _ in range(n_states)]
        for s, row in enumerate(feedback):
            for a, x in enumerate(row):
                if x != -1:
                    preds[x].append((s, a))
        # One step: a new edge s -> x and lowered distances at some cells.
        s, a, x = rng.randrange(n_states), rng.randrange(4), rng.randrange(n_states)
        feedback[s][a] = x
        preds[x].append((s, a))
        seeds = [x]
        for cell in rng.sample(range(n_states), rng.randint(0, n_states)):
            value = float(rng.randint(0, 9))
            if value < dist[cell]:
                dist[cell] = value
            seeds.append(cell)
        expected = list(dist)
        _brute_relax(expected, feedback)
        oracle_step_rule._relax_from(dist, feedback, preds, seeds)
        assert dist == expected


@pytest.mark.parametrize("make_task", [classic, behind, between])
def test_distance_tables_bound_true_distances_and_relaxed_equals_seen_graph_bfs(make_task):
    task = make_task(5)
    true = bfs_distances(task)
    for run_id in range(4):
        paper = run_reference(task, ReferenceConfig("original", 30, 50), reference_decisions(3, run_id, 2))
        relaxed = run_reference(task, ReferenceConfig("original", 30, 50, distances="relaxed"), reference_decisions(3, run_id, 2))
        assert paper.actions == relaxed.actions  # the original never reads D
        for g in range(2):
            assert paper.known[g] == (g in paper.goals_entered)
            if paper.known[g]:
                assert paper.distances[g][task.goals[g]] == 0.0
                assert relaxed.distances[g][task.start] <= paper.distances[g][task.start] < INF
            seen = bfs_over_known(relaxed.feedback, task.goals[g], 25) if relaxed.known[g] else [INF] * 25
            for s in range(25):
                # relaxed distances are the exact shortest paths over the moves seen
                assert relaxed.distances[g][s] == seen[s]
                assert true[g][s] <= relaxed.distances[g][s]
                if s not in task.goals:  # forward values assume a reverse move: still >= the truth
                    assert true[g][s] <= paper.distances[g][s]
        mod = run_reference(task, ReferenceConfig("modified", 30, 50, distances="relaxed"), reference_decisions(3, run_id, 2))
        for g in range(2):
            for s in range(25):
                assert true[g][s] <= mod.distances[g][s]
                for x in mod.feedback[s]:
                    if x != -1:
                        assert mod.distances[g][s] <= 1.0 + mod.distances[g][x]


# --------------------------------------------------------------------------- legibility shaping
#
# Task side_goals(): start 4, goal 0 = 3 (left of 4), goal 1 = 5 (right of 4).
# Episode 0: explore, 4 -left-> 3 (goal 0): D0 = {4: 1, 3: 0}, Q0[4][left] = 7.0.
# Episode 1: target 0, explore, U = {up, down, right} -> right, 4 -> 5 (goal 1):
#   forward D0[5] = D0[4] + 1 = 2; backward D1 = {4: 1, 5: 0}; Q1[4][right] = 7.0.
# Now both goals are known, P = 1/2, F[4] = [-1, -1, 3, 5], D1[3] unknown.
_SETUP = [(EXPLORE, pick(LEFT)), (EXPLORE, pick(RIGHT))]
_E0, _E1 = [1, 0], [0, 1]  # goal keys choosing target 0 / target 1
_KEYS = [3, 2, 1, 0]  # ties go to up, then down, then left


@pytest.mark.parametrize(
    ("overrides", "goal_keys", "expected"),
    [
        # E = 1: p_up = p_down = P = 0.5 (F unknown); p_left = 0.5 (D1[3] unknown);
        # p_right = L * sig(7) with L = exp(-1 - 0) / exp(-1) * 0.5 = 0.5 -> 0.49954 < 0.5.
        # Argmax ties up, down, left -> keys -> up.
        ({}, _E1, UP),
        # normalize: L_right = 0.5 / (exp(-1 - 2) / exp(-1) * 0.5 + 0.5) = 1 / (1 + e^-2) = 0.881,
        # p_right = 0.881 * sig(7) = 0.880 > 0.5 -> right.
        ({"normalize": True}, _E1, RIGHT),
        # normalize with the paper's squash 1 / (1 + exp(7)): p_right = 0.0008 -> up.
        ({"normalize": True, "q_squash": "paper"}, _E1, UP),
        # prior_times_q: p_up = p_down = p_left = 0.5 * sig(0) = 0.25 < p_right = 0.49954 -> right.
        ({"unknown_score": "prior_times_q"}, _E1, RIGHT),
        # min_goals = 3 > 2 known: argmax Q1[4] = [0, 0, 0, 7] -> right.
        ({"min_goals": 3}, _E1, RIGHT),
        # E = 0: p_left = exp(-1 - 0) / exp(-1) * 0.5 * sig(7) = 0.49954, p_right = e^-2 * 0.5 * 0.5,
        # p_up = p_down = 0.5 -> up.
        ({}, _E0, UP),
        # E = 0, normalize: L_left = 1 (only goal 0 has D[g][3]), p_left = sig(7) = 0.999 -> left.
        ({"normalize": True}, _E0, LEFT),
        # min_goals = 3: argmax Q0[4] = [0, 0, 7, 0] -> left.
        ({"min_goals": 3}, _E0, LEFT),
    ],
)
def test_shaped_exploit_takes_argmax_of_legibility_times_squashed_q(overrides, goal_keys, expected):
    setup = run_reference(side_goals(), ReferenceConfig("modified", 2, 1, **overrides), scripted(_SETUP))
    assert setup.actions == [LEFT, RIGHT]
    assert setup.distances == [[INF, INF, INF, 0.0, 1.0, 2.0, INF, INF, INF], [INF, INF, INF, INF, 1.0, 0.0, INF, INF, INF]]
    assert setup.q[0][4] == [0.0, 0.0, 7.0, 0.0] and setup.q[1][4] == [0.0, 0.0, 0.0, 7.0]
    assert setup.feedback[4] == [-1, -1, 3, 5]

    config = ReferenceConfig("modified", episodes=3, max_steps=1, **overrides)
    run = run_reference(side_goals(), config, scripted(_SETUP + [(EXPLOIT, _KEYS, goal_keys)]))
    assert run.actions[:2] == [LEFT, RIGHT]
    assert run.targets[2] == goal_keys.index(1)
    assert run.known_counts == [0, 1, 2]
    assert run.explore[2] is False
    assert run.actions[2] == expected


def test_prior_times_q_squashes_the_default_score():
    # Same setup, E = 1, prior_times_q with the paper squash: unknown p = 0.5 / (1 + e^0) = 0.25,
    # p_right = 0.5 / (1 + e^7) = 0.00045 -> up (keys).
    config = ReferenceConfig("modified", 3, 1, unknown_score="prior_times_q", q_squash="paper")
    run = run_reference(side_goals(), config, scripted(_SETUP + [(EXPLOIT, _KEYS, _E1)]))
    assert run.actions[2] == UP


# Explore rules on side_goals(), after _SETUP:
# Episode 2 (target 1), every step explores:
#   t0 at 4: U = {up, down} -> keys up: 4 -> 1; forward D0[1] = D1[1] = 2.
#   t1 at 1: U = all -> down: 1 -> 4.
#   t2 at 4: U = {down} -> down even though up/left/right hold larger keys: 4 -> 7; D0[7] = D1[7] = 2.
#   t3 at 7: U = all -> up: 7 -> 4.
#   t4 at 4: U = {}; V = actions with D1[x] unknown = {left} (x = 3) -> left: 4 -> 3 (goal 0).
#       forward (goal 1 known before): D1[3] = D1[4] + 1 = 2; backward for goal 0 changes nothing.
# Episode 3 at 4, t0: U = {}, V = {} (D1 = 2, 2, 2, 0 for x = 1, 7, 3, 5), so argmin over a of
#   L(x, E) = exp(-1 - D_E[x]) / exp(-D_E[4] = -1) * 0.5.
_EXPLORE_SETUP = _SETUP + [
    (EXPLORE, [5, 0, 0, 0], _E1),
    (EXPLORE, pick(DOWN)),
    (EXPLORE, [9, 1, 9, 9]),
    (EXPLORE, pick(UP)),
    (EXPLORE, [9, 9, 0, 9]),
]


def test_explore_prefers_untried_actions_then_unknown_distances():
    config = ReferenceConfig("modified", episodes=3, max_steps=5)
    run = run_reference(side_goals(), config, scripted(_EXPLORE_SETUP))
    assert run.actions == [LEFT, RIGHT, UP, DOWN, DOWN, UP, LEFT]
    assert run.next_cells == [3, 5, 1, 4, 7, 4, 3]
    assert run.targets == [-1, 0, 1, 1, 1, 1, 1]
    assert run.explore == [True] * 7
    assert run.goals_entered == [0, 1, -1, -1, -1, -1, 0]
    assert run.distances == [
        [INF, 2.0, INF, 0.0, 1.0, 2.0, INF, 2.0, INF],
        [INF, 2.0, INF, 2.0, 1.0, 0.0, INF, 2.0, INF],
    ]


@pytest.mark.parametrize(
    ("overrides", "goal_keys", "expected"),
    [
        # E = 1: D1[x] = 2, 2, 2, 0 for up, down, left, right: the minimum e^-2 * 0.5 ties up,
        # down and left (right, with the largest key, is not a candidate); keys [1, 5, 3, 9] -> down.
        ({}, _E1, DOWN),
        # E = 0: D0[x] = 2, 2, 0, 2 -> minimum ties up, down, right -> keys -> right.
        ({}, _E0, RIGHT),
        # E = 1, normalize (D0[4] = D1[4] = 1): up, down: D0 = D1 = 2 -> 0.5; left: D0 = 0, D1 = 2
        # -> e^-2 / (1 + e^-2) = 0.119; right: 0.881 -> left is the unique minimum.
        ({"normalize": True}, _E1, LEFT),
    ],
)
def test_explore_with_all_known_takes_argmin_legibility_with_ties_by_keys(overrides, goal_keys, expected):
    config = ReferenceConfig("modified", episodes=4, max_steps=5, **overrides)
    run = run_reference(side_goals(), config, scripted(_EXPLORE_SETUP + [(EXPLORE, [1, 5, 3, 9], goal_keys)]))
    assert run.actions[:7] == [LEFT, RIGHT, UP, DOWN, DOWN, UP, LEFT]
    assert run.targets[7] == goal_keys.index(1)
    assert run.actions[7] == expected


def test_explore_with_no_known_goal_and_all_tried_is_by_keys_among_all():
    # 2 x 2 grid, start 0, goal 3, walls at 1 and 2: every move from 0 stays at 0. After 4 steps
    # all of F[0] is known and no goal is known, so the 5th explore step is by keys among all 4:
    # keys [0, 0, 4, 4] tie left and right -> left.
    task = SimpleNamespace(size=2, start=0, goals=(3,), walls=frozenset({1, 2}))
    steps = [(EXPLORE, pick(a)) for a in (UP, DOWN, LEFT, RIGHT)] + [(EXPLORE, [0, 0, 4, 4])]
    run = run_reference(task, ReferenceConfig("modified", episodes=1, max_steps=5), scripted(steps, 1))
    assert run.actions == [UP, DOWN, LEFT, RIGHT, LEFT]
    assert run.feedback[0] == [0, 0, 0, 0]
    assert run.targets == [-1] * 5


def test_modified_exploit_without_target_is_by_keys():
    run = run_reference(classic(3), ReferenceConfig("modified", episodes=1, max_steps=1), scripted([(EXPLOIT, pick(RIGHT))]))
    assert run.actions == [RIGHT]
    assert run.targets == [-1]


def test_target_is_the_known_goal_with_the_largest_key_lowest_index_on_equal_keys():
    # After _SETUP both goals are known; equal goal keys -> goal 0.
    run = run_reference(side_goals(), ReferenceConfig("modified", 3, 1), scripted(_SETUP + [(EXPLOIT, _KEYS, [4, 4])]))
    assert run.targets[2] == 0


# --------------------------------------------------------------------------- decisions, batch, config


def test_reference_decisions_read_the_counter_based_stream():
    decide = reference_decisions(seed=11, run_id=4, num_goals=3)
    for k in (0, 1, 17, 1000):
        words = draw_words(run_key(11, 4), k, 8)
        u, action_keys, goal_keys = decide(k)
        assert u == words[0] / 2**32 and 0.0 <= u < 1.0
        assert list(action_keys) == words[1:5]
        assert list(goal_keys) == words[5:]


def test_reference_decisions_equal_the_batched_tensor_stream():
    torch = pytest.importorskip("torch")
    from legiq_torch.core.random_streams import DecisionStream

    stream = DecisionStream(seed=5, run_ids=torch.tensor([2, 0, 7]), num_actions=4, num_goals=2, chunk=8)
    for k in (0, 3, 9):
        draws = stream.draws(k)
        for i, run_id in enumerate((2, 0, 7)):
            u, action_keys, goal_keys = reference_decisions(5, run_id, 2)(k)
            assert u == draws.explore_uniform[i].item()
            assert list(action_keys) == draws.action_keys[i].tolist()
            assert list(goal_keys) == draws.goal_keys[i].tolist()


def test_batch_runs_equal_single_runs_and_differ_across_run_ids():
    config = ReferenceConfig("modified", episodes=20, max_steps=25, decay=0.05)
    batch = run_reference_batch(classic(3), config, seed=9, run_ids=[3, 1])
    single = run_reference(classic(3), config, reference_decisions(9, 1, 2))
    assert batch[1] == single
    assert batch[0].actions != batch[1].actions
    assert len(batch[0].episode_returns) == 20
    assert sum(batch[0].rewards) == sum(batch[0].episode_returns)


def test_duck_typed_config_gives_the_same_run_and_uses_defaults_for_missing_options():
    duck = SimpleNamespace(algorithm="modified", episodes=10, max_steps=25, decay=0.05, normalize=True)
    config = ReferenceConfig("modified", episodes=10, max_steps=25, decay=0.05, normalize=True)
    a = run_reference(between(3), duck, reference_decisions(2, 0, 2))
    b = run_reference(between(3), config, reference_decisions(2, 0, 2))
    assert a == b


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("algorithm", "sarsa"),
        ("distances", "exact"),
        ("q_squash", "tanh"),
        ("unknown_score", "zero"),
        ("alpha", 0.0),
        ("alpha", 1.5),
        ("gamma", -0.1),
        ("gamma", 1.01),
        ("decay", -0.01),
        ("episodes", 0),
        ("episodes", 2.5),
        ("max_steps", 0),
        ("min_goals", 0),
        ("normalize", "yes"),
    ],
)
def test_invalid_config_raises_value_error_naming_field_and_value(field, value):
    fields = dict(algorithm="modified", episodes=2, max_steps=5)
    fields[field] = value
    with pytest.raises(ValueError) as info:
        ReferenceConfig(**fields)
    message = str(info.value)
    assert field in message and repr(value) in message and "expected" in message
    with pytest.raises(ValueError, match=field):
        run_reference(classic(3), SimpleNamespace(**fields), reference_decisions(0, 0, 2))


def test_missing_required_config_field_is_named():
    with pytest.raises(ValueError, match="max_steps"):
        run_reference(classic(3), SimpleNamespace(algorithm="original", episodes=1), reference_decisions(0, 0, 2))


def test_a_new_option_value_reaches_the_config_checks_and_the_rules_refuse_what_they_lack(monkeypatch):
    # The allowed values come from the registry: a value added there passes ReferenceConfig's checks,
    # and the step rule, which has no rule for it, says so instead of running another rule.
    score = option("legibility_score")
    widened = replace(score, choices=(*score.choices, "new_score"))
    registry = tuple(widened if o is score else o for o in OPTIONS)
    monkeypatch.setattr(core_config, "check_options", lambda config: check_options(config, registry))
    config = ReferenceConfig("modified", episodes=1, max_steps=1, legibility_score="new_score")
    with pytest.raises(ValueError, match="legibility_score: the oracle has no rule for 'new_score'"):
        run_reference(classic(3), config, reference_decisions(0, 0, 2))


def test_the_oracle_s_numbers_equal_the_core_s():
    from legiq_torch.core.grid import GOAL_REWARD
    from legiq_torch.core.legibility import TIE_TOLERANCE
    from legiq_torch.core.tasks import NUM_ACTIONS

    assert oracle_step_rule.NUM_ACTIONS == NUM_ACTIONS
    assert oracle_step_rule.GOAL_REWARD == GOAL_REWARD
    assert oracle_step_rule.TIE_TOLERANCE == TIE_TOLERANCE


def _imports_torch(module: str) -> bool:
    code = f"import sys, {module}; print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    return done.stdout.strip() == "True"


@pytest.mark.parametrize("module", ["legiq_torch.testing.oracle_config", "legiq_torch.testing.oracle_step_rule"])
def test_the_oracle_s_config_and_step_rule_import_no_torch(module):
    assert not _imports_torch(module)


def test_the_oracle_imports_no_torch():
    # It failed while the plain-Python words sat in core/random_streams.py beside the tensor streams.
    assert not _imports_torch("legiq_torch.testing.oracle")


def test_the_oracle_reads_beta_tau_the_exploit_score_and_the_explore_rule_of_a_learner_config():
    # Before, it refused beta and tau other than 1 (it had no rule for them).
    changed = dict(legibility_weight=2.0, q_temperature=0.5, exploit_score="policy", explore_rule="uniform")
    read = ReferenceConfig.read(paper_config("modified", 3, **changed))
    assert {name: getattr(read, name) for name in changed} == changed


def test_the_oracle_refuses_a_learner_setting_it_has_no_rule_for(monkeypatch):
    # A learner field without an oracle field must hold its default: the oracle would run the default's rule.
    @dataclass(frozen=True)
    class WiderConfig(core_config.LearnerConfig):
        toy_bonus: float = 0.0

    monkeypatch.setattr(oracle_config, "LearnerConfig", WiderConfig)
    monkeypatch.setattr(oracle_config, "_LEARNER", WiderConfig())
    assert ReferenceConfig.read(WiderConfig(episodes=3)).episodes == 3
    with pytest.raises(ValueError, match="^toy_bonus: the oracle runs only 0.0, got 0.5$"):
        ReferenceConfig.read(WiderConfig(toy_bonus=0.5))
