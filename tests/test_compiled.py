"""The compiled backend against the torch fast loop: the same tables and every record.

The oracle comparison (``test_learner_matches_reference.py``) runs both
backends on taken steps; here the whole ``[K, B]`` record buffers must match
too, rows after a run has finished included, for the batches the experiment
builds (several tasks, per-run shaping options and decay rates, custom run
ids), more goals than the paper's two, a step limit and threads.
"""

from __future__ import annotations

from dataclasses import fields

import pytest
import torch

from legiq_torch import compiled, load_task, paper_task
from legiq_torch.config import paper_config
from legiq_torch.learners import make_learner
from legiq_torch.policy import ShapingOptions
from legiq_torch.tasks import envs_dir


def _both(tasks, cfg, runs, **kwargs):
    """``(torch learner, result), (compiled learner, result)`` of the same batch."""
    limit = kwargs.pop("max_batched_steps", None)
    out = []
    for backend in ("torch", "compiled"):
        learner = make_learner(tasks, cfg, runs, **kwargs)
        out.append((learner, learner.run(progress=False, backend=backend, max_batched_steps=limit)))
    return out


def _assert_identical(pair) -> None:
    (left, left_result), (right, right_result) = pair
    assert left_result.steps == right_result.steps
    assert left_result.agent_steps == right_result.agent_steps
    assert int(right.agent.decision_step) == int(left.agent.decision_step)
    for field in fields(left.state):
        assert torch.equal(getattr(left.state, field.name), getattr(right.state, field.name)), field.name
    for key in left_result.records.keys():
        a, b = left_result.records[key], right_result.records[key]
        if a.is_floating_point():  # nan where a goal is unknown on both sides
            assert torch.equal(a.isnan(), b.isnan()) and torch.equal(a.nan_to_num(), b.nan_to_num()), key
        else:
            assert torch.equal(a, b), key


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
    pair = _both(tasks, cfg, runs, seed=5, run_ids=[100 + 7 * b for b in range(runs)], shaping=shaping,
                 decays=decays)
    _assert_identical(pair)
    finished_early = pair[0][1].records["active"].sum(dim=0) < pair[0][1].steps
    assert finished_early.any()  # the rows after a run's end are compared too


def test_compiled_equals_the_torch_loop_with_four_goals_and_a_step_limit():
    task = load_task(envs_dir() / "corners_9.txt")  # four goals
    cfg = paper_config("modified", 9, episodes=25, dtype="float64")
    _assert_identical(_both(task, cfg, 4, seed=2))
    _assert_identical(_both(task, cfg, 4, seed=2, max_batched_steps=300))


def test_compiled_results_do_not_depend_on_the_thread_count():
    task, cfg = paper_task("classic", 5), paper_config("modified", 5, episodes=30, dtype="float64")
    finals = []
    previous = compiled.threads()
    for threads in (1, 2):
        compiled.set_threads(threads)
        try:
            learner = make_learner(task, cfg, 7, seed=3)
            learner.run(progress=False, backend="compiled", record=False)
        finally:
            compiled.set_threads(previous)
        finals.append(learner.state)
    for field in fields(finals[0]):
        assert torch.equal(getattr(finals[0], field.name), getattr(finals[1], field.name)), field.name


def test_compiled_float32_agrees_with_the_torch_loop_on_most_runs_and_in_distribution():
    """float32 is not bitwise (libm vs torch's vectorised softplus may differ in the last bit and
    flip a near-tie), but nearly every run is identical and the learning curves agree."""
    task, cfg, runs = paper_task("classic", 9), paper_config("modified", 9), 40
    pair = _both(task, cfg, runs, seed=1)
    (left, _), (right, _) = pair
    identical = [torch.equal(left.state.q[b], right.state.q[b]) and torch.equal(left.state.clock[b], right.state.clock[b])
                 for b in range(runs)]
    assert sum(identical) >= 0.8 * runs
    # Mean steps per run (about 7,300 here) agree within 3 % of each other.
    steps = left.state.clock.double().mean(), right.state.clock.double().mean()
    assert abs(steps[0] - steps[1]) <= 0.03 * steps[0]


def test_select_backend_auto_picks_compiled_on_the_cpu_and_torch_elsewhere():
    assert compiled.select_backend("auto", torch.device("cpu")) == "compiled"
    assert compiled.select_backend("auto", torch.device("cuda")) == "torch"
    assert compiled.select_backend("torch", torch.device("cuda")) == "torch"


def test_bad_backends_fail_with_one_line_naming_the_problem(monkeypatch):
    with pytest.raises(ValueError, match="backend: expected one of 'auto', 'torch', 'compiled', got 'numba'"):
        compiled.select_backend("numba", torch.device("cpu"))
    with pytest.raises(ValueError, match="runs on the CPU, got device 'cuda'"):
        compiled.select_backend("compiled", torch.device("cuda"))
    monkeypatch.setattr(compiled, "numba", None)
    with pytest.raises(ValueError, match=r"needs numba: pip install 'legiq-torch\[compiled\]'"):
        compiled.select_backend("compiled", torch.device("cpu"))
    assert compiled.select_backend("auto", torch.device("cpu")) == "torch"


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


def test_experiment_results_are_the_same_with_either_backend_in_float64():
    from legiq_torch.experiment import ExperimentSpec, run_experiment

    def cells(backend):
        spec = ExperimentSpec(runs=3, sizes=(3,), options={"dtype": "float64"}, backend=backend, workers=1,
                              controls=False)
        results = run_experiment(spec, progress=False)
        return results["cells"], results["comparisons"]

    (torch_cells, torch_comparisons), (compiled_cells, compiled_comparisons) = cells("torch"), cells("compiled")
    assert len(torch_cells) == 2 * 3 + 5 * 3  # 3 tasks x 2 algorithms, 5 ablation variants x 3 tasks
    assert repr(torch_cells) == repr(compiled_cells)  # repr: nan-safe, every digit
    assert repr(torch_comparisons) == repr(compiled_comparisons)


def test_experiment_spec_rejects_a_bad_backend_or_device():
    from legiq_torch.experiment import ExperimentSpec

    with pytest.raises(ValueError, match="backend: expected one of"):
        ExperimentSpec(runs=2, sizes=(3,), backend="jax")
    with pytest.raises(ValueError, match="device: expected a torch device"):
        ExperimentSpec(runs=2, sizes=(3,), device="nodevice")


def test_the_compiled_backend_leaves_the_torch_loop_as_fast_as_before():
    """numba's OpenMP threading layer, once started, slowed torch's kernels about sixfold in the
    same process; the compiled backend must not start it."""
    from numba.np.ufunc import parallel

    previous = compiled.threads()
    compiled.set_threads(2)
    try:
        make_learner(paper_task("classic", 3), paper_config("modified", 3), 2).run(progress=False, backend="compiled")
    finally:
        compiled.set_threads(previous)
    assert not parallel._is_initialized  # numba's thread pool was never launched


def test_compiled_loop_refuses_legibility_weights_other_than_algorithm_1_and_auto_falls_back():
    cfg = paper_config("modified", 3, episodes=3, legibility_weight=2.0)
    learner = make_learner(paper_task("classic", 3), cfg, 2)
    with pytest.raises(ValueError, match="compiled loop scores Algorithm 1"):
        learner.run(progress=False, backend="compiled")
    assert learner.run(progress=False, backend="auto").steps > 0  # the torch loop ran instead
