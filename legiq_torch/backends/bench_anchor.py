"""The bench's speed anchor: plain tabular Q-learning as a lean compiled loop (numba), written apart from
the project's kernels, so that ``legiq bench`` can say how far the compiled learners are from what the
arithmetic of Q-learning alone costs on the same machine in the same minute.

One Q table ``[S, A]`` per run, epsilon-greedy (``epsilon_e = epsilon_start * exp(-decay * e)``, ties to the
first action, or with ``random_ties`` to one of the tied actions drawn uniformly, as the paper's Q-learning
breaks them), ``+10`` and the episode's end on entering any goal, the one-step update
``Q[s, a] += alpha * (r + gamma * max_a' Q[s', a'] - Q[s, a])`` (no bootstrap from a goal), and nothing
else: no feedback, distances, visit clock or records. Each run is one loop over its episodes and steps
on a thread's share of the runs (:func:`~legiq_torch.backends.cpu.over_threads`), its random numbers
from its own xorshift64* stream. It lives in ``backends`` because nothing else may import numba
(``.importlinter``); only the bench calls it.

Examples:
    >>> moves = grid_moves(2, frozenset())  # 2 x 2, cells 0 1 / 2 3; actions right, down, left, up
    >>> moves.tolist()
    [[1, 2, 0, 0], [1, 3, 0, 1], [3, 2, 2, 0], [3, 3, 2, 1]]
"""

from __future__ import annotations

import math

import numpy as np

from legiq_torch.backends.numba_environment import prepare_numba

prepare_numba()  # before numba loads and the kernels are decorated: a bad NUMBA_NUM_THREADS, a broken cache
from numba import njit  # noqa: E402

from legiq_torch.backends.cpu import over_threads  # noqa: E402

ANCHOR_REWARD = 10.0  # the reward of entering a goal, as the project's grid gives it
# Row and column offsets of the actions right, down, left, up.
MOVES = ((0, 1), (1, 0), (0, -1), (-1, 0))


def grid_moves(size: int, walls: frozenset[int]) -> np.ndarray:
    """``[S, 4]`` int32: the cell each action leads to from each cell of the ``size`` x ``size`` grid
    (row-major cells), staying put at the border and before a wall."""
    moves = np.empty((size * size, len(MOVES)), np.int32)
    for cell in range(size * size):
        row, col = divmod(cell, size)
        for action, (dr, dc) in enumerate(MOVES):
            r, c = row + dr, col + dc
            inside = 0 <= r < size and 0 <= c < size and r * size + c not in walls
            moves[cell, action] = r * size + c if inside else cell
    return moves


def anchor_q_learning(moves: np.ndarray, goals: tuple[int, ...], start: int, runs: int, episodes: int,
                      max_steps: int, alpha: float, gamma: float, epsilon_start: float, decay: float,
                      step_limit: int, seed: int, threads: int, random_ties: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``runs`` independent learning runs of plain Q-learning on the grid of ``moves`` (:func:`grid_moves`),
    each stopped after ``episodes`` episodes of at most ``max_steps`` steps, or after ``step_limit`` steps
    in all (the bench gives it the compiled learners' budget), split over ``threads`` threads; the greedy
    action's ties to the first action, or with ``random_ties`` to a uniform draw among them.

    Returns:
        ``(q [runs, S, A] float32, steps [runs] int64)``: each run's final table and the steps it took.
        The results do not depend on ``threads``.
    """
    is_goal = np.zeros(moves.shape[0], np.bool_)
    is_goal[list(goals)] = True
    epsilon = np.array([epsilon_start * math.exp(-decay * e) for e in range(episodes)], np.float64)
    q = np.zeros((runs, *moves.shape), np.float32)
    steps = np.zeros(runs, np.int64)
    over_threads(runs, threads, lambda first, last: _anchor_runs(
        first, last, moves, is_goal, start, max_steps, np.float32(alpha), np.float32(gamma), epsilon,
        step_limit, np.uint64(seed), random_ties, q, steps))
    return q, steps


@njit(cache=True, nogil=True)
def _anchor_runs(first, last, moves, is_goal, start, max_steps, alpha, gamma, epsilon, step_limit, seed, random_ties,
                 q, steps):
    """Runs ``first .. last - 1`` of :func:`anchor_q_learning`, one thread's share; writes ``q`` and ``steps``."""
    actions = moves.shape[1]
    reward = np.float32(ANCHOR_REWARD)
    for b in range(first, last):
        table = q[b]  # [S, A], this run's
        state = _splitmix64(seed * np.uint64(0x9E3779B97F4A7C15) + np.uint64(b))
        taken = 0
        for e in range(epsilon.shape[0]):
            cell = start
            for _ in range(max_steps):
                if taken == step_limit:
                    break
                state = _xorshift(state)
                if _uniform(state) < epsilon[e]:
                    state = _xorshift(state)
                    action = min(int(_uniform(state) * actions), actions - 1)
                elif not random_ties:
                    action = 0
                    for a in range(1, actions):
                        if table[cell, a] > table[cell, action]:
                            action = a
                else:
                    action, ties = 0, 1
                    for a in range(1, actions):
                        if table[cell, a] > table[cell, action]:
                            action, ties = a, 1
                        elif table[cell, a] == table[cell, action]:
                            ties += 1
                    if ties > 1:  # the j-th of the tied actions, j uniform
                        state = _xorshift(state)
                        j = min(int(_uniform(state) * ties), ties - 1)
                        best = table[cell, action]
                        for a in range(actions):
                            if table[cell, a] == best:
                                if j == 0:
                                    action = a
                                    break
                                j -= 1
                after = moves[cell, action]
                taken += 1
                if is_goal[after]:
                    table[cell, action] += alpha * (reward - table[cell, action])
                    break
                best = table[after, 0]
                for a in range(1, actions):
                    best = max(best, table[after, a])
                table[cell, action] += alpha * (gamma * best - table[cell, action])
                cell = after
            if taken == step_limit:
                break
        steps[b] = taken


@njit(cache=True, inline="always")
def _splitmix64(x):
    """A nonzero 64-bit state from ``x`` (splitmix64's finaliser)."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return x if x != np.uint64(0) else np.uint64(1)


@njit(cache=True, inline="always")
def _xorshift(x):
    """The next state of Marsaglia's xorshift64 (shifts 13, 7, 17)."""
    x ^= x << np.uint64(13)
    x ^= x >> np.uint64(7)
    x ^= x << np.uint64(17)
    return x


@njit(cache=True, inline="always")
def _uniform(x):
    """A float in ``[0, 1)`` from the state's 53 high bits (the star multiplier of xorshift64*)."""
    return float((x * np.uint64(0x2545F4914F6CDD1D)) >> np.uint64(11)) * (1.0 / 9007199254740992.0)
