"""The end of a ``legiq`` process: once its command has returned, the process exits at once.

The interpreter's own shutdown after a command has nothing left to save: it collects and tears down
every module (torch, numba, scipy: about 400,000 objects after ``legiq reproduce``), which took 0.5 s
of a 2.6 s ``legiq reproduce --no-ablation --no-controls --no-figures`` here. :func:`exit_process`
flushes the standard streams, runs the ``atexit`` handlers (logging's flush, temporary folders'
clean-up) and leaves with ``os._exit``. Where a thread or a worker process still runs, it exits the
usual way instead, so that the interpreter joins them.

Only the entry points call it (``legiq``, ``python -m legiq_torch.cli``); :func:`~legiq_torch.cli.commands.main`
returns its status to a caller in its own process (the tests) as before.
"""

from __future__ import annotations

import atexit
import os
import sys
import threading
from typing import NoReturn

from legiq_torch.cli.commands import main


def exit_process(status: int) -> NoReturn:
    """Ends the process with ``status``: at once where only the main thread runs and no worker process
    is alive (streams flushed, ``atexit`` handlers run), else through ``sys.exit``."""
    multiprocessing = sys.modules.get("multiprocessing")
    if threading.active_count() > 1 or (multiprocessing is not None and multiprocessing.active_children()):
        sys.exit(status)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can reach it
            pass
    atexit._run_exitfuncs()
    os._exit(status)


def legiq() -> NoReturn:
    """The ``legiq`` console command: :func:`~legiq_torch.cli.commands.main`, then :func:`exit_process`."""
    exit_process(main())
