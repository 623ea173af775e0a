"""What numba reads from its environment, checked before it loads: ``NUMBA_NUM_THREADS`` and the
on-disk cache of the compiled kernels.

Left to numba, each of these ends a run with a traceback: ``NUMBA_NUM_THREADS=0`` (or ``-1``) fails
numba's import (``x`` is ignored with a warning); a truncated or garbage cache file, an index
(``.nbi``) or a kernel's data (``.nbc``), fails the first call of the kernel with ``UnpicklingError``
(``EOFError``, ``ValueError``, ...), and ``legiq compile`` with it; a cache with no writable place
fails the import of the kernels' modules (``RuntimeError: cannot cache function``). The compiled
backends' modules (:mod:`~legiq_torch.backends.cpu`, :mod:`~legiq_torch.backends.cuda`,
:mod:`~legiq_torch.backends.metrics_walk`) call :func:`prepare_numba` before they import numba, once
per process, which makes these:

* a bad ``NUMBA_NUM_THREADS``: a one-line ``ValueError`` naming the value (:func:`check_numba_threads`;
  :mod:`~legiq_torch.backends.selection` asks it too before it imports numba);
* a cache file numba cannot read (:func:`unreadable_cache_files`): moved aside into a folder
  ``corrupt-<time>-<pid>`` of the cache folder (:func:`repair_cache`) with one warning; numba compiles
  that kernel anew (about 20 s for all of them) and writes it back;
* no writable place for the cache: numba caches into a fresh private folder for this process (and the
  worker processes it starts), with one warning.

This module imports numba only inside :func:`prepare_numba` and :func:`cache_folder`, after the check.

Examples:
    >>> check_numba_threads({"NUMBA_NUM_THREADS": "2"})
    2
    >>> check_numba_threads({"NUMBA_NUM_THREADS": "0"})
    Traceback (most recent call last):
    ValueError: NUMBA_NUM_THREADS: expected an integer >= 1, got '0'
"""

from __future__ import annotations

import atexit
import glob
import os
import pickle
import pickletools
import shutil
import tempfile
import time
import warnings
from pathlib import Path
from typing import Mapping

_prepared = False  # prepare_numba has run in this process


def check_numba_threads(environ: Mapping[str, str] = os.environ) -> int | None:
    """``NUMBA_NUM_THREADS`` of ``environ`` as numba would read it (``None`` where unset), or a one-line
    ``ValueError`` naming a value numba refuses (``0``, ``-1``) or would ignore (``x``, ``1.5``, empty)."""
    text = environ.get("NUMBA_NUM_THREADS")
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"NUMBA_NUM_THREADS: expected an integer >= 1, got {text!r}")
    return value


def _cache_probe() -> None:
    """A function of this folder, for numba's cache locator: where it caches this folder's kernels."""


def cache_folder() -> Path:
    """The folder where numba caches the kernels of ``legiq_torch/backends`` (``$NUMBA_CACHE_DIR/backends_<hash>``,
    else ``__pycache__`` beside them, else numba's user-wide cache), made if missing.

    Raises:
        RuntimeError: numba finds no writable place for it.
    """
    from numba.core.caching import FunctionCache  # deferred: numba loads only after check_numba_threads

    return Path(FunctionCache(_cache_probe).cache_path)


def _index_data_files(index: Path) -> list[str]:
    """The data files the cache index ``index`` names, read as numba reads it (a version, then the
    source stamp and the overloads); raises on anything numba's read would fail on."""
    import numba  # deferred: as cache_folder

    with open(index, "rb") as handle:
        version = pickle.load(handle)
        rest = handle.read()
    if version != numba.__version__:
        return []  # another numba's: this one ignores it and writes its own
    _stamp, overloads = pickle.loads(rest)
    return [str(name) for name in dict(overloads).values()]


def _whole_pickle(path: Path) -> bool:
    """Whether ``path`` holds one whole pickle: its opcodes are walked to ``STOP``, none is run."""
    try:
        for _ in pickletools.genops(path.read_bytes()):
            pass
    except Exception:  # noqa: BLE001 - truncated, garbage, unreadable, a folder: numba's load would fail too
        return False
    return True


def unreadable_cache_files(folder: Path) -> list[Path]:
    """The cache files in ``folder`` that numba would fail on: an index it cannot read (with the data
    files of its kernel), or a data file an index names that is not one whole pickle."""
    bad: list[Path] = []
    for index in sorted(folder.glob("*.nbi")):
        try:
            names = _index_data_files(index)
        except Exception:  # noqa: BLE001 - whatever numba's read would raise
            bad += [index, *sorted(folder.glob(glob.escape(index.name[: -len(".nbi")]) + ".*.nbc"))]
            continue
        bad += [folder / name for name in names if (folder / name).exists() and not _whole_pickle(folder / name)]
    return bad


def repair_cache(folder: Path) -> tuple[Path, int] | None:
    """Moves :func:`unreadable_cache_files` of ``folder`` into ``folder / "corrupt-<time>-<pid>"``;
    returns that folder and how many files went there, ``None`` when every file reads."""
    bad = unreadable_cache_files(folder)
    if not bad:
        return None
    aside = folder / f"corrupt-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    aside.mkdir(exist_ok=True)
    moved = 0
    for path in bad:
        try:
            os.rename(path, aside / path.name)
            moved += 1
        except FileNotFoundError:  # another process moved it first
            continue
    if not moved:
        aside.rmdir()
        return None
    return aside, moved


def _private_cache(reason: str) -> None:
    """Points numba (and the workers this process starts) at a fresh private cache folder, removed at exit."""
    import numba  # deferred: as cache_folder

    private = tempfile.mkdtemp(prefix="legiq-numba-cache-")
    numba.config.CACHE_DIR = private
    os.environ["NUMBA_CACHE_DIR"] = private
    atexit.register(shutil.rmtree, private, True)
    warnings.warn(f"numba's cache has no writable place ({reason}); the compiled kernels compile into "
                  f"{private} for this process (about 20 s; set NUMBA_CACHE_DIR to a writable folder to keep them)",
                  UserWarning, stacklevel=3)


def prepare_numba() -> None:
    """Checks ``NUMBA_NUM_THREADS`` and numba's cache of the compiled kernels, repairing the cache, once
    per process; the compiled backends' modules call it before they import numba (see the module).

    Raises:
        ValueError: a bad ``NUMBA_NUM_THREADS``.
    """
    global _prepared
    if _prepared:
        return
    check_numba_threads()
    try:
        folder = cache_folder()
    except RuntimeError:  # numba's "cannot cache function ...: no locator available"
        _private_cache(f"none of NUMBA_CACHE_DIR, {Path(__file__).parent / '__pycache__'} and numba's user cache")
        folder = cache_folder()
    try:
        repaired = repair_cache(folder)
    except OSError as error:  # the folder cannot be written after all
        _private_cache(f"{folder}: {error.strerror}")
        repaired = None
    if repaired is not None:
        aside, moved = repaired
        warnings.warn(f"numba's cache: {moved} unreadable file(s) of the compiled kernels moved aside to {aside}; "
                      "those kernels compile anew (all of them: about 20 s) and are cached again", UserWarning,
                      stacklevel=3)
    _prepared = True
