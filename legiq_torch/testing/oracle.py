"""Plain-Python reference learners: the test oracle of the batched tensor code.

This module implements both algorithms of docs/algorithms.md sections 2 and 3 (the
original Q-learning baseline and the legibility-shaped "modified" learner) for
one learning run at a time, with lists, loops and :mod:`math` only (no torch, no
numpy). It follows the exact step rules that the tensor learner follows, and it
reads every random choice from a ``decide(k)`` callable, so that given the same
decisions (for example :func:`reference_decisions`, built on
:mod:`legiq_torch.core.random_streams`) it reproduces a tensor run step for step.

It is also the plain-Python baseline for benchmarks, so the inner loop avoids
copies: tables are nested lists updated in place and the ``relaxed`` distance
option relaxes incrementally from the cells whose distance changed (which gives
the same fixed point as sweeping all cells until nothing changes, because the
tables are at that fixed point before every step).

Rules in brief (docs/algorithms.md sections 2-3 and docs/readings.md): actions ``0 up, 1 down,
2 left, 3 right``; "by keys" among candidates means the candidate with the
largest action key, the lowest index on equal keys; an argmax (argmin) with
random ties takes the candidates within ``TIE_TOLERANCE`` of the maximum
(minimum) and chooses among them by keys. Legibility-shaped scores are
compared as logarithms (``log(L * squash(Q))``), as the tensor code does.
"""

from __future__ import annotations

import math
import operator
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable, Iterable, Sequence

from legiq_torch.core.random_streams import draw_words, run_key

__all__ = [
    "NUM_ACTIONS",
    "GOAL_REWARD",
    "ReferenceConfig",
    "ReferenceRun",
    "reference_decisions",
    "run_reference",
    "run_reference_batch",
]

NUM_ACTIONS = 4
GOAL_REWARD = 10.0
_INF = math.inf
_ALL_ACTIONS = (0, 1, 2, 3)
# Scores within this distance of the best tie (then keys decide). Legibility
# scores are compared as logarithms, so this is a relative 1e-9 on L * squash(Q);
# float noise between implementations (~1e-15) never decides a choice.
TIE_TOLERANCE = 1e-9

_CHOICES = {
    "algorithm": ("original", "modified"),
    "distances": ("paper", "relaxed"),
    "q_squash": ("logistic", "paper"),
    "unknown_score": ("prior", "prior_times_q"),
    "legibility_score": ("paper", "progress", "posterior_ratio"),
}

Decide = Callable[[int], "tuple[float, Sequence[int], Sequence[int]]"]


