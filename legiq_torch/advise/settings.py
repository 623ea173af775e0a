"""What ``legiq advise`` runs, checked without torch: :class:`AdviseArgs`, the hyperparameters of the
Advise experiment (simulated teachers of consistency ``C`` and likelihood ``L`` on the paper's tasks),
and its arms.

The command (:mod:`legiq_torch.cli.advise_command`) and ``scripts/advise.py`` have one flag per field;
every check here is made before torch loads, so a bad flag answers in one line in a fraction of a second.

Examples:
    >>> [arm.label for arm in AdviseArgs(consistencies=(0.8,), likelihoods=(0.1, 1.0)).arms()]
    ['no feedback', 'C=0.8 L=0.1', 'C=0.8 L=1']
    >>> AdviseArgs(consistencies=(0.0,))
    Traceback (most recent call last):
    ValueError: consistencies: expected a finite number in (0, 1], got 0.0
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from legiq_torch.core.config import ALGORITHMS
from legiq_torch.core.layout_files import check_grids
from legiq_torch.core.options import check_integer, check_real


@dataclass(frozen=True)
class Arm:
    """One teacher of the sweep: its consistency ``C`` and likelihood ``L`` (``L = 0``: no feedback)."""

    consistency: float
    likelihood: float

    @property
    def label(self) -> str:
        return "no feedback" if self.likelihood == 0 else f"C={self.consistency:g} L={self.likelihood:g}"


@dataclass(frozen=True)
class AdviseArgs:
    """The Advise experiment's hyperparameters (the learners' schedules are the paper's, ``paper_config``)."""

    tasks: tuple[str, ...] = ("classic", "behind", "between")  # the paper's tasks
    sizes: tuple[int, ...] = (5, 9)  # grid sides N (episodes, step limit and decay of paper_config)
    algorithms: tuple[str, ...] = ("original", "modified")  # the learners shaped by the feedback
    consistencies: tuple[float, ...] = (0.55, 0.8, 1.0)  # C, the probability that a label is correct (the agent assumes the same)
    likelihoods: tuple[float, ...] = (0.01, 0.1, 1.0)  # L, the probability that the teacher labels a step
    runs: int = 30  # learning runs per task, size, algorithm and arm (95% intervals over them)
    seed: int = 0  # experiment seed, 0 <= seed < 2**32
    held_out_seed: int = 1  # the seed every cell is run again with, to check each difference on other runs (-1: none)
    out: str = "reports/advise"  # output folder of results.json and ADVISE.md
    quick: bool = False  # the smoke run: classic 3, 4 runs, C 0.8 and 1, L 1 (seconds)

    def __post_init__(self) -> None:
        check_grids(self.tasks, self.sizes)
        for name, values in (("algorithms", self.algorithms), ("consistencies", self.consistencies),
                             ("likelihoods", self.likelihoods)):
            if not values or len(set(values)) < len(values):
                raise ValueError(f"{name}: expected one or more, each once, got {', '.join(map(str, values)) or 'none'}")
        unknown = [a for a in self.algorithms if a not in ALGORITHMS]
        if unknown:
            raise ValueError(f"algorithms: expected some of {', '.join(ALGORITHMS)}, got {', '.join(unknown)}")
        for value in self.consistencies:
            check_real("consistencies", value, 0.0, 1.0, low_open=True)
        for value in self.likelihoods:
            check_real("likelihoods", value, 0.0, 1.0, low_open=True)
        check_integer("runs", self.runs, minimum=2)
        check_integer("seed", self.seed, minimum=0)
        if self.seed >= 1 << 32:
            raise ValueError(f"seed: expected an integer in [0, 2**32), got {self.seed}")
        check_integer("held_out_seed", self.held_out_seed, minimum=-1)
        if self.held_out_seed == self.seed or self.held_out_seed >= 1 << 32:
            raise ValueError(f"held_out_seed: expected -1 or an integer in [0, 2**32) other than seed {self.seed}, "
                             f"got {self.held_out_seed}")

    def resolved(self) -> "AdviseArgs":
        """The args with ``quick``'s overrides applied."""
        if not self.quick:
            return self
        return replace(self, tasks=("classic",), sizes=(3,), runs=4, consistencies=(0.8, 1.0), likelihoods=(1.0,))

    def arms(self) -> list[Arm]:
        """The arms: no feedback first, then every ``(C, L)`` of the sweep."""
        return [Arm(1.0, 0.0)] + [Arm(c, lk) for c in self.consistencies for lk in self.likelihoods]

    def to_dict(self) -> dict:
        return asdict(self)
