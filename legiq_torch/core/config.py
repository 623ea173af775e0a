"""The learners' configuration: the paper's hyperparameters and the specification's options.

The options and their allowed values come from the registry
:mod:`legiq_torch.core.options`; the rules each one selects are in
``docs/algorithms.md`` (sections 2 and 3) and the readings behind the
defaults in ``docs/readings.md``.

Examples:
    >>> cfg = paper_config("modified", size=9)
    >>> cfg.episodes, cfg.max_steps, cfg.decay
    (200, 100, 0.01)
    >>> LearnerConfig(decay=float("inf"))
    Traceback (most recent call last):
    ...
    ValueError: decay: expected a finite number >= 0, got inf
    >>> LearnerConfig(legibility_weight=-1)
    Traceback (most recent call last):
    ...
    ValueError: legibility_weight: expected a finite number >= 0, got -1
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from legiq_torch.core.options import (
    OPTIONS,
    SHAPING_OPTIONS,
    check_integer,
    check_options,
    check_real,
    option,
    option_record,
)

ALGORITHMS = option("algorithm").choices
# The allowed values of each choice option, by field name.
CHOICES = {o.name: o.choices for o in OPTIONS if o.choices and not o.is_bool}
# The learning loops of TabularLearner.run: "auto" picks "compiled" on the CPU when numba
# imports and "cuda" on a CUDA device when numba's CUDA target finds the GPU.
BACKENDS = ("auto", "torch", "compiled", "cuda")
# The paper's table (section V.D): episodes, step limit, decay of each algorithm.
PAPER_SCHEDULE = {
    3: dict(episodes=50, max_steps=25, original=0.025, modified=0.05),
    5: dict(episodes=100, max_steps=50, original=0.05, modified=0.05),
    9: dict(episodes=200, max_steps=100, original=0.0, modified=0.01),
}


@dataclass(frozen=True)
class LearnerConfig:
    """Everything that defines a learning run besides the task and the seed."""

    algorithm: str = option("algorithm").default
    episodes: int = 200  # episodes per learning run
    max_steps: int = 100  # step limit of an episode (truncation)
    alpha: float = 0.7  # learning rate, in (0, 1]
    gamma: float = 0.85  # discount factor, in [0, 1]
    epsilon_start: float = 0.7  # exploration rate of episode 0, in [0, 1]
    decay: float = 0.0  # epsilon_e = epsilon_start * exp(-decay * e), decay >= 0
    # The options (allowed values and meaning in legiq_torch.core.options.OPTIONS).
    distances: str = option("distances").default
    normalize: bool = option("normalize").default
    q_squash: str = option("q_squash").default
    unknown_score: str = option("unknown_score").default
    min_goals: int = option("min_goals").default
    legibility_score: str = option("legibility_score").default
    dtype: str = option("dtype").default
    # beta and tau of the exploit score (legiq_torch.core.scores.exploit_scores); beta = tau = 1 is Algorithm 1.
    legibility_weight: float = option("legibility_weight").default
    q_temperature: float = option("q_temperature").default
    # The exploit score ("paper" beta * log L + log squash(Q / tau), "policy" log softmax(Q / tau) + beta * log L)
    # and the modified algorithm's explore step ("least_legible", or "uniform" as the original's).
    exploit_score: str = option("exploit_score").default
    explore_rule: str = option("explore_rule").default

    def __post_init__(self) -> None:
        check_options(self)
        check_integer("episodes", self.episodes, minimum=1)
        check_integer("max_steps", self.max_steps, minimum=1)
        check_real("alpha", self.alpha, 0.0, 1.0, low_open=True)
        check_real("gamma", self.gamma, 0.0, 1.0)
        check_real("epsilon_start", self.epsilon_start, 0.0, 1.0)
        check_real("decay", self.decay, 0.0)

    def options(self) -> dict:
        """The specification options of this config (the ``options`` record of every result file)."""
        return option_record(self)

    def shaping(self) -> dict:
        """The options that shape the action choice, as keyword arguments of
        :class:`legiq_torch.core.scores.ShapingOptions`.

        Examples:
            >>> LearnerConfig(min_goals=1).shaping()
            {'normalize': False, 'q_squash': 'logistic', 'unknown_score': 'prior', 'min_goals': 1, \
'legibility_score': 'paper', 'legibility_weight': 1.0, 'q_temperature': 1.0, 'exploit_score': 'paper', \
'explore_rule': 'least_legible'}
        """
        return {name: getattr(self, name) for name in SHAPING_OPTIONS}

    def to_dict(self) -> dict:
        return asdict(self)

    def replace(self, **changes) -> "LearnerConfig":
        return replace(self, **changes)


def paper_config(algorithm: str, size: int, **overrides) -> LearnerConfig:
    """The paper's configuration of ``algorithm`` at grid ``size`` (3, 5 or 9).

    Larger sizes, outside the paper, scale its size-9 schedule: episodes
    ``200 * size / 9`` rounded up and a step limit of ``100 * size / 9``,
    with the size-9 decays. ``overrides`` replace any field.
    """
    option("algorithm").check(algorithm)
    check_integer("size", size, minimum=2)
    if size in PAPER_SCHEDULE:
        row = PAPER_SCHEDULE[size]
        base = dict(episodes=row["episodes"], max_steps=row["max_steps"], decay=row[algorithm])
    else:
        row = PAPER_SCHEDULE[9]
        base = dict(episodes=-(-200 * size // 9), max_steps=-(-100 * size // 9), decay=row[algorithm])
    return LearnerConfig(algorithm=algorithm, **{**base, **overrides})
