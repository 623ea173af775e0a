"""The oracle's step rule: one run's tables and its step in two halves,
:meth:`ReferenceAgent.choose` and :meth:`ReferenceAgent.learn`, which read part
for part against the core's :func:`~legiq_torch.core.step_rule.choose_action`
and :func:`~legiq_torch.core.step_rule.learn` (the same order of the rule's
parts, the same names for the same quantities), in plain Python: lists, loops
and :mod:`math` (no torch, no numpy).

Where the core computes a score for every action and takes one argmax, the
oracle states the rule as docs/algorithms.md does, as candidate sets chosen
from by keys; the two agree step for step (tests/testing). The inner loop
avoids copies: tables are nested lists updated in place, and the ``relaxed``
distance option relaxes incrementally from the cells whose distance changed
(:func:`_relax_from`).

The three numbers below are stated here, as the oracle states its rules,
rather than imported: their core homes (:mod:`legiq_torch.core.tasks`,
:mod:`legiq_torch.core.grid`, :mod:`legiq_torch.core.legibility`) import torch,
which the oracle must not; tests/testing/test_oracle.py pins each to the core's.

Examples:
    >>> from types import SimpleNamespace
    >>> from legiq_torch.testing.oracle_config import ReferenceConfig
    >>> grid = ReferenceGrid.read(SimpleNamespace(size=3, start=1, goals=(6, 8), walls=frozenset()))
    >>> agent = ReferenceAgent(grid, ReferenceConfig("original", episodes=1, max_steps=5))
    >>> agent.choose(-1, 1, 0, (0.99, [0, 1, 0, 0], [0, 0]))  # exploits: the all-zero Q ties, keys pick down
    (-1, 1, False, 0)
    >>> agent.learn(1, 1, 4, -1, False, False, [1, 4])
    >>> agent.feedback[1]
    [-1, 4, -1, -1]
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable, NamedTuple, Sequence

from legiq_torch.testing.oracle_config import ReferenceConfig

NUM_ACTIONS = 4  # actions 0 up, 1 down, 2 left, 3 right (core.tasks.NUM_ACTIONS)
GOAL_REWARD = 10.0  # the reward of entering a goal (core.grid.GOAL_REWARD)
# Scores within this distance of the best tie (then keys decide): core.legibility.TIE_TOLERANCE.
# Legibility scores are compared as logarithms, so this is a relative 1e-9 on L * squash(Q);
# float noise between implementations (~1e-15) never decides a choice.
TIE_TOLERANCE = 1e-9
_INF = math.inf
_ALL_ACTIONS = (0, 1, 2, 3)

# One step's random decisions: (explore_uniform, action_keys [A], goal_keys [G]), the core's Draws.
Draws = tuple[float, Sequence[int], Sequence[int]]


class ReferenceGrid(NamedTuple):
    """A task's grid as plain lists (the core's :mod:`~legiq_torch.core.grid`)."""

    num_states: int  # S = N * N cells, cell (r, c) is r * N + c
    start: int  # the start cell S'
    goals: tuple[int, ...]  # goal g's cell at position g
    moves: list[tuple[int, ...]]  # moves[s][a]: the cell reached from s by action a (blocked moves stay)
    goal_of: list[int]  # goal_of[s]: the goal at cell s, -1 none

    @classmethod
    def read(cls, task: Any) -> "ReferenceGrid":
        """The grid of ``task``: an object with ``size`` (side N), ``start``, ``goals`` and ``walls`` (cells)."""
        size = int(task.size)
        num_states = size * size
        start = int(task.start)
        goals = tuple(int(g) for g in task.goals)
        walls = frozenset(int(w) for w in getattr(task, "walls", frozenset()))
        if size < 1 or not goals or not all(0 <= c < num_states for c in (start, *goals)):
            raise ValueError(
                f"task is invalid: expected size >= 1, at least one goal and cells in [0, {num_states}), "
                f"got size={size}, start={start}, goals={goals}"
            )
        goal_of = [-1] * num_states
        for g in reversed(range(len(goals))):
            goal_of[goals[g]] = g
        return cls(num_states, start, goals, _moves(size, walls), goal_of)


def _moves(size: int, walls: frozenset) -> list[tuple[int, ...]]:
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
    """The candidate with the largest key, the lowest index on equal keys (-1 for no candidate)."""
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


def _share(gains: Iterable[float], gain_target: float) -> float:
    """``softmax_g(gain_g)[E]`` as ``1 / sum_g exp(gain_g - gain_E)``: whole-number
    differences, so equal ratios are equal floats, as ties need."""
    total = 0.0
    for gain in gains:
        total += math.exp(gain - gain_target)
    return 1.0 / total


def _progress(distances: list[list[float]], goals: list[int], target: int, start: int, cell: int, x: int) -> float:
    """``softmax_g(D[g, s] - D[g, x])[E]`` over ``goals`` (option ``legibility_score="progress"``)."""
    return _share([distances[g][cell] - distances[g][x] for g in goals], distances[target][cell] - distances[target][x])


def _posterior_ratio(distances: list[list[float]], goals: list[int], target: int, start: int, cell: int, x: int) -> float:
    """``P(E | S' -> x) / P(E | S' -> s)``, ``P(g | S' -> y) = softmax_g(D[g, S'] - D[g, y])`` over ``goals``."""
    d_target = distances[target]
    after = _share([distances[g][start] - distances[g][x] for g in goals], d_target[start] - d_target[x])
    return after / _share([distances[g][start] - distances[g][cell] for g in goals], d_target[start] - d_target[cell])


# The direction-aware scores of a move s -> x (core.scores.move_log_legibility), by option value.
_MOVE_SCORES: dict[str, Callable[..., float]] = {"progress": _progress, "posterior_ratio": _posterior_ratio}


def _rule(name: str, value: Any, rules: dict) -> Any:
    """``rules[value]``, the oracle's rule for option ``name``'s ``value``; a ``ValueError``
    for a value the registry allows and the oracle has no rule for."""
    try:
        return rules[value]
    except KeyError:
        raise ValueError(f"{name}: the oracle has no rule for {value!r}") from None


def _relax_from(dist: list[float], feedback: list[list[int]], preds: list[list[tuple[int, int]]], seeds: Iterable[int]) -> None:
    """Shortest-path relaxation ``D[s] = min(D[s], 1 + D[F[s][a]])`` to its fixed point, in place.

    ``dist`` must satisfy the relaxation everywhere except at edges into the
    ``seeds`` (cells whose distance may have dropped or that gained an incoming
    edge); ``preds[y]`` lists the ``(s, a)`` with ``F[s][a] == y`` (stale pairs,
    whose ``F`` has changed, are skipped). This gives the same fixed point as
    sweeping all cells until nothing changes (the core's
    :func:`~legiq_torch.core.tables.relax_distances`), because the tables are
    at that fixed point before every step.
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


