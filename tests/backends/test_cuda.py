"""The GPU backend (legiq_torch.backends.cuda) against the compiled CPU loop: on a GPU where one is
present, under numba's CUDA simulator otherwise (the kernel's launch, indexing and table views)."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.agents.learners import make_learner
from legiq_torch.backends import selection
from legiq_torch.core.config import paper_config
from legiq_torch.core.scores import ShapingOptions
from support_backends import assert_identical, on_backends


def _gpu_batch(algorithm: str, device: str = "cpu"):
    """A small mixed batch for the GPU backend: two tasks, per-run shaping options (both exploit scores and
    explore rules, several betas and taus) and decays."""
    tasks = [paper_task(name, 5) for name in ("classic", "behind")]
    distances = "relaxed" if algorithm == "modified" else "paper"
    cfg = paper_config(algorithm, 5, episodes=12, dtype="float64", distances=distances)
    runs = 6
    shaping = ShapingOptions.per_run(
        [ShapingOptions(normalize=b % 2 == 1, q_squash="paper" if b % 3 == 0 else "logistic",
                        unknown_score="prior_times_q" if b % 4 == 1 else "prior",
                        exploit_score="policy" if b % 2 == 0 else "paper",
                        explore_rule="uniform" if b == 3 else "least_legible",
                        legibility_weight=(1.0, 0.3, 3.0)[b % 3], q_temperature=(1.0, 0.5)[b % 2])
         for b in range(runs)]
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
    code = f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_cuda; " \
           f"test_cuda._simulated_gpu_run({str(out)!r})"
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
    pair = [on_backends(batch.pop("tasks"), batch.pop("cfg"), batch.pop("runs"), backends=(backend,), **batch)[0]
            for batch, backend in ((cpu, "compiled"), (gpu, "cuda"))]
    assert pair[1][0].state.q.device.type == "cuda"
    assert_identical(pair)
    assert selection.select_backend("auto", torch.device("cuda")) == "cuda"


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: the cuda backend runs")
def test_the_cuda_backend_without_a_gpu_fails_naming_the_extra():
    with pytest.raises(ValueError, match=r"backend='cuda' needs numba's CUDA target and a GPU: "
                                         r"pip install 'legiq-torch\[gpu\]'"):
        selection.select_backend("cuda", torch.device("cpu"))
    learner = make_learner(paper_task("classic", 3), paper_config("original", 3), 2)
    with pytest.raises(ValueError, match="backend='cuda' needs numba's CUDA target"):
        learner.run(progress=False, backend="cuda")


def test_the_gpu_check_script_parses_and_refuses_an_unknown_argument_in_one_line(tmp_path):
    # scripts/gpu_check.sh, the device check (run on a GPU machine, or with --cpu-only anywhere: about 1.5 min
    # here, not in the suite): bash parses it, and a wrong argument stops it before any work.
    script = Path(__file__).resolve().parents[2] / "scripts" / "gpu_check.sh"
    assert subprocess.run(["bash", "-n", str(script)], check=False).returncode == 0
    done = subprocess.run(["bash", str(script), "--gpu"], capture_output=True, text=True, check=False,
                          env={**os.environ, "OUT": str(tmp_path)})
    assert (done.returncode, done.stdout) == (2, "")
    assert done.stderr == "gpu_check.sh: unknown argument --gpu; expected --cpu-only or nothing\n"
    assert list(tmp_path.iterdir()) == []  # nothing written
