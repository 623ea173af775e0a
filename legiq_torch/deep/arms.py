"""The DQN run's arms: legible DQN's builder under config variants, every arm on the same network,
loss, epsilon schedule and seeds.

An arm is a :class:`~legiq_torch.core.config.LearnerConfig` variant of legible DQN
(:func:`~legiq_torch.deep.training.build_legible_dqn`): the run's config with the exploit
score, its weight ``beta`` and the explore step replaced (:meth:`Arm.config`). The run's arms:

* the **2x2** of exploitation x exploration (:func:`factorial_arms`): *greedy*
  (``exploit_score="policy"``, ``beta = 0``: argmax of the target goal's Q) or *shaped* (the policy
  score ``log softmax(Q_E / tau) + beta * log L`` at the run's ``beta``), times *uniform*
  (the original algorithm's explore step) or *least-legible* exploration;
* the **Pareto sweep** (:func:`pareto_arms`): the policy score with least-legible exploration at
  each ``beta`` of the sweep (``beta = 0`` and the run's ``beta`` are arms of the 2x2 already);
* the **paper's algorithm** (:data:`PAPER_ARM`): ``exploit_score="paper"``, ``beta = 1``,
  least-legible exploration (Algorithm 1, at the run's ``tau``).

Every arm names the same three options (:data:`ARM_OPTIONS`), so two arms' configs differ exactly
where their variants do. The arms differ only in options of the action choice, which the tabular
agent holds per run, so one training holds them all (:func:`~legiq_torch.deep.training.train`'s
``arms``), every arm with the same member streams (common random numbers).

Examples:
    >>> [arm.label for arm in factorial_arms(1.0)]
    ['greedy, uniform', 'greedy, least-legible', 'shaped, uniform', 'shaped, least-legible']
    >>> factorial_arms(1.0)[2].variant
    {'exploit_score': 'policy', 'legibility_weight': 1.0, 'explore_rule': 'uniform'}
    >>> [arm.label for arm in run_arms(1.0, (0.0, 1.0, 3.0))][4:]
    ['policy, beta=3, least-legible', 'paper, beta=1, least-legible']
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from legiq_torch.core.config import LearnerConfig

# The options an arm sets (the rest of its config is the run's).
ARM_OPTIONS = ("exploit_score", "legibility_weight", "explore_rule")
EXPLORATIONS = ("uniform", "least_legible")  # the 2x2's exploration factor (explore_rule), control first
EXPLOITATIONS = ("greedy", "shaped")  # the 2x2's exploitation factor, control first
_SHOWN = {"uniform": "uniform", "least_legible": "least-legible"}


@dataclass(frozen=True)
class Arm:
    """One arm: the exploit score, its weight ``beta`` and the explore step of legible DQN."""

    exploit_score: str  # "policy" or "paper"
    legibility_weight: float  # beta
    explore_rule: str  # "uniform" or "least_legible"
    exploitation: str = ""  # the 2x2's level ("greedy" or "shaped"); "" for an arm outside the 2x2

    @property
    def variant(self) -> dict:
        """What the arm changes in the run's config (every arm names the same options)."""
        return {"exploit_score": self.exploit_score, "legibility_weight": float(self.legibility_weight),
                "explore_rule": self.explore_rule}

    @property
    def label(self) -> str:
        """The arm as the report names it."""
        if self.exploitation:
            return f"{self.exploitation}, {_SHOWN[self.explore_rule]}"
        return f"{self.exploit_score}, beta={self.legibility_weight:g}, {_SHOWN[self.explore_rule]}"

    def config(self, base: LearnerConfig) -> LearnerConfig:
        """``base`` with the arm's options."""
        return base.replace(**self.variant)


PAPER_ARM = Arm("paper", 1.0, "least_legible")


def factorial_arms(beta: float) -> list[Arm]:
    """The 2x2 of exploitation (greedy: the policy score at ``beta = 0``; shaped: at ``beta``) x
    exploration (uniform, least-legible), in that order."""
    if not beta > 0:
        raise ValueError(f"legibility_weight: the shaped arm's beta must differ from the greedy arm's 0, got {beta}")
    return [Arm("policy", weight, explore, level) for level, weight in (("greedy", 0.0), ("shaped", beta))
            for explore in EXPLORATIONS]


def pareto_arms(weights: Sequence[float]) -> list[Arm]:
    """The policy score with least-legible exploration at each ``beta`` of ``weights``."""
    return [Arm("policy", float(weight), "least_legible") for weight in weights]


def run_arms(beta: float, weights: Sequence[float], paper: bool = True) -> list[Arm]:
    """Every arm of a run, each once: the 2x2 at ``beta``, the Pareto sweep's ``weights`` not in
    it, and the paper's algorithm (``paper``)."""
    arms = factorial_arms(beta)
    seen = [arm.variant for arm in arms]
    for arm in pareto_arms(weights) + ([PAPER_ARM] if paper else []):
        if arm.variant not in seen:
            arms.append(arm)
            seen.append(arm.variant)
    return arms


def arm_of(variant: dict, beta: float) -> Arm:
    """The arm of a cell's ``variant`` in a run whose shaped beta is ``beta`` (its 2x2 level where it
    is in the 2x2)."""
    exploit, weight, explore = (variant[name] for name in ARM_OPTIONS)
    level = {0.0: "greedy", float(beta): "shaped"}.get(float(weight), "") if exploit == "policy" else ""
    return Arm(exploit, float(weight), explore, level)
