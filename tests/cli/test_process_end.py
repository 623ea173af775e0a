"""The end of a ``legiq`` process (legiq_torch.cli.process_end): at once, with nothing lost."""

from __future__ import annotations

import subprocess
import sys


def probe(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_exit_process_flushes_the_streams_and_runs_the_atexit_handlers_then_exits_with_the_status():
    done = probe("import atexit, sys\n"
                 "from legiq_torch.cli.process_end import exit_process\n"
                 "atexit.register(lambda: print('handler ran'))\n"
                 "sys.stdout.write('x' * 200000)  # more than a pipe's buffer, still in Python's\n"
                 "sys.stderr.write('to stderr')\n"
                 "exit_process(3)\n")
    assert done.returncode == 3
    assert done.stdout == "x" * 200000 + "handler ran\n"
    assert done.stderr == "to stderr"


def test_exit_process_leaves_the_usual_way_while_another_thread_runs():
    # the interpreter's shutdown joins the thread, so what it does still happens
    done = probe("import threading, time\n"
                 "from legiq_torch.cli.process_end import exit_process\n"
                 "threading.Thread(target=lambda: (time.sleep(0.3), print('thread done'))).start()\n"
                 "exit_process(4)\n")
    assert done.returncode == 4
    assert done.stdout == "thread done\n"


def test_the_module_entry_point_exits_with_the_commands_status():
    done = subprocess.run([sys.executable, "-m", "legiq_torch.cli", "reproduce", "--bogus"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2
    assert "--bogus" in done.stderr
    done = subprocess.run([sys.executable, "-m", "legiq_torch.cli", "--help"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("usage: legiq")
