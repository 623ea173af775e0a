"""Fault injection on small runs: killed parents and workers, interrupts, two writers, a file-size limit
and a full disk, a closed stdout, stale and unwritable work folders, a long output name.

Each test checks that the output folder then holds exactly one consistent run
(its manifest's hashes match) or the untouched earlier one, that what the folder
held beside the run (a git repository, empty folders, a FIFO, private modes,
links) is exactly as it was, and that no process of the run survives. The runs are real ``legiq reproduce`` processes
(``--runs 2 --sizes 3 --no-ablation``), so the file is marked slow.
"""

from __future__ import annotations

import errno
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from legiq_torch.experiment.output_folders import verify_output, work_dir
from support_folders import FOREIGN, snapshot

# One pytest-xdist worker runs them all (--dist loadgroup): the tests share the module's `earlier` run.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("faults")]
SMALL = ["--runs", "2", "--sizes", "3", "--no-ablation", "--quiet", "--workers", "2"]
CODE = "import sys; from legiq_torch.cli.commands import main; sys.exit(main())"
# The run under test takes Ctrl-C as a terminal gives it (KeyboardInterrupt), even where the suite
# itself was started in the background, whose children inherit SIGINT ignored.
INTERRUPTIBLE = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); " + CODE
TIMEOUT = 300


