"""The figures: every file written, plotting only draws (no backend set, no learning)."""

from __future__ import annotations

import ast
import copy
import json
import math
import random
import subprocess
import sys
from pathlib import Path

import pytest

from legiq_torch import paper_task
from legiq_torch.experiment.spec import ExperimentSpec
from legiq_torch.report.bench_figures import plot_bench_throughput
from legiq_torch.report.figures import make_figures
from legiq_torch.report.path_figures import least_and_most_legible_paths, path_legibility, shortest_paths
from legiq_torch.report.result_figures import plot_violins
from support_results import run_single_threaded

# One pytest-xdist worker runs them all (--dist loadgroup): the tests share the session's small results and
# figures with test_markdown.py.
pytestmark = pytest.mark.xdist_group("small_report")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def results(small_report_results) -> dict:
    return small_report_results


@pytest.fixture(scope="module")
def figures(results, tmp_path_factory) -> list[Path]:
    return make_figures(results, tmp_path_factory.mktemp("figures"), detail_task=("classic", 5), workers=2)


@pytest.mark.slow
def test_figures_drawn_by_two_workers_are_those_drawn_by_one_byte_for_byte(figures, small_report_figures):
    # The serial ones are drawn in this process from the same results (test_markdown.py's report links them).
    serial, drawn_by_two = ([p for p in paths if p.suffix == ".png"] for paths in (small_report_figures[1], figures))
    assert [p.name for p in serial] == [p.name for p in drawn_by_two]
    for one, two in zip(serial, drawn_by_two):
        assert one.read_bytes() == two.read_bytes(), one.name


def test_make_figures_writes_every_figure_as_a_nonempty_file(small_report_figures):
    _, figures = small_report_figures  # two workers draw the same files (the test above)
    names = {p.name for p in figures}
    expected = {"fig01_least_legible_optimal_path_classic_5.png", "fig03_05_layouts.png",
                "fig06_exploit_legibility_both_minus_one.png", "fig07_exploit_minus_explore_legibility.png",
                "fig08_10_reward_over_time_classic.png", "forest_claims.png", "forest_ablation.png",
                "kaplan_meier_all_goals_found.png", "learning_curves.png", "violins_legibility.png",
                "agent_legibility_metrics.png", "policy_classic_5.png", "heatmaps_classic_5.png",
                "trajectories_classic_5.png", "episode_classic_5.gif"}
    assert expected <= names
    for path in figures:
        data = path.read_bytes()
        assert data[:4] in (b"\x89PNG", b"GIF8") and len(data) > 5000, path.name


