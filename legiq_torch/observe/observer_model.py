"""Simulated observers: Boltzmann-rational, with a noise level.

The observer takes the robot to be Boltzmann-rational towards one of the goals with rationality
``beta``: goal ``g``'s policy is ``pi_g(a | s) ∝ exp(-beta * V_g(s'))`` over the four moves (``s'``
the cell move ``a`` leads to, ``V_g`` the goal distance), and exploring is a uniformly random
move. After ``t`` moves ``s_0 .. s_t`` it answers from its posterior:

* goal: ``P(g | s_0 .. s_t) = softmax_g(beta * (V_g(s_0) - V_g(s_t)))`` (Dragan's posterior with
  a uniform prior; at ``beta = 1`` exactly the project's model observer,
  :meth:`~legiq_torch.core.tasks.Task.observer_posterior`); it names a goal drawn from it and
  states that goal's probability as its confidence;
* mode: ``P(exploit | last move) = L_exploit / (L_exploit + L_explore)`` with
  ``L_exploit = sum_g P(g | s_0 .. s_{t-1}) * pi_g(s_{t-1} -> s_t)`` and ``L_explore`` the
  uniform move's probability of the same transition (prior 1/2); it answers ``exploit`` with
  that probability, as sure as its posterior is: ``mode_confidence = |2 P(exploit) - 1|``.

With probability ``noise`` an answer is a lapse: a uniform goal (confidence ``1 / G``) and a
fair coin for the mode (a mode confidence of 0). Each participant's ``beta`` is ``rationality * exp(spread * z)``,
``z ~ N(0, 1)`` from the participant's seed, so participants differ as people do.

Shapes: ``Q`` questions, ``G`` goals (the most of any layout; missing goals get probability 0).

Examples:
    >>> layout = {"goals": [6, 8], "transitions": [[0, 3, 0, 1], [1, 4, 0, 2]],  # cells 0 and 1 of classic 3
    ...           "distances": [[2, 3, 4, 1, 2, 3, 0, 1, None], [4, 3, 2, 3, 2, 1, None, 1, 0]]}
    >>> features = question_features({"classic_3": layout}, [("classic_3", [1, 4, 7], 1)])
    >>> goal, exploit = observer_probabilities(features, 1.0)
    >>> goal.tolist(), round(float(exploit[0]), 4)  # straight down keeps both goals equally likely
    ([[0.5, 0.5]], 0.6151)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legiq_torch.observe.answer_checks import MODES

MOVES = 4  # up, down, left, right: the columns of a layout's frozen ``transitions`` [S][4]


def question_features(layouts: dict, questions: list[tuple[str, list[int], int]]) -> dict[str, np.ndarray]:
    """The arrays the observer reads for each ``(layout name, cells, step)`` of ``layouts`` (a study's,
    with their ``transitions`` and ``distances``): ``progress`` ``[Q, G]``
    ``V_g(s_0) - V_g(s_t)``, ``before`` ``[Q, G]`` the same at ``t - 1`` (``-inf``: unreachable or no
    such goal), ``successors`` ``[Q, G, 4]`` ``V_g`` after each move from ``s_{t-1}`` (``inf``:
    unreachable) and ``taken`` ``[Q, 4]`` the moves that lead from ``s_{t-1}`` to ``s_t``."""
    goals = max(len(layout["goals"]) for layout in layouts.values())
    count = len(questions)
    distances = {name: np.array([[np.inf if d is None else d for d in row] for row in layout["distances"]])
                 for name, layout in layouts.items()}  # [G, S] each
    progress, before = np.full((count, goals), -np.inf), np.full((count, goals), -np.inf)
    successors, taken = np.full((count, goals, MOVES), np.inf), np.zeros((count, MOVES), dtype=bool)
    for q, (name, cells, step) in enumerate(questions):
        distance = distances[name]
        last, here = cells[step - 1], cells[step]
        g = distance.shape[0]
        progress[q, :g] = distance[:, cells[0]] - distance[:, here]
        before[q, :g] = distance[:, cells[0]] - distance[:, last]
        for a, after in enumerate(layouts[name]["transitions"][last]):
            successors[q, :g, a] = distance[:, after]
            taken[q, a] = after == here
    progress[np.isnan(progress)], before[np.isnan(before)] = -np.inf, -np.inf  # inf - inf: unreachable
    return {"progress": progress, "before": before, "successors": successors, "taken": taken}


def _softmax(logits: np.ndarray) -> np.ndarray:
    """Softmax over the last axis; a row of ``-inf`` only gives zeros."""
    top = logits.max(axis=-1, keepdims=True)
    weights = np.exp(logits - np.where(np.isfinite(top), top, 0.0))
    total = weights.sum(axis=-1, keepdims=True)
    return np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)


def observer_probabilities(features: dict[str, np.ndarray], beta: float) -> tuple[np.ndarray, np.ndarray]:
    """``(P(g | path) [Q, G], P(exploit | last move) [Q])`` of an observer of rationality ``beta``."""
    goal = _softmax(beta * features["progress"])
    earlier = _softmax(beta * features["before"])
    policy = _softmax(-beta * features["successors"])  # [Q, G, 4] each goal's Boltzmann policy at s_{t-1}
    moved = (policy * features["taken"][:, None, :]).sum(axis=-1)  # [Q, G]
    exploit = (earlier * moved).sum(axis=-1)
    explore = features["taken"].sum(axis=-1) / MOVES
    return goal, exploit / (exploit + explore)


@dataclass(frozen=True)
class ObserverModel:
    """Simulated participants: rationality ``beta``, its spread between people, the lapse rate."""

    rationality: float = 1.0
    spread: float = 0.5
    noise: float = 0.1

    def __post_init__(self) -> None:
        for name, low, high in (("rationality", 0.0, 100.0), ("spread", 0.0, 5.0), ("noise", 0.0, 1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                raise ValueError(f"{name}: expected a number in [{low:g}, {high:g}], got {value!r}")

    def to_dict(self) -> dict:
        return {"rationality": self.rationality, "spread": self.spread, "noise": self.noise}

    def draw_rationality(self, rng: np.random.Generator) -> float:
        """A participant's ``beta``: ``rationality * exp(spread * z)``, ``z ~ N(0, 1)`` from ``rng``."""
        return self.rationality * float(np.exp(self.spread * rng.standard_normal()))

    def answers(self, features: dict[str, np.ndarray], goal_counts: np.ndarray, beta: float,
                rng: np.random.Generator) -> list[dict]:
        """The answers (``goal``, ``confidence``, ``mode``, ``mode_confidence``) of a participant of rationality ``beta`` to the
        questions of ``features``, ``goal_counts`` ``[Q]`` the goals of each question's layout; the
        draws of each question in turn from ``rng``, three uniforms each (so answering one question at a
        time draws the same)."""
        goal_p, exploit_p = observer_probabilities(features, beta)
        uniform = rng.random((len(goal_counts), 3))  # [Q, 3] per question: lapse, goal, mode
        lapse = uniform[:, 0] < self.noise
        drawn = np.minimum((np.cumsum(goal_p, axis=1) <= uniform[:, 1:2]).sum(axis=1), goal_counts - 1)
        goal = np.where(lapse, np.floor(uniform[:, 1] * goal_counts).astype(int), drawn)
        confidence = np.where(lapse, 1.0 / goal_counts, goal_p[np.arange(len(goal)), goal])
        exploit = uniform[:, 2] < np.where(lapse, 0.5, exploit_p)
        sure = np.where(lapse, 0.0, np.abs(2.0 * exploit_p - 1.0))
        # Stated as the page's sliders state them, in whole percent.
        return [{"goal": int(g), "confidence": round(float(c), 2), "mode": MODES[int(e)], "mode_confidence": round(float(m), 2)}
                for g, c, e, m in zip(goal, confidence, exploit, sure)]


def participant_rng(seed: int, participant: int) -> np.random.Generator:
    """The random stream of simulated participant ``participant`` of a simulation of ``seed``."""
    return np.random.default_rng([seed, participant])