def start(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", INTERRUPTIBLE, "reproduce", *SMALL, "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _stat(pid: int) -> tuple[int, str] | None:
    """(parent pid, state) of a live process; None when it is gone or a zombie."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return (int(fields[1]), fields[0]) if fields[0] != "Z" else None


def descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (stat := _stat(int(entry.name))) is not None:
            children.setdefault(stat[0], []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def workers_of(pid: int) -> list[int]:
    return [p for p in descendants(pid) if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]


def wait_for(condition, what: str, process: subprocess.Popen | None = None, timeout: float = TIMEOUT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if process is not None and process.poll() is not None:
            pytest.fail(f"the run ended (status {process.returncode}) before {what}: {process.stderr.read()}")
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


def assert_none_survive(pids: set[int], within: float = 30.0) -> None:
    # A worker orphaned while still importing torch exits as soon as its import ends.
    wait_for(lambda: not any(_stat(p) for p in pids) or None, f"the end of processes {sorted(pids)}", timeout=within)


def checkpoints(out: Path) -> list[Path]:
    return list(work_dir(out.resolve()).glob("*/loop-*.json"))


def temp_results(out: Path) -> list[Path]:
    """The new run's results.json in its temporary folder, before the swap: once swapped, that folder's
    name holds the earlier run (its manifest included) until it is removed."""
    return [p for p in out.parent.glob(f".{out.name}.legiq-tmp-*/results.json")
            if not (p.parent / "MANIFEST.json").exists()]


def _cells(folder: Path) -> str:
    return json.dumps(json.loads((folder / "results.json").read_text())["cells"], sort_keys=True)


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A finished run of the small spec (seed 0), with figures."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    done = subprocess.run([sys.executable, "-c", CODE, "reproduce", *SMALL, "--out", str(out)],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture
def out(tmp_path, earlier) -> Path:
    """A copy of the earlier run with a user's entries beside it (:data:`support_folders.FOREIGN`), the
    target of the run under test."""
    target = tmp_path / "out"
    shutil.copytree(earlier, target)
    for make in FOREIGN.values():
        make(target)
    return target


def assert_untouched(out: Path, earlier: Path, before: dict) -> None:
    """``out`` holds the earlier run, and everything else it held (``before``: its snapshot), as it was."""
    assert verify_output(out) == verify_output(earlier)
    assert snapshot(out) == before


def beside_the_run(out: Path) -> dict:
    """The snapshot of what ``out`` holds that is not its run's (the run's files and its figures folder)."""
    return snapshot(out, set(verify_output(out)["files"]) | {"MANIFEST.json", "figures"})


POINTS = {
    "workers started": lambda p, out: len(workers_of(p.pid)) == 2,
    "a loop checkpointed": lambda p, out: checkpoints(out),
    "figure stage": lambda p, out: temp_results(out),
}


@pytest.mark.parametrize("point", list(POINTS))
def test_a_killed_parent_leaves_no_process_and_the_earlier_folder_or_a_new_whole_one(out, earlier, point):
    before = snapshot(out)
    process = start(out, "--seed", "5")
    family = wait_for(lambda: descendants(process.pid) if POINTS[point](process, out) else None, point, process)
    family |= descendants(process.pid)
    process.kill()
    process.wait()
    assert_none_survive(family)
    assert_untouched(out, earlier, before)


def test_finished_loops_of_a_killed_run_are_resumed_and_give_the_same_results(out, earlier):
    foreign = beside_the_run(out)
    process = start(out)
    wait_for(lambda: checkpoints(out), "a loop checkpointed", process)
    family = descendants(process.pid)
    process.kill()
    process.wait()
    assert_none_survive(family)
    done = subprocess.run([sys.executable, "-c", CODE, "reproduce", *SMALL, "--out", str(out), "--resume",
                           "--no-figures"], capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr
    assert "resuming: " in done.stderr and " of 2 loops finished earlier" in done.stderr
    assert verify_output(out)["seed"] == 0 and _cells(out) == _cells(earlier) and beside_the_run(out) == foreign
    assert not work_dir(out.resolve()).exists()  # the checkpoints go once the run is in place
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]  # no temporary folder either


@pytest.mark.parametrize("signum, status, point", [(signal.SIGTERM, 143, "workers started"),
                                                   (signal.SIGINT, 130, "figure stage")])
def test_sigterm_or_sigint_ends_the_run_promptly_with_one_line(out, earlier, signum, status, point):
    before = snapshot(out)
    process = start(out, "--seed", "5")
    wait_for(lambda: POINTS[point](process, out), point, process)
    family = descendants(process.pid)
    sent = time.monotonic()
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert time.monotonic() - sent < 10, "the run kept going after the signal"
    assert process.returncode == status, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "interrupted; " in lines[0] and "left as it was" in lines[0]
    assert_none_survive(family, within=5)
    assert_untouched(out, earlier, before)
    kept = [work_dir(out).name] if checkpoints(out) else []  # the finished loops, for --resume
    assert sorted(p.name for p in out.parent.iterdir()) == sorted(["out", *kept])


def test_a_worker_killed_by_sigkill_ends_the_run_with_one_line_and_a_memory_hint(out, earlier):
    before = snapshot(out)
    process = start(out, "--seed", "5")
    workers = wait_for(lambda: workers_of(process.pid) if len(workers_of(process.pid)) == 2 else None,
                       "workers started", process)
    family = descendants(process.pid)
    os.kill(workers[0], signal.SIGKILL)
    _, stderr = process.communicate(timeout=60)
    lines = stderr.strip().splitlines()
    # The kill may land before the worker took a loop (it then dies idle, still mid-run for the pool).
    assert process.returncode == 1 and len(lines) == 1, stderr
    assert "a worker died of SIGKILL while running the " in lines[0] and "out-of-memory killer" in lines[0]
    assert "finished loops kept in" in lines[0] and "--resume" in lines[0]
    assert_none_survive(family, within=5)
    assert_untouched(out, earlier, before)


def test_two_writers_on_one_folder_leave_one_whole_run(out):
    # One writes figures and REPORT.md, the other results.json only: whichever swaps in last,
    # the folder holds exactly its files (no REPORT.md of the other next to its results.json).
    foreign = beside_the_run(out)
    # One process each (the last --workers wins): the race is between the two writers, not their workers.
    first = start(out, "--seed", "1", "--workers", "1")
    second = start(out, "--seed", "2", "--no-figures", "--workers", "1")
    for process in (first, second):
        _, stderr = process.communicate(timeout=TIMEOUT)
        assert process.returncode == 0, stderr
    manifest = verify_output(out)
    assert manifest["seed"] in (1, 2)
    assert json.loads((out / "results.json").read_text())["seed"] == manifest["seed"]
    run_files = [out / "results.json", out / "REPORT.md", *out.glob("figures/*")]
    assert sorted(p.relative_to(out).as_posix() for p in run_files if p.exists()) == sorted(manifest["files"])
    assert beside_the_run(out) == foreign
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]


def _file_size_limit(limit: int):
    """A ``preexec_fn``: files of the child may grow to ``limit`` bytes (a write past it fails EFBIG; Python
    ignores the SIGXFSZ that comes with it)."""
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


@pytest.mark.parametrize("limit", [2000, 600_000], ids=["at the first checkpoint", "at results.json"])
def test_a_file_size_limit_mid_write_leaves_the_earlier_folder_as_it_was_and_no_temporary_folder(out, earlier,
                                                                                                 limit):
    # The small spec's loops are checkpointed in about 310 and 345 kB, its results.json takes about 785 kB.
    before = snapshot(out)
    done = subprocess.run([sys.executable, "-c", CODE, "reproduce", *SMALL, "--out", str(out), "--seed", "5"],
                          capture_output=True, text=True, timeout=TIMEOUT,
                          preexec_fn=_file_size_limit(limit))
    assert done.returncode != 0 and "File too large" in done.stderr, done.stderr  # EFBIG, Python ignores SIGXFSZ
    assert_untouched(out, earlier, before)
    assert sorted(p.name for p in out.parent.iterdir()) in (["out"], sorted(["out", work_dir(out).name]))


def test_a_file_size_limit_mid_run_is_one_line_naming_the_file(out, earlier):
    # 64 KiB: the first loop's checkpoint (about 300 kB) is refused. Before: a traceback.
    before = snapshot(out)
    done = subprocess.run([sys.executable, "-c", CODE, "reproduce", *SMALL, "--seed", "5", "--out", str(out)],
                          capture_output=True, text=True, timeout=TIMEOUT, preexec_fn=_file_size_limit(64 * 1024))
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert re.match(rf"legiq reproduce: cannot write {re.escape(str(work_dir(out)))}/\w+/loop-\d+\.json \(File too "
                    r"large\); .* left as it was", lines[0]), lines[0]
    assert_untouched(out, earlier, before)
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]  # no temporary folder, no empty work folder


def test_a_full_disk_mid_run_is_one_line_naming_the_file(out, earlier, monkeypatch, capsys):
    from legiq_torch.cli import commands

    def full(document, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    before = snapshot(out)
    monkeypatch.setattr(commands, "write_json_atomic", full)  # results.json, after the loops
    status = commands.main(["reproduce", *SMALL, "--workers", "1", "--no-controls", "--seed", "5", "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 1 and err.count("\n") == 1, err
    assert "cannot write " in err and "results.json (No space left on device);" in err and "left as it was" in err
    assert_untouched(out, earlier, before)


def test_a_closed_stdout_is_one_line_and_the_run_is_written(tmp_path):
    # `legiq reproduce ... | true`: the reader is gone when the closing line is printed. Before: a traceback.
    process = subprocess.Popen([sys.executable, "-c", CODE, "reproduce", *SMALL, "--workers", "1", "--no-figures",
                                "--out", str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    process.stdout.close()
    stderr = process.stderr.read()
    assert process.wait(timeout=TIMEOUT) == 1
    assert stderr == "legiq reproduce: stdout was closed (broken pipe); its lines were not all printed\n"
    assert verify_output(tmp_path / "out")["seed"] == 0


def test_stale_work_folders_are_removed_and_said_so(tmp_path, capsys):
    from legiq_torch.cli.commands import main

    work = work_dir(tmp_path / "out")
    stale, recent = work / "0123456789abcdef", work / "fedcba9876543210"
    for folder in (stale, recent):
        folder.mkdir(parents=True)
        (folder / "loop-000.json").write_text("[]")
    month_ago = time.time() - 30 * 86400
    for path in (stale / "loop-000.json", stale):
        os.utime(path, (month_ago, month_ago))
    assert main(["reproduce", *SMALL, "--workers", "1", "--no-controls", "--no-figures", "--out",
                 str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert f"removed 1 stale work folder(s) of runs that never finished (untouched for 7+ days, held by no run) " \
           f"from {work}" in err
    assert sorted(p.name for p in work.iterdir()) == [recent.name]  # the recent one stays for its --resume


def test_an_unwritable_checkpoint_folder_is_refused_before_any_loop(tmp_path, monkeypatch, capsys):
    from legiq_torch.cli.commands import main
    from legiq_torch.experiment import work_folders

    def read_only(dir):  # what a read-only folder answers (root writes anywhere, so it is staged)
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), dir)

    monkeypatch.setattr(work_folders.tempfile, "TemporaryFile", read_only)
    with pytest.raises(SystemExit) as stop:
        main(["reproduce", *SMALL, "--workers", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1
    assert err.startswith(f"legiq reproduce: error: --out: cannot keep checkpoints in {work_dir(tmp_path / 'out')}/")
    assert err.endswith("(Permission denied)\n")


def test_a_250_byte_out_name_runs(tmp_path):
    # Legal (255 is the limit), refused before: the temporary folder's prefix pushed it past 255.
    from legiq_torch.cli.commands import main

    out = tmp_path / ("o" * 250)
    assert main(["reproduce", *SMALL, "--workers", "1", "--no-controls", "--no-figures", "--out", str(out)]) == 0
    assert verify_output(out)["seed"] == 0 and sorted(p.name for p in tmp_path.iterdir()) == [out.name]
