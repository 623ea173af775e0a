"""Output folders that always hold one whole run: build aside, then swap in.

A run writes every file into a fresh folder beside the target
(``.{name}.legiq-tmp-*``, unique per writer), adds ``MANIFEST.json`` (the
seed, the spec and the sha256 of every file of the run), and then swaps the
new folder in with one ``renameat2(RENAME_EXCHANGE)``. An observer of the
target path therefore sees, at every instant, either the complete earlier
folder or the complete new one, never a mix and never nothing:

1. while the run works and writes, the target is untouched;
2. the exchange makes the new folder the target in one step (the earlier one
   now sits at the temporary name);
3. the earlier folder is deleted from the temporary name.

Where the exchange is not available (not Linux, or a file system without
it) the swap is two renames, target away then new in, and for that instant
the target path is absent (still never mixed).

Files of an earlier run (those its manifest names) do not survive; files
that are not a run's (say ``BENCH.md`` from ``legiq bench``) are carried
over by hard link; temporary files older versions left behind are dropped. A folder from before manifests counts ``results.json``,
``REPORT.md`` and the figures ``REPORT.md`` links to as its run.

Swaps of one target are serialised by a lock on its parent folder, so two
writers end with one of the two runs, whole. A temporary folder is locked by
its writer (``flock``) for the writer's life; folders whose lock is free
belong to dead writers and are removed by the next writer.

Examples:
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as parent:
    ...     with OutputFolder(Path(parent) / "out") as folder:
    ...         _ = (folder.path / "results.json").write_text("{}")
    ...         _ = folder.commit({"seed": 0})
    ...     sorted(verify_output(Path(parent) / "out")["files"]), sorted(os.listdir(parent))
    (['results.json'], ['out'])
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import glob
import hashlib
import json
import os
import re
import shutil
import signal
import tempfile
from pathlib import Path

MANIFEST = "MANIFEST.json"
# Names a run writes, with whether each is a folder; an earlier entry of
# another kind (a file named ``figures``) is the user's and stops the run.
RUN_ENTRIES = {"results.json": False, "REPORT.md": False, "figures": True, MANIFEST: False}
_TEMP_TAG = ".legiq-tmp-"
# Temporary files that writers before this module left in the folder itself.
_OLD_DEBRIS = re.compile(r"\.(results\.json\..+|REPORT\.md)\.tmp")
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
NAME_MAX = 255  # bytes of one file name (Linux, macOS)


class OutputError(ValueError):
    """An output location that cannot take a run's files."""


def file_mode(folder: bool = False) -> int:
    """The mode of a new file (or folder) under the process's umask (``0o644``, ``0o755`` under ``022``)."""
    umask = os.umask(0)
    os.umask(umask)
    return (0o777 if folder else 0o666) & ~umask


def check_target(out: str | os.PathLike, entries: dict[str, bool] = RUN_ENTRIES, swapped: bool = True) -> Path:
    """The resolved target folder for ``out``, or an :class:`OutputError` naming the problem.

    The target is new or a folder (an earlier run's, or holding other files)
    whose ``entries`` (name: is a folder) are absent or of that kind; its
    parent must be a folder where a process may create and rename folders
    (it is created when missing). A ``swapped`` target cannot be the current
    folder, a folder above it or a mount point.
    """
    given = Path(out)
    try:
        target = given.resolve()
    except RuntimeError:  # Python 3.11's "Symlink loop from ..." (an OSError ELOOP from 3.13)
        raise OutputError(f"--out: {given} is a symlink loop; expected a folder") from None
    except OSError as error:
        raise OutputError(f"--out: cannot resolve {given} ({error.strerror})") from None
    if len(os.fsencode(target.name)) > NAME_MAX:
        raise OutputError(f"--out: the name {target.name[:40]}... is {len(os.fsencode(target.name))} bytes long; "
                          f"a file name holds at most {NAME_MAX}")
    if target.exists() and not target.is_dir():
        raise OutputError(f"--out: {given} is a file; expected a folder (new, or from an earlier run)")
    for name, is_dir in entries.items():
        entry = target / name
        if entry.exists() and entry.is_dir() != is_dir:
            kind = "a folder" if entry.is_dir() else "a file"
            raise OutputError(f"--out: {entry} is {kind}; the run writes {'a folder' if is_dir else 'a file'} there")
    if not swapped:
        writable = target if target.exists() else target.parent
        if writable.exists() and not os.access(writable, os.W_OK | os.X_OK):
            raise OutputError(f"--out: cannot write in {writable} (permission denied)")
        return target
    if target == Path(target.anchor) or os.path.ismount(target):
        raise OutputError(f"--out: {given} is a mount point; expected a folder inside one")
    cwd = Path.cwd().resolve()
    if target == cwd or target in cwd.parents:
        raise OutputError(f"--out: {given} holds the current folder and cannot be replaced; give a folder inside it")
    parent = target.parent
    existing = next(p for p in (parent, *parent.parents) if p.exists())
    if not existing.is_dir():
        raise OutputError(f"--out: {existing} is a file; expected a folder above {given}")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"--out: cannot create {parent} ({error.strerror})") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"--out: cannot write in {parent} (permission denied)")
    return target


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _files(folder: Path) -> list[str]:
    """Every file under ``folder``, as sorted POSIX paths relative to it."""
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() or p.is_symlink())