class ReferenceAgent:
    """One run's tables (the core's :class:`~legiq_torch.core.step_rule.Tables`) and its step rule.

    Attributes:
        q: ``[Gq][S][A]`` Q-tables: one per goal (modified) or one (original).
        feedback: ``[S][A]`` F, the next cell observed for ``(s, a)``, -1 unknown.
        distances: ``[G][S]`` D, the estimated steps to each goal, inf unknown.
        known: ``[G]`` whether each goal has been entered.
        num_known: the number of known goals.
        episode: the episodes completed (which epsilon the step reads).
    """

    __slots__ = (
        "modified", "relaxed", "move_score", "squash_sign", "prior_only", "policy_score", "uniform_explore", "weight",
        "temperature", "normalize", "min_goals", "alpha", "gamma", "start", "goal_range", "epsilon", "table_rewards", "q", "feedback", "distances", "known", "num_known",
        "episode", "predecessors",
    )

    def __init__(self, grid: ReferenceGrid, cfg: ReferenceConfig) -> None:
        num_goals = len(grid.goals)
        self.modified = _rule("algorithm", cfg.algorithm, {"original": False, "modified": True})
        self.relaxed = _rule("distances", cfg.distances, {"paper": False, "relaxed": True})
        # "paper" scores the cell x (None here), the others the move s -> x.
        self.move_score = _rule("legibility_score", cfg.legibility_score, {"paper": None, **_MOVE_SCORES})
        self.squash_sign = _rule("q_squash", cfg.q_squash, {"logistic": -1.0, "paper": 1.0})  # 1 / (1 + exp(sign * q))
        self.prior_only = _rule("unknown_score", cfg.unknown_score, {"prior": True, "prior_times_q": False})
        self.policy_score = _rule("exploit_score", cfg.exploit_score, {"paper": False, "policy": True})
        self.uniform_explore = _rule("explore_rule", cfg.explore_rule, {"least_legible": False, "uniform": True})
        self.weight, self.temperature = cfg.legibility_weight, cfg.q_temperature  # beta and tau
        self.normalize, self.min_goals, self.alpha, self.gamma = cfg.normalize, cfg.min_goals, cfg.alpha, cfg.gamma
        self.start = grid.start
        self.goal_range = range(num_goals)
        self.epsilon = [cfg.epsilon_start * math.exp(-cfg.decay * e) for e in range(cfg.episodes)]  # epsilon_table
        num_tables = num_goals if self.modified else 1
        # Each Q-table's reward on entering goal g (row g) or none (row -1, the last): the goal's own for the
        # per-goal tables, any goal's for the original's one table (core.grid's goal_rewards and goal_reward).
        if self.modified:
            rows = [[GOAL_REWARD if g == entered else 0.0 for g in self.goal_range] for entered in self.goal_range]
        else:
            rows = [[GOAL_REWARD]] * num_goals
        self.table_rewards = rows + [[0.0] * num_tables]
        self.q = [[[0.0] * NUM_ACTIONS for _ in range(grid.num_states)] for _ in range(num_tables)]
        self.feedback = [[-1] * NUM_ACTIONS for _ in range(grid.num_states)]
        self.distances = [[_INF] * grid.num_states for _ in self.goal_range]
        self.known = [False] * num_goals
        self.num_known = 0
        self.episode = 0
        # predecessors[y]: the (s, a) with F[s][a] == y, for the incremental relaxation.
        self.predecessors: list[list[tuple[int, int]]] = [[] for _ in range(grid.num_states)]

    def choose(self, target: int, cell: int, step: int, draws: Draws) -> tuple[int, int, bool, int]:
        """The action at ``cell``, episode step ``step``: :func:`legiq_torch.core.step_rule.choose_action`.

        In the core's order: ``begin_step`` (at the episode's first step the
        target, the known goal with the largest goal key), ``exploring``
        (``u < epsilon_e``), ``q_values`` (``Q[E, cell]``), the known goals and
        the prior ``log_uniform_prior``, then the scores of the modified
        algorithm (the legibility inputs, the exploit and the explore scores)
        or the original's greedy and uniform scores, and ``explore_or_exploit``.
        The core computes both scores and takes one; the oracle computes only
        the one taken.

        Args:
            target: the episode's target goal E so far, -1 none (the core's ``EpisodeContext``).
            draws: the step's ``(explore_uniform, action_keys, goal_keys)``.

        Returns:
            ``(target, action, explore, num_known)``: the episode's target (set
            at step 0), the action, whether the step explored, and the goals
            known (the core's ``EpisodeContext`` and ``Decision``).
        """
        explore_uniform, action_keys, goal_keys = draws
        if step == 0 and self.modified:
            target = _by_keys([g for g in self.goal_range if self.known[g]], goal_keys)
        explore = explore_uniform < self.epsilon[self.episode]
        action_value = self.q[target if target > 0 else 0][cell]  # table 0: the original's one, or no target
        num_known = self.num_known
        if self.modified:
            prior = 1.0 / max(num_known, 1)  # P(E), uniform over the known goals
            if explore:
                action = self._explore_action(target, cell, step, prior, action_keys)
            else:
                action = self._exploit_action(target, cell, step, num_known, prior, action_value, action_keys)
        elif explore:
            action = _by_keys(_ALL_ACTIONS, action_keys)  # uniform_explore_scores
        else:
            action = _argmax_keys(action_value, action_keys)
        return target, action, explore, num_known

    def legibility_inputs(self, target: int, cell: int, step: int, prior: float) -> list[float | None]:
        """``[A]`` the legibility of the move to each action's next cell ``x = F[cell][a]`` for the target:
        :func:`legiq_torch.core.scores.legibility_inputs`, with ``None`` where it is not known (``F`` or
        ``D[E, x]`` unknown, or ``D[E, cell]`` for the direction-aware scores; the core's ``legibility_known``).
        The target is set (``target >= 0``): the choices ask only then."""
        d_target, start = self.distances[target], self.start
        if self.move_score is None and not self.normalize:
            # L(x, E) = exp(-(t + 1) - D[E, x]) / exp(-D[E, S']) * P(E)
            steps_next, from_start = -(step + 1), math.exp(-d_target[start])
            return [None if x < 0 or d_target[x] == _INF else math.exp(steps_next - d_target[x]) / from_start * prior
                    for x in self.feedback[cell]]
        return [None if x < 0 or d_target[x] == _INF else self._goal_share(target, cell, x) for x in self.feedback[cell]]

    def _goal_share(self, target: int, cell: int, x: int) -> float | None:
        """The scores of the move ``cell -> x`` that are the target's share over the known goals ``g``
        with ``D[g, x]`` known: the normalised paper score, or a direction-aware score (which also needs
        ``D[g, cell]`` known, and ``None`` where ``D[E, cell]`` is not)."""
        distances, known, start = self.distances, self.known, self.start
        if self.move_score is None:
            # L(x, E) / sum_g L(x, g), with gain_g = D[g, S'] - D[g, x] (t and P cancel).
            goals = [g for g in self.goal_range if known[g] and distances[g][x] != _INF]
            return _share([distances[g][start] - distances[g][x] for g in goals], distances[target][start] - distances[target][x])
        if distances[target][cell] == _INF:
            return None
        goals = [g for g in self.goal_range if known[g] and distances[g][x] != _INF and distances[g][cell] != _INF]
        return self.move_score(distances, goals, target, start, cell, x)

    def _exploit_action(
        self, target: int, cell: int, step: int, num_known: int, prior: float, action_value: list[float],
        action_keys: Sequence[int],
    ) -> int:
        """The modified algorithm's exploit action: :func:`legiq_torch.core.scores.exploit_scores`.

        With ``num_known >= min_goals`` the argmax of the exploit score, with ``beta``, ``tau``
        and each action's legibility ``L`` (:meth:`legibility_inputs`):

        * ``exploit_score="paper"``: ``beta * log L + log squash(Q / tau)`` where ``L`` is
          known, else ``beta * log P(E)`` (``unknown_score="prior"``) or
          ``beta * log P(E) + log squash(Q / tau)``;
        * ``"policy"``: ``log_softmax(Q / tau) + beta * log L``, ``log P(E)`` standing in for
          ``log L`` where it is not known;

        with fewer known goals the argmax of ``Q[E, cell]``, and any action while none is
        known; ties by keys.
        """
        if num_known >= self.min_goals:
            legibility = self.legibility_inputs(target, cell, step, prior)
            beta = self.weight
            scaled = [value / self.temperature for value in action_value]  # Q / tau
            if self.policy_score:
                top = max(scaled)
                log_total = math.log(sum(math.exp(value - top) for value in scaled))
                log_policy = [(value - top) - log_total for value in scaled]  # log_softmax(Q / tau)
                own = [math.log(prior if value is None else value) for value in legibility]  # l_a
                scores = [log_policy[a] + beta * own[a] for a in _ALL_ACTIONS]
                return _argmax_keys(scores, action_keys)
            scores = []
            for a in _ALL_ACTIONS:
                log_squashed = math.log(1.0 / (1.0 + math.exp(self.squash_sign * scaled[a])))
                if legibility[a] is not None:
                    scores.append(beta * math.log(legibility[a]) + log_squashed)
                elif self.prior_only:
                    scores.append(beta * math.log(prior))
                else:
                    scores.append(beta * math.log(prior) + log_squashed)
            return _argmax_keys(scores, action_keys)
        if num_known == 0:
            return _by_keys(_ALL_ACTIONS, action_keys)
        return _argmax_keys(action_value, action_keys)

    def _explore_action(self, target: int, cell: int, step: int, prior: float, action_keys: Sequence[int]) -> int:
        """The modified algorithm's explore action: :func:`legiq_torch.core.scores.explore_scores`.

        With ``explore_rule="uniform"`` any action, by keys (the original's rule). Else the
        scores' priorities as candidate sets, each chosen from by keys: the actions with
        unknown feedback ``F[cell, a]``; with no target, every action; the actions whose
        legibility is not known (an unknown distance); else the **least** legible actions
        (argmin, ties by keys).
        """
        if self.uniform_explore:
            return _by_keys(_ALL_ACTIONS, action_keys)
        row = self.feedback[cell]
        unseen = [a for a in _ALL_ACTIONS if row[a] == -1]
        if unseen:
            return _by_keys(unseen, action_keys)
        if target == -1:
            return _by_keys(_ALL_ACTIONS, action_keys)
        legibility = self.legibility_inputs(target, cell, step, prior)
        far = [a for a in _ALL_ACTIONS if legibility[a] is None]
        if far:
            return _by_keys(far, action_keys)
        return _argmin_keys([math.log(value) for value in legibility], action_keys)

    def learn(
        self, cell: int, action: int, next_cell: int, goal_id: int, terminated: bool, done: bool, path: list[int]
    ) -> None:
        """Applies the transition ``(cell, action) -> next_cell`` to the tables: :func:`legiq_torch.core.step_rule.learn`.

        In the core's order: ``update_q_tables`` (each table from its own
        values before its update, no bootstrap on entering a goal),
        ``record_feedback``, ``propagate_distances`` (forward for the goals
        known before this step, then the goal entered becomes known and
        backward propagation runs over the path), ``relax_distances`` (the
        ``relaxed`` option), and the episode count.

        Args:
            goal_id: the goal entered, -1 none.
            terminated: a goal was entered.
            done: the episode ended (terminated or truncated).
            path: the episode's cells so far, ``next_cell`` last.
        """
        alpha, gamma, relaxed = self.alpha, self.gamma, self.relaxed
        for table, table_reward in zip(self.q, self.table_rewards[goal_id]):
            next_best = 0.0 if terminated else max(table[next_cell])
            row = table[cell]
            row[action] = row[action] + alpha * ((table_reward + gamma * next_best) - row[action])

        row = self.feedback[cell]
        if row[action] != next_cell:
            row[action] = next_cell
            if relaxed:
                self.predecessors[next_cell].append((cell, action))

        # Forward propagation is not run with relaxed distances: those are exact on the
        # seen graph, and forward propagation assumes a reverse move never seen.
        distances, known = self.distances, self.known
        if self.num_known and not relaxed:
            for g in self.goal_range:
                d_g = distances[g]
                if known[g] and d_g[cell] != _INF and d_g[next_cell] == _INF:
                    d_g[next_cell] = d_g[cell] + 1.0
        if terminated:
            if not known[goal_id]:
                known[goal_id] = True
                self.num_known += 1
            d_g = distances[goal_id]
            steps_total = len(path) - 1
            for tau, visited in enumerate(path):
                remaining = float(steps_total - tau)
                if remaining < d_g[visited]:
                    d_g[visited] = remaining

        if relaxed and self.num_known:
            for g in self.goal_range:
                if known[g]:
                    _relax_from(distances[g], self.feedback, self.predecessors, path if g == goal_id else (next_cell,))
        if done:
            self.episode += 1