@dataclass(frozen=True)
class ReferenceConfig:
    """The settings of one reference run, validated and converted to plain values on construction.

    Any object with these attribute names may be passed to
    :func:`run_reference` instead (see :meth:`read`); missing optional
    attributes take the defaults below.
    """

    algorithm: str  # "original" (Q-learning baseline) or "modified" (legibility shaping).
    episodes: int  # Number of episodes of the run, >= 1.
    max_steps: int  # Step limit of an episode (truncation), >= 1.
    alpha: float = 0.7  # Learning rate, in (0, 1].
    gamma: float = 0.85  # Discount factor, in [0, 1].
    epsilon_start: float = 0.7  # Exploration rate of episode 0.
    decay: float = 0.0  # Exponential decay of epsilon per episode, >= 0.
    distances: str = "paper"  # "paper" (backward + forward propagation) or "relaxed" (also shortest-path relaxation).
    normalize: bool = False  # Divide the legibility by its sum over the known goals (Dragan et al.).
    q_squash: str = "logistic"  # "logistic" 1/(1+exp(-q)) or "paper" 1/(1+exp(q)).
    unknown_score: str = "prior"  # Score of an action without a legibility: "prior" P or "prior_times_q" P*squash(Q).
    min_goals: int = 2  # Known goals needed before exploitation is legibility-shaped, >= 1.
    # Score of a move s -> x: "paper" L(x, E); "progress" softmax_g(D[g, s] - D[g, x])[E];
    # "posterior_ratio" P(E | S' -> x) / P(E | S' -> s) with P(g | S' -> y) = softmax_g(D[g, S'] - D[g, y]).
    legibility_score: str = "paper"

    @classmethod
    def read(cls, config: Any) -> "ReferenceConfig":
        """The settings of ``config``, a :class:`ReferenceConfig` or any object with its attribute names."""
        if isinstance(config, cls):
            return config
        values = {}
        for spec in fields(cls):
            if hasattr(config, spec.name):
                values[spec.name] = getattr(config, spec.name)
            elif spec.default is MISSING:
                raise ValueError(f"config.{spec.name} is missing: expected an attribute {spec.name!r}")
        return cls(**values)

    def __post_init__(self) -> None:
        def bad(name: str, value: Any, expected: str) -> ValueError:
            return ValueError(f"config.{name} = {value!r} is invalid: expected {expected}")

        def set_value(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        for name, allowed in _CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise bad(name, value, " or ".join(repr(v) for v in allowed))
            set_value(name, str(value))
        for name, low in (("episodes", 1), ("max_steps", 1), ("min_goals", 1)):
            value = getattr(self, name)
            try:
                number = operator.index(value)
            except TypeError:
                raise bad(name, value, f"an integer >= {low}") from None
            if isinstance(value, bool) or number < low:
                raise bad(name, value, f"an integer >= {low}")
            set_value(name, number)
        for name, test, expected in (
            ("alpha", lambda x: 0.0 < x <= 1.0, "a number in (0, 1]"),
            ("gamma", lambda x: 0.0 <= x <= 1.0, "a number in [0, 1]"),
            ("decay", lambda x: x >= 0.0, "a number >= 0"),
            ("epsilon_start", lambda x: not math.isnan(x), "a number"),
        ):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise bad(name, value, expected) from None
            if isinstance(value, bool) or not test(number):
                raise bad(name, value, expected)
            set_value(name, number)
        if self.normalize not in (True, False):
            raise bad("normalize", self.normalize, "True or False")
        set_value("normalize", bool(self.normalize))


@dataclass
class ReferenceRun:
    """Everything one reference run did: per-step records and final tables.

    Per-step lists hold one entry per step ``k`` of the run, in order.
    """

    cells: list[int] = field(default_factory=list)  # Cell before the step.
    actions: list[int] = field(default_factory=list)  # Action taken.
    explore: list[bool] = field(default_factory=list)  # Whether the step explored (u < epsilon).
    targets: list[int] = field(default_factory=list)  # Target goal E of the episode, -1 for none.
    next_cells: list[int] = field(default_factory=list)  # Cell after the step.
    goals_entered: list[int] = field(default_factory=list)  # Goal index entered by the step, -1 for none.
    rewards: list[float] = field(default_factory=list)  # Reward of the step (10.0 on entering a goal).
    episodes: list[int] = field(default_factory=list)  # Episode index e of the step.
    steps: list[int] = field(default_factory=list)  # Step t within the episode, before the step.
    known_counts: list[int] = field(default_factory=list)  # Number of known goals before the step.
    episode_returns: list[float] = field(default_factory=list)  # Sum of rewards of each episode.
    q: list[list[list[float]]] = field(default_factory=list)  # Final Q tables [tables][S][A] (1 original, G modified).
    feedback: list[list[int]] = field(default_factory=list)  # Final F [S][A]: observed next state, -1 unknown.
    distances: list[list[float]] = field(default_factory=list)  # Final D [G][S]: estimated steps to goal, inf unknown.
    known: list[bool] = field(default_factory=list)  # Final known flag of each goal.


def reference_decisions(seed: int, run_id: int, num_goals: int) -> Callable[[int], tuple[float, list[int], list[int]]]:
    """The decision draws of run ``run_id`` under ``seed``, as a ``decide(k)`` callable.

    Step ``k`` reads ``1 + 4 + G`` words of :func:`legiq_torch.core.random_streams.draw_words`:
    the explore uniform ``words[0] / 2**32``, four action keys and ``G`` goal keys,
    the same draws as :class:`legiq_torch.core.random_streams.DecisionStream`.

    Args:
        seed: the experiment's seed.
        run_id: the run's index.
        num_goals: ``G``, the task's number of goals.

    Returns:
        ``decide(k) -> (u, action_keys, goal_keys)``.

    Examples:
        >>> decide = reference_decisions(seed=0, run_id=3, num_goals=2)
        >>> u, action_keys, goal_keys = decide(0)
        >>> 0.0 <= u < 1.0, len(action_keys), len(goal_keys)
        (True, 4, 2)
    """
    key = run_key(seed, run_id)
    num_slots = 1 + NUM_ACTIONS + num_goals

    def decide(k: int) -> tuple[float, list[int], list[int]]:
        words = draw_words(key, k, num_slots)
        return words[0] / 4294967296.0, words[1 : 1 + NUM_ACTIONS], words[1 + NUM_ACTIONS :]

    return decide


def _moves(size: int, walls: frozenset) -> list[tuple[int, int, int, int]]:
    """``moves[s][a]``: the cell reached from ``s`` by action ``a`` (blocked moves stay)."""
    moves = []
    for s in range(size * size):
        r, c = divmod(s, size)
        up = s - size if r > 0 else s
        down = s + size if r < size - 1 else s
        left = s - 1 if c > 0 else s
        right = s + 1 if c < size - 1 else s
        moves.append(tuple(s if x in walls else x for x in (up, down, left, right)))
    return moves


def _by_keys(candidates: Iterable[int], keys: Sequence[int]) -> int:
    """The candidate with the largest key, the lowest index on equal keys."""
    best = -1
    best_key = None
    for a in candidates:
        key = keys[a]
        if best_key is None or key > best_key:
            best, best_key = a, key
    return best


def _argmax_keys(scores: Sequence[float], keys: Sequence[int]) -> int:
    """Argmax of ``scores``, ties (within ``TIE_TOLERANCE``) chosen by keys."""
    top = max(scores) - TIE_TOLERANCE
    return _by_keys([a for a in _ALL_ACTIONS if scores[a] >= top], keys)


def _argmin_keys(scores: Sequence[float], keys: Sequence[int]) -> int:
    """Argmin of ``scores``, ties (within ``TIE_TOLERANCE``) chosen by keys."""
    low = min(scores) + TIE_TOLERANCE
    return _by_keys([a for a in _ALL_ACTIONS if scores[a] <= low], keys)


def _relax_from(dist: list[float], feedback: list[list[int]], preds: list[list[tuple[int, int]]], seeds: Iterable[int]) -> None:
    """Shortest-path relaxation ``D[s] = min(D[s], 1 + D[F[s][a]])`` to its fixed point, in place.

    ``dist`` must satisfy the relaxation everywhere except at edges into the
    ``seeds`` (cells whose distance may have dropped or that gained an incoming
    edge); ``preds[y]`` lists the ``(s, a)`` with ``F[s][a] == y`` (stale pairs,
    whose ``F`` has changed, are skipped).
    """
    stack = list(seeds)
    while stack:
        y = stack.pop()
        through = dist[y] + 1.0
        if through == _INF:
            continue
        for p, b in preds[y]:
            if through < dist[p] and feedback[p][b] == y:
                dist[p] = through
                stack.append(p)


def run_reference(task: Any, config: Any, decide: Callable[[int], tuple[float, Sequence[int], Sequence[int]]]) -> ReferenceRun:
    """Runs one learning run of the original or the modified algorithm in plain Python.

    Args:
        task: an object with ``size`` (grid side N), ``start`` (cell index),
            ``goals`` (tuple of cell indices; goal ``g`` is position ``g``) and
            ``walls`` (frozenset of cell indices); cell ``(r, c)`` is ``r * N + c``.
        config: a :class:`ReferenceConfig` or any object with its attribute names.
        decide: ``decide(k) -> (u, action_keys, goal_keys)`` for the run's step
            ``k`` (counted from 0 across episodes), e.g. :func:`reference_decisions`.

    Returns:
        The per-step records and final tables of the run.

    Raises:
        ValueError: a config field (named in the message) or the task is invalid.

    Examples:
        >>> from types import SimpleNamespace
        >>> task = SimpleNamespace(size=3, start=1, goals=(6, 8), walls=frozenset())
        >>> config = ReferenceConfig(algorithm="modified", episodes=5, max_steps=25)
        >>> run = run_reference(task, config, reference_decisions(seed=0, run_id=0, num_goals=2))
        >>> len(run.episode_returns), len(run.q), len(run.cells) == len(run.actions)
        (5, 2, True)
    """
    cfg = ReferenceConfig.read(config)
    size = int(task.size)
    num_states = size * size
    start = int(task.start)
    goals = tuple(int(g) for g in task.goals)
    walls = frozenset(int(w) for w in getattr(task, "walls", frozenset()))
    num_goals = len(goals)
    if size < 1 or num_goals < 1 or not all(0 <= c < num_states for c in (start, *goals)):
        raise ValueError(
            f"task is invalid: expected size >= 1, at least one goal and cells in [0, {num_states}), "
            f"got size={size}, start={start}, goals={goals}"
        )

    modified = cfg.algorithm == "modified"
    relaxed = cfg.distances == "relaxed"
    normalize = cfg.normalize
    score = cfg.legibility_score
    prior_only = cfg.unknown_score == "prior"
    sign = -1.0 if cfg.q_squash == "logistic" else 1.0  # squash(q) = 1 / (1 + exp(sign * q))
    alpha, gamma, min_goals = cfg.alpha, cfg.gamma, cfg.min_goals

    moves = _moves(size, walls)
    goal_of = [-1] * num_states
    for g in reversed(range(num_goals)):
        goal_of[goals[g]] = g
    num_tables = num_goals if modified else 1
    q = [[[0.0] * NUM_ACTIONS for _ in range(num_states)] for _ in range(num_tables)]
    feedback = [[-1] * NUM_ACTIONS for _ in range(num_states)]
    dist = [[_INF] * num_states for _ in range(num_goals)]
    known = [False] * num_goals
    n_known = 0
    preds: list[list[tuple[int, int]]] = [[] for _ in range(num_states)]
    goal_range = range(num_goals)

    def share(target: int, gain_of: Callable[[int], float], goals: list[int]) -> float:
        """softmax_g(gain_of(g))[target] over ``goals``, as 1 / sum_g exp(gain_g - gain_E):
        whole-number differences, so equal ratios are equal floats, as ties need."""
        gain_target = gain_of(target)
        total = 0.0
        for g in goals:
            total += math.exp(gain_of(g) - gain_target)
        return 1.0 / total

    def legibility(s: int, x: int, target: int, t: int, p_goal: float) -> float | None:
        """The score of the move s -> x for the target at step t, or None where it is not computable."""
        if target < 0 or x < 0:
            return None
        d_x = dist[target][x]
        if d_x == _INF:
            return None
        if score == "paper":
            if not normalize:
                return math.exp(-(t + 1) - d_x) / math.exp(-dist[target][start]) * p_goal
            # L(x, E) / sum_g L(x, g), with gain_g = D[g, S'] - D[g, x] (t and P cancel).
            goals = [g for g in goal_range if known[g] and dist[g][x] != _INF]
            return share(target, lambda g: dist[g][start] - dist[g][x], goals)
        if dist[target][s] == _INF:
            return None
        goals = [g for g in goal_range if known[g] and dist[g][x] != _INF and dist[g][s] != _INF]
        if score == "progress":
            return share(target, lambda g: dist[g][s] - dist[g][x], goals)
        after = share(target, lambda g: dist[g][start] - dist[g][x], goals)
        return after / share(target, lambda g: dist[g][start] - dist[g][s], goals)

    run = ReferenceRun(q=q, feedback=feedback, distances=dist, known=known)
    rec_cells, rec_actions, rec_explore = run.cells, run.actions, run.explore
    rec_targets, rec_next, rec_goals = run.targets, run.next_cells, run.goals_entered
    rec_rewards, rec_episodes, rec_steps, rec_known = run.rewards, run.episodes, run.steps, run.known_counts

    k = 0
    for e in range(cfg.episodes):
        eps = cfg.epsilon_start * math.exp(-cfg.decay * e)
        s = start
        t = 0
        path = [start]
        target = -1
        episode_return = 0.0
        while True:
            u, action_keys, goal_keys = decide(k)
            if t == 0 and modified:
                target = _by_keys([g for g in goal_range if known[g]], goal_keys)
            explore = u < eps
            known_before = n_known

            # 3. Choose the action.
            if not modified:
                if explore:
                    a = _by_keys(_ALL_ACTIONS, action_keys)
                else:
                    a = _argmax_keys(q[0][s], action_keys)
            elif explore:
                row = feedback[s]
                unseen = [b for b in _ALL_ACTIONS if row[b] == -1]
                if unseen:
                    a = _by_keys(unseen, action_keys)
                elif target == -1:
                    a = _by_keys(_ALL_ACTIONS, action_keys)
                else:
                    p_goal = 1.0 / n_known
                    values = [legibility(s, row[b], target, t, p_goal) for b in _ALL_ACTIONS]
                    far = [b for b in _ALL_ACTIONS if values[b] is None]  # an unknown distance
                    if far:
                        a = _by_keys(far, action_keys)
                    else:
                        a = _argmin_keys([math.log(v) for v in values], action_keys)
            elif n_known >= min_goals and target >= 0:
                p_goal = 1.0 / n_known
                row = feedback[s]
                q_row = q[target][s]
                scores = []
                for b in _ALL_ACTIONS:
                    value = legibility(s, row[b], target, t, p_goal)
                    if value is not None:
                        scores.append(math.log(value * (1.0 / (1.0 + math.exp(sign * q_row[b])))))
                    elif prior_only:
                        scores.append(math.log(p_goal))
                    else:
                        scores.append(math.log(p_goal * (1.0 / (1.0 + math.exp(sign * q_row[b])))))
                a = _argmax_keys(scores, action_keys)
            elif target == -1:
                a = _by_keys(_ALL_ACTIONS, action_keys)
            else:
                a = _argmax_keys(q[target][s], action_keys)

            # 4. Move.
            s2 = moves[s][a]
            entered = goal_of[s2]
            terminated = entered >= 0
            reward = GOAL_REWARD if terminated else 0.0

            # 5a. Q update(s), each from the values before its own update.
            if modified:
                for g in goal_range:
                    table = q[g]
                    nxt = 0.0 if terminated else max(table[s2])
                    r_g = GOAL_REWARD if entered == g else 0.0
                    row_q = table[s]
                    row_q[a] = row_q[a] + alpha * ((r_g + gamma * nxt) - row_q[a])
            else:
                table = q[0]
                nxt = 0.0 if terminated else max(table[s2])
                row_q = table[s]
                row_q[a] = row_q[a] + alpha * ((reward + gamma * nxt) - row_q[a])

            # 5b. Feedback.
            if feedback[s][a] != s2:
                feedback[s][a] = s2
                if relaxed:
                    preds[s2].append((s, a))

            # 5c. Forward propagation for the goals known before this step
            # (not with relaxed distances: those are exact on the seen graph,
            # and forward propagation assumes a reverse move never seen).
            if n_known and not relaxed:
                for g in goal_range:
                    if known[g]:
                        d_g = dist[g]
                        if d_g[s] != _INF and d_g[s2] == _INF:
                            d_g[s2] = d_g[s] + 1.0

            # 5d. Backward propagation on entering a goal.
            path.append(s2)
            if terminated:
                if not known[entered]:
                    known[entered] = True
                    n_known += 1
                d_g = dist[entered]
                steps_total = t + 1
                for tau, cell in enumerate(path):
                    remaining = float(steps_total - tau)
                    if remaining < d_g[cell]:
                        d_g[cell] = remaining

            # 5e. Relaxation over the known transitions.
            if relaxed and n_known:
                for g in goal_range:
                    if known[g]:
                        _relax_from(dist[g], feedback, preds, path if g == entered else (s2,))

            rec_cells.append(s)
            rec_actions.append(a)
            rec_explore.append(explore)
            rec_targets.append(target)
            rec_next.append(s2)
            rec_goals.append(entered)
            rec_rewards.append(reward)
            rec_episodes.append(e)
            rec_steps.append(t)
            rec_known.append(known_before)
            episode_return += reward
            s = s2
            k += 1
            t += 1
            if terminated or t == cfg.max_steps:
                break
        run.episode_returns.append(episode_return)
    return run


def run_reference_batch(task: Any, config: Any, seed: int, run_ids: Iterable[int]) -> list[ReferenceRun]:
    """Runs :func:`run_reference` for each run index, with :func:`reference_decisions` draws.

    Args:
        task: as for :func:`run_reference`.
        config: as for :func:`run_reference`.
        seed: the experiment's seed.
        run_ids: run indices; run ``i`` sees the same decisions in any batch.

    Returns:
        One :class:`ReferenceRun` per run index, in order.
    """
    num_goals = len(tuple(task.goals))
    return [run_reference(task, config, reference_decisions(seed, int(r), num_goals)) for r in run_ids]
