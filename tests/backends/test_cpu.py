"""The compiled backend against the torch fast loop: the same tables and every record.

The oracle comparison (``test_learner_matches_reference.py``) runs both
backends on taken steps; here the whole ``[K, B]`` record buffers must match
too, rows after a run has finished included, for the batches the experiment
builds (several tasks, per-run shaping options and decay rates, custom run
ids), more goals than the paper's two, a step limit and threads.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest
import torch

from legiq_torch.backends import cpu as compiled
from legiq_torch import load_task, paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.agents.learners import make_learner
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.core.tasks import layouts_dir


def _both(tasks, cfg, runs, backends=("torch", "compiled"), threads=(None, None), **kwargs):
    """``(learner, result)`` of the same batch on each of ``backends`` (the compiled one on ``threads``)."""
    limit = kwargs.pop("max_batched_steps", None)
    out = []
    for backend, count in zip(backends, threads):
        learner = make_learner(tasks, cfg, runs, **kwargs)
        out.append((learner, learner.run(progress=False, backend=backend, max_batched_steps=limit, threads=count)))
    return out


def _assert_identical(pair) -> None:
    (left, left_result), (right, right_result) = pair
    assert left_result.steps == right_result.steps
    assert left_result.agent_steps == right_result.agent_steps
    assert int(right.agent.decision_step) == int(left.agent.decision_step)
    for field in fields(left.state):
        a, b = getattr(left.state, field.name).cpu(), getattr(right.state, field.name).cpu()
        assert torch.equal(a, b), field.name
    for key in left_result.records.keys():
        a, b = left_result.records[key].cpu(), right_result.records[key].cpu()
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
    task = load_task(layouts_dir() / "corners_9.txt")  # four goals
    cfg = paper_config("modified", 9, episodes=25, dtype="float64")
    _assert_identical(_both(task, cfg, 4, seed=2))
    _assert_identical(_both(task, cfg, 4, seed=2, max_batched_steps=300))


def test_compiled_tables_and_records_are_the_same_on_one_thread_and_two():
    task, cfg = paper_task("classic", 5), paper_config("modified", 5, episodes=30, dtype="float64")
    pair = _both(task, cfg, 7, backends=("compiled", "compiled"), threads=(1, 2), seed=3)  # 7: uneven halves 3 + 4
    _assert_identical(pair)
    previous = compiled.threads()
    compiled.set_threads(2)  # the default count the learners use when threads is None
    try:
        _assert_identical([pair[0], _both(task, cfg, 7, backends=("compiled",), seed=3)[0]])
    finally:
        compiled.set_threads(previous)


def test_the_thread_count_must_be_a_positive_integer():
    learner = make_learner(paper_task("classic", 3), paper_config("original", 3), 2)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match=f"threads: expected an integer >= 1, got {bad!r}"):
            learner.run(progress=False, backend="compiled", threads=bad)
    assert compiled.threads() >= 1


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


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: auto picks the cuda backend there")
def test_select_backend_auto_picks_compiled_on_the_cpu_and_torch_on_a_cuda_device_without_a_gpu():
    assert compiled.select_backend("auto", torch.device("cpu")) == "compiled"
    assert compiled.select_backend("auto", torch.device("cuda")) == "torch"
    assert compiled.select_backend("torch", torch.device("cuda")) == "torch"


def test_bad_backends_fail_with_one_line_naming_the_problem(monkeypatch):
    with pytest.raises(ValueError, match="backend: expected one of 'auto', 'torch', 'compiled', 'cuda', got 'numba'"):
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


def test_experiment_spec_rejects_a_bad_backend_or_device():
    from legiq_torch.experiment.run import ExperimentSpec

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


# -- the GPU backend (legiq_torch.backends.cuda) ------------------------------------------------


def _gpu_batch(algorithm: str, device: str = "cpu"):
    """A small mixed batch for the GPU backend: two tasks, per-run shaping options and decays."""
    tasks = [paper_task(name, 5) for name in ("classic", "behind")]
    distances = "relaxed" if algorithm == "modified" else "paper"
    cfg = paper_config(algorithm, 5, episodes=12, dtype="float64", distances=distances)
    runs = 6
    shaping = ShapingOptions.per_run(
        [ShapingOptions(normalize=b % 2 == 1, q_squash="paper" if b % 3 == 0 else "logistic",
                        unknown_score="prior_times_q" if b % 4 == 1 else "prior") for b in range(runs)]
    )
    return dict(tasks=tasks, cfg=cfg, runs=runs, seed=4, shaping=shaping, decays=[0.05 * (b % 3) for b in range(runs)],
                device=device)


def _simulated_gpu_run(out: str) -> None:
    """In a process with ``NUMBA_ENABLE_CUDASIM=1``: each algorithm's batch with ``backend="cuda"``, saved to ``out``."""
    saved = {}
    for algorithm in ("original", "modified"):
        batch = _gpu_batch(algorithm)
        learner = make_learner(batch.pop("tasks"), batch.pop("cfg"), batch.pop("runs"), **batch)
        result = learner.run(progress=False, backend="cuda")
        saved[algorithm] = (result.steps, result.agent_steps, int(learner.agent.decision_step),
                            {f.name: getattr(learner.state, f.name) for f in fields(learner.state)},
                            result.records.to_dict())
    torch.save(saved, out)