def _run_files(folder: Path) -> set[str]:
    """The files of the run held in ``folder``: its manifest's, or a pre-manifest run's."""
    manifest = folder / MANIFEST
    if manifest.is_file():
        try:
            return set(json.loads(manifest.read_text())["files"]) | {MANIFEST}
        except (ValueError, KeyError, TypeError):
            return {MANIFEST}
    owned = {name for name in ("results.json", "REPORT.md") if (folder / name).is_file()}
    if "REPORT.md" in owned:
        text = (folder / "REPORT.md").read_text(errors="replace")
        owned |= {f"figures/{name}" for name in re.findall(r"\(figures/([^)\s]+)\)", text)}
    return owned


def _lock(path: Path) -> int | None:
    """An open descriptor of ``path`` holding its exclusive lock, or ``None`` if another holds it."""
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def hidden_name(target: Path, tag: str, room: int = 0) -> str:
    """The name ``.{name}{tag}`` of a hidden file beside ``target``, its name cut and hashed where the
    name (with ``room`` bytes more for what is appended to it) would pass :data:`NAME_MAX` bytes: a
    legal 250-byte ``--out`` name gets its temporary folders and work folder too.

    Examples:
        >>> hidden_name(Path("reports"), ".legiq-work")
        '.reports.legiq-work'
        >>> len(hidden_name(Path("a" * 250), ".legiq-work"))
        255
    """
    name = target.name
    if len(os.fsencode(f".{name}{tag}")) + room <= NAME_MAX:
        return f".{name}{tag}"
    digest = hashlib.sha256(os.fsencode(name)).hexdigest()[:16]
    while len(os.fsencode(f".{name}-{digest}{tag}")) + room > NAME_MAX:
        name = name[:-1]
    return f".{name}-{digest}{tag}"


# mkdtemp's random part (8) and the "-old" of a swap without the exchange (4): what follows a temp prefix.
_TEMP_ROOM = 12


def remove_unheld(folder: Path) -> bool:
    """Removes ``folder`` unless a live process holds a lock on it (``flock``); whether it did."""
    try:
        fd = _lock(folder)
    except OSError:
        return False
    if fd is None:
        return False  # a live writer's
    try:
        shutil.rmtree(folder, ignore_errors=True)
        return True
    finally:
        os.close(fd)


def remove_stale_temps(target: Path) -> list[Path]:
    """Removes the temporary folders of dead writers beside ``target``; returns them."""
    candidates = target.parent.glob(glob.escape(hidden_name(target, _TEMP_TAG, _TEMP_ROOM)) + "*")
    return [candidate for candidate in candidates if remove_unheld(candidate)]


