"""Shared helpers of the browser tests: ``legiq observe serve`` in a subprocess and headless Chromium
(Debian's ``chromium``; ``.ci/run`` installs it where it is missing), driven by Playwright."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx

from legiq_torch.observe.server import LOCALHOST, free_port

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]


def start_server(db: Path, port: int) -> subprocess.Popen:
    """``legiq observe serve --db db --port port`` on 127.0.0.1, once it answers."""
    server = subprocess.Popen([sys.executable, "-m", "legiq_torch.cli", "observe", "serve", "--db", str(db),
                               "--port", str(port)], env={**os.environ, "PYTHONPATH": str(ROOT)},
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise RuntimeError(f"legiq observe serve exited {server.returncode}: {server.stderr.read().decode()}")
        with contextlib.suppress(httpx.TransportError):
            if httpx.get(f"http://{LOCALHOST}:{port}/", timeout=1).status_code == 200:
                return server
        time.sleep(0.05)
    server.kill()
    raise RuntimeError(f"legiq observe serve did not answer on port {port} within 30 s")


@contextlib.contextmanager
def serving(db: Path):
    """The study of ``db`` served by a subprocess while the block runs: ``(base URL, the process)``."""
    port = free_port()
    server = start_server(db, port)
    try:
        yield f"http://{LOCALHOST}:{port}", server
    finally:
        server.kill()
        server.wait(10)


def chromium(playwright):
    if not Path(CHROMIUM).is_file():
        raise RuntimeError(f"{CHROMIUM} is missing: apt-get install -y chromium (.ci/run does it)")
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS, headless=True)


def answer_shown_question(page, goal: int = 0, mode: str = "exploit", confidence: int = 80) -> str:
    """Answers the question on ``page`` and waits for the next one (or the end): the progress line it answered."""
    page.wait_for_selector("#question:not([hidden])")
    asked = page.inner_text("#progress")
    assert page.is_disabled("#submit")  # until a goal and a mode are chosen
    page.check(f"input[name=goal][value='{goal}']")
    page.check(f"input[name=mode][value='{mode}']")
    page.eval_on_selector("#confidence", "(e, v) => { e.value = v; e.dispatchEvent(new Event('input', "
                          "{bubbles: true})); }", confidence)
    page.click("#submit")
    page.wait_for_function("asked => document.getElementById('progress').textContent !== asked", arg=asked)
    return asked
