"""A throwaway PostgreSQL server for the tests: ``initdb`` into a temporary folder, started with
``pg_ctl`` on 127.0.0.1 at a free port, stopped and deleted afterwards. The binaries come from
``PATH`` or Debian's ``/usr/lib/postgresql/<version>/bin`` (``.ci/run`` installs Debian's
``postgresql`` where neither has them). PostgreSQL refuses to run as root, so under root the
server runs as the ``postgres`` user (or ``nobody``), which owns the folder."""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

from legiq_torch.observe.server import LOCALHOST, free_port

USER = "legiq"  # the server's superuser, trusted on 127.0.0.1 without a password
SERVER_USERS = ("postgres", "nobody")  # who runs the server when the tests run as root


def postgres_bin() -> Path:
    """The folder of ``initdb`` and ``pg_ctl``: on ``PATH``, else the newest Debian one."""
    found = shutil.which("initdb")
    if found and shutil.which("pg_ctl", path=str(Path(found).parent)):
        return Path(found).parent
    debian = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=lambda p: int(Path(p).parts[-3]))
    if debian:
        return Path(debian[-1]).parent
    raise RuntimeError("PostgreSQL's initdb and pg_ctl are missing (neither on PATH nor in /usr/lib/postgresql/*/bin): "
                       "apt-get install -y postgresql (.ci/run does it)")


def _server_user() -> pwd.struct_passwd | None:
    """The unprivileged user that runs the server under root; ``None`` when the tests are not root."""
    if os.geteuid() != 0:
        return None
    for name in SERVER_USERS:
        with contextlib.suppress(KeyError):
            return pwd.getpwnam(name)
    raise RuntimeError(f"the tests run as root and none of the users {SERVER_USERS} exists to run PostgreSQL")


def _run(command: list[str], user: pwd.struct_passwd | None) -> None:
    as_user = ["runuser", "-u", user.pw_name, "--"] if user else []
    done = subprocess.run(as_user + command, capture_output=True, text=True, timeout=60)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command[:2])} exited {done.returncode}: {done.stderr.strip() or done.stdout}")


@contextlib.contextmanager
def postgres_server() -> Iterator[str]:
    """A fresh PostgreSQL server while the block runs: its URL without a database,
    ``postgresql+psycopg://legiq@127.0.0.1:<port>``."""
    binaries, user = postgres_bin(), _server_user()
    folder = Path(tempfile.mkdtemp(prefix="legiq-postgres-"))  # in /tmp: the server's user can reach it
    try:
        if user:
            os.chown(folder, user.pw_uid, user.pw_gid)
        data, port = folder / "data", free_port()
        _run([str(binaries / "initdb"), "-D", str(data), "-U", USER, "-A", "trust", "-E", "UTF8", "--no-sync"], user)
        options = f"-h {LOCALHOST} -p {port} -k {folder} -c fsync=off -c max_connections=200"
        _run([str(binaries / "pg_ctl"), "start", "-w", "-D", str(data), "-l", str(folder / "log"), "-o", options], user)
        try:
            yield f"postgresql+psycopg://{USER}@{LOCALHOST}:{port}"
        finally:
            _run([str(binaries / "pg_ctl"), "stop", "-D", str(data), "-m", "immediate"], user)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def create_database(server: str, name: str) -> str:
    """A new empty database ``name`` on ``server`` (:func:`postgres_server`): its URL."""
    import psycopg  # deferred: the driver, only for the PostgreSQL tests

    with psycopg.connect(f"host={LOCALHOST} port={server.rsplit(':', 1)[1]} user={USER} dbname=postgres",
                         autocommit=True) as connection:
        connection.execute(f'CREATE DATABASE "{name}"')
    return f"{server}/{name}"
