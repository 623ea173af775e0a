"""What the paper's experiment runs (docs/algorithms.md section 4): its spec, configurations and batched loops.

The design (:func:`_configurations`): at every size, each algorithm runs

* the paper's configuration, ``runs`` runs per task (and ``replicates`` more
  sets of runs on disjoint streams, for verdict stability);
* the 2x2 control: each algorithm at the other algorithm's decay, same seeds;
* ``normalize=True`` for the modified (and at the largest size every specification
  option switched, the ablation);
* a decay sweep (:data:`DECAY_SWEEP`, ``sweep_runs`` runs per task and rate).

Configurations of one algorithm and size that differ only in shaping options
and decay share a batched learner (per-run shaping options and decay rates),
so the experiment is a few batched loops per size (:func:`experiment_jobs`). Run
``r`` of a task draws its decisions from the stream ``(seed, run_id(task, size, r))``
(:mod:`~legiq_torch.experiment.run_ids`)
in every configuration of both algorithms: the same seeds for the same run index.

Examples:
    >>> spec = ExperimentSpec(runs=4, tasks=("classic",), sizes=(3,), controls=False, workers=1)
    >>> for size, batch in experiment_jobs(spec):  # the ablation at the largest size; distances alone
    ...     print(size, batch[0].config.algorithm, [dict(c.variant) for c in batch])
    3 modified [{}, {'normalize': True}, {'q_squash': 'paper'}, {'unknown_score': 'prior_times_q'}, {'min_goals': 1}]
    3 modified [{'distances': 'relaxed'}]
    3 original [{}]
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from legiq_torch.backends.selection import select_backend
from legiq_torch.core.config import ALGORITHMS, LearnerConfig, paper_config
from legiq_torch.core.options import ablation_alternatives, check_integer
from legiq_torch.core.stream_words import run_key
from legiq_torch.core.layout_files import PAPER_SIZES, PAPER_TASKS
from legiq_torch.core.tasks import layout_task
from legiq_torch.experiment.local_engine import ENGINES
from legiq_torch.experiment.ray_engine import check_address, require_ray
from legiq_torch.experiment.run_ids import check_run_ids

# Each specification option's alternative to the default, for the ablation at
# the largest size; ``normalize=True`` also runs at every size (a control).
ABLATIONS = ablation_alternatives()
# The decay sweep of both algorithms at every size (fewer runs per rate).
DECAY_SWEEP = (0.0, 0.005, 0.01, 0.025, 0.05, 0.1)


@dataclass(frozen=True)
class ExperimentSpec:
    """What to run; the defaults are the paper's whole experiment and its controls."""

    runs: int = 150  # learning runs (learning periods) per task, size and algorithm
    tasks: tuple[str, ...] = PAPER_TASKS  # task names, layouts legiq_torch/core/layouts/{task}_{size}.txt
    sizes: tuple[int, ...] = PAPER_SIZES  # grid sizes
    seed: int = 0  # experiment seed
    device: str = "cpu"  # torch device of the learners
    options: dict = field(default_factory=dict)  # LearnerConfig overrides for both algorithms (specification options)
    ablation: bool = True  # also run the option ablation at the largest size
    workers: int = 0  # worker processes for the batched loops; 0: one per CPU core (at most 4), 1 for compiled loops
    controls: bool = True  # the 2x2 algorithm x decay design, normalize=True at every size, the decay sweep
    sweep_runs: int = 30  # runs per task of each decay-sweep rate (0: no sweep)
    replicates: int = 0  # extra replicates of the paper's cells on disjoint runs (verdict stability)
    backend: str = "auto"  # the learners' loop: "torch", "compiled" (numba, CPU), "cuda" (numba, GPU) or "auto"
    engine: str = "local"  # where the batched loops run: "local" (worker processes) or "ray" (Ray tasks)
    ray_address: str | None = None  # the Ray cluster of engine="ray": None, "auto", "host:6379" or "ray://host:10001"

    def __post_init__(self) -> None:
        check_integer("runs", self.runs, minimum=1)
        if isinstance(self.tasks, str) or isinstance(self.sizes, int):
            raise ValueError(f"tasks, sizes: expected sequences such as ('classic',) and (3,), got {self.tasks!r}, "
                             f"{self.sizes!r}")
        if not self.tasks or not self.sizes:
            raise ValueError("tasks, sizes: expected at least one of each")
        for name, values in (("tasks", self.tasks), ("sizes", self.sizes)):
            twice = sorted({str(v) for v in values if list(values).count(v) > 1})
            if twice:
                raise ValueError(f"{name}: expected each once, got {', '.join(twice)} more than once")
        for size in self.sizes:
            check_integer("sizes", size, minimum=1)
        for name, value in (("workers", self.workers), ("sweep_runs", self.sweep_runs),
                            ("replicates", self.replicates)):
            check_integer(name, value, minimum=0)
        check_run_ids(self.tasks, self.sizes, (self.replicates + 1) * self.runs, "runs x (1 + replicates)")
        check_run_ids(self.tasks, self.sizes, self.sweep_runs, "sweep_runs")
        for size in self.sizes:
            goals = {name: layout_task(name, size).num_goals for name in self.tasks}  # LayoutError: a missing layout
            if len(set(goals.values())) > 1:
                raise ValueError(f"tasks: the tasks of one experiment share a batch at each size, so they need the "
                                 f"same number of goals, got {goals} at size {size}")
        LearnerConfig(**self.options)  # raises ValueError naming a bad option
        run_key(self.seed, 0)  # raises ValueError for a seed outside [0, 2**32)
        select_backend(self.backend, self.device)  # raises ValueError naming a bad backend or device
        if self.engine not in ENGINES:
            raise ValueError(f"engine: expected one of {', '.join(map(repr, ENGINES))}, got {self.engine!r}")
        if self.engine == "ray":
            require_ray()  # raises ValueError naming the extra to install
            check_address(self.ray_address)
            if self.workers:
                raise ValueError(f"workers: the ray engine runs as many loops at once as the cluster has CPUs; "
                                 f"expected 0 with engine='ray', got {self.workers}")
        elif self.ray_address is not None:
            raise ValueError(f"ray_address: only engine='ray' connects to a cluster, got {self.ray_address!r} "
                             f"with engine={self.engine!r}")

    def config(self, algorithm: str, size: int, **extra) -> LearnerConfig:
        return paper_config(algorithm, size, **{**self.options, **extra})


