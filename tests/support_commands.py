"""Helper of the command tests: ``legiq`` commands answered in one fresh interpreter, and what it loaded."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The modules an answer given before any work must not load (torch and the numeric libraries; the
# version's reader importlib.metadata, 0.1 s, is also watched, by its full name).
HEAVY = ("torch", "numpy", "numba", "scipy", "torchrl", "tensordict", "matplotlib", "pandas", "importlib.metadata")


def answers_in_a_fresh_process(argvs: list[list[str]]) -> tuple[list[tuple[int, str, str, float]], list[str]]:
    """``main(argv)`` of :mod:`legiq_torch.cli.commands` for each of ``argvs`` in turn, in one fresh interpreter:
    each ``(status, stdout, stderr, seconds)`` (the first timed from before the import), then which of
    :data:`HEAVY` it loaded."""
    probe = ("import contextlib, io, json, sys, time; began = time.perf_counter()\n"
             "from legiq_torch.cli.commands import main\n"
             "answers = []\n"
             f"for argv in {argvs!r}:\n"
             "    out, err = io.StringIO(), io.StringIO()\n"
             "    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):\n"
             "        try: code = main(argv)\n"
             "        except SystemExit as stop: code = stop.code\n"
             "    answers.append((code, out.getvalue(), err.getvalue(), time.perf_counter() - began))\n"
             "    began = time.perf_counter()\n"
             f"loaded = [m for m in {HEAVY!r} if m in sys.modules or m in {{n.split('.')[0] for n in sys.modules}}]\n"
             "print(json.dumps({'answers': answers, 'loaded': loaded}))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout)
    return [tuple(answer) for answer in found["answers"]], found["loaded"]
