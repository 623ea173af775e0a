"""Output folders: built aside, swapped in whole with a manifest, nothing stale left."""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path

import pytest

from legiq_torch.experiment.output_folders import (
    MANIFEST,
    OutputError,
    OutputFolder,
    check_target,
    hidden_name,
    json_text,
    verify_output,
    work_dir,
    write_json_atomic,
)


def _write_run(target, files: dict[str, str], seed: int = 0):
    with OutputFolder(target) as folder:
        for rel, text in files.items():
            (folder.path / rel).parent.mkdir(parents=True, exist_ok=True)
            (folder.path / rel).write_text(text)
        folder.commit({"seed": seed})


def _siblings(tmp_path) -> list[str]:
    return sorted(p.name for p in tmp_path.iterdir())


def test_a_committed_folder_holds_exactly_the_runs_files_with_their_hashes(tmp_path):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}", "REPORT.md": "r", "figures/a.png": "a"})
    manifest = verify_output(target)
    assert sorted(manifest["files"]) == ["REPORT.md", "figures/a.png", "results.json"]
    assert manifest["seed"] == 0
    assert _siblings(tmp_path) == ["out"]  # no temporary folder left


def test_files_of_the_earlier_run_do_not_survive_but_foreign_files_do(tmp_path):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}", "REPORT.md": "old", "figures/behind.png": "b", "figures/a.png": "a"})
    (target / "BENCH.md").write_text("bench")  # written by `legiq bench`, not part of the run
    (target / "figures" / "bench_throughput.png").write_text("plot")
    _write_run(target, {"results.json": '{"new": 1}', "figures/a.png": "A"}, seed=1)
    assert sorted(str(p.relative_to(target)) for p in target.rglob("*") if p.is_file()) == [
        "BENCH.md", MANIFEST, "figures/a.png", "figures/bench_throughput.png", "results.json"]
    assert verify_output(target)["seed"] == 1 and (target / "BENCH.md").read_text() == "bench"


def test_a_folder_from_before_manifests_loses_its_run_and_temporary_files_but_keeps_the_rest(tmp_path):
    target = tmp_path / "out"
    (target / "figures").mkdir(parents=True)
    (target / "results.json").write_text("{}")
    (target / "REPORT.md").write_text("![x](figures/old.png)")
    (target / "figures" / "old.png").write_text("o")
    (target / "figures" / "bench_throughput.png").write_text("b")
    (target / ".results.json.k2x9.tmp").write_text("{")  # debris of the old writers' temporary files
    (target / ".REPORT.md.tmp").write_text("#")
    _write_run(target, {"results.json": "{}"})
    assert sorted(str(p.relative_to(target)) for p in target.rglob("*") if p.is_file()) == [
        MANIFEST, "figures/bench_throughput.png", "results.json"]


def test_leaving_without_a_commit_keeps_the_earlier_folder_and_removes_the_temporary_one(tmp_path):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}"})
    before = verify_output(target)
    with pytest.raises(KeyboardInterrupt):
        with OutputFolder(target) as folder:
            (folder.path / "results.json").write_text("half")
            raise KeyboardInterrupt
    assert verify_output(target) == before and _siblings(tmp_path) == ["out"]


def test_a_dead_writers_temporary_folder_is_removed_by_the_next_writer(tmp_path):
    target = tmp_path / "out"
    stale = tmp_path / ".out.legiq-tmp-dead"
    stale.mkdir()  # nobody holds its lock: its writer died
    (stale / "results.json").write_text("partial")
    live = OutputFolder(target)  # a live writer: its folder is locked and must stay
    _write_run(target, {"results.json": "{}"})
    assert not stale.exists() and live.path.exists()
    live.close()
    assert _siblings(tmp_path) == ["out"]