@dataclass(frozen=True)
class Configuration:
    """One configuration of a batched loop: its config, what it switches from the
    paper's (``variant``, option -> value), and which runs of each task it holds
    (``first_run`` .. ``first_run + runs - 1``: the same seeds in every configuration)."""

    config: LearnerConfig
    variant: tuple = ()  # ((option, value), ...)
    runs: int = 1
    role: str = "main"
    first_run: int = 0


Job = tuple  # (size, [Configuration, ...]): one batched loop, a picklable work item


def _configurations(spec: ExperimentSpec, size: int, algorithm: str) -> list[Configuration]:
    """Every configuration of ``algorithm`` at ``size``: the paper's, its
    replicates, the controls (the other algorithm's decay; ``normalize=True``
    for the modified), the ablation at the largest size, and the decay sweep."""
    own = spec.config(algorithm, size)
    out = [Configuration(own, runs=spec.runs)]
    out += [Configuration(own, (("replicate", k),), spec.runs, "replicate", k * spec.runs)
            for k in range(1, spec.replicates + 1)]
    other = spec.config("original" if algorithm == "modified" else "modified", size).decay
    rates = {own.decay}
    if spec.controls and other != own.decay:
        out.append(Configuration(spec.config(algorithm, size, decay=other), (("decay", other),), spec.runs, "variant"))
        rates.add(other)
    if algorithm == "modified":
        switched = ABLATIONS if spec.ablation and size == max(spec.sizes) else \
            (("normalize", True),) if spec.controls else ()
        for option, value in switched:
            if spec.options.get(option, getattr(LearnerConfig, option)) != value:
                out.append(Configuration(spec.config(algorithm, size, **{option: value}), ((option, value),),
                                         spec.runs, "variant"))
    if spec.controls and spec.sweep_runs:
        out += [Configuration(spec.config(algorithm, size, decay=d), (("decay", d),), spec.sweep_runs, "sweep")
                for d in DECAY_SWEEP if d not in rates]
    return out


# Runs (over all tasks) per batched loop: a larger batch costs less per run
# (an N = 9 loop is bound by its ~20k sequential steps), but the loops must
# also spread evenly over the workers and a batch's step records must fit in
# memory (about 3 GB per worker at 1600 runs of N = 9).
MAX_BATCH_RUNS = 1600


def experiment_jobs(spec: ExperimentSpec) -> list[Job]:
    """Every batched loop of the experiment, costliest first.

    Configurations of one algorithm and size that differ only in shaping
    options and decay share batches of at most :data:`MAX_BATCH_RUNS` runs
    (first fit, so the small sweep configurations fill the batches' room);
    ``distances`` changes the learner's updates and gets a loop of its own.
    """
    jobs = []
    for size in spec.sizes:
        for algorithm in ALGORITHMS:
            batches: list[list[Configuration]] = []
            for c in _configurations(spec, size, algorithm):
                if dict(c.variant).get("distances") is not None:
                    jobs.append((size, [c]))
                    continue
                room = [b for b in batches if (sum(x.runs for x in b) + c.runs) * len(spec.tasks) <= MAX_BATCH_RUNS]
                (room[0] if room else batches.append([]) or batches[-1]).append(c)
            jobs += [(size, batch) for batch in batches]
    # Longest first keeps the workers busy to the end: steps grow with the size,
    # cost with the batch, and the modified algorithm is the slower.
    return sorted(jobs, key=lambda job: (-job[0], job[1][0].config.algorithm != "modified",
                                         -sum(c.runs for c in job[1])))


# The spec's fields that say where the loops run, not what they compute.
WHERE_IT_RAN = ("workers", "engine", "ray_address")


def checkpoint_spec(spec: ExperimentSpec) -> dict:
    """What identifies the experiment's work: the spec (but where it runs: workers, engine) and the layouts read."""
    document = {**asdict(spec), "tasks": list(spec.tasks), "sizes": list(spec.sizes)}
    for name in WHERE_IT_RAN:
        del document[name]
    document["layouts"] = [repr(layout_task(name, size)) for name in spec.tasks for size in spec.sizes]
    return document
