"""Serving the app in a thread (legiq_torch.observe.server.served) leaves the process's logging as it was."""

from __future__ import annotations

import logging

import httpx

from legiq_torch.observe.app import make_app
from legiq_torch.observe.server import served
from legiq_torch.observe.storage import Storage


def test_a_served_app_leaves_the_processs_logging_handlers_open(tmp_path):
    # Before: uvicorn's default log config (logging.config.dictConfig) closed every handler of the
    # process, pytest's own log-file handler among them, and every later test of that xdist worker
    # failed with "I/O operation on closed file".
    handler = logging.FileHandler(tmp_path / "log")
    logging.getLogger().addHandler(handler)
    try:
        storage = Storage("sqlite://")
        storage.create({"seed": 0, "stimuli": [], "layouts": {}}, {"per_group": 1, "pauses": 1})
        with served(make_app(storage)) as url:
            assert httpx.get(f"{url}/").status_code == 200
        assert handler.stream is not None and not handler.stream.closed
        assert logging.getLogger().handlers.count(handler) == 1
    finally:
        logging.getLogger().removeHandler(handler)
        handler.close()
