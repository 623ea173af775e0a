"""The results document (``results.json``): its typed schema, written by
:mod:`legiq_torch.experiment.run` and read by the report and the figures.

A document holds **cells** (one configuration of one task and size: per-run
values and their summaries) and **comparisons** (two cells, metric by
metric). A cell's per-run ``values`` and additive ``sums`` are what a loop
produces; everything in ``metrics``, ``survival``, ``curves``, ``grid`` and
``policy`` is computed from them by :func:`legiq_torch.results.result_cells.summarize_cell`,
so cells of run chunks merge (:func:`legiq_torch.results.result_cells.merge_cells`).

Cell ids read ``"{task} {size} {algorithm}"`` and, for a variant, the switched
options after it, e.g. ``"classic 9 modified decay=0.0"``.

Examples:
    >>> cell_id("classic", 9, "modified", {"decay": 0.0})
    'classic 9 modified decay=0.0'
    >>> SCHEMA
    2
"""

from __future__ import annotations

from typing import TypedDict

SCHEMA = 2
ROLES = ("main", "variant", "sweep", "replicate")


class Summary(TypedDict):
    """Of one metric over runs (:func:`legiq_torch.results.statistics.summarize` without values)."""

    mean: float
    ci95: list[float]
    n: int  # runs with a value
    median: float
    iqr: list[float]


class Comparison(TypedDict):
    """``a - b`` of one metric (:func:`legiq_torch.results.statistics.welch` or ``paired``)."""

    difference: float
    ci95: list[float]
    p: float
    excludes_zero: bool
    relative: float  # mean(a) / mean(b) - 1, delta-method interval
    relative_ci95: list[float]
    n: list[int]
    test: str  # "welch" | "paired"


class Survival(TypedDict):
    """Kaplan-Meier of the episode by which all goals were found (:func:`legiq_torch.results.statistics.survival`)."""

    times: list[float]
    survival: list[float]
    lower: list[float]
    upper: list[float]
    median: float
    median_ci95: list[float]
    restricted_mean: float
    censored_fraction: float


class Cell(TypedDict, total=False):
    """One cell of the document: a configuration of one task, size and algorithm (a variant's switched
    options in ``variant``), its per-run ``values`` and additive ``sums`` and the summaries computed from them."""

    id: str
    task: str
    size: int
    algorithm: str  # "original" | "modified"
    variant: dict  # option -> value switched from the paper's configuration ({} for the paper's own)
    role: str  # one of ROLES
    runs: int
    first_run: int  # run indices first_run .. first_run + runs - 1 (replicates use disjoint ones)
    episodes: int
    max_steps: int
    decay: float
    options: dict
    config: dict
    values: dict[str, list]  # per-run values: "{reading}/{metric}", episode_all_goals_found, censored, ...
    sums: dict[str, list]  # additive over runs: episode_return[_sq], episode_steps[_sq], visits_*, q
    metrics: dict[str, Summary]
    survival: Survival
    curves: dict[str, dict[str, list[float]]]  # per episode: {"reward"|"steps": {"mean", "lo", "hi"}}
    grid: dict[str, list[float]]  # per cell: visits_{phase} per run, legibility_{phase} mean
    policy: dict  # {"value": [Gq][S], "greedy": [Gq][S]} of the runs' mean final Q
    trajectory: list[dict]  # first run: early and late episodes ending in a goal
    state_bytes_per_run: float
    agent_steps: int


class ComparisonSet(TypedDict):
    """Two cells compared metric by metric: ``a - b`` of each metric, by ``test``, and of the episode
    all goals were found (``survival``)."""

    id: str  # "{a} - {b}"
    a: str  # cell id
    b: str
    kind: str  # "main" | "matched decay" | "decay effect" | "variant" | "replicate"
    test: str
    metrics: dict[str, Comparison]
    survival: dict  # logrank_p, mannwhitney_p, median_difference


class Document(TypedDict):
    """The results document (``results.json``): the run's spec, versions, device and engine, its loops,
    its cells and comparisons, and the structural check of claim A."""

    schema: int
    wall_seconds: float
    versions: dict
    seed: int
    spec: dict
    device: str
    engine: str  # where the loops ran: "local" | "ray" (legiq_torch.experiment.local_engine.ENGINES)
    workers: int  # loops run at once
    loops: list[dict]  # size, algorithm, configurations (cell-id suffixes), runs, wall_seconds
    cells: list[Cell]
    comparisons: list[ComparisonSet]
    checks: dict  # the structural check of claim A (legiq_torch.experiment.claim_a_check)


def algorithm_label(algorithm: str, variant: dict | None = None) -> str:
    """The algorithm and its variant, as a cell id ends.

    Examples:
        >>> algorithm_label("legible_dqn", {"legibility_weight": 4.0})
        'legible_dqn legibility_weight=4.0'
    """
    return algorithm + "".join(f" {k}={v}" for k, v in (variant or {}).items())


def cell_id(task: str, size: int, algorithm: str, variant: dict | None = None) -> str:
    """The id of a cell (see the module docstring)."""
    return f"{task} {size} {algorithm_label(algorithm, variant)}"


def find_cell(results: Document, task: str, size: int, algorithm: str, variant: dict | None = None) -> Cell | None:
    """The cell of ``(task, size, algorithm, variant)``, ``None`` when not run."""
    wanted = cell_id(task, size, algorithm, variant)
    return next((c for c in results["cells"] if c["id"] == wanted), None)


def find_comparison(results: Document, a: str, b: str) -> ComparisonSet | None:
    """The comparison of cell ids ``a - b``, ``None`` when not made."""
    return next((c for c in results.get("comparisons", []) if c["a"] == a and c["b"] == b), None)


def main_comparison(results: Document, task: str, size: int) -> ComparisonSet | None:
    """The paper's comparison, modified - original, of ``(task, size)``."""
    return find_comparison(results, cell_id(task, size, "modified"), cell_id(task, size, "original"))


def tasks_and_sizes(results: Document) -> tuple[list[str], list[int]]:
    """The tasks and sizes of the main cells, in the spec's order."""
    main = [c for c in results["cells"] if c.get("role") == "main"]
    spec = results.get("spec", {})
    tasks = [t for t in spec.get("tasks", []) if any(c["task"] == t for c in main)]
    sizes = [s for s in spec.get("sizes", []) if any(c["size"] == s for c in main)]
    tasks += [t for t in dict.fromkeys(c["task"] for c in main) if t not in tasks]
    sizes += [s for s in dict.fromkeys(c["size"] for c in main) if s not in sizes]
    return tasks, sizes
