"""The learners' configuration: the paper's hyperparameters and DESIGN.md's options.

Readings of DESIGN.md made here (see also the issue notes):

* ``distances="relaxed"`` makes ``D`` the exact shortest-path steps on the
  graph of transitions the agent has seen (``F``), as DESIGN.md states its
  intent: backward propagation (observed path lengths, upper bounds) and
  relaxation ``D[g,s] = min(D[g,s], 1 + min_a D[g, F[s,a]])`` to the fixed
  point. Forward propagation is not applied there: it assumes the reverse
  move ``s' -> s``, which the agent has not seen, and mixing it in would make
  the result neither the paper's table nor the seen graph's distances.
* With ``distances="paper"`` forward propagation runs as DESIGN.md writes it,
  into any cell, another goal's cell included (that goal ends the episode,
  so the value there is never a real path; it is what the paper's table holds).

Examples:
    >>> cfg = paper_config("modified", size=9)
    >>> cfg.episodes, cfg.max_steps, cfg.decay
    (200, 100, 0.01)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

ALGORITHMS = ("original", "modified")
CHOICES = {
    "algorithm": ALGORITHMS,
    "distances": ("paper", "relaxed"),
    "q_squash": ("logistic", "paper"),
    "unknown_score": ("prior", "prior_times_q"),
    "dtype": ("float32", "float64"),
}
# The learning loops of TabularLearner.run: "auto" picks "compiled" on the CPU when numba imports.
BACKENDS = ("auto", "torch", "compiled")
# The paper's table (section V.D): episodes, step limit, decay of each algorithm.
PAPER_SCHEDULE = {
    3: dict(episodes=50, max_steps=25, original=0.025, modified=0.05),
    5: dict(episodes=100, max_steps=50, original=0.05, modified=0.05),
    9: dict(episodes=200, max_steps=100, original=0.0, modified=0.01),
}


@dataclass(frozen=True)
class LearnerConfig:
    """Everything that defines a learning run besides the task and the seed."""

    algorithm: str = "modified"  # "original" (plain Q-learning) or "modified" (legibility shaping)
    episodes: int = 200  # episodes per learning run
    max_steps: int = 100  # step limit of an episode (truncation)
    alpha: float = 0.7  # learning rate, in (0, 1]
    gamma: float = 0.85  # discount factor, in [0, 1]
    epsilon_start: float = 0.7  # exploration rate of episode 0, in [0, 1]
    decay: float = 0.0  # epsilon_e = epsilon_start * exp(-decay * e), decay >= 0
    distances: str = "paper"  # "paper" propagation, or "relaxed": exact shortest paths on the seen graph F
    normalize: bool = False  # divide legibility by its sum over known goals (Dragan et al.)
    q_squash: str = "logistic"  # "logistic" 1/(1+e^-q), or the literal "paper" 1/(1+e^q) of Algorithm 1
    unknown_score: str = "prior"  # score of an action without legibility: "prior" P(E) or "prior_times_q"
    min_goals: int = 2  # known goals from which legibility shapes exploitation
    dtype: str = "float32"  # float type of the Q and optimal-steps tables

    def __post_init__(self) -> None:
        for name, allowed in CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"{name}: expected one of {', '.join(map(repr, allowed))}, got {value!r}")
        checks = [
            ("episodes", self.episodes >= 1, "an integer >= 1"),
            ("max_steps", self.max_steps >= 1, "an integer >= 1"),
            ("alpha", 0.0 < self.alpha <= 1.0, "a value in (0, 1]"),
            ("gamma", 0.0 <= self.gamma <= 1.0, "a value in [0, 1]"),
            ("epsilon_start", 0.0 <= self.epsilon_start <= 1.0, "a value in [0, 1]"),
            ("decay", self.decay >= 0.0, "a value >= 0"),
            ("min_goals", self.min_goals >= 1, "an integer >= 1"),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise ValueError(f"{name}: expected {expected}, got {getattr(self, name)!r}")
        if not isinstance(self.normalize, bool):
            raise ValueError(f"normalize: expected True or False, got {self.normalize!r}")

    def options(self) -> dict:
        """The DESIGN.md options of this config (recorded in every result file)."""
        return {k: getattr(self, k) for k in ("distances", "normalize", "q_squash", "unknown_score", "min_goals")}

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
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm: expected one of {', '.join(map(repr, ALGORITHMS))}, got {algorithm!r}")
    if size in PAPER_SCHEDULE:
        row = PAPER_SCHEDULE[size]
        base = dict(episodes=row["episodes"], max_steps=row["max_steps"], decay=row[algorithm])
    else:
        if size < 2:
            raise ValueError(f"size: expected a grid side >= 2, got {size}")
        row = PAPER_SCHEDULE[9]
        base = dict(episodes=-(-200 * size // 9), max_steps=-(-100 * size // 9), decay=row[algorithm])
    return LearnerConfig(algorithm=algorithm, **{**base, **overrides})
