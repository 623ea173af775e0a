"""The ``ray`` engine: the experiment's batched loops as Ray tasks, on one machine or a cluster.

Optional: ``pip install 'legiq-torch[ray]'``. :func:`legiq_torch.experiment.local_engine.run_loops`
hands the loops still to run to :meth:`RayEngine.run`, which submits each as
one Ray task and gives each output back to the driver (this process) as it
finishes. So the loops are the local engine's loops, cut the same way (one
batched learner per task, :func:`legiq_torch.experiment.spec.experiment_jobs`); each is a
deterministic function of its inputs, and the results document is the same
whichever engine ran them. What Ray adds:

* **Resources.** A task asks for one CPU (it runs single-threaded, torch and
  the compiled loop alike), its loop's estimated peak memory and, for a CUDA
  device, one GPU; Ray runs as many at once as the nodes hold. A loop that no
  node's memory holds raises :class:`~legiq_torch.experiment.local_engine.NotEnoughMemory`
  before anything is submitted (Ray would wait for it forever).
* **Checkpoints** stay the driver's: each finished loop is saved there as it
  arrives, exactly as with the local engine, so ``--resume`` reuses them
  whichever engine wrote them. Ray's own object store keeps nothing between
  runs.
* **Failures.** A loop lost with its worker or node is run again by Ray
  (:data:`RETRIES` times; it gives the same output), then raises
  :class:`~legiq_torch.experiment.local_engine.WorkerDied`; a loop that raises ends the run
  with ``RuntimeError``. On an error or an interrupt the loops still queued or
  running are cancelled.
* **Connection.** ``address`` is ``ray.init``'s: ``None`` connects where
  ``RAY_ADDRESS`` points, else to the cluster ``ray start`` made on this
  machine, else starts a Ray instance here for the run (and stops it after);
  ``"auto"`` is the same but refuses to start one; ``"host:6379"`` joins a
  cluster's head from one of its nodes; ``"ray://host:10001"`` connects from
  outside it (Ray Client). A Ray session already open in this process
  (``ray.init`` called by the caller) is used as it is and left open.
  Before ``ray.init``, a cluster's address (``host:port``, ``ray://``, or
  ``RAY_ADDRESS``) is asked for the gRPC greeting every Ray server answers
  (:func:`probe_cluster`), for at most :data:`CONNECT_SECONDS`: Ray's own
  connect retries a closed or silent port for minutes, deaf to signals. A
  cluster that does not answer, or that ``ray.init`` refuses, raises
  :class:`ClusterUnreachable`, one line naming the address.

Examples:
    >>> RayEngine(address="auto").address
    'auto'
"""

from __future__ import annotations

import importlib.util
import os
import re
import socket
from dataclasses import dataclass
from typing import Callable, Sequence

from legiq_torch.experiment.local_engine import WORKER_BASE_BYTES, WorkerDied, fit_workers

INSTALL = "pip install 'legiq-torch[ray]'"
# Runs of a loop lost with its worker or node (the out-of-memory killer, a node going away).
RETRIES = 2
_COLOUR = re.compile(r"\x1b\[[0-9;]*m")  # ANSI colour codes
# The longest wait for a cluster's greeting (connect and reply), in seconds.
CONNECT_SECONDS = 10.0
# An address ray.init takes: "auto", "local", or [ray://]HOST:PORT.
_ADDRESS = re.compile(r"(?:ray://)?(?P<host>\[[0-9a-fA-F:.]+\]|[^\s:/\[\]]+):(?P<port>\d{1,5})")
# The client's HTTP/2 connection preface and an empty SETTINGS frame: a gRPC server (Ray's GCS, its
# client server) answers with a SETTINGS frame of its own (frame type 4).
_HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_SETTINGS = 4


class ClusterUnreachable(ValueError):
    """The Ray cluster of ``ray_address`` does not answer, or ``ray.init`` refuses it."""


def check_address(address: str | None) -> None:
    """Raises a one-line ``ValueError`` unless ``address`` is one ``ray.init`` takes: ``None``,
    ``"auto"``, ``"local"``, ``HOST:PORT`` or ``ray://HOST:PORT``.

    Examples:
        >>> check_address("ray://head:10001")
        >>> check_address("head")
        Traceback (most recent call last):
        ValueError: ray_address: expected 'auto', 'local', HOST:PORT or ray://HOST:PORT, got 'head'
    """
    if address is None or address in ("auto", "local"):
        return
    found = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    if found is None or not 0 < int(found["port"]) < 1 << 16:
        raise ValueError(f"ray_address: expected 'auto', 'local', HOST:PORT or ray://HOST:PORT, got {address!r}")


