"""numba's environment, checked before numba loads: a bad ``NUMBA_NUM_THREADS`` is one line, and a
corrupt or unwritable cache of the compiled kernels is moved aside (or replaced) and rebuilt.

The unit tests build cache folders by hand, as numba writes them (an index ``.nbi``: numba's
version pickled, then the source stamp and the overloads; a data file ``.nbc``: one pickle).
The slow tests fill a real cache with ``legiq compile`` in a private ``NUMBA_CACHE_DIR`` and
break it as a crash, a full disk or a bad copy would: on the code before this module every later
run ended with ``UnpicklingError`` (``legiq compile`` included).
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numba
import pytest

from legiq_torch.backends import numba_environment, selection
from legiq_torch.backends.numba_environment import check_numba_threads, repair_cache, unreadable_cache_files
from legiq_torch.cli.commands import main

# One pytest-xdist worker runs them all (--dist loadgroup): the slow tests share the module's filled cache.
pytestmark = pytest.mark.xdist_group("numba_environment")

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("value", ["0", "-1", "x", "1.5", ""])
def test_a_bad_numba_num_threads_is_one_line_naming_the_value(value):
    with pytest.raises(ValueError, match=rf"^NUMBA_NUM_THREADS: expected an integer >= 1, got '{value}'$"):
        check_numba_threads({"NUMBA_NUM_THREADS": value})


def test_a_good_or_absent_numba_num_threads_passes():
    assert check_numba_threads({"NUMBA_NUM_THREADS": "3"}) == 3 and check_numba_threads({}) is None


@pytest.mark.parametrize("value", ["0", "x"])
def test_the_thread_count_and_legiq_compile_refuse_a_bad_numba_num_threads(value, monkeypatch, capsys):
    # numba itself fails its import on "0" (a traceback) and ignores "x" with a warning.
    monkeypatch.setenv("NUMBA_NUM_THREADS", value)
    monkeypatch.setattr(selection, "_threads", None)
    with pytest.raises(ValueError, match=f"NUMBA_NUM_THREADS: expected an integer >= 1, got '{value}'"):
        selection.threads()
    with pytest.raises(SystemExit) as stop:
        main(["compile"])
    assert stop.value.code == 2
    assert capsys.readouterr().err == f"legiq compile: error: NUMBA_NUM_THREADS: expected an integer >= 1, got '{value}'\n"


def _index(folder: Path, base: str, data: dict, version: str = numba.__version__) -> Path:
    """An index as numba writes it: its version, then (source stamp, {key: data file})."""
    path = folder / f"{base}.nbi"
    with open(path, "wb") as handle:
        pickle.dump(version, handle)
        handle.write(pickle.dumps(("stamp", data)))
    return path


def _cache(folder: Path) -> dict[str, Path]:
    """Two kernels' index and data files, all readable."""
    paths = {"a.nbi": _index(folder, "a", {"sig1": "a.1.nbc", "sig2": "a.2.nbc"}),
             "b.nbi": _index(folder, "b", {"sig": "b.1.nbc"})}
    for name in ("a.1.nbc", "a.2.nbc", "b.1.nbc"):
        paths[name] = folder / name
        paths[name].write_bytes(pickle.dumps(("library", name)))
    return paths


def test_a_readable_cache_has_no_unreadable_file(tmp_path):
    _cache(tmp_path)
    (tmp_path / "c.7.nbc").write_bytes(b"garbage of no index")  # numba never reads it
    _index(tmp_path, "d", {"sig": "d.1.nbc"})  # its data file is missing: numba compiles it
    _index(tmp_path, "e", {"sig": "e.1.nbc"}, version="0.1")  # another numba's: ignored, rewritten
    assert unreadable_cache_files(tmp_path) == [] and repair_cache(tmp_path) is None


@pytest.mark.parametrize("damage, bad", [
    ("truncated index", ["a.nbi", "a.1.nbc", "a.2.nbc"]),  # the kernel's data go with its index
    ("garbage index", ["b.nbi", "b.1.nbc"]),
    ("truncated data", ["a.2.nbc"]),
    ("garbage data", ["b.1.nbc"]),
    ("index is a folder", ["b.nbi", "b.1.nbc"]),
])
def test_unreadable_cache_files_are_found_and_moved_aside(tmp_path, damage, bad):
    paths = _cache(tmp_path)
    if damage == "truncated index":
        paths["a.nbi"].write_bytes(paths["a.nbi"].read_bytes()[:20])
    elif damage == "garbage index":
        paths["b.nbi"].write_bytes(b"garbage\n")
    elif damage == "truncated data":
        paths["a.2.nbc"].write_bytes(paths["a.2.nbc"].read_bytes()[:-3])
    elif damage == "garbage data":
        paths["b.1.nbc"].write_bytes(b"garbage\n")  # numba's pickle.loads: ValueError: invalid literal for int()
    else:
        paths["b.nbi"].unlink()
        paths["b.nbi"].mkdir()
    assert sorted(p.name for p in unreadable_cache_files(tmp_path)) == sorted(bad)
    aside, moved = repair_cache(tmp_path)
    assert moved == len(bad) and aside.parent == tmp_path and aside.name.startswith("corrupt-")
    assert sorted(p.name for p in aside.iterdir()) == sorted(bad)
    assert unreadable_cache_files(tmp_path) == []  # what is left reads
    assert sorted(p.name for p in tmp_path.glob("*.nb?")) == sorted(set(paths) - set(bad))