def test_two_writers_swapping_at_once_leave_one_whole_run(tmp_path):
    target = tmp_path / "out"
    files = {f"figures/{i}.png": "x" * 1000 for i in range(20)}

    def writer(seed: int) -> None:
        _write_run(target, {**files, "results.json": json.dumps({"seed": seed})}, seed)

    for _ in range(5):
        threads = [threading.Thread(target=writer, args=(seed,)) for seed in (1, 2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        manifest = verify_output(target)
        assert json.loads((target / "results.json").read_text())["seed"] == manifest["seed"]
        assert _siblings(tmp_path) == ["out"]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: (p / "out").write_text("x"), "is a file; expected a folder"),
        (lambda p: (p / "parent").write_text("x"), "parent is a file; expected a folder above"),
        (lambda p: (p / "out" / "figures").parent.mkdir() or (p / "out" / "figures").write_text("x"),
         "figures is a file; the run writes a folder there"),
        (lambda p: (p / "out" / "results.json").mkdir(parents=True), "results.json is a folder"),
    ],
)
def test_bad_targets_are_refused_with_one_line_naming_the_path(tmp_path, make, message):
    make(tmp_path)
    target = tmp_path / "parent" / "out" if "parent" in message else tmp_path / "out"
    with pytest.raises(OutputError, match=message):
        check_target(target)


def test_the_current_folder_is_not_swapped(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="holds the current folder"):
        check_target(".")


def test_results_json_gets_the_same_mode_as_other_files(tmp_path):
    write_json_atomic({"a": 1}, tmp_path / "results.json")
    (tmp_path / "REPORT.md").write_text("r")
    assert os.stat(tmp_path / "results.json").st_mode == os.stat(tmp_path / "REPORT.md").st_mode


def test_a_file_that_changed_after_the_manifest_fails_verification(tmp_path):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}"})
    (target / "results.json").write_text('{"torn": 1}')
    with pytest.raises(OutputError, match="not the file of the manifest"):
        verify_output(target)


def test_write_json_atomic_leaves_no_temporary_file_and_reads_back_nan(tmp_path):
    path = tmp_path / "out" / "results.json"
    write_json_atomic({"cells": [{"task": "classic", "mean": math.nan}]}, path)
    back = json.loads(path.read_text())
    assert back["cells"][0]["task"] == "classic" and math.isnan(back["cells"][0]["mean"])
    assert [p.name for p in path.parent.iterdir()] == ["results.json"]


def test_write_json_atomic_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "results.json"
    path.write_text('{"old": true}')
    with pytest.raises(TypeError):
        write_json_atomic({"bad": object()}, path)
    assert json.loads(path.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]


def test_json_text_reads_back_as_json_does_with_each_list_of_scalars_on_one_line():
    document = {"values": [1.5, 2, None, True, "a"], "empty": {}, "none": [], 3: {"nested": [[1, 2], [3]]},
                "cells": [{"id": "classic 3 original", "per_run": [0.25, -1.0]}]}
    text = json_text(document)
    assert json.loads(text) == json.loads(json.dumps(document))
    assert ' "values": [1.5, 2, null, true, "a"],' in text.splitlines()  # one line, one space per level
    assert '   "per_run": [0.25, -1.0]' in text.splitlines()


def test_a_legal_250_byte_name_gets_its_temporary_and_work_folders(tmp_path):
    # Before: ".{name}.legiq-tmp-XXXXXXXX" passed 255 bytes and mkdtemp failed "File name too long".
    target = tmp_path / ("r" * 250)
    _write_run(target, {"results.json": "{}"})
    assert sorted(verify_output(target)["files"]) == ["results.json"] and _siblings(tmp_path) == [target.name]
    work = work_dir(target)
    assert len(work.name) == 255 and work.parent == tmp_path and work.name.endswith(".legiq-work")
    work.mkdir()  # a name the file system takes
    assert work_dir(target) != work_dir(tmp_path / ("r" * 249 + "s"))  # the hash keeps long names apart


def test_hidden_names_stay_as_they_were_for_short_names():
    assert hidden_name(Path("reports"), ".legiq-work") == ".reports.legiq-work"
    assert work_dir(Path("/x/reports")) == Path("/x/.reports.legiq-work")


def test_a_symlink_loop_as_out_is_one_line(tmp_path):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(OutputError, match=f"^--out: {tmp_path / 'a'} is a symlink loop; expected a folder$"):
        check_target(tmp_path / "a")
