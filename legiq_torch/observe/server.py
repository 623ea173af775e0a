"""Serving the web app with uvicorn: on ``127.0.0.1`` unless told otherwise, in the foreground
(``legiq observe serve``) or in a thread for as long as a ``with`` block runs (the simulated
observers, the tests).

Examples:
    >>> 1024 <= free_port() < 65536
    True
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Iterator

import uvicorn

LOCALHOST = "127.0.0.1"


def free_port(host: str = LOCALHOST) -> int:
    """A TCP port free on ``host`` now."""
    with socket.socket() as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


def serve(app, host: str = LOCALHOST, port: int = 8000) -> None:
    """Serves ``app`` on ``host:port`` until interrupted."""
    uvicorn.run(app, host=host, port=port, log_level="warning")


@contextlib.contextmanager
def served(app, host: str = LOCALHOST, timeout: float = 10.0) -> Iterator[str]:
    """``app`` served in a thread on a free port of ``host`` while the block runs: its base URL."""
    port = free_port(host)
    # log_config None: uvicorn's own (logging.config.dictConfig) would close every logging handler of
    # this process, whose logging is its caller's, not the server's.
    server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning", log_config=None))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError(f"server: uvicorn did not start on {host}:{port} within {timeout:.0f} s")
        time.sleep(0.01)
    try:
        yield f"http://{host}:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout)
