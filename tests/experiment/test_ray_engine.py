"""The ray engine: a sweep run as Ray tasks on a local Ray instance the tests start (two CPUs).

ray is in the ``test`` extra, so these tests run wherever the suite does; without
it the module fails to import, loudly.
"""

from __future__ import annotations

import json
import os
import re
import sys

import pytest

try:
    import ray
except ImportError as error:  # never skipped: the test extra installs ray
    raise ImportError("the ray engine's tests need ray: pip install -e '.[test]'") from error

from legiq_torch.cli.commands import reproduce
from legiq_torch.experiment import ray_engine
from legiq_torch.experiment.checkpoints import Checkpoints
from legiq_torch.experiment.local_engine import NotEnoughMemory, WorkerDied, run_loops
from legiq_torch.experiment.run import run_experiment, what_ran
from legiq_torch.experiment.spec import ExperimentSpec, checkpoint_spec, experiment_jobs
from legiq_torch.experiment.ray_engine import RayEngine

# Both algorithms at N = 3 with the controls and a decay sweep of 2 runs per
# rate: 2 jobs (one batched learner per algorithm), 17 and 14 runs.
TINY = dict(runs=3, tasks=("classic",), sizes=(3,), ablation=False, sweep_runs=2)


@pytest.fixture(scope="module")
def ray_instance():
    # address="local": a new instance of its own, whatever cluster runs on the machine or RAY_ADDRESS names.
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_the_tiny_sweep_is_two_jobs():
    assert len(experiment_jobs(ExperimentSpec(**TINY))) == 2


@pytest.mark.slow
def test_ray_and_local_engines_write_the_same_results_document(ray_instance, tmp_path, capsys):
    local = run_experiment(ExperimentSpec(workers=1, **TINY), progress=False)
    spec = ExperimentSpec(engine="ray", **TINY)
    checkpoints = Checkpoints(tmp_path, checkpoint_spec(spec))
    on_ray = run_experiment(spec, progress=True, checkpoints=checkpoints)
    assert re.search(r"batched loops: 100%\|.*\| 2/2 ", capsys.readouterr().err)  # one bar over the finished jobs
    assert (local["engine"], local["workers"]) == ("local", 1)
    assert (on_ray["engine"], on_ray["workers"]) == ("ray", 2)  # two jobs at once on the two CPUs
    assert on_ray["spec"]["engine"] == "ray" and len(on_ray["loops"]) == 2
    assert json.dumps(what_ran(on_ray), sort_keys=True) == json.dumps(what_ran(local), sort_keys=True)

    # The driver checkpointed both loops; the local engine resumes from them (the key ignores the engine).
    lines = []
    resumed = run_experiment(ExperimentSpec(workers=1, **TINY), progress=False, resume=True, notice=lines.append,
                             checkpoints=Checkpoints(tmp_path, checkpoint_spec(ExperimentSpec(**TINY))))
    assert lines == [f"resuming: 2 of 2 loops finished earlier, read from {checkpoints.folder}"]
    assert json.dumps(what_ran(resumed), sort_keys=True) == json.dumps(what_ran(local), sort_keys=True)


def test_a_loop_that_raises_on_ray_names_the_loop(ray_instance):
    remote = r"ray::_run_one\(\) \(pid=\d+, .*ValueError: invalid literal"  # Ray's line, then the traceback
    with pytest.raises(RuntimeError, match=rf"(?s)loop the bad one failed on a Ray worker:\n{remote}"):
        run_loops(int, ["1", "x"], 0, engine=RayEngine(), labels=["the good one", "the bad one"])


def test_a_loop_no_ray_node_can_hold_is_refused_before_it_runs(ray_instance):
    # 2**50 bytes of peak and the 500 MiB of a worker: 2**20 GiB + 500/1024 GiB = 1048576.5 GiB.
    with pytest.raises(NotEnoughMemory, match=r"the largest loop \(the huge one\) needs about 1048576\.5 GiB"):
        run_loops(int, ["1"], 0, engine=RayEngine(peaks=[2**50]), labels=["the huge one"])


def test_a_loop_whose_worker_dies_raises_worker_died(ray_instance, monkeypatch):
    monkeypatch.setattr(ray_engine, "RETRIES", 0)  # no rerun: the first death ends the run
    with pytest.raises(WorkerDied, match=r"^Ray lost the dying one, rerun 0 times \(WorkerCrashedError: "):
        run_loops(os._exit, [1], 0, engine=RayEngine(), labels=["the dying one"])


def test_engine_ray_without_ray_installed_names_the_extra(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # what importlib sees when ray is not installed
    with pytest.raises(ValueError, match=r"engine='ray' needs the ray package: pip install 'legiq-torch\[ray\]'"):
        ExperimentSpec(engine="ray", **TINY)
    with pytest.raises(SystemExit) as stopped:
        reproduce(["--engine", "ray", "--runs", "2", "--sizes", "3", "--out", str(tmp_path / "out")])
    assert stopped.value.code == 2
    assert "needs the ray package: pip install 'legiq-torch[ray]'" in capsys.readouterr().err


@pytest.mark.parametrize("fields, message", [
    (dict(engine="spark"), "engine: expected one of 'local', 'ray', got 'spark'"),
    (dict(ray_address="auto"), "ray_address: only engine='ray' connects to a cluster, got 'auto'"),
    (dict(engine="ray", workers=2), "workers: the ray engine runs as many loops at once as the cluster has CPUs"),
])
def test_bad_engine_settings_are_refused(fields, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        ExperimentSpec(**{**TINY, **fields})
