"""Checkpoint records: each names its spec, its code, its loop and its content's hash, and is reused only
when all of them match (an edited value, another spec's or another loop's record, or a file of the wrong
shape is rejected with its reason)."""

from __future__ import annotations

import hashlib
import json

import pytest

from legiq_torch.core.version import package_version
from legiq_torch.experiment.checkpoints import FORMAT, CheckpointError, Checkpoints, code_digest, content_digest

SPEC = {"runs": 2, "seed": 0}
LOOPS = [{"index": 0, "cells": ["a", "b"]}, {"index": 1, "cells": ["c"]}]
OUTPUTS = [[[{"id": "a", "mean": 0.25}, {"id": "b", "mean": float("nan")}], 1.5], [[{"id": "c", "mean": 2.0}], 0.5]]


@pytest.fixture
def checkpoints(tmp_path) -> Checkpoints:
    checkpoints = Checkpoints(tmp_path, SPEC)
    for index, (loop, output) in enumerate(zip(LOOPS, OUTPUTS)):
        checkpoints.save(index, output, loop)
    return checkpoints


def test_a_record_names_the_full_spec_key_the_code_the_loop_and_its_contents_hash(checkpoints):
    record = json.loads(checkpoints.path(1).read_text())
    key = hashlib.sha256((json.dumps(SPEC, sort_keys=True) + code_digest()).encode()).hexdigest()
    assert record == {"format": FORMAT, "spec_key": key, "code": code_digest(), "version": package_version(),
                      "loop": LOOPS[1], "sha256": hashlib.sha256(b'[[{"id":"c","mean":2.0}],0.5]').hexdigest(),
                      "output": OUTPUTS[1]}
    assert checkpoints.folder.name == key[:16]
    assert checkpoints.load(1, LOOPS[1]) == OUTPUTS[1]
    assert content_digest(checkpoints.load(0, LOOPS[0])) == json.loads(checkpoints.path(0).read_text())["sha256"]


def _edit_value(checkpoints, path):
    record = json.loads(path.read_text())
    record["output"][0][0]["mean"] += 0.123  # one value of one metric
    path.write_text(json.dumps(record))


def _other_spec(checkpoints, path):
    other = Checkpoints(checkpoints.folder.parent, {**SPEC, "seed": 1})  # the seed-1 run's record, copied in
    other.save(0, OUTPUTS[0], LOOPS[0])
    path.write_bytes(other.path(0).read_bytes())


def _other_loop(checkpoints, path):
    record = json.loads(checkpoints.path(1).read_text())
    path.write_text(json.dumps(record))  # loop 1's record (hash intact) as loop 0's


def _other_code(checkpoints, path):
    record = json.loads(path.read_text())
    record["code"] = "0" * 64
    path.write_text(json.dumps(record))


def _forged_cells(checkpoints, path):
    record = json.loads(path.read_text())
    record["output"] = [[], 0.5]
    record["sha256"] = content_digest(record["output"])  # a consistent hash of the wrong cells
    path.write_text(json.dumps(record))


def _text(text):
    return lambda checkpoints, path: path.write_text(text)


@pytest.mark.parametrize("tamper, reason", [
    (_edit_value, "loop-000.json does not match its sha256 (edited or corrupted)"),
    (_other_spec, "loop-000.json was written for another spec (its spec key differs)"),
    (_other_loop, "loop-000.json holds another loop (its cells, index differ)"),
    (_other_code, "loop-000.json was written by other code (its code digest differs)"),
    (_forged_cells, "loop-000.json does not hold the loop's cells"),
    (_text("[[], 0.5]"), "loop-000.json is not a checkpoint record (expected an object with format"),
    (_text("null"), "loop-000.json is not a checkpoint record"),
    (_text("[]"), "loop-000.json is not a checkpoint record"),
    (_text('{"a": 1}'), "loop-000.json is not a checkpoint record"),
    (_text('{"format": '), "loop-000.json is not JSON (torn or edited)"),
], ids=["edited value", "seed-1 record", "loop 1's record", "other code", "forged cells", "old bare output",
        "null", "empty list", "other object", "torn"])
def test_a_record_that_fails_any_check_is_rejected_with_its_reason(checkpoints, tamper, reason):
    tamper(checkpoints, checkpoints.path(0))
    with pytest.raises(CheckpointError, match="^" + reason.replace("(", r"\(").replace(")", r"\)")):
        checkpoints.load(0, LOOPS[0])
    rejected = []
    assert checkpoints.finished(LOOPS, lambda index, why: rejected.append((index, why))) == {1: OUTPUTS[1]}
    assert len(rejected) == 1 and rejected[0][0] == 0 and rejected[0][1].startswith(reason)


def test_a_missing_record_is_not_reported_as_rejected(checkpoints):
    checkpoints.path(0).unlink()
    rejected = []
    assert checkpoints.finished(LOOPS, lambda index, why: rejected.append(index)) == {1: OUTPUTS[1]}
    assert rejected == []
    with pytest.raises(CheckpointError, match="loop-000.json is missing"):
        checkpoints.load(0, LOOPS[0])
