"""The experiment's design (cells, controls, batches, comparisons), its results.json and the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.agents.learners import make_learner
from legiq_torch.core.config import paper_config
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.experiment.run import run_experiment, run_size, what_ran
from legiq_torch.experiment.spec import DECAY_SWEEP, Configuration, ExperimentSpec
from legiq_torch.results.result_cells import merge_cells
from legiq_torch.results.schema import SCHEMA, cell_id, find_cell, find_comparison
from legiq_torch.results.statistics import paired, welch
from support_results import run_single_threaded

ROOT = Path(__file__).resolve().parents[2]
SMALL = dict(runs=8, tasks=("classic", "between"), sizes=(3,), ablation=True, sweep_runs=4)
LEGIBILITY = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility", "mean_step_legibility",
              "exploit_legibility", "explore_legibility")


@pytest.fixture(scope="module")
def small_results():
    return run_single_threaded(ExperimentSpec(workers=1, **SMALL))


def _same(a, b) -> bool:
    """Equal, nan included (as JSON writes them)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _without_timings(results: dict) -> str:
    return json.dumps(what_ran(results), sort_keys=True)


def test_main_cells_carry_per_run_values_and_their_summaries(small_results):
    main = [c for c in small_results["cells"] if c["role"] == "main"]
    assert [c["id"] for c in main] == ["classic 3 original", "classic 3 modified", "between 3 original",
                                       "between 3 modified"]
    for cell in main:
        assert (cell["runs"], cell["episodes"], cell["max_steps"]) == (8, 50, 25)
        assert cell["decay"] == (0.025 if cell["algorithm"] == "original" else 0.05)
        assert set(cell["options"]) == {"distances", "normalize", "q_squash", "unknown_score", "min_goals",
                                        "legibility_score", "legibility_weight", "q_temperature", "exploit_score",
                                        "explore_rule"}
        for reading in ("observer", "target", "agent"):
            for metric in LEGIBILITY:
                assert len(cell["values"][f"{reading}/{metric}"]) == 8
        assert set(cell["metrics"]) == set(cell["values"]) - {"censored"}
        assert len(cell["curves"]["reward"]["mean"]) == 50 and len(cell["grid"]["visits_exploit"]) == 9
        assert cell["survival"]["restricted_mean"] == pytest.approx(np.mean(cell["values"]["episode_all_goals_found"]))
        assert cell["trajectory"] and cell["policy"]["greedy"]
        assert all(1 <= v <= 50 for v in cell["values"]["episode_all_goals_found"])  # from 1, censored at E
        assert all(0.0 <= v <= 1.0 for v in cell["values"]["observer/mean_step_legibility"])
    assert small_results["schema"] == SCHEMA and small_results["seed"] == 0
    assert set(small_results["versions"]) >= {"torch", "torchrl", "tensordict", "python", "legiq_torch"}
    assert small_results["checks"]["claim_a"]["matches_shortest_path_rule"] == 1.0


def test_main_comparisons_are_welch_and_variant_comparisons_paired(small_results):
    mod, orig = (find_cell(small_results, "classic", 3, a) for a in ("modified", "original"))
    main = find_comparison(small_results, mod["id"], orig["id"])
    assert main["kind"] == "main" and main["test"] == "welch"
    key = "observer/exploit_minus_explore_legibility"
    assert main["metrics"][key] == welch(mod["values"][key], orig["values"][key])
    assert main["survival"]["logrank_p"] >= 0.0
    variant = find_cell(small_results, "classic", 3, "modified", {"q_squash": "paper"})
    ablation = find_comparison(small_results, variant["id"], mod["id"])
    assert ablation["test"] == "paired" and ablation["metrics"][key] == paired(variant["values"][key], mod["values"][key])


def test_the_2x2_design_runs_each_algorithm_at_the_others_decay_with_the_same_runs(small_results):
    for task in ("classic", "between"):
        swapped_orig = find_cell(small_results, task, 3, "original", {"decay": 0.05})
        swapped_mod = find_cell(small_results, task, 3, "modified", {"decay": 0.025})
        assert swapped_orig["decay"] == 0.05 and swapped_mod["decay"] == 0.025
        assert swapped_orig["runs"] == swapped_mod["runs"] == 8 and swapped_orig["first_run"] == 0
        kinds = {c["kind"] for c in small_results["comparisons"] if c["a"].startswith(task)}
        assert {"main", "matched decay", "decay effect", "normalize", "variant"} <= kinds


def test_the_decay_sweep_covers_every_rate_for_both_algorithms(small_results):
    for algorithm in ("original", "modified"):
        own = find_cell(small_results, "classic", 3, algorithm)
        other = 0.05 if algorithm == "original" else 0.025
        for rate in DECAY_SWEEP:
            if rate in (own["decay"], other):
                continue
            cell = find_cell(small_results, "classic", 3, algorithm, {"decay": rate})
            assert cell["role"] == "sweep" and cell["runs"] == 4


def test_ablation_switches_each_option_once_per_task(small_results):
    switched = {(c["task"], *c["variant"]) for c in small_results["cells"]
                if c["role"] == "variant" and c["algorithm"] == "modified" and "decay" not in c["variant"]}
    options = {"distances", "normalize", "q_squash", "unknown_score", "min_goals"}
    assert switched == {(t, o) for t in ("classic", "between") for o in options}


