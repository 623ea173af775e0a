"""Helpers of the output-folder tests: a folder's exact state, and the entries a user's folder may hold
that a run must leave as they are (a git repository, empty folders, a FIFO, private modes, links)."""

from __future__ import annotations

import hashlib
import os
import stat
import subprocess
from pathlib import Path


def snapshot(folder: Path, leave_out: set[str] = frozenset()) -> dict:
    """Everything under ``folder`` (itself included, as "."), not following links: each entry's kind,
    mode and content (a file's sha256, a link's target), less the paths ``leave_out``."""
    entries = {}
    for path in [folder, *folder.rglob("*")]:
        rel = path.relative_to(folder).as_posix()
        if rel in leave_out:
            continue
        info = os.lstat(path)
        if stat.S_ISLNK(info.st_mode):
            content = os.readlink(path)
        elif stat.S_ISREG(info.st_mode):
            content = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            content = None
        entries[rel] = (stat.S_IFMT(info.st_mode), stat.S_IMODE(info.st_mode), content)
    return entries


def _git(folder: Path) -> None:
    """A git repository with a commit: its .git holds empty folders (branches, objects/info, objects/pack,
    refs/tags) besides its files."""
    (folder / "code.py").write_text("x = 1\n")
    for args in (["init", "-q"], ["add", "code.py"], ["-c", "user.name=a", "-c", "user.email=a@b", "commit", "-qm", "c"]):
        subprocess.run(["git", *args], cwd=folder, check=True, capture_output=True)
    assert (folder / ".git" / "refs" / "tags").is_dir() and not any((folder / ".git" / "refs" / "tags").iterdir())


def _empty_folder(folder: Path) -> None:
    (folder / "empty" / "deeper").mkdir(parents=True)


def _fifo(folder: Path) -> None:
    os.mkfifo(folder / "pipe")


def _private_modes(folder: Path) -> None:
    folder.chmod(0o750)
    (folder / "private").mkdir()
    (folder / "private" / "key").write_text("k")
    (folder / "private" / "key").chmod(0o600)
    (folder / "private").chmod(0o700)


def _links(folder: Path) -> None:
    (folder / "notes.txt").write_text("mine")
    (folder / "to-notes").symlink_to("notes.txt")
    (folder / "dangling").symlink_to("nowhere")
    (folder / "to-root").symlink_to("/")


FOREIGN = {"git repository": _git, "empty folder": _empty_folder, "FIFO": _fifo, "private modes": _private_modes,
           "links": _links}
