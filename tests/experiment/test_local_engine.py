"""The loop runner: memory-fitted worker counts, checkpoints and resume, dead and failing workers."""

from __future__ import annotations

import json
import signal

import pytest

from legiq_torch.experiment.checkpoints import Checkpoints
from legiq_torch.experiment.local_engine import WORKER_BASE_BYTES, NotEnoughMemory, WorkerDied, fit_workers, run_loops

GIB = 2**30


def test_fit_workers_lowers_the_count_until_the_largest_concurrent_loops_fit():
    base = WORKER_BASE_BYTES
    # 8 GiB * 0.9 = 7.2 GiB: three workers need 6 GiB + 3 bases (> 7.2), two need 5 GiB + 2 bases (< 7.2).
    assert fit_workers([3 * GIB, 2 * GIB, GIB], wanted=3, available=8 * GIB) == 2
    assert fit_workers([GIB, GIB], wanted=4, available=None) == 2  # unknown memory: as asked, at most one per loop
    assert fit_workers([GIB], wanted=1, available=int((GIB + base) / 0.9) + 1) == 1


def test_a_loop_too_large_for_memory_is_refused_with_one_line_suggesting_fewer_runs():
    # 10 GiB + a 0.49 GiB worker = 10.5 GiB; (4 * 0.9 - 0.49) / 10 = 31% of the runs would fit.
    with pytest.raises(NotEnoughMemory, match=r"^not enough memory: the largest loop \(the big one\) needs about "
                                              r"10\.5 GiB, 4\.0 GiB available; use fewer --runs \(about 31% of them"):
        fit_workers([10 * GIB, GIB], wanted=2, available=4 * GIB, labels=["the big one", "small"])


def test_finished_loops_are_checkpointed_and_resumed_without_running_again(tmp_path):
    work = tmp_path / "work"
    checkpoints = Checkpoints(work, {"spec": 1})
    outputs, _ = run_loops(str.upper, ["a", "b"], workers=1, checkpoints=checkpoints)
    assert outputs == ["A", "B"]
    checkpoints.path(1).unlink()  # as if the run died before its second loop finished
    ran = []
    outputs, _ = run_loops(str.upper, ["a", "b"], workers=1, checkpoints=checkpoints, resume=True,
                           on_done=ran.append)
    assert outputs == ["A", "B"] and ran == [1]
    assert checkpoints.load(0) == "A" and json.loads(checkpoints.path(0).read_text())["output"] == "A"
    assert Checkpoints(work, {"spec": 2}).folder != checkpoints.folder  # another spec: other checkpoints
    (checkpoints.folder / ".loop-001.json.x1y2.tmp").write_text('"B')  # a writer killed mid-write left this
    checkpoints.remove()
    assert not work.exists()  # the work folder goes with its last checkpoints and the stray temporary file


def test_a_worker_killed_by_sigkill_is_named_with_a_memory_hint():
    with pytest.raises(WorkerDied, match=r"a worker died of SIGKILL while running loop \d; the out-of-memory "
                                         r"killer sends it: try fewer --runs or --workers 1"):
        run_loops(signal.raise_signal, [signal.SIGKILL, signal.SIGKILL], workers=2)


def test_an_error_in_a_worker_is_raised_with_its_traceback():
    with pytest.raises(RuntimeError, match=r"loop 0 failed in a worker:\n(.|\n)*ValueError: invalid literal"):
        run_loops(int, ["x", "1"], workers=2)
