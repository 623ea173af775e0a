"""The ray engine: a sweep run as Ray tasks on a local Ray instance the tests start (two CPUs).

ray is in the ``test`` extra, so these tests run wherever the suite does; without
it the module fails to import, loudly.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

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
from legiq_torch.experiment.ray_engine import ClusterUnreachable, RayEngine, connect_cluster, probe_cluster

# One pytest-xdist worker runs them all (--dist loadgroup): one Ray instance at a time on the machine, the module's.
pytestmark = pytest.mark.xdist_group("ray")

ROOT = Path(__file__).resolve().parents[2]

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


def test_a_closed_port_is_refused_at_once_in_one_line():
    # Before: ray.init retried the closed port for 76 s (and ignored Ctrl-C for ~30 s at a time).
    began = time.perf_counter()
    with pytest.raises(ClusterUnreachable, match=r"^ray_address '127.0.0.1:1': cannot connect \(Connection refused\)$"):
        probe_cluster("127.0.0.1:1")
    with pytest.raises(ClusterUnreachable, match=r"^ray_address 'ray://127.0.0.1:1': cannot connect"):
        probe_cluster("ray://127.0.0.1:1")
    assert time.perf_counter() - began < 5


@pytest.fixture
def listener():
    """A TCP port on 127.0.0.1 that accepts connections: ``(port, serve)``, ``serve(reply)`` answering each with ``reply``."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def serve(reply: bytes) -> None:
        def answer():
            connection, _ = server.accept()
            connection.recv(64)
            connection.sendall(reply)
            connection.close()
        threading.Thread(target=answer, daemon=True).start()

    yield server.getsockname()[1], serve
    server.close()


def test_a_port_that_never_answers_is_refused_after_the_timeout(listener):
    port, _ = listener  # the kernel accepts the connection; nothing ever speaks
    began = time.perf_counter()
    with pytest.raises(ClusterUnreachable, match=rf"^ray_address '127.0.0.1:{port}': no answer within 0.5 s"):
        probe_cluster(f"127.0.0.1:{port}", timeout=0.5)
    assert time.perf_counter() - began < 3


def test_a_server_that_is_not_ray_is_refused(listener):
    port, serve = listener
    serve(b"HTTP/1.1 400 Bad Request\r\n\r\n")
    with pytest.raises(ClusterUnreachable, match="something answers there, but not a Ray cluster"):
        probe_cluster(f"127.0.0.1:{port}", timeout=5)


def test_a_ray_cluster_answers_the_probe(ray_instance):
    probe_cluster(ray.get_runtime_context().gcs_address)  # Ray's GCS: a gRPC server on this machine


@pytest.mark.parametrize("address", ["nonsense", "head:port", "head:70000", "http://head:6379"])
def test_a_malformed_address_is_one_line_before_any_work(address):
    with pytest.raises(ValueError, match=rf"^ray_address: expected 'auto', 'local', HOST:PORT or ray://HOST:PORT, got '{address}'$"):
        ExperimentSpec(engine="ray", ray_address=address, **TINY)


def test_reproduce_on_a_closed_port_answers_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(ray, "is_initialized", lambda: False)  # as in a fresh process: the engine connects
    began = time.perf_counter()
    with pytest.raises(SystemExit) as stopped:
        reproduce(["--engine", "ray", "--ray-address", "127.0.0.1:1", "--runs", "2", "--sizes", "3", "--tasks", "classic",
                   "--no-ablation", "--no-figures", "--quiet", "--out", str(tmp_path / "out")])
    assert stopped.value.code == 2 and time.perf_counter() - began < 15
    assert capsys.readouterr().err == ("legiq reproduce: error: ray_address '127.0.0.1:1': cannot connect "
                                       "(Connection refused)\n")
    assert list(tmp_path.iterdir()) == []


class _RayWithoutCluster:
    """What ``ray.init`` does with ``"auto"`` where no cluster runs on the machine (Ray 2.61's words)."""

    @staticmethod
    def init(address=None):
        raise ConnectionError("Could not find any running Ray instance. Please specify the one to connect to by "
                              "setting `--address` flag or `RAY_ADDRESS` environment variable.")


def test_auto_with_no_cluster_is_one_line():
    # Before: ray.init's ConnectionError ended the run with a traceback.
    with pytest.raises(ClusterUnreachable, match=r"^ray_address 'auto': Could not find any running Ray instance\."):
        connect_cluster(_RayWithoutCluster, "auto")


@pytest.mark.slow
@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_while_connecting_ends_the_run_at_once(listener, tmp_path, signum, status):
    # The cluster's port accepts and never answers: the run waits for the greeting (10 s at most), and a
    # signal then ends it at once. Before: ray.init's C++ connect held SIGTERM for about 30 s.
    port, _ = listener
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "from legiq_torch.cli.commands import main; sys.exit(main())")
    args = ["reproduce", "--engine", "ray", "--ray-address", f"127.0.0.1:{port}", "--runs", "2", "--sizes", "3",
            "--tasks", "classic", "--no-ablation", "--no-figures", "--quiet", "--out", str(tmp_path / "out")]
    process = subprocess.Popen([sys.executable, "-c", code, *args], stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
    deadline = time.monotonic() + 120
    while not _connected_to(process.pid, port) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    assert process.poll() is None, process.stderr.read()
    process.send_signal(signum)
    began = time.perf_counter()
    assert process.wait(timeout=30) == status
    # Well under the greeting's 10 s: the signal ended the wait. 6 s, not 3: exiting a process that loaded torch
    # and ray took 4.5 s at load average 7 (2 cores), which failed the suite there.
    assert time.perf_counter() - began < 6
    assert len(process.stderr.read().strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def _connected_to(pid: int, port: int) -> bool:
    """Whether process ``pid`` holds a TCP connection to 127.0.0.1:``port`` (Linux's /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[2].endswith(f":{port:04X}") and fields[9] in inodes:
            return True
    return False
