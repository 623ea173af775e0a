"""What ``legiq scaling`` runs: :class:`ScalingArgs`, checked without torch.

The command (:mod:`legiq_torch.cli.scaling_command`) has one flag per field; every check here is
made before torch loads, so a bad flag answers in a fraction of a second. The checks that need
the layouts read and the loops planned (the tasks' goal counts, each loop's memory) are
:func:`legiq_torch.study.scaling_run.check_plan`'s, before any work too.

Examples:
    >>> ScalingArgs(quick=True).resolved().sizes
    (3, 5, 9)
    >>> ScalingArgs(sizes=(3, 5), runs=(4, 1))
    Traceback (most recent call last):
    ValueError: runs: expected integers >= 2 (an interval needs two runs), got 1
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from legiq_torch.core.layout_files import PAPER_SIZES, PAPER_TASKS, layout_path
from legiq_torch.core.options import check_integer, option
from legiq_torch.core.stream_words import run_key
from legiq_torch.experiment.local_engine import ENGINES
from legiq_torch.experiment.ray_engine import check_address, require_ray
from legiq_torch.experiment.run_ids import check_run_ids

SCALING_SIZES = (3, 5, 9, 15, 25, 51)
# The goals section: the classic layout (G = 2) and the generated layouts with G = 3, 4 and 6
# goals of both families (legiq_torch.core.goal_layouts), at N = 9.
GOALS_SIZE = 9
GOAL_TASKS = ("classic",) + tuple(f"{family}{g}goals" for g in (3, 4, 6) for family in ("edge", "ring"))


@dataclass(frozen=True)
class ScalingArgs:
    """What the scaling study and the reading search run."""

    sizes: tuple[int, ...] = SCALING_SIZES  # grid sides N of the study (layouts legiq_torch/core/layouts/{task}_{N}.txt)
    runs: tuple[int, ...] = (100, 100, 100, 40, 20, 10)  # runs per task, algorithm and schedule, one per size
    tasks: tuple[str, ...] = PAPER_TASKS  # the tasks of both the study and the search
    reading_sizes: tuple[int, ...] = PAPER_SIZES  # the sizes the reading search runs (the paper's figures')
    readings: int = 0  # readings scored: 0 every reading; k the defaults' and the next k - 1 (study.readings)
    reading_runs: int = 150  # runs per task of each configuration in each seed set (selection, held out)
    noise_resamples: int = 200  # bootstrap resamplings of the defaults' reading: the distance's noise floor
    goal_tasks: tuple[str, ...] = GOAL_TASKS  # layouts legiq_torch/core/layouts/{task}_9.txt of the goals section (empty: none)
    goal_runs: int = 100  # runs per layout and algorithm of the goals section
    direction_scores: tuple[str, ...] = ("progress", "posterior_ratio")  # legibility_score values against the paper's
    direction_sizes: tuple[int, ...] = (9, 15)  # classic sizes of the direction section (runs: the study's)
    seed: int = 0  # the learners' streams and the noise floor's resamplings
    engine: str = "local"  # where the batched loops run: "local" (this process) or "ray" (Ray tasks)
    ray_address: str = ""  # with engine "ray": the cluster ("auto", HEAD:6379, ray://HEAD:10001); "": Ray's default
    out: str = "reports"  # folder of scaling.json, SCALING.md and figures/scaling_*.png
    quick: bool = False  # the smoke run: sizes 3 5 9 at 4 runs, 4 readings at 3 and 5, 4 runs a seed set (seconds)
    progress: bool = True  # progress bars over the loops and the readings

    def resolved(self) -> "ScalingArgs":
        """The arguments as run (``quick`` replaces the sizes, runs and readings)."""
        if self.quick:
            return replace(self, sizes=(3, 5, 9), runs=(4, 4, 4), reading_sizes=(3, 5), readings=4, reading_runs=4,
                           noise_resamples=20, goal_runs=4, direction_sizes=(5,))
        return self

    def __post_init__(self) -> None:
        if len(self.runs) != len(self.sizes):
            raise ValueError(f"runs: expected one count per size ({len(self.sizes)}), got {len(self.runs)}")
        check_integer("readings", self.readings, minimum=0)
        for name in ("reading_runs", "noise_resamples"):
            check_integer(name, getattr(self, name), minimum=2)
        for count in (*self.runs, self.goal_runs):
            if check_integer("runs", count, minimum=1) < 2:
                raise ValueError(f"runs: expected integers >= 2 (an interval needs two runs), got {count}")
        for size in (*self.sizes, *self.reading_sizes):
            check_integer("sizes", size, minimum=2)
        if self.direction_scores and not set(self.direction_sizes) <= set(self.sizes):
            raise ValueError(f"direction_sizes: expected sizes of the study ({self.sizes}), got {self.direction_sizes}")
        for score in self.direction_scores:
            option("legibility_score").check(score)
        self._check_where()
        for tasks, sizes, runs, what in self._parts():
            for name in tasks:
                for size in sizes:
                    layout_path(name, size)  # raises naming a missing layout
            check_run_ids(tasks, sizes, runs, what)

    def _check_where(self) -> None:
        run_key(self.seed, 0)  # raises for a seed outside [0, 2**32)
        if self.engine not in ENGINES:
            raise ValueError(f"engine: expected one of {', '.join(map(repr, ENGINES))}, got {self.engine!r}")
        if self.engine == "ray":
            require_ray()
            check_address(self.ray_address or None)

    def _parts(self) -> list[tuple[tuple[str, ...], tuple[int, ...], int, str]]:
        """Each part's tasks, sizes and most runs per task, and the field naming the runs."""
        parts = [(self.tasks, self.sizes, max(self.runs), "runs"), (self.tasks, self.reading_sizes,
                                                                   2 * self.reading_runs, "reading_runs x 2 (its two seed sets)")]
        parts += [(self.goal_tasks, (GOALS_SIZE,), self.goal_runs, "goal_runs")] if self.goal_tasks else []
        return parts
