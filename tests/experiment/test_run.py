"""The experiment's design (cells, controls, batches, comparisons), its results.json and the CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.agents.learners import make_learner
from legiq_torch.backends import selection
from legiq_torch.core.config import paper_config
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.experiment.checkpoints import Checkpoints
from legiq_torch.experiment.run import loop_backend, loop_identity, loop_peak_bytes, run_experiment, run_size, what_ran
from legiq_torch.experiment.spec import DECAY_SWEEP, Configuration, ExperimentSpec, checkpoint_spec, experiment_jobs
from legiq_torch.results.result_cells import merge_cells
from legiq_torch.results.schema import SCHEMA, cell_id, find_cell, find_comparison
from legiq_torch.results.statistics import paired, welch
from support_results import edit_one_value, run_single_threaded

# One pytest-xdist worker runs them all (--dist loadgroup): the tests share the module's results and checkpoints.
pytestmark = pytest.mark.xdist_group("run")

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


def test_a_configuration_gives_the_same_runs_wherever_it_sits_in_its_batch():
    # Alone, and behind another decay's runs (the same run ids: one batch holds each id once per configuration;
    # the learner refuses one configuration twice, which would be the same runs twice).
    spec = ExperimentSpec(runs=3, tasks=("classic",), sizes=(3,))
    config = spec.config("modified", 3)
    alone, _ = run_size(spec, 3, [Configuration(config, runs=3)], progress=False)
    behind, _ = run_size(spec, 3, [Configuration(config.replace(decay=0.0), (("decay", 0.0),), 3, "variant"),
                                   Configuration(config, runs=3)], progress=False)
    assert _same(alone[0]["values"], behind[1]["values"]) and not _same(behind[0]["values"], behind[1]["values"])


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


# -- resuming from checkpoints -------------------------------------------------------------------

TINY = dict(runs=2, tasks=("classic",), sizes=(3,), ablation=False, controls=False, workers=1)


@pytest.fixture(scope="module")
def checkpointed(tmp_path_factory) -> tuple[Path, dict]:
    """A work folder holding the checkpoints of the TINY spec at seeds 0 and 1; the seed-0 results."""
    work = tmp_path_factory.mktemp("work")
    for seed in (1, 0):
        spec = ExperimentSpec(**{**TINY, "seed": seed})
        results = run_experiment(spec, progress=False, checkpoints=Checkpoints(work, checkpoint_spec(spec)))
    return work, results


def _edit_one_value(path: Path, work: Path) -> None:
    edit_one_value(path)


def _seed_1_copied_in(path: Path, work: Path) -> None:
    seed_1 = ExperimentSpec(**{**TINY, "seed": 1})
    shutil.copyfile(Checkpoints(work, checkpoint_spec(seed_1)).path(0), path)


def _text(text: str):
    return lambda path, work: path.write_text(text)


@pytest.mark.parametrize("tamper, reason", [
    (_edit_one_value, "does not match its sha256 (edited or corrupted)"),
    (_seed_1_copied_in, "was written for another spec (its spec key differs)"),
    (_text("[[], 0.5]"), "is not a checkpoint record"), (_text("null"), "is not a checkpoint record"),
    (_text("[]"), "is not a checkpoint record"), (_text('{"a": 1}'), "is not a checkpoint record"),
], ids=["one value +0.123", "seed-1 checkpoint", "[[], 0.5]", "null", "[]", '{"a": 1}'])
def test_resume_recomputes_a_tampered_or_foreign_checkpoint_and_names_the_loop(checkpointed, tmp_path, tamper,
                                                                                reason):
    work = tmp_path / "work"
    shutil.copytree(checkpointed[0], work)
    spec = ExperimentSpec(**TINY)
    checkpoints = Checkpoints(work, checkpoint_spec(spec))
    tamper(checkpoints.path(0), work)
    lines = []
    resumed = run_experiment(spec, progress=False, checkpoints=checkpoints, resume=True, notice=lines.append)
    assert _without_timings(resumed) == _without_timings(checkpointed[1])  # the fresh run's numbers
    assert len(lines) == 2 and lines[1] == f"resuming: 1 of 2 loops finished earlier, read from {checkpoints.folder}"
    assert lines[0].startswith("resuming: recomputing the modified loop at N=3 (x1 configurations): its checkpoint "
                               f"loop-000.json {reason}")
    assert checkpoints.load(0, loop_identity(spec, 0, experiment_jobs(spec)[0]))[0] == \
        [c for c in checkpointed[1]["cells"] if c["algorithm"] == "modified"]  # rewritten, verified


def test_a_loops_identity_names_its_cells_and_run_streams():
    spec = ExperimentSpec(runs=2, tasks=("classic", "between"), sizes=(3,), controls=False, ablation=False)
    identity = loop_identity(spec, 1, experiment_jobs(spec)[1])
    assert {k: identity[k] for k in ("index", "seed", "size", "algorithm", "tasks", "cells")} == {
        "index": 1, "seed": 0, "size": 3, "algorithm": "original", "tasks": ["classic", "between"],
        "cells": ["classic 3 original", "between 3 original"]}
    assert identity["configurations"] == [{"variant": [], "role": "main", "first_run": 0, "runs": 2}]
    # run_id: size 3 << 24, task index (classic 0, between 2) << 20, run
    assert identity["run_ids"] == [0x3000000, 0x3000001, 0x3200000, 0x3200001]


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


def test_each_loop_records_the_backend_that_ran_it(small_results, monkeypatch):
    # The spec says backend "auto"; before, nothing said which loop ran (numba is in the test extra).
    assert small_results["spec"]["backend"] == "auto"
    assert [loop["backend"] for loop in small_results["loops"]] == ["compiled"] * len(small_results["loops"])
    spec = ExperimentSpec(runs=2, tasks=("classic",), sizes=(3,), controls=False, ablation=False,
                          options={"legibility_score": "progress"})  # the compiled kernel scores the paper's only
    monkeypatch.setattr(selection, "_warned", set())  # as in a process that has not warned yet
    with pytest.warns(UserWarning, match="backend='auto' runs the torch loop"):
        assert {loop_backend(spec, job) for job in experiment_jobs(spec)} == {"torch"}
    assert {loop_backend(ExperimentSpec(**{**spec.__dict__, "options": {}, "backend": "torch"}), job)
            for job in experiment_jobs(spec)} == {"torch"}


@pytest.mark.slow
@pytest.mark.skipif(not selection.compiled_available(), reason="the streamed tally is the compiled loops'")
def test_the_2000_run_modified_loop_at_n9_peaks_below_1_5_gb():
    # Issue 24: with the metrics from the step records, this loop (2000 runs x 3 tasks) peaked at 4 to 9.6 GB;
    # streamed, only the trajectory runs keep records, so memory per run no longer grows with its steps.
    code = ("import resource; from legiq_torch.experiment.run import run_size; "
            "from legiq_torch.experiment.spec import ExperimentSpec, experiment_jobs; "
            "spec = ExperimentSpec(runs=2000, sizes=(9,), ablation=False, controls=False); "
            "size, configurations = [j for j in experiment_jobs(spec) if j[1][0].config.algorithm == 'modified'][0]; "
            "cells, _ = run_size(spec, size, configurations, False); "
            "print(len(cells), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    cells, peak = map(int, done.stdout.split())
    assert cells == 3 and peak <= 1.5e9, peak


@pytest.mark.skipif(not selection.compiled_available(), reason="the torch loop keeps every run's records")
def test_an_experiments_loop_keeps_the_records_of_its_trajectory_runs_only():
    spec = ExperimentSpec(runs=3, tasks=("classic", "behind"), sizes=(3,), ablation=False, controls=False)
    size, configurations = experiment_jobs(spec)[0]
    estimate = loop_peak_bytes(spec, (size, configurations))
    doubled = loop_peak_bytes(spec, (size, [Configuration(c.config, c.variant, 6, c.role) for c in configurations]))
    per_run_tally = 8 * (30 + 4 * 50 + 6 * 9)  # a run's StepTally at N = 3 (50 episodes)
    assert doubled - estimate == 3 * 2 * per_run_tally  # three more runs of each task: their tallies, no records
