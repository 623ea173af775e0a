"""``legiq scaling``'s output folder: a folder legiq did not write is refused in one line before any work,
unless ``--overwrite``; new, empty, an earlier run's or an earlier study's folders are taken."""

from __future__ import annotations

import json

import pytest

from legiq_torch.cli import scaling_command
from legiq_torch.experiment.output_folders import OutputFolder
from legiq_torch.study import scaling_run


class Started(Exception):
    """Raised in place of the study: the arguments and the folder passed every check."""


@pytest.fixture
def started(monkeypatch):
    def run(args, plan):
        raise Started(args.out)

    monkeypatch.setattr(scaling_run, "run", run)  # the command imports it on use, after its checks


def _foreign(tmp_path):
    (tmp_path / "out" / ".git" / "refs" / "tags").mkdir(parents=True)
    (tmp_path / "out" / "SCALING.md").write_text("my own notes")
    return tmp_path / "out"


def _earlier_study(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "scaling.json").write_text(json.dumps({"args": {}, "costs": [], "timing": {}}))
    return tmp_path / "out"


def _earlier_run(tmp_path):
    with OutputFolder(tmp_path / "out") as folder:
        (folder.path / "results.json").write_text("{}")
        folder.commit({"seed": 0})
    return tmp_path / "out"


def test_a_folder_legiq_did_not_write_is_refused_in_one_line_before_any_work(tmp_path, capsys, started):
    out = _foreign(tmp_path)
    with pytest.raises(SystemExit) as stop:
        scaling_command.main(["--quick", "--out", str(out)])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"legiq scaling: error: --out: {out} is not an earlier legiq run (" in err and "--overwrite" in err
    assert (out / "SCALING.md").read_text() == "my own notes"


@pytest.mark.parametrize("make, extra", [(_foreign, ["--overwrite"]), (_earlier_study, []), (_earlier_run, []),
                                         (lambda p: p / "new", [])],
                         ids=["foreign with --overwrite", "an earlier study's", "an earlier run's", "new"])
def test_new_and_legiq_folders_are_taken_and_a_foreign_one_with_overwrite(tmp_path, started, make, extra):
    out = make(tmp_path)
    with pytest.raises(Started):
        scaling_command.main(["--quick", "--out", str(out), *extra])