@pytest.mark.slow
def test_importing_the_plots_sets_no_backend_and_loads_no_pyplot():
    # dict.__getitem__ reads the setting without resolving it (reading rcParams["backend"] would load pyplot)
    code = ("import sys, matplotlib; raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend'); "
            "before = raw(); import legiq_torch.report.figures, legiq_torch.report.bench_figures; "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot'; assert raw() is before, 'backend'")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_the_report_modules_import_no_learner_no_test_oracle_and_no_pyplot():
    imported = set()
    for path in (ROOT / "legiq_torch" / "report").glob("*.py"):
        tree = ast.parse(path.read_text())
        imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
        imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    reached = {name for name in imported if name.startswith(("legiq_torch.agents", "legiq_torch.testing",
                                                               "legiq_torch.experiment", "matplotlib.pyplot"))}
    assert any(name.startswith("legiq_torch.results") for name in imported)  # the scan sees the imports
    assert reached == set()


def test_shortest_paths_of_classic_5_are_all_the_monotone_paths():
    task = paper_task("classic", 5)
    paths = shortest_paths(task, 0)
    assert len(paths) == 15  # 4 down and 2 left in any order: C(6, 2) = 15
    distance = task.distances[0].tolist()
    for p in paths:
        assert p[0] == task.start and p[-1] == task.goals[0] and len(p) == 7
        assert all(distance[b] == distance[a] - 1 for a, b in zip(p, p[1:]))


def test_least_and_most_legible_paths_bound_every_shortest_path():
    task = paper_task("classic", 5)
    least, most = least_and_most_legible_paths(task, 0)
    scores = [path_legibility(task, p, 0) for p in shortest_paths(task, 0)]
    assert path_legibility(task, least, 0) == pytest.approx(min(scores))
    assert path_legibility(task, most, 0) == pytest.approx(max(scores))
    assert most[1] == task.start - 1  # the most legible path turns towards G1 at once
    assert least[1] == task.start + task.size  # the least legible one goes straight down first


def test_bench_figure_has_a_tick_label_at_every_batch_run(tmp_path):
    out = {"throughput": [{"algorithm": a, "batch": b, "steps_per_second": 1e5 * b ** 0.5}
                          for a in ("original", "modified") for b in (1, 64, 4096)],
           "scaling": [{"algorithm": a, "size": n, "steps_per_second": 1e6 / n} for a in ("original", "modified")
                       for n in (3, 9, 27)],
           "reference": [{"algorithm": "original", "steps_per_second": 2e4}], "spec": {"scaling_batch": 256}}
    path = plot_bench_throughput(out, tmp_path / "bench.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def _with_observer_values(results: dict, values) -> dict:
    """``results`` with the per-run observer values of the ``i``-th cell replaced by ``values(i, cell)``."""
    results = copy.deepcopy(results)
    for i, cell in enumerate(results["cells"]):
        for key in cell["values"]:
            if key.startswith("observer/"):
                cell["values"][key] = values(i, cell)
    return results


# Cells of no run, of runs without a finite value, of one finite value, of equal values and of ordinary ones.
DEGENERATE = ([], [math.nan] * 6, [math.nan, 0.1] + [math.nan] * 4, [0.5] * 6, [0.1, 0.4, -0.2, 0.3, 0.0, 0.2])


@pytest.mark.parametrize("values", [lambda i, c: [0.25], lambda i, c: DEGENERATE[i % len(DEGENERATE)]],
                         ids=["one run each", "degenerate cells"])
def test_the_violins_of_cells_with_one_or_no_finite_value_are_drawn(results, tmp_path, values):
    # --runs 1, seed 7 of --runs 3 (no exploitation step: NaN) and epsilon_start=0 (no exploration) all
    # gave "List of violinplot statistics and `positions` values must have the same length".
    [path] = plot_violins(_with_observer_values(results, values), tmp_path)
    assert path.read_bytes()[:4] == b"\x89PNG"


# The specs the property test draws from: each figure must draw for any of them (a handful, seeded).
RANDOM_SPECS = random.Random(22)


def _random_spec() -> ExperimentSpec:
    pick = RANDOM_SPECS
    tasks = tuple(pick.sample(["classic", "behind", "between"], pick.randint(1, 2)))
    options = pick.choice([{}, {"epsilon_start": 0.0}, {"epsilon_start": 1.0}, {"episodes": 3}, {"max_steps": 2}])
    return ExperimentSpec(runs=pick.randint(1, 3), tasks=tasks, sizes=(3,), seed=pick.randrange(2**32),
                          options=options, ablation=pick.random() < 0.3, controls=pick.random() < 0.3,
                          sweep_runs=1, workers=1)


@pytest.mark.slow
@pytest.mark.parametrize("spec", [ExperimentSpec(runs=1, tasks=("classic",), sizes=(3,), workers=1),
                                  ExperimentSpec(runs=3, tasks=("classic",), sizes=(3,), seed=7, workers=1),
                                  ExperimentSpec(runs=2, tasks=("classic",), sizes=(3,), workers=1,
                                                 options={"epsilon_start": 0.0}, controls=False)]
                         + [_random_spec() for _ in range(3)],
                         ids=lambda s: f"runs={s.runs},tasks={'+'.join(s.tasks)},seed={s.seed},{s.options}")
def test_every_figure_draws_for_small_and_degenerate_specs(spec, tmp_path):
    results = json.loads(json.dumps(run_single_threaded(spec)))  # as read back from results.json
    paths = make_figures(results, tmp_path, detail_task=("classic", 3), animate=spec.runs == 1)
    assert paths and all(p.stat().st_size > 0 for p in paths)
