"""Plain-Python reference learners: the test oracle of the batched tensor code.

This module implements both algorithms of docs/algorithms.md sections 2 and 3 (the
original Q-learning baseline and the legibility-shaped "modified" learner) for
one learning run at a time, with lists, loops and :mod:`math` only (no torch, no
numpy). It follows the exact step rules that the tensor learner follows, and it
reads every random choice from a ``decide(k)`` callable, so that given the same
decisions (for example :func:`reference_decisions`, built on
:mod:`legiq_torch.core.random_streams`) it reproduces a tensor run step for step.

:func:`run_reference` is the episode bookkeeping (the grid's move, the records)
around the two halves of the step rule, :meth:`~legiq_torch.testing.oracle_step_rule.ReferenceAgent.choose`
and :meth:`~legiq_torch.testing.oracle_step_rule.ReferenceAgent.learn`
(:mod:`legiq_torch.testing.oracle_step_rule`, the twins of the core's
:func:`~legiq_torch.core.step_rule.choose_action` and
:func:`~legiq_torch.core.step_rule.learn`); its settings are a
:class:`~legiq_torch.testing.oracle_config.ReferenceConfig`. It is also the
plain-Python baseline for benchmarks (``legiq bench``), so the inner loop avoids copies.

Rules in brief (docs/algorithms.md sections 2-3 and docs/readings.md): actions ``0 up, 1 down,
2 left, 3 right``; "by keys" among candidates means the candidate with the
largest action key, the lowest index on equal keys; an argmax (argmin) with
random ties takes the candidates within ``TIE_TOLERANCE`` of the maximum
(minimum) and chooses among them by keys. Legibility-shaped scores are
compared as logarithms (``beta * log L + log squash(Q / tau)``, or the shaped policy's
``log_softmax(Q / tau) + beta * log L``), as the tensor code does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

from legiq_torch.core.stream_words import draw_words, run_key
from legiq_torch.testing.oracle_config import ReferenceConfig
from legiq_torch.testing.oracle_step_rule import GOAL_REWARD, NUM_ACTIONS, ReferenceAgent, ReferenceGrid

__all__ = [
    "NUM_ACTIONS",
    "GOAL_REWARD",
    "ReferenceConfig",
    "ReferenceRun",
    "reference_decisions",
    "run_reference",
    "run_reference_batch",
]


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

    Step ``k`` reads ``1 + 4 + G`` words of :func:`legiq_torch.core.stream_words.draw_words`:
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
    grid = ReferenceGrid.read(task)
    agent = ReferenceAgent(grid, cfg)
    run = ReferenceRun(q=agent.q, feedback=agent.feedback, distances=agent.distances, known=agent.known)
    rec_cells, rec_actions, rec_explore = run.cells.append, run.actions.append, run.explore.append
    rec_targets, rec_next, rec_goals = run.targets.append, run.next_cells.append, run.goals_entered.append
    rec_rewards, rec_episodes, rec_steps, rec_known = run.rewards.append, run.episodes.append, run.steps.append, run.known_counts.append
    choose, learn, moves, goal_of, max_steps = agent.choose, agent.learn, grid.moves, grid.goal_of, cfg.max_steps
    k = 0
    for e in range(cfg.episodes):
        cell, step, target, path, episode_return, done = grid.start, 0, -1, [grid.start], 0.0, False
        while not done:
            target, action, explore, num_known = choose(target, cell, step, decide(k))
            next_cell = moves[cell][action]
            goal_id = goal_of[next_cell]
            terminated = goal_id >= 0
            reward = GOAL_REWARD if terminated else 0.0
            done = terminated or step + 1 == max_steps
            path.append(next_cell)
            learn(cell, action, next_cell, goal_id, terminated, done, path)
            rec_cells(cell)
            rec_actions(action)
            rec_explore(explore)
            rec_targets(target)
            rec_next(next_cell)
            rec_goals(goal_id)
            rec_rewards(reward)
            rec_episodes(e)
            rec_steps(step)
            rec_known(num_known)
            episode_return += reward
            cell, step, k = next_cell, step + 1, k + 1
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