def _exchange(new: Path, target: Path) -> bool:
    """Atomically swaps the paths ``new`` and ``target``; ``False`` where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    done = renameat2(_AT_FDCWD, os.fsencode(new), _AT_FDCWD, os.fsencode(target), _RENAME_EXCHANGE)
    if done == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(target))


def _carry(old: Path, new: Path, skip: set[str]) -> None:
    """Hard-links (or copies) the files of ``old`` not in ``skip`` into ``new`` where ``new`` has none."""
    for rel in _files(old):
        if rel in skip or _OLD_DEBRIS.fullmatch(rel):
            continue
        source, dest = old / rel, new / rel
        if dest.exists() or any(p.exists() and not p.is_dir() for p in dest.parents if new in p.parents):
            continue
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(source, dest, follow_symlinks=False)
        except OSError:
            shutil.copy2(source, dest, follow_symlinks=False)


@contextlib.contextmanager
def _parent_lock(parent: Path):
    fd = os.open(parent, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def work_dir(target: Path) -> Path:
    """The folder beside ``target`` where unfinished runs keep their finished loops."""
    return target.parent / hidden_name(target, ".legiq-work")


def verify_output(folder: str | os.PathLike) -> dict:
    """The manifest of the run in ``folder`` after checking every file's hash.

    Raises:
        OutputError: no manifest, a file missing, or a hash that differs.
    """
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError) as error:
        raise OutputError(f"{folder}: no readable {MANIFEST} ({error})") from None
    for rel, digest in manifest["files"].items():
        path = folder / rel
        if not path.is_file() or _sha256(path) != digest:
            raise OutputError(f"{path}: missing or not the file of the manifest")
    return manifest


class OutputFolder:
    """A fresh temporary folder beside ``target`` that :meth:`commit` swaps in.

    Leaving the ``with`` block without a commit (an error, an interrupt)
    removes the temporary folder and leaves the target as it was.

    Args:
        target: the output folder; checked with :func:`check_target`.
    """

    def __init__(self, target: str | os.PathLike) -> None:
        self.target = check_target(target)
        remove_stale_temps(self.target)
        self._fd = None
        while self._fd is None:
            prefix = hidden_name(self.target, _TEMP_TAG, _TEMP_ROOM)
            path = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=prefix))
            fd = _lock(path)
            # A dead-writer sweep by another process may have taken it between mkdtemp and the lock.
            if fd is not None and path.exists() and os.stat(path).st_ino == os.fstat(fd).st_ino:
                self._fd, self.path = fd, path
            elif fd is not None:
                os.close(fd)
        os.chmod(self.path, file_mode(folder=True))  # mkdtemp makes it 0o700
        self._discard = self.path  # what close() removes
        self.committed = False

    def commit(self, info: dict) -> Path:
        """Writes the manifest (``info`` plus every file's sha256) and swaps the folder in."""
        files = {rel: _sha256(self.path / rel) for rel in _files(self.path)}
        manifest = {**info, "files": files}
        (self.path / MANIFEST).write_text(json.dumps(manifest, indent=1, allow_nan=True) + "\n")
        os.chmod(self.path / MANIFEST, file_mode())
        signals = {signal.SIGINT, signal.SIGTERM}
        signal.pthread_sigmask(signal.SIG_BLOCK, signals)  # the swap is never cut in half
        try:
            self._swap(files)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, signals)
        return self.target

    def _swap(self, files: dict) -> None:
        with _parent_lock(self.target.parent):
            if self.target.is_dir():
                _carry(self.target, self.path, _run_files(self.target) | set(files) | {MANIFEST})
                if not _exchange(self.path, self.target):
                    self._discard = self.path.with_name(self.path.name + "-old")
                    os.rename(self.target, self._discard)
                    os.rename(self.path, self.target)
            else:
                os.rename(self.path, self.target)
                self._discard = None
        self.committed = True

    def close(self) -> None:
        """Removes the temporary folder (after a commit: the earlier run's) and drops the lock."""
        if self._discard is not None:
            shutil.rmtree(self._discard, ignore_errors=True)
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def json_text(document, level: int = 0) -> str:
    """``document`` as JSON indented by one space per level, but a list of
    scalars (the per-run values) on one line; NaN as ``NaN``.

    Examples:
        >>> print(json_text({"values": [1.5, float("nan")], "cells": [{"id": "a"}]}))
        {
         "values": [1.5, NaN],
         "cells": [
          {
           "id": "a"
          }
         ]
        }
    """
    inner = " " * (level + 1)
    if isinstance(document, dict) and document:
        items = (f"{inner}{json.dumps(k if isinstance(k, str) else json.dumps(k))}: {json_text(v, level + 1)}"
                 for k, v in document.items())
    elif isinstance(document, (list, tuple)) and any(isinstance(v, (dict, list, tuple)) for v in document):
        items = (f"{inner}{json_text(v, level + 1)}" for v in document)
    else:
        return json.dumps(document, allow_nan=True)
    brackets = "{}" if isinstance(document, dict) else "[]"
    return f"{brackets[0]}\n" + ",\n".join(items) + f"\n{' ' * level}{brackets[1]}"


def write_json_atomic(document, path: str | os.PathLike) -> None:
    """Writes ``document`` to ``path`` (as :func:`json_text`) through a unique temporary file and a rename.

    NaN is written as JSON ``NaN`` (Python's ``json`` reads it back). The
    file gets the umask's ordinary mode (``0o644`` under ``022``), not
    ``mkstemp``'s ``0o600``. A failed write (a full disk, a file-size limit)
    raises an ``OSError`` naming ``path`` and leaves no temporary file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(json_text(document) + "\n")
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException as error:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(error, OSError) and error.filename is None:  # a write's ENOSPC or EFBIG names no file
            raise OSError(error.errno, error.strerror, str(path)) from error
        raise
