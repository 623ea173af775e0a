"""The settings of one oracle run: :class:`ReferenceConfig`.

Its defaults are :class:`~legiq_torch.core.config.LearnerConfig`'s and its
checks are that config's (built on the options registry
:mod:`legiq_torch.core.options`), so an option's allowed values, a default or
a range reach the oracle by themselves; every check raises a one-line
``ValueError`` that starts with the field's name. Both core modules import the
standard library only (no torch).

Examples:
    >>> ReferenceConfig("modified", episodes=5, max_steps=25).q_squash
    'logistic'
    >>> ReferenceConfig("modified", episodes=0, max_steps=25)
    Traceback (most recent call last):
    ...
    ValueError: episodes: expected an integer >= 1, got 0
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields
from typing import Any

from legiq_torch.core.config import LearnerConfig

_LEARNER = LearnerConfig()  # the learners' defaults
# Each field's annotation -> the plain type its value is converted to once checked.
_PLAIN = {"str": str, "int": int, "float": float, "bool": bool}


@dataclass(frozen=True)
class ReferenceConfig:
    """The settings of one reference run, validated and converted to plain values on construction.

    Any object with these attribute names may be passed to
    :func:`~legiq_torch.testing.oracle.run_reference` instead (see
    :meth:`read`); missing optional attributes take the defaults below.
    """

    algorithm: str  # "original" (Q-learning baseline) or "modified" (legibility shaping).
    episodes: int  # Number of episodes of the run, >= 1.
    max_steps: int  # Step limit of an episode (truncation), >= 1.
    alpha: float = _LEARNER.alpha  # Learning rate, in (0, 1].
    gamma: float = _LEARNER.gamma  # Discount factor, in [0, 1].
    epsilon_start: float = _LEARNER.epsilon_start  # Exploration rate of episode 0, in [0, 1].
    decay: float = _LEARNER.decay  # Exponential decay of epsilon per episode, >= 0.
    distances: str = _LEARNER.distances  # "paper" (backward + forward propagation) or "relaxed" (also shortest-path relaxation).
    normalize: bool = _LEARNER.normalize  # Divide the legibility by its sum over the known goals (Dragan et al.).
    q_squash: str = _LEARNER.q_squash  # "logistic" 1/(1+exp(-q)) or "paper" 1/(1+exp(q)).
    unknown_score: str = _LEARNER.unknown_score  # Score of an action without a legibility: "prior" P or "prior_times_q" P*squash(Q).
    min_goals: int = _LEARNER.min_goals  # Known goals needed before exploitation is legibility-shaped, >= 1.
    # Score of a move s -> x: "paper" L(x, E); "progress" softmax_g(D[g, s] - D[g, x])[E];
    # "posterior_ratio" P(E | S' -> x) / P(E | S' -> s) with P(g | S' -> y) = softmax_g(D[g, S'] - D[g, y]).
    legibility_score: str = _LEARNER.legibility_score
    legibility_weight: float = _LEARNER.legibility_weight  # beta, the weight of log L in the exploit score, >= 0.
    q_temperature: float = _LEARNER.q_temperature  # tau, the temperature of Q in the exploit score, > 0.
    # The exploit score: "paper" beta * log L + log squash(Q / tau), "policy" log_softmax(Q / tau) + beta * log L.
    exploit_score: str = _LEARNER.exploit_score
    explore_rule: str = _LEARNER.explore_rule  # "least_legible", or "uniform" (a uniformly random action).

    @classmethod
    def read(cls, config: Any) -> "ReferenceConfig":
        """The settings of ``config``, a :class:`ReferenceConfig` or any object with its attribute names.

        A learner's setting that the oracle has no rule for must hold the value the oracle
        runs, its default, else a one-line ``ValueError``; ``dtype`` is read as float64 (the
        oracle's arithmetic), whatever it says.

        Examples:
            >>> ReferenceConfig.read(LearnerConfig(legibility_weight=2.0, dtype="float32")).legibility_weight
            2.0
        """
        if isinstance(config, cls):
            return config
        own = {spec.name for spec in fields(cls)}
        for spec in fields(LearnerConfig):
            value = getattr(config, spec.name, None)
            if spec.name not in own and spec.name != "dtype" and value is not None \
                    and value != getattr(_LEARNER, spec.name):
                raise ValueError(f"{spec.name}: the oracle runs only {getattr(_LEARNER, spec.name)!r}, got {value!r}")
        values = {}
        for spec in fields(cls):
            if hasattr(config, spec.name):
                values[spec.name] = getattr(config, spec.name)
            elif spec.default is MISSING:
                raise ValueError(f"config.{spec.name} is missing: expected an attribute {spec.name!r}")
        return cls(**values)

    def __post_init__(self) -> None:
        values = {spec.name: getattr(self, spec.name) for spec in fields(self)}
        LearnerConfig(**values)  # the learners' checks: a one-line ValueError naming the field
        for spec in fields(self):
            object.__setattr__(self, spec.name, _PLAIN[spec.type](values[spec.name]))