@pytest.mark.slow
def test_the_gpu_kernel_under_numbas_cuda_simulator_equals_the_compiled_cpu_loop(tmp_path):
    """The simulator runs the kernel's launch, indexing and table views (one simulated thread
    per run, calling the CPU build of run_one); the GPU's own build is the next test's."""
    out = tmp_path / "simulated.pt"
    code = f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_cpu; " \
           f"test_compiled._simulated_gpu_run({str(out)!r})"
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    simulated = torch.load(out)
    for algorithm in ("original", "modified"):
        batch = _gpu_batch(algorithm)
        learner = make_learner(batch.pop("tasks"), batch.pop("cfg"), batch.pop("runs"), **batch)
        result = learner.run(progress=False, backend="compiled")
        steps, agent_steps, decision_step, state, records = simulated[algorithm]
        assert (steps, agent_steps, decision_step) == (result.steps, result.agent_steps, int(learner.agent.decision_step))
        for field in fields(learner.state):
            assert torch.equal(state[field.name], getattr(learner.state, field.name)), (algorithm, field.name)
        for key, value in result.records.items():
            assert torch.equal(records[key].nan_to_num(), value.nan_to_num()), (algorithm, key)
            assert torch.equal(records[key].isnan(), value.isnan()), (algorithm, key)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device: the GPU backend's build runs on a GPU only")
@pytest.mark.parametrize("algorithm", ["original", "modified"])
def test_the_gpu_backend_on_a_gpu_equals_the_compiled_cpu_loop(algorithm):
    cpu, gpu = _gpu_batch(algorithm), _gpu_batch(algorithm, device="cuda")
    pair = [_both(batch.pop("tasks"), batch.pop("cfg"), batch.pop("runs"), backends=(backend,), **batch)[0]
            for batch, backend in ((cpu, "compiled"), (gpu, "cuda"))]
    assert pair[1][0].state.q.device.type == "cuda"
    _assert_identical(pair)
    assert compiled.select_backend("auto", torch.device("cuda")) == "cuda"


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: the cuda backend runs")
def test_the_cuda_backend_without_a_gpu_fails_naming_the_extra():
    with pytest.raises(ValueError, match=r"backend='cuda' needs numba's CUDA target and a GPU: "
                                         r"pip install 'legiq-torch\[gpu\]'"):
        compiled.select_backend("cuda", torch.device("cpu"))
    learner = make_learner(paper_task("classic", 3), paper_config("original", 3), 2)
    with pytest.raises(ValueError, match="backend='cuda' needs numba's CUDA target"):
        learner.run(progress=False, backend="cuda")


def test_the_warm_up_compiles_every_kernel_signature_an_experiment_runs():
    # In a fresh process: after warm_up_compiled (what `legiq compile` runs at set-up), an experiment's
    # batches find every kernel they call already typed, so they compile nothing more.
    code = ("from legiq_torch.backends import cpu as compiled; from legiq_torch.results import metrics; from legiq_torch.agents.learners import warm_up_compiled; "
            "from legiq_torch.experiment.run import ExperimentSpec, run_experiment; warm_up_compiled(); "
            "before = [len(compiled._runs.signatures), len(metrics._compiled_walk.signatures)]; "
            "run_experiment(ExperimentSpec(runs=3, sizes=(3, 5), ablation=False, controls=False, workers=1), "
            "progress=False); "
            "print(before, [len(compiled._runs.signatures), len(metrics._compiled_walk.signatures)])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split("\n")[-2] == "[1, 1] [1, 1]"


def test_compile_command_fills_the_cache_and_says_so(capsys):
    from legiq_torch.cli.commands import main

    assert main(["compile"]) == 0
    assert capsys.readouterr().out.startswith("compiled the kernels into numba's cache in ")
