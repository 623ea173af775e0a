"""JSON documents: written whole through a rename, with the umask's mode, NaN read back, lists of scalars
on one line."""

from __future__ import annotations

import json
import math
import os

import pytest

from legiq_torch.experiment.json_files import json_text, write_json_atomic


def test_results_json_gets_the_same_mode_as_other_files(tmp_path):
    write_json_atomic({"a": 1}, tmp_path / "results.json")
    (tmp_path / "REPORT.md").write_text("r")
    assert os.stat(tmp_path / "results.json").st_mode == os.stat(tmp_path / "REPORT.md").st_mode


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
