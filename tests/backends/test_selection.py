"""Which backend runs: the names, the devices, numba's presence, the thread count, the options the
compiled loops refuse, ``backend="auto"``'s fallback to the torch loop (warned once per process and
reason), and that neither ``import legiq_torch`` nor the torch loop loads numba."""

from __future__ import annotations

import subprocess
import sys
import warnings

import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.agents.learners import make_learner
from legiq_torch.backends import selection
from legiq_torch.core.config import paper_config
from legiq_torch.core.scores import ShapingOptions


@pytest.fixture
def fresh_warnings(monkeypatch):
    """A process that has warned about no fallback yet."""
    monkeypatch.setattr(selection, "_warned", set())


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: auto picks the cuda backend there")
def test_select_backend_auto_picks_compiled_on_the_cpu_and_torch_on_a_cuda_device_without_a_gpu():
    assert selection.select_backend("auto", torch.device("cpu")) == "compiled"
    assert selection.select_backend("auto", torch.device("cuda")) == "torch"
    assert selection.select_backend("torch", torch.device("cuda")) == "torch"


def test_bad_backends_fail_with_one_line_naming_the_problem(monkeypatch):
    with pytest.raises(ValueError, match="backend: expected one of 'auto', 'torch', 'compiled', 'cuda', got 'numba'"):
        selection.select_backend("numba", torch.device("cpu"))
    with pytest.raises(ValueError, match="runs on the CPU, got device 'cuda'"):
        selection.select_backend("compiled", torch.device("cuda"))
    monkeypatch.setattr(selection, "compiled_available", lambda: False)  # as without the extra
    with pytest.raises(ValueError, match=r"needs numba: pip install 'legiq-torch\[compiled\]'"):
        selection.select_backend("compiled", torch.device("cpu"))
    assert selection.select_backend("auto", torch.device("cpu")) == "torch"
    assert not selection.cuda_available()


def test_the_thread_count_must_be_a_positive_integer():
    learner = make_learner(paper_task("classic", 3), paper_config("original", 3), 2)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match=f"threads: expected an integer >= 1, got {bad!r}"):
            learner.run(progress=False, backend="compiled", threads=bad)
        with pytest.raises(ValueError, match=f"threads: expected an integer >= 1, got {bad!r}"):
            learner.run(progress=False, backend="torch", threads=bad)  # checked whichever loop runs
    assert selection.threads() >= 1


def test_experiment_spec_rejects_a_bad_backend_or_device():
    from legiq_torch.experiment.run import ExperimentSpec

    with pytest.raises(ValueError, match="backend: expected one of"):
        ExperimentSpec(runs=2, sizes=(3,), backend="jax")
    with pytest.raises(ValueError, match="device: expected a torch device"):
        ExperimentSpec(runs=2, sizes=(3,), device="nodevice")


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: auto picks the cuda backend there")
def test_auto_keeps_the_compiled_loop_for_every_exploit_score_explore_rule_beta_and_tau(fresh_warnings):
    # Before, beta and tau other than 1 sent backend="auto" to the torch loop (the kernel ran only Algorithm 1).
    changed = dict(legibility_weight=2.0, q_temperature=0.5, exploit_score="policy", explore_rule="uniform")
    mixed = ShapingOptions.per_run([ShapingOptions(), ShapingOptions(**changed)])
    for options in (ShapingOptions(**changed), mixed):
        assert selection.compiled_unsupported(options) is None
        assert selection.select_backend("auto", torch.device("cpu"), options) == "compiled"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback warning
        learner = make_learner(paper_task("classic", 3), paper_config("modified", 3, episodes=3, **changed), 2)
        assert learner.run(progress=False, backend="compiled").steps > 0


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: auto picks the cuda backend there")
def test_auto_warns_once_per_process_and_reason_when_the_options_force_the_torch_loop(fresh_warnings):
    progress, ratio = (paper_config("modified", 3, episodes=2, legibility_score=score) for score in
                       ("progress", "posterior_ratio"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # whatever the filters, the learners warn once per reason
        for cfg in (progress, progress, ratio, progress, ratio):
            assert make_learner(paper_task("classic", 3), cfg, 2).run(progress=False, backend="auto").steps > 0
        paper = paper_config("modified", 3, episodes=2)  # the compiled loop runs the paper's score: no warning
        assert make_learner(paper_task("classic", 3), paper, 2).run(progress=False, backend="auto").steps > 0
        options = make_learner(paper_task("classic", 3), progress, 2).agent.options
        assert selection.select_backend("auto", "cuda", options) == "torch"  # torch anyway here: no warning
    assert [(w.category, str(w.message)) for w in caught] == [
        (UserWarning, "backend='auto' runs the torch loop: the compiled loop scores the paper's legibility, "
                      f"got legibility_score={score!r}") for score in ("progress", "posterior_ratio")]
    assert all(w.filename == __file__ for w in caught)  # it points at the learner's caller


@pytest.mark.slow
def test_import_and_the_torch_loop_never_load_numba():
    code = ("import sys; import legiq_torch; from legiq_torch.agents.learners import make_learner; "
            "learner = make_learner(legiq_torch.paper_task('classic', 3), legiq_torch.paper_config('modified', 3), 2); "
            "assert learner.run(progress=False, backend='torch').steps > 0; "
            "assert 'numba' not in sys.modules, sorted(name for name in sys.modules if 'numba' in name)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