def probe_cluster(address: str, timeout: float = CONNECT_SECONDS) -> None:
    """Raises :class:`ClusterUnreachable` unless a gRPC server (a Ray cluster's GCS, or its Ray
    Client server for ``ray://``) answers at ``address`` (``[ray://]HOST:PORT``) within ``timeout``
    seconds. A signal (Ctrl-C, SIGTERM) interrupts the wait at once."""
    check_address(address)
    found = _ADDRESS.fullmatch(address)
    host, port = found["host"].strip("[]"), int(found["port"])
    try:
        with socket.create_connection((host, port), timeout=timeout) as connection:
            connection.sendall(_HTTP2_HELLO)
            reply = connection.recv(9)
    except socket.timeout:
        raise ClusterUnreachable(f"ray_address {address!r}: no answer within {timeout:g} s") from None
    except OSError as error:
        reason = error.strerror or str(error) or type(error).__name__
        raise ClusterUnreachable(f"ray_address {address!r}: cannot connect ({reason})") from None
    if len(reply) < 9 or reply[3] != _SETTINGS:
        raise ClusterUnreachable(f"ray_address {address!r}: something answers there, but not a Ray cluster "
                                 "(no gRPC greeting)")


def connect_cluster(ray, address: str | None) -> None:
    """``ray.init(address=address)`` after :func:`probe_cluster` of the address it would connect to
    (``address``, else ``RAY_ADDRESS``); raises :class:`ClusterUnreachable` in one line where it fails."""
    target = address if address is not None else os.environ.get("RAY_ADDRESS") or None
    if target not in (None, "auto", "local"):
        probe_cluster(target)
    try:
        ray.init(address=address)
    except (ConnectionError, ValueError) as error:  # no cluster for "auto", an address Ray cannot parse
        shown = target if target is not None else "(none: a new local instance)"
        raise ClusterUnreachable(f"ray_address {shown!r}: {str(error).splitlines()[0]}") from None


def require_ray() -> None:
    """Raises ``ValueError`` naming the extra to install when ray is not importable."""
    if importlib.util.find_spec("ray") is None:
        raise ValueError(f"engine='ray' needs the ray package: {INSTALL} (or pip install 'ray[client]')")


def _run_one(function: Callable, initializer: Callable | None, job):
    """A Ray task: one loop, single-threaded."""
    if initializer is not None:
        initializer()
    return function(job)


@dataclass(frozen=True)
class RayEngine:
    """Runs loops as Ray tasks (see the module docstring).

    Args:
        address: the Ray cluster to connect to (``ray.init``'s ``address``).
        peaks: each loop's estimated peak memory in bytes (as for
            :func:`~legiq_torch.experiment.local_engine.fit_workers`); empty: no memory asked.
        device: the loops' torch device; a CUDA device makes each task ask for a GPU.
    """

    address: str | None = None
    peaks: Sequence[int] = ()
    device: str = "cpu"

    def run(self, function: Callable, jobs: Sequence, pending: Sequence[int], initializer: Callable | None,
            finish: Callable, labels: Sequence[str]) -> int:
        """Runs ``function(jobs[i])`` for each ``i`` in ``pending`` as Ray tasks, calling
        ``finish(i, output)`` as each arrives; returns how many could run at once (the cluster's CPUs)."""
        if not pending:  # every loop resumed from its checkpoint: no cluster needed
            return 1
        require_ray()
        import ray  # the optional extra: imported only when this engine runs

        started = not ray.is_initialized()
        if started:
            connect_cluster(ray, self.address)
        try:
            return self._submit(ray, function, jobs, pending, initializer, finish, labels)
        finally:
            if started:
                ray.shutdown()

    def _submit(self, ray, function, jobs, pending, initializer, finish, labels) -> int:
        label = (lambda i: labels[i]) if labels else (lambda i: f"loop {i}")
        if self.peaks:
            room = max(node["Resources"].get("memory", 0.0) for node in ray.nodes() if node["Alive"])
            fit_workers([self.peaks[i] for i in pending], 1, int(room), [label(i) for i in pending])
        at_once = max(1, min(int(ray.cluster_resources().get("CPU", 1)), len(pending)))
        gpus = 1 if str(self.device).partition(":")[0] == "cuda" else 0  # "cuda", "cuda:1": a torch device's type
        task = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=RETRIES)(_run_one)
        function_ref = ray.put(function)  # shipped once, not with every task
        running = {}  # Ray's reference to a loop's output -> the loop's index
        for i in pending:
            sized = task.options(memory=self.peaks[i] + WORKER_BASE_BYTES) if self.peaks else task
            running[sized.remote(function_ref, initializer, jobs[i])] = i
        try:
            while running:
                ready, _ = ray.wait(list(running), num_returns=1)
                index = running.pop(ready[0])
                try:
                    output = ray.get(ready[0])
                except ray.exceptions.RayTaskError as error:
                    remote = _COLOUR.sub("", str(error))  # Ray's traceback, pid and node, without its colours
                    raise RuntimeError(f"loop {label(index)} failed on a Ray worker:\n{remote}") from None
                except ray.exceptions.RayError as error:
                    raise WorkerDied(f"Ray lost {label(index)}, rerun {RETRIES} times "
                                     f"({type(error).__name__}: {str(error).splitlines()[0]})") from None
                finish(index, output)
        finally:
            for ref in running:
                ray.cancel(ref, force=True)
        return at_once
