"""The work folder beside --out: a spec's checkpoints held while a run uses them, stale ones removed."""

from __future__ import annotations

import os
import time

import pytest

from legiq_torch.experiment.output_folders import OutputError
from legiq_torch.experiment.work_folders import STALE_DAYS, check_work_dir, hold, remove_stale


def _spec_folder(work, name: str, days_old: float):
    folder = work / name
    folder.mkdir(parents=True)
    (folder / "loop-000.json").write_text("[]")
    when = time.time() - days_old * 86400
    for path in (folder / "loop-000.json", folder):
        os.utime(path, (when, when))
    return folder


def test_only_folders_untouched_for_days_and_held_by_no_run_are_removed(tmp_path):
    work = tmp_path / ".out.legiq-work"
    old, recent, held, mine = (_spec_folder(work, name, days) for name, days in
                               (("old", STALE_DAYS + 1), ("recent", STALE_DAYS - 1), ("held", 30), ("mine", 30)))
    (work / "a-file").write_text("not a spec's")
    with hold(held):  # another run of that spec is running
        assert remove_stale(work, keep=mine) == [old]
    assert sorted(p.name for p in work.iterdir()) == ["a-file", "held", "mine", "recent"]
    assert remove_stale(work, keep=mine) == [held]  # its run has ended


def test_a_fresh_file_in_an_old_folder_keeps_it(tmp_path):
    work = tmp_path / "work"
    folder = _spec_folder(work, "resumed", STALE_DAYS + 5)
    (folder / "loop-001.json").write_text("[]")  # a loop finished just now
    assert remove_stale(work, keep=work / "other") == [] and folder.exists()


def test_hold_makes_the_folder_and_leaves_nothing_empty_behind(tmp_path):
    folder = tmp_path / "work" / "key"
    with hold(folder):
        assert folder.is_dir()
    assert not (tmp_path / "work").exists()  # a run refused before its first loop leaves no folder
    with hold(folder):
        (folder / "loop-000.json").write_text("[]")
    assert (folder / "loop-000.json").is_file()


def test_hold_refuses_a_folder_it_cannot_make(tmp_path):
    (tmp_path / "work").write_text("x")
    with pytest.raises(OSError):
        with hold(tmp_path / "work" / "key"):
            pass


def test_a_work_folder_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "work").write_text("x")
    with pytest.raises(OutputError, match=f"^--out: {tmp_path / 'work'} \\(where unfinished runs keep"):
        check_work_dir(tmp_path / "work")
    check_work_dir(tmp_path / "new")  # absent: made when a run starts