def test_prepare_numba_moves_the_cache_aside_once_with_one_warning(tmp_path, monkeypatch):
    paths = _cache(tmp_path)
    paths["a.1.nbc"].write_bytes(b"\x80\x05garbage")
    monkeypatch.setattr(numba_environment, "_prepared", False)
    monkeypatch.setattr(numba_environment, "cache_folder", lambda: tmp_path)
    with pytest.warns(UserWarning, match=r"^numba's cache: 1 unreadable file\(s\) of the compiled kernels moved aside"):
        numba_environment.prepare_numba()
    numba_environment.prepare_numba()  # once per process: no second look, no second warning
    assert not paths["a.1.nbc"].exists()


def _legiq(cache: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    environ = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache), **env}
    return subprocess.run([sys.executable, "-m", "legiq_torch.cli", *args], capture_output=True, text=True,
                          env=environ, timeout=600)


def _damage(cache: Path, suffix: str, how) -> int:
    # The launcher's files only (cpu._runs, which numba loads first): the run fails on them as on any other
    # kernel's, and rebuilding it alone takes 3 s where every kernel takes 20 s.
    files = sorted(cache.rglob(f"cpu._runs-*.{suffix}"))
    for path in files:
        path.write_bytes(how(path.read_bytes()))
    return len(files)


@pytest.fixture(scope="module")
def filled_cache(tmp_path_factory) -> Path:
    """numba's cache of every kernel, filled by ``legiq compile``."""
    cache = tmp_path_factory.mktemp("numba-cache")
    done = _legiq(cache, "compile")
    assert done.returncode == 0, done.stderr
    return cache


SMALL_RUN = ["reproduce", "--runs", "2", "--sizes", "3", "--tasks", "classic", "--no-ablation", "--no-controls",
             "--no-figures", "--quiet", "--backend", "compiled"]


@pytest.mark.slow
@pytest.mark.parametrize("suffix, how, command, moved", [
    # before: UnpicklingError: pickle data was truncated. A bad index goes aside with its data.
    ("nbi", lambda data: data[:20], ["compile"], [".nbc", ".nbi"]),
    # before: ValueError: invalid literal for int() with base 10
    ("nbc", lambda data: b"garbage\n", SMALL_RUN, [".nbc"]),
], ids=["truncated indexes, legiq compile", "garbage data, a run"])
def test_a_corrupt_cache_is_moved_aside_and_rebuilt(filled_cache, tmp_path, suffix, how, command, moved):
    cache = tmp_path / "cache"
    subprocess.run(["cp", "-r", str(filled_cache), str(cache)], check=True)
    assert _damage(cache, suffix, how) == 1
    done = _legiq(cache, *command, *(["--out", str(tmp_path / "out")] if command == SMALL_RUN else []))
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr.count("\n") == 1 and "unreadable file(s) of the compiled kernels moved aside" in done.stderr
    (folder,) = [p for p in cache.iterdir() if p.name.startswith("backends_")]
    assert unreadable_cache_files(folder) == []  # and rebuilt: the launcher's index and its data again
    assert [len(list(folder.glob(f"cpu._runs-*.{kind}"))) for kind in ("nbi", "nbc")] == [1, 1]
    aside = list(folder.glob("corrupt-*/*.nb?"))
    assert sorted(p.suffix for p in aside) == moved and all(p.name.startswith("cpu._runs-") for p in aside)


@pytest.mark.slow
def test_a_cache_with_no_writable_place_compiles_into_a_private_folder(tmp_path):
    # numba tries its locators in turn and raises "cannot cache function" at the kernels' import when
    # none can write; here the one locator allowed points below a file.
    (tmp_path / "file").write_text("x")
    done = _legiq(tmp_path / "file" / "cache", "compile", NUMBA_CACHE_LOCATOR_CLASSES="numba.core.caching.UserProvidedCacheLocator")
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr.count("\n") == 1 and "numba's cache has no writable place" in done.stderr
    assert "legiq-numba-cache-" in done.stdout  # where it compiled into
