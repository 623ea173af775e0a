"""Output folders: built aside and moved in with a manifest, nothing stale left, nothing of others touched
(a folder that is not an earlier run is refused; in an earlier run's folder only its files change)."""

from __future__ import annotations

import hashlib
import json
import stat
import threading
from pathlib import Path

import pytest

from legiq_torch.experiment.output_folders import (
    MANIFEST,
    OutputError,
    OutputFolder,
    check_target,
    earlier_run,
    hidden_name,
    verify_output,
    work_dir,
)
from support_folders import FOREIGN, snapshot


def _write_run(target, files: dict[str, str], seed: int = 0, overwrite: bool = False):
    with OutputFolder(target, overwrite=overwrite) as folder:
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


def test_a_file_that_changed_after_the_manifest_fails_verification(tmp_path):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}"})
    (target / "results.json").write_text('{"torn": 1}')
    with pytest.raises(OutputError, match="not the file of the manifest"):
        verify_output(target)


RUN = {"results.json": '{"new": 1}', "REPORT.md": "new", "figures/a.png": "A"}


@pytest.mark.parametrize("make", list(FOREIGN.values()), ids=list(FOREIGN))
def test_an_earlier_runs_folder_is_replaced_file_by_file_leaving_everything_else_as_it_was(tmp_path, make):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}", "REPORT.md": "old", "figures/a.png": "a", "figures/b.png": "b"})
    make(target)
    earlier = set(verify_output(target)["files"]) | {MANIFEST}
    before = snapshot(target, earlier | {"figures"})
    _write_run(target, RUN, seed=1)
    assert sorted(verify_output(target)["files"]) == sorted(RUN) and (target / "figures" / "a.png").read_text() == "A"
    assert not (target / "figures" / "b.png").exists()  # the earlier run's, not written again
    assert snapshot(target, set(RUN) | {MANIFEST, "figures"}) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("make", list(FOREIGN.values()), ids=list(FOREIGN))
def test_a_folder_that_is_not_an_earlier_run_is_refused_before_any_work_and_taken_with_overwrite(tmp_path, make):
    target = tmp_path / "out"
    target.mkdir()
    make(target)
    before = snapshot(target)
    with pytest.raises(OutputError, match=r"^--out: .*out is not an earlier legiq run \(.*MANIFEST.json: no "
                                          r"readable manifest .*\); pass --overwrite to write the run into it"):
        OutputFolder(target)
    assert snapshot(target) == before and sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    _write_run(target, RUN, overwrite=True)
    assert sorted(verify_output(target)["files"]) == sorted(RUN)
    assert snapshot(target, set(RUN) | {MANIFEST, "figures"}) == before


def test_a_folder_from_before_manifests_is_refused_and_with_overwrite_keeps_all_but_the_names_written(tmp_path):
    target = tmp_path / "out"
    (target / "figures").mkdir(parents=True)
    (target / "results.json").write_text("{}")
    (target / "REPORT.md").write_text("![x](figures/old.png)")
    (target / "figures" / "old.png").write_text("o")
    with pytest.raises(OutputError, match="is not an earlier legiq run"):
        OutputFolder(target)
    _write_run(target, {"results.json": '{"new": 1}'}, overwrite=True)
    assert sorted(str(p.relative_to(target)) for p in target.rglob("*") if p.is_file()) == [
        MANIFEST, "REPORT.md", "figures/old.png", "results.json"]  # not the run's: not in its manifest
    assert sorted(verify_output(target)["files"]) == ["results.json"]


@pytest.mark.parametrize("manifest, message", [
    ("{not json", "MANIFEST.json: not JSON"),
    ("[]", "MANIFEST.json: not a manifest (expected an object with a files table)"),
    ('{"files": {"/etc/hostname": "' + "0" * 64 + '"}}', "names '/etc/hostname', not a plain relative path"),
])
def test_an_earlier_manifest_that_is_not_valid_is_refused_rather_than_mixing_stale_files_in(tmp_path, manifest,
                                                                                            message):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}", "REPORT.md": "old", "figures/a.png": "a"})
    (target / MANIFEST).write_text(manifest)
    before = snapshot(target)
    with pytest.raises(OutputError, match=f"is not an earlier legiq run .*{message.replace('(', '.').replace(')', '.')}"):
        OutputFolder(target)
    assert snapshot(target) == before


def test_a_file_of_the_earlier_run_changed_since_its_manifest_is_refused_unless_overwrite(tmp_path):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}", "REPORT.md": "old"})
    (target / "REPORT.md").write_text("my notes on the run")
    with pytest.raises(OutputError, match=r"REPORT.md changed since the run that wrote it .*pass --overwrite"):
        OutputFolder(target)
    _write_run(target, {"results.json": '{"new": 1}'}, overwrite=True)
    assert not (target / "REPORT.md").exists() and sorted(verify_output(target)["files"]) == ["results.json"]


def test_a_file_in_the_way_of_the_new_run_is_refused_at_the_commit_and_nothing_moves(tmp_path):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}"})
    with OutputFolder(target) as folder:
        (folder.path / "figures").mkdir()
        (folder.path / "figures" / "a.png").write_text("new")
        (target / "figures").mkdir()
        (target / "figures" / "a.png").write_text("the user's")  # put there while the run worked
        before = snapshot(target)
        with pytest.raises(OutputError, match=r"figures/a.png is in the way: the run writes it, but it is not the "
                                              r"earlier run's"):
            folder.commit({"seed": 1})
    assert snapshot(target) == before and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_an_empty_folder_is_taken_as_it_is_with_its_mode(tmp_path):
    target = tmp_path / "out"
    target.mkdir(mode=0o700)
    _write_run(target, {"results.json": "{}"})
    assert stat.S_IMODE(target.stat().st_mode) == 0o700 and sorted(verify_output(target)["files"]) == ["results.json"]


def test_earlier_run_names_the_files_a_new_run_replaces(tmp_path):
    target = tmp_path / "out"
    assert earlier_run(target) == set()
    _write_run(target, {"results.json": "{}", "figures/a.png": "a"})
    (target / "BENCH.md").write_text("bench")
    assert earlier_run(target) == {"results.json", "figures/a.png", MANIFEST}


@pytest.mark.parametrize("entry, message", [
    ("/etc/hostname", "names '/etc/hostname', not a plain relative path inside the folder"),
    ("../out/results.json", "names '../out/results.json', not a plain relative path"),
    ("figures/../results.json", "not a plain relative path"),
    ("./results.json", "not a plain relative path"),
    ("figures//a.png", "not a plain relative path"),
    ("linked/hostname", "names 'linked/hostname', which resolves outside the folder"),
    ("", "names '', not a relative path"),
])
def test_verify_output_refuses_a_manifest_entry_outside_the_folder(tmp_path, entry, message):
    target = tmp_path / "out"
    _write_run(target, {"results.json": "{}"})
    (target / "linked").symlink_to("/etc")
    manifest = json.loads((target / MANIFEST).read_text())
    outside = Path("/etc/hostname")
    manifest["files"][entry] = hashlib.sha256(outside.read_bytes()).hexdigest() if outside.exists() else "0" * 64
    (target / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(OutputError, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        verify_output(target)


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
