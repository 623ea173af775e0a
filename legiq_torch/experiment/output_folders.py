"""Output folders that hold one whole run, and nothing of theirs destroyed: build aside, then move in.

A run writes every file into a fresh folder beside the target
(``.{name}.legiq-tmp-*``, unique per writer) and adds ``MANIFEST.json`` (the
seed, the spec and the sha256 of every file of the run, by its path relative
to the folder). While it works and writes, the target is untouched. The commit
then moves the run in:

* a **new** target: the folder is renamed into place in one step;
* an **earlier run's** folder (one whose ``MANIFEST.json`` verifies, see
  :func:`earlier_run`): file by file. Its manifest goes first (so the folder
  claims no run), each new file replaces its old one with one rename, the
  earlier run's files that the new run does not write are removed (with the
  folders this leaves empty), and the new manifest comes last. Everything
  else in the folder (other files such as ``BENCH.md``, links, FIFOs, empty
  folders, a ``.git``, the modes of the folder and of what it holds) is left
  exactly as it was;
* any other existing folder (not empty, no valid manifest) is **refused**
  before any work, in one line, unless ``overwrite`` is given: then the run's
  files replace those of the same names and nothing else is touched.

So ``MANIFEST.json``, whenever present, describes the files beside it; for
the few renames of a commit the folder has none. SIGINT and SIGTERM wait for
the commit to end; a SIGKILL inside it leaves a folder without a manifest,
which the next run refuses until ``overwrite``. A file of the run that
changed since its manifest, or a file in the way of the new run that is not
the earlier run's, is refused the same way (:class:`OutputError`).

Commits to one target are serialised by a lock on its parent folder, so two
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
import fcntl
import glob
import hashlib
import json
import os
import re
import shutil
import signal
import tempfile
from pathlib import Path, PurePosixPath
from typing import Callable

MANIFEST = "MANIFEST.json"
# Names a run writes, with whether each is a folder; an earlier entry of
# another kind (a file named ``figures``, or a link) is the user's and stops the run.
RUN_ENTRIES = {"results.json": False, "REPORT.md": False, "figures": True, MANIFEST: False}
_TEMP_TAG = ".legiq-tmp-"
_SHA256 = re.compile(r"[0-9a-f]{64}")
OVERWRITE_HINT = "pass --overwrite to write the run into it anyway (its files replace those of the same names; " \
                 "nothing else is touched)"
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

    The target is new or a folder whose ``entries`` (name: is a folder) are
    absent or of that kind (not links); its parent must be a folder where a
    process may create and rename folders (it is created when missing). A
    ``swapped`` target (built aside and moved in) cannot be the current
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
        if entry.is_symlink():
            raise OutputError(f"--out: {entry} is a link; the run writes {'a folder' if is_dir else 'a file'} there")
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


def _entry_problem(folder: Path, rel, digest) -> str | None:
    """Why ``rel: digest`` is not a manifest entry of a file inside ``folder``; ``None`` when it is."""
    if not isinstance(rel, str) or not rel or "\0" in rel:
        return f"names {rel!r}, not a relative path"
    path = PurePosixPath(rel)
    if path.is_absolute() or path.as_posix() != rel or any(part in (".", "..") for part in path.parts):
        return f"names {rel!r}, not a plain relative path inside the folder"
    if rel == MANIFEST or not isinstance(digest, str) or not _SHA256.fullmatch(digest):
        return f"gives {rel!r} {digest!r}, not the sha256 of a file of the run"
    if not (folder / rel).resolve().is_relative_to(folder.resolve()):
        return f"names {rel!r}, which resolves outside the folder"
    return None


def read_manifest(folder: str | os.PathLike) -> dict:
    """The manifest of the run in ``folder``, every file entry checked to be a plain relative path that
    resolves inside it, with a sha256 (the files themselves are not read: see :func:`verify_output`).

    Raises:
        OutputError: no manifest, not JSON, not an object with a ``files`` table, or an entry that is
            absolute, holds ``..`` or resolves outside the folder.
    """
    path = Path(folder) / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except OSError as error:
        raise OutputError(f"{path}: no readable manifest ({error.strerror})") from None
    except ValueError:
        raise OutputError(f"{path}: not JSON") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        raise OutputError(f"{path}: not a manifest (expected an object with a files table)")
    for rel, digest in manifest["files"].items():
        problem = _entry_problem(Path(folder), rel, digest)
        if problem:
            raise OutputError(f"{path}: {problem}")
    return manifest


def verify_output(folder: str | os.PathLike) -> dict:
    """The manifest of the run in ``folder`` after checking every file's hash.

    Raises:
        OutputError: no valid manifest (:func:`read_manifest`), a file missing, or a hash that differs.
    """
    folder = Path(folder)
    manifest = read_manifest(folder)
    for rel, digest in manifest["files"].items():
        path = folder / rel
        if not path.is_file() or _sha256(path) != digest:
            raise OutputError(f"{path}: missing or not the file of the manifest")
    return manifest


def _changed(folder: Path, files: dict[str, str]) -> list[str]:
    """The entries of ``files`` present in ``folder`` but not as the regular file of that sha256."""
    changed = []
    for rel, digest in files.items():
        path = folder / rel
        if path.is_symlink() or path.exists():
            if path.is_symlink() or not path.is_file() or _sha256(path) != digest:
                changed.append(rel)
    return changed


def refuse_foreign(target: Path, overwrite: bool = False, also_ours: Callable[[Path], bool] | None = None) -> dict | None:
    """The manifest of the earlier run in ``target`` (:func:`read_manifest`); ``None`` for a new or empty
    folder, and for a folder without a valid manifest that ``overwrite`` is given for or that ``also_ours``
    says legiq wrote otherwise (another command's document).

    Raises:
        OutputError: ``target`` holds files but no valid manifest: it is not an earlier legiq run, and a
            run would mix its files with someone else's (one line, naming the folder and why).
    """
    try:
        if not target.is_dir() or not any(target.iterdir()):
            return None
        return read_manifest(target)
    except OSError as error:
        raise OutputError(f"--out: cannot read {target} ({error.strerror})") from None
    except OutputError as error:
        if overwrite or (also_ours is not None and also_ours(target)):
            return None
        raise OutputError(f"--out: {target} is not an earlier legiq run ({error}); {OVERWRITE_HINT}") from None


def earlier_run(target: Path, overwrite: bool = False) -> set[str]:
    """The files of the earlier run in ``target`` that a new run replaces or removes (its manifest's and
    the manifest); empty for a new or empty folder.

    Raises:
        OutputError: ``target`` is not an earlier run (:func:`refuse_foreign`), or a file of its run
            changed since the manifest; one line naming it. ``overwrite`` accepts both: then the earlier
            run's files are those its manifest names, if it has a valid one.
    """
    manifest = refuse_foreign(target, overwrite)
    if manifest is None:
        return set()
    changed = _changed(target, manifest["files"])
    if changed and not overwrite:
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise OutputError(f"--out: {target / changed[0]}{more} changed since the run that wrote it (not the file "
                          f"its {MANIFEST} names); move it away or {OVERWRITE_HINT}")
    return set(manifest["files"]) | {MANIFEST}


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


# mkdtemp's random part: what follows a temp prefix.
_TEMP_ROOM = 8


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


def _check_room(new: Path, target: Path, written: set[str], earlier: set[str], overwrite: bool) -> None:
    """Raises :class:`OutputError` when a file of the new run cannot replace what stands at its name in
    ``target``: a folder or a link there (or above it), or, without ``overwrite``, a file not the earlier run's."""
    for rel in sorted(written):
        dest = target / rel
        for above in list(dest.relative_to(target).parents)[-2::-1]:
            if (target / above).is_symlink() or ((target / above).exists() and not (target / above).is_dir()):
                raise OutputError(f"--out: {target / above} is in the way of {rel} (not a folder)")
        if dest.is_dir() and not dest.is_symlink():
            raise OutputError(f"--out: {dest} is a folder; the run writes a file there")
        if (dest.exists() or dest.is_symlink()) and rel not in earlier and not overwrite:
            raise OutputError(f"--out: {dest} is in the way: the run writes it, but it is not the earlier run's "
                              f"(not in its {MANIFEST}); move it away or {OVERWRITE_HINT}")


def _move_in(new: Path, target: Path, written: set[str], earlier: set[str]) -> None:
    """The file-by-file commit into an existing ``target`` (see the module docstring)."""
    (target / MANIFEST).unlink(missing_ok=True)  # from here until the end the folder claims no run
    for rel in sorted(written - {MANIFEST}):
        (target / rel).parent.mkdir(parents=True, exist_ok=True)
        os.replace(new / rel, target / rel)
    for rel in sorted(earlier - written - {MANIFEST}, reverse=True):
        path = target / rel
        if path.is_file() or path.is_symlink():  # never a folder, a FIFO or a device put there since
            path.unlink()
            for folder in path.relative_to(target).parents[:-1]:  # the folders this leaves empty
                try:
                    (target / folder).rmdir()
                except OSError:
                    break
    os.replace(new / MANIFEST, target / MANIFEST)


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


class OutputFolder:
    """A fresh temporary folder beside ``target`` that :meth:`commit` moves in.

    Leaving the ``with`` block without a commit (an error, an interrupt)
    removes the temporary folder and leaves the target as it was.

    Args:
        target: the output folder; checked with :func:`check_target`, and
            refused when it holds files of no earlier run (:func:`earlier_run`).
        overwrite: write into such a folder all the same (files of the run's
            names are replaced; nothing else is touched).
    """

    def __init__(self, target: str | os.PathLike, overwrite: bool = False) -> None:
        self.target = check_target(target)
        self.overwrite = overwrite
        earlier_run(self.target, overwrite)  # refused before any work
        remove_stale_temps(self.target)
        self._fd = None
        while self._fd is None:
            prefix = hidden_name(self.target, _TEMP_TAG, _TEMP_ROOM)
            path = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=prefix))
            # A dead-writer sweep by another process may have taken it between mkdtemp and the lock.
            try:
                fd = _lock(path)
            except FileNotFoundError:
                continue
            if fd is not None and path.exists() and os.stat(path).st_ino == os.fstat(fd).st_ino:
                self._fd, self.path = fd, path
            elif fd is not None:
                os.close(fd)
        os.chmod(self.path, file_mode(folder=True))  # mkdtemp makes it 0o700
        self._discard = self.path  # what close() removes
        self.committed = False

    def commit(self, info: dict) -> Path:
        """Writes the manifest (``info`` plus every file's sha256) and moves the run in.

        Raises:
            OutputError: the target changed since the run began so that it would lose what it did not
                write (:func:`earlier_run`, or a file in the way); nothing is moved.
        """
        files = {rel: _sha256(self.path / rel) for rel in _files(self.path)}
        manifest = {**info, "files": files}
        (self.path / MANIFEST).write_text(json.dumps(manifest, indent=1, allow_nan=True) + "\n")
        os.chmod(self.path / MANIFEST, file_mode())
        signals = {signal.SIGINT, signal.SIGTERM}
        signal.pthread_sigmask(signal.SIG_BLOCK, signals)  # the commit is never cut in half
        try:
            with _parent_lock(self.target.parent):
                if self.target.exists():
                    earlier = earlier_run(self.target, self.overwrite)
                    _check_room(self.path, self.target, set(files) | {MANIFEST}, earlier, self.overwrite)
                    _move_in(self.path, self.target, set(files) | {MANIFEST}, earlier)
                else:
                    os.rename(self.path, self.target)
                    self._discard = None
            self.committed = True
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, signals)
        return self.target

    def close(self) -> None:
        """Removes the temporary folder (after a commit: the folders the files left) and drops the lock."""
        if self._discard is not None:
            shutil.rmtree(self._discard, ignore_errors=True)
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

