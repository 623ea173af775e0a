"""The work folder beside an output folder (:func:`~legiq_torch.experiment.output_folders.work_dir`,
``.{out}.legiq-work``): one folder of checkpoints per spec whose run has not finished, held by the
runs that use it, and the stale ones removed.

A run holds its spec's folder (a shared ``flock``) while it runs; ``--resume`` reuses what it
holds, and a run that finishes removes it. A run that never finishes (interrupted, killed, or of a
spec or code that was then changed) leaves its folder for ``--resume``. Once such a folder is
:data:`STALE_DAYS` days old (its newest file) and no run holds it, the next run into the same
``--out`` removes it (:func:`remove_stale`) and says so: by then its spec, its code or its user
has moved on, and a 150-run N = 9 loop's checkpoint is megabytes.

Examples:
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as root:
    ...     work = Path(root) / ".out.legiq-work"
    ...     old, mine = work / "0123456789abcdef", work / "fedcba9876543210"
    ...     _ = old.mkdir(parents=True), (old / "loop-000.json").write_text("[]")
    ...     os.utime(old / "loop-000.json", (0, 0)); os.utime(old, (0, 0))  # written in 1970
    ...     with hold(mine):
    ...         [p.name for p in remove_stale(work, keep=mine)], sorted(p.name for p in work.iterdir())
    (['0123456789abcdef'], ['fedcba9876543210'])
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
import time
from pathlib import Path
from typing import Iterator

from legiq_torch.experiment.output_folders import OutputError, remove_unheld

STALE_DAYS = 7  # a work folder untouched this long, and held by no run, is removed


def check_work_dir(work: Path) -> None:
    """Raises :class:`~legiq_torch.experiment.output_folders.OutputError` (one line naming ``work``) where the
    work folder cannot hold checkpoints: something else than a folder has its name."""
    if work.exists() and not work.is_dir():
        raise OutputError(f"--out: {work} (where unfinished runs keep their finished loops) is a file, not a "
                          "folder; remove it or choose another --out")


@contextlib.contextmanager
def hold(folder: Path) -> Iterator[None]:
    """Makes ``folder`` (a spec's checkpoints) and holds it for the block: :func:`remove_stale` leaves it
    alone. Raises ``OSError`` naming it where it cannot be made or written in. Left empty (a run refused
    before its first loop), it is removed after the block, and its work folder if that is empty too."""
    folder.mkdir(parents=True, exist_ok=True)
    tempfile.TemporaryFile(dir=folder).close()  # writable: refused now, not at the first finished loop
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)  # shared: two runs of one spec may hold it at once
        yield
    finally:
        os.close(fd)
        for empty in (folder, folder.parent):
            with contextlib.suppress(OSError):  # not empty, or gone
                empty.rmdir()


def _newest(folder: Path) -> float:
    """The latest modification time of ``folder`` and the files in it."""
    times = [folder.stat().st_mtime]
    for path in folder.iterdir():
        with contextlib.suppress(OSError):  # removed meanwhile
            times.append(path.stat().st_mtime)
    return max(times)


def remove_stale(work: Path, keep: Path, days: float = STALE_DAYS) -> list[Path]:
    """Removes the folders of ``work`` but ``keep`` whose newest file is older than ``days`` days and
    that no run holds (:func:`hold`); returns them. Anything else in ``work`` is left alone."""
    if not work.is_dir():
        return []
    removed, limit = [], time.time() - days * 86400
    for folder in sorted(work.iterdir()):
        if folder == keep or folder.is_symlink() or not folder.is_dir():
            continue
        try:
            old = _newest(folder) <= limit
        except OSError:  # removed meanwhile
            continue
        if old and remove_unheld(folder):  # held: a live run uses it
            removed.append(folder)
    return removed
