"""The compiled CPU backend against the torch fast loop: the same tables and every record.

The oracle comparison (``tests/testing/test_learner_matches_oracle.py``) runs both
backends on taken steps; here the whole ``[K, B]`` record buffers must match
too, rows after a run has finished included, for the batches the experiment
builds (several tasks, per-run shaping options and decay rates, custom run
ids), batches mixing exploit scores, explore rules, betas and taus, more goals
than the paper's two, a step limit and threads.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from legiq_torch import load_task, paper_task
from legiq_torch.agents.kernel_inputs import kernel_arguments
from legiq_torch.agents.learners import make_learner
from legiq_torch.backends import selection, step_scores
from legiq_torch.backends.numba_environment import cache_folder
from legiq_torch.backends.cpu import run_compiled
from legiq_torch.core.config import paper_config
from legiq_torch.core.stream_words import mix32_int
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.core.layout_files import layouts_dir
from support_backends import assert_identical, on_backends


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["original", "modified"])
@pytest.mark.parametrize("distances", ["paper", "relaxed"])
def test_compiled_records_and_tables_equal_the_torch_loop_on_a_mixed_batch(algorithm, distances):
    tasks = [paper_task(name, 5) for name in ("classic", "behind", "between")]
    cfg = paper_config(algorithm, 5, episodes=40, dtype="float64", distances=distances)
    runs = 12
    shaping = ShapingOptions.per_run(
        [ShapingOptions(normalize=b % 2 == 1, q_squash="paper" if b % 3 == 0 else "logistic",
                        unknown_score="prior_times_q" if b % 4 == 1 else "prior", min_goals=1 + b % 2)
         for b in range(runs)]
    )
    decays = [0.05 * (b % 3) for b in range(runs)]
    pair = on_backends(tasks, cfg, runs, seed=5, run_ids=[100 + 7 * b for b in range(runs)], shaping=shaping,
                 decays=decays)
    assert_identical(pair)
    finished_early = pair[0][1].records["active"].sum(dim=0) < pair[0][1].steps
    assert finished_early.any()  # the rows after a run's end are compared too


@pytest.mark.slow
@pytest.mark.parametrize("distances", ["paper", "relaxed"])
def test_compiled_equals_the_torch_loop_on_a_batch_mixing_exploit_scores_explore_rules_betas_and_taus(distances):
    tasks = [paper_task(name, 5) for name in ("classic", "behind", "between")]
    cfg = paper_config("modified", 5, episodes=40, dtype="float64", distances=distances)
    runs = 12
    shaping = ShapingOptions.per_run(
        [ShapingOptions(normalize=b % 2 == 1, q_squash="paper" if b % 3 == 0 else "logistic",
                        unknown_score="prior_times_q" if b % 4 == 1 else "prior", min_goals=1 + b % 2,
                        exploit_score="paper" if b % 3 == 2 else "policy",
                        explore_rule="uniform" if b % 5 == 0 else "least_legible",
                        legibility_weight=(0.0, 0.3, 1.0, 3.0)[b % 4], q_temperature=(0.5, 1.0, 2.0)[b % 3])
         for b in range(runs)]
    )
    assert shaping.exploit_score.any() and shaping.explore_rule.any() and (shaping.q_temperature != 1).any()
    pair = on_backends(tasks, cfg, runs, seed=5, run_ids=[100 + 7 * b for b in range(runs)], shaping=shaping)
    assert_identical(pair)


@pytest.mark.slow
def test_compiled_equals_the_torch_loop_with_four_goals_and_a_step_limit():
    task = load_task(layouts_dir() / "corners_9.txt")  # four goals
    cfg = paper_config("modified", 9, episodes=25, dtype="float64")
    assert_identical(on_backends(task, cfg, 4, seed=2))
    assert_identical(on_backends(task, cfg, 4, seed=2, max_batched_steps=300))


def test_compiled_tables_and_records_are_the_same_on_one_thread_and_two():
    task, cfg = paper_task("classic", 5), paper_config("modified", 5, episodes=30, dtype="float64")
    pair = on_backends(task, cfg, 7, backends=("compiled", "compiled"), threads=(1, 2), seed=3)  # 7: uneven halves 3 + 4
    assert_identical(pair)
    previous = selection.threads()
    selection.set_threads(2)  # the default count the learners use when threads is None
    try:
        assert_identical([pair[0], on_backends(task, cfg, 7, backends=("compiled",), seed=3)[0]])
    finally:
        selection.set_threads(previous)


@pytest.mark.slow
def test_compiled_float32_agrees_with_the_torch_loop_on_most_runs_and_in_distribution():
    """float32 is not bitwise (libm vs torch's vectorised softplus may differ in the last bit and
    flip a near-tie), but nearly every run is identical and the learning curves agree."""
    task, cfg, runs = paper_task("classic", 9), paper_config("modified", 9), 40
    pair = on_backends(task, cfg, runs, seed=1)
    (left, _), (right, _) = pair
    identical = [torch.equal(left.state.q[b], right.state.q[b]) and torch.equal(left.state.clock[b], right.state.clock[b])
                 for b in range(runs)]
    assert sum(identical) >= 0.8 * runs
    # Mean steps per run (about 7,300 here) agree within 3 % of each other.
    steps = left.state.clock.double().mean(), right.state.clock.double().mean()
    assert abs(steps[0] - steps[1]) <= 0.03 * steps[0]


def test_a_compiled_learner_counts_its_steps_and_starts_fresh_learners_only():
    learner = make_learner(paper_task("classic", 3), paper_config("original", 3), 2)
    result = learner.run(progress=False, backend="compiled")
    assert int(learner.agent.decision_step) == result.steps > 0
    with pytest.raises(RuntimeError, match="already completed"):
        learner.run(progress=False, backend="compiled")
    part = make_learner(paper_task("classic", 3), paper_config("original", 3), 2)
    part.run(progress=False, max_batched_steps=10)
    with pytest.raises(ValueError, match="starts fresh learners only; resume with backend='torch'"):
        part.run(progress=False, backend="compiled")


@pytest.mark.slow
def test_experiment_results_are_the_same_with_either_backend_in_float64():
    from legiq_torch.experiment.run import ExperimentSpec, run_experiment

    def cells(backend):
        spec = ExperimentSpec(runs=3, sizes=(3,), options={"dtype": "float64"}, backend=backend, workers=1,
                              controls=False)
        results = run_experiment(spec, progress=False)
        return results["cells"], results["comparisons"]

    (torch_cells, torch_comparisons), (compiled_cells, compiled_comparisons) = cells("torch"), cells("compiled")
    assert len(torch_cells) == 2 * 3 + 5 * 3  # 3 tasks x 2 algorithms, 5 ablation variants x 3 tasks
    assert repr(torch_cells) == repr(compiled_cells)  # repr: nan-safe, every digit
    assert repr(torch_comparisons) == repr(compiled_comparisons)


def test_the_compiled_backend_leaves_the_torch_loop_as_fast_as_before():
    """numba's OpenMP threading layer, once started, slowed torch's kernels about sixfold in the
    same process; the compiled backend must not start it."""
    from numba.np.ufunc import parallel

    previous = selection.threads()
    selection.set_threads(2)
    try:
        make_learner(paper_task("classic", 3), paper_config("modified", 3), 2).run(progress=False, backend="compiled")
    finally:
        selection.set_threads(previous)
    assert not parallel._is_initialized  # numba's thread pool was never launched


@pytest.mark.slow
def test_the_warm_up_compiles_every_kernel_signature_an_experiment_runs():
    # In a fresh process: after warm_up_compiled (what `legiq compile` runs at set-up), an experiment's
    # batches find every kernel they call already typed, so they compile nothing more.
    code = ("from legiq_torch.backends import cpu; from legiq_torch.backends import metrics_walk; "
            "from legiq_torch.agents.compile_cache import warm_up_compiled; "
            "from legiq_torch.experiment.run import ExperimentSpec, run_experiment; warm_up_compiled(); "
            "before = [len(cpu._runs.signatures), len(metrics_walk.walk_records.signatures)]; "
            "run_experiment(ExperimentSpec(runs=3, sizes=(3, 5), ablation=False, controls=False, workers=1), "
            "progress=False); "
            "print(before, [len(cpu._runs.signatures), len(metrics_walk.walk_records.signatures)])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    # one learning-loop signature (with a few runs' records, an experiment's, and without, the bench's), one walk
    assert done.stdout.split("\n")[-2] == "[1, 1] [1, 1]"


@pytest.mark.parametrize("recorded", [[0], [1, 2], [0, 1, 2, 3]])
def test_a_learner_with_records_and_without_gives_the_kernel_one_array_type(recorded):
    # numba compiles the kernel once per argument types: the records' [K, R] views of run-major storage were
    # typed non-contiguous, the stand-ins of a run without records contiguous, and the kernel compiled twice
    from numba import typeof

    from legiq_torch.agents.kernel_inputs import kernel_arguments
    from legiq_torch.agents.record_buffers import record_buffers
    from legiq_torch.backends.cpu_kernel import as_arrays

    learner = make_learner(paper_task("classic", 3), paper_config("original", 3), 4)
    ints, gains = record_buffers(learner.params, learner.config, 10, True, len(recorded))
    slots = torch.full((4,), -1, dtype=torch.int64)
    slots[recorded] = torch.arange(len(recorded))
    with_records = as_arrays(kernel_arguments(learner, ints, gains, slots), torch.Tensor.numpy)
    without = as_arrays(kernel_arguments(learner, None, None), torch.Tensor.numpy)
    assert with_records[3][6]  # run-major: each recorded run's steps together
    assert typeof(with_records[3]) == typeof(without[3])


def test_compile_command_fills_the_cache_and_says_so(capsys):
    from legiq_torch.cli.commands import main

    assert main(["compile"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"compiled the kernels into numba's cache ({cache_folder()}) in ") and out.endswith(" s\n")


def test_the_kernels_hash_is_the_cores_mix32_int_compiled():
    assert step_scores._mix32.py_func is mix32_int  # one definition of the streams' hash
    for word in (0, 1, 0x9E3779B9, 0xFFFFFFFF, 123456789):
        assert step_scores._mix32(word) == mix32_int(word)


def test_the_cpu_launcher_takes_the_kernels_arrays_and_returns_the_step_count():
    # No learner reaches the backend: it writes the tables it is given and returns K; the learner
    # records K itself (its decision step is untouched here).
    task, cfg = paper_task("classic", 3), paper_config("modified", 3, episodes=4, dtype="float64")
    (reference, result), = on_backends(task, cfg, 3, backends=("torch",), seed=6)
    learner = make_learner(task, cfg, 3, seed=6)
    steps, _ = run_compiled(kernel_arguments(learner, None, None), limit=cfg.episodes * cfg.max_steps, sync_every=64)
    assert steps == result.steps and int(learner.agent.decision_step) == 0
    assert torch.equal(learner.state.q, reference.state.q) and torch.equal(learner.state.clock, reference.state.clock)


def test_over_threads_gives_the_calling_thread_the_first_share_and_raises_a_workers_error():
    import threading

    from legiq_torch.backends.cpu import over_threads

    seen = []
    over_threads(10, 3, lambda first, last: seen.append((first, last, threading.current_thread())))
    assert sorted(s[:2] for s in seen) == [(0, 3), (3, 6), (6, 10)]
    assert [s[2] for s in seen if s[0] == 0] == [threading.current_thread()]  # no thread started for it
    assert len({s[2] for s in seen}) == 3

    def fail_late(first, last):
        if first:
            raise RuntimeError(f"share {first}")

    with pytest.raises(RuntimeError, match="share 5"):
        over_threads(10, 2, fail_late)
