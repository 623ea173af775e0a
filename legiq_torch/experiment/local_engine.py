"""Running the experiment's batched loops: worker processes, signals, memory (and the checkpoints of
:mod:`legiq_torch.experiment.checkpoints`).

A loop is an opaque picklable job; :func:`run_loops` returns each job's
output in order. Loops run in spawned, single-threaded worker processes
(or in this process with one worker) under these rules:

* **Checkpoints.** With a :class:`~legiq_torch.experiment.checkpoints.Checkpoints`
  folder every finished loop's output is written there at once
  (``loop-{index}.json``, a record naming the spec, the code and the loop),
  so a crash, an interrupt or a killed worker loses only the loops still
  running; ``resume`` reads back the loops whose records verify instead of
  running them again, and runs the others (one line each says why).
* **No orphans.** A worker exits when its parent dies (``PR_SET_PDEATHSIG``
  on Linux, and a thread polling ``os.getppid()`` everywhere); it ignores
  SIGINT, which the parent handles. When the parent stops early (an error,
  SIGINT, SIGTERM turned into :class:`Interrupted` by
  :func:`raise_on_sigterm`) it terminates every worker and waits for them.
* **A dead worker** raises :class:`WorkerDied` with one line naming the loop,
  the signal and, for SIGKILL, the likely cause (the out-of-memory killer).
* **Memory.** Before anything starts, the loops' estimated peaks are
  checked against ``MemAvailable``: the worker count is lowered until the
  largest loops that may run at once fit, and :class:`NotEnoughMemory`
  says so when even one loop does not.

Examples:
    >>> run_loops(str.upper, ["a", "b"], workers=1)
    (['A', 'B'], 1)
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from multiprocessing.connection import wait
from typing import Callable, Sequence

from legiq_torch.experiment.checkpoints import Checkpoints

# Resident memory of a worker before its loop: the interpreter with torch
# and torchrl imported (measured 420 to 440 MiB), rounded up.
WORKER_BASE_BYTES = 500 * 2**20
# Memory kept free for the parent and the rest of the machine.
HEADROOM = 0.9
_PR_SET_PDEATHSIG = 1
# Where the loops run: worker processes of this machine (the default), or Ray
# tasks (:mod:`legiq_torch.experiment.ray_engine`, the optional extra ``ray``).
ENGINES = ("local", "ray")


class Interrupted(KeyboardInterrupt):
    """The run was stopped by SIGTERM (SIGINT raises ``KeyboardInterrupt``)."""


class WorkerDied(RuntimeError):
    """A worker process ended without finishing its loop."""


class NotEnoughMemory(ValueError):
    """Even one loop at a time would exceed the available memory."""


def raise_on_sigterm() -> None:
    """Makes SIGTERM raise :class:`Interrupted` in the main thread, so cleanup runs."""

    def handler(signum, frame):
        raise Interrupted("terminated by SIGTERM")

    signal.signal(signal.SIGTERM, handler)


def available_bytes() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes; ``None`` where unknown."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def fit_workers(peaks: Sequence[int], wanted: int, available: int | None, labels: Sequence[str] = (),
                fewer: str = "--runs") -> int:
    """The most workers, at most ``wanted``, whose concurrent loops fit in ``available`` bytes (the refusal
    names the flag to lower, ``fewer``).

    With ``w`` workers the ``w`` largest loops may run at once, each in a
    worker of :data:`WORKER_BASE_BYTES` plus its peak.

    Raises:
        NotEnoughMemory: the largest loop alone does not fit.

    Examples:
        >>> fit_workers([3 * 2**30, 2 * 2**30, 2**30], wanted=3, available=8 * 2**30)
        2
    """
    if not peaks:
        return 1
    if available is None:
        return max(1, min(wanted, len(peaks)))
    budget = available * HEADROOM
    largest = sorted(peaks, reverse=True)
    for workers in range(max(1, min(wanted, len(peaks))), 0, -1):
        if sum(largest[:workers]) + workers * WORKER_BASE_BYTES <= budget:
            return workers
    worst = max(range(len(peaks)), key=peaks.__getitem__)
    label = f" ({labels[worst]})" if labels else ""
    share = (budget - WORKER_BASE_BYTES) / largest[0]
    raise NotEnoughMemory(
        f"not enough memory: the largest loop{label} needs about {(largest[0] + WORKER_BASE_BYTES) / 2**30:.1f} GiB, "
        f"{available / 2**30:.1f} GiB available; use fewer {fewer} (about {max(0.0, share):.0%} of them would fit)"
    )


def _exit_with_parent(parent: int) -> None:
    """Ends this process when ``parent`` dies (at once on Linux, else within 0.2 s)."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _worker(conn, parent: int, function: Callable, initializer: Callable | None) -> None:
    """A worker: runs ``function(job)`` for each ``(index, job)`` received until ``None``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; it terminates us
    _exit_with_parent(parent)
    if initializer is not None:
        initializer()
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        index, job = task
        try:
            conn.send((index, True, function(job)))
        except Exception:
            conn.send((index, False, traceback.format_exc()))


def _death_line(label: str, exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        name = signal.Signals(-exitcode).name
        hint = "; the out-of-memory killer sends it: try fewer --runs or --workers 1" if name == "SIGKILL" else ""
        return f"a worker died of {name} while running {label}{hint}"
    return f"a worker exited with status {exitcode} while running {label}"


def run_loops(
    function: Callable,
    jobs: Sequence,
    workers: int,
    *,
    initializer: Callable | None = None,
    checkpoints: Checkpoints | None = None,
    resume: bool = False,
    labels: Sequence[str] = (),
    on_done: Callable[[int], None] | None = None,
    engine=None,
    loops: Sequence[dict] = (),
    notice: Callable[[str], None] | None = None,
) -> tuple[list, int]:
    """``[function(job) for job in jobs]`` in ``workers`` processes; returns it and the workers used.

    ``engine`` runs the loops elsewhere instead: an object with the
    :meth:`legiq_torch.experiment.ray_engine.RayEngine.run` method (``workers`` is then
    unused and the count it returns is reported); checkpoints, resume and
    ``on_done`` are this function's, the same for every engine.

    With ``checkpoints`` each output is saved as it arrives, under the job's
    identity ``loops[i]`` (by default ``{"index": i}``), and returned as read
    back and verified from its record (so resumed and fresh outputs are equal);
    ``resume`` takes the checkpointed ones whose records verify without running
    them, and ``notice`` gets one line for each record it rejects (naming the
    loop and why) and one on what it reuses. ``on_done(index)`` is called as
    each loop finishes.

    Raises:
        WorkerDied: a worker process ended during a loop (or the engine lost one).
        RuntimeError: a loop raised in a worker (its traceback in the message).
    """
    outputs: list = [None] * len(jobs)
    identities = list(loops) or [{"index": i} for i in range(len(jobs))]
    done = _resumed(checkpoints, identities, labels, notice) if checkpoints is not None and resume else {}
    for index, output in done.items():
        outputs[index] = output
    pending = [i for i in range(len(jobs)) if i not in done]

    def finish(index: int, output) -> None:
        if checkpoints is not None:
            checkpoints.save(index, output, identities[index])
            output = checkpoints.load(index, identities[index])
        outputs[index] = output
        if on_done is not None:
            on_done(index)

    if engine is not None:
        return outputs, engine.run(function, jobs, pending, initializer, finish, labels)
    workers = max(1, min(workers, len(pending)))
    if workers == 1:
        if initializer is not None and pending:
            initializer()
        for index in pending:
            finish(index, function(jobs[index]))
        return outputs, workers
    _pool(function, jobs, pending, workers, initializer, finish, labels)
    return outputs, workers


def _resumed(checkpoints: Checkpoints, loops: list[dict], labels: Sequence[str],
             notice: Callable[[str], None] | None) -> dict[int, object]:
    """The outputs of the loops whose checkpoints verify, by index; a line to ``notice`` for each record
    rejected and one on what is reused."""
    say = notice or (lambda line: None)

    def rejected(index: int, reason: str) -> None:
        say(f"resuming: recomputing {labels[index] if labels else f'loop {index}'}: its checkpoint {reason}")

    done = checkpoints.finished(loops, rejected)
    if done:
        say(f"resuming: {len(done)} of {len(loops)} loops finished earlier, read from {checkpoints.folder}")
    else:
        say(f"resuming: no loop of this spec finished earlier ({checkpoints.folder}); running all {len(loops)}")
    return done


def _pool(function, jobs, pending, workers, initializer, finish, labels) -> None:
    context = multiprocessing.get_context("spawn")
    queue = list(pending)
    processes = []
    busy: dict = {}  # connection -> (process, index)
    finished = False
    try:
        for _ in range(workers):
            ours, theirs = context.Pipe()
            process = context.Process(target=_worker, args=(theirs, os.getpid(), function, initializer), daemon=True)
            process.start()
            theirs.close()
            processes.append((process, ours))
            index = queue.pop(0)
            ours.send((index, jobs[index]))
            busy[ours] = (process, index)
        while busy:
            ready = wait([c for c in busy] + [p.sentinel for p, _ in busy.values()])
            for conn, (process, index) in list(busy.items()):
                if conn not in ready and process.sentinel not in ready:
                    continue
                try:
                    got, ok, output = conn.recv()
                except (EOFError, OSError):
                    process.join(1.0)
                    label = labels[index] if labels else f"loop {index}"
                    raise WorkerDied(_death_line(label, process.exitcode)) from None
                if not ok:
                    raise RuntimeError(f"loop {labels[index] if labels else index} failed in a worker:\n{output}")
                finish(got, output)
                del busy[conn]
                if queue:
                    index = queue.pop(0)
                    conn.send((index, jobs[index]))
                    busy[conn] = (process, index)
                else:
                    conn.send(None)
        finished = True
    finally:
        for process, conn in processes:
            if finished:
                process.join(5.0)  # told to stop: it exits by itself
            if process.is_alive():
                process.terminate()
        for process, conn in processes:
            process.join(2.0)
            if process.is_alive():
                process.kill()
                process.join()
            conn.close()