def test_a_configuration_repeated_in_one_batch_gives_the_same_runs():
    spec = ExperimentSpec(runs=3, tasks=("classic",), sizes=(3,))
    config = spec.config("modified", 3)
    cells, _ = run_size(spec, 3, [Configuration(config, runs=3), Configuration(config, (("decay", config.decay),), 3,
                                                                                "variant")], progress=False)
    assert _same(cells[0]["values"], cells[1]["values"])


def test_cells_of_run_chunks_merge_into_the_cell_of_all_runs():
    spec = ExperimentSpec(runs=6, tasks=("between",), sizes=(3,))
    config = spec.config("original", 3)
    whole, _ = run_size(spec, 3, [Configuration(config, runs=6)], progress=False)
    first, _ = run_size(spec, 3, [Configuration(config, runs=2)], progress=False)
    rest, _ = run_size(spec, 3, [Configuration(config, runs=4, first_run=2)], progress=False)
    merged = merge_cells([first[0], rest[0]])
    assert _same(merged["values"], whole[0]["values"]) and _same(merged["metrics"], whole[0]["metrics"])
    assert merged["sums"]["episode_steps"] == pytest.approx(whole[0]["sums"]["episode_steps"])
    assert _same(merged["survival"], whole[0]["survival"])


def test_replicates_run_the_papers_cells_on_disjoint_runs():
    spec = ExperimentSpec(runs=3, tasks=("classic",), sizes=(3,), controls=False, replicates=1, workers=1)
    results = run_experiment(spec, progress=False)
    main, again = find_cell(results, "classic", 3, "modified"), find_cell(results, "classic", 3, "modified",
                                                                       {"replicate": 1})
    assert again["first_run"] == 3 and again["values"] != main["values"]
    assert find_comparison(results, again["id"], cell_id("classic", 3, "original", {"replicate": 1}))["kind"] == \
        "replicate"


@pytest.mark.slow
def test_same_seed_gives_identical_results_with_one_or_two_workers(small_results):
    again = run_experiment(ExperimentSpec(workers=2, **SMALL), progress=False)
    assert _without_timings(again) == _without_timings(small_results)


def test_a_different_seed_changes_the_results(small_results):
    spec = ExperimentSpec(workers=1, seed=1, **{**SMALL, "ablation": False, "controls": False})
    other = run_experiment(spec, progress=False)
    key = "observer/mean_step_legibility"
    assert other["cells"][0]["values"][key] != small_results["cells"][0]["values"][key]


# -- the command line ---------------------------------------------------------------------------


def _reproduce(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce.py"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        (["--runs", "0"], "--runs: expected an integer >= 1, got 0"),
        (["--tasks", "nope"], "unknown task 'nope'"),
        (["--sizes", "7"], "no layout for task 'classic' at size 7"),
        (["--q-squash", "sideways"], "--q-squash: invalid choice"),
    ],
)
def test_reproduce_rejects_bad_arguments_with_one_line_and_status_2_writing_nothing(tmp_path, args, message):
    out = tmp_path / "reports"
    done = _reproduce(*args, "--out", str(out))
    assert done.returncode == 2
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_reproduce_writes_results_figures_and_report_in_a_reduced_run(tmp_path):
    out = tmp_path / "reports"
    done = _reproduce("--runs", "4", "--sizes", "3", "--tasks", "classic", "--out", str(out), "--quiet",
                      "--no-ablation", "--workers", "1")
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and " s" in done.stdout
    results = json.loads((out / "results.json").read_text())
    assert [c["id"] for c in results["cells"] if c["role"] == "main"] == ["classic 3 original", "classic 3 modified"]
    report = (out / "REPORT.md").read_text()
    assert "classic" in report
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures and all((out / "figures" / name).stat().st_size > 1000 for name in figures)


@pytest.mark.slow
def test_a_batch_mixing_shaping_options_equals_one_batch_per_configuration():
    task = paper_task("between", 5)
    configs = [paper_config("modified", 5, episodes=30), paper_config("modified", 5, episodes=30, normalize=True),
               paper_config("modified", 5, episodes=30, q_squash="paper"),
               paper_config("modified", 5, episodes=30, unknown_score="prior_times_q"),
               paper_config("modified", 5, episodes=30, min_goals=1)]
    runs = 4
    options = [ShapingOptions(c.normalize, c.q_squash, c.unknown_score, c.min_goals) for c in configs]
    mixed = make_learner(task, configs[0], runs * len(configs), seed=5, run_ids=list(range(runs)) * len(configs),
                         shaping=ShapingOptions.per_run([o for o in options for _ in range(runs)]))
    mixed_result = mixed.run(progress=False)
    for v, cfg in enumerate(configs):
        alone = make_learner(task, cfg, runs, seed=5, run_ids=list(range(runs)))
        result = alone.run(progress=False)
        block = slice(v * runs, (v + 1) * runs)
        assert torch.equal(mixed.state.q[block], alone.state.q), cfg.options()
        assert torch.equal(mixed.state.distances[block], alone.state.distances)
        assert torch.equal(mixed.state.feedback[block], alone.state.feedback)
        taken = result.records["active"]
        assert torch.equal(mixed_result.records["action"][: result.steps, block][taken], result.records["action"][taken])
    # the configurations really differ
    assert not torch.equal(mixed.state.q[:runs], mixed.state.q[2 * runs : 3 * runs])
