"""The Advise experiment: the batch's layout, a small run's document (deterministic per seed), and the
quick run end to end into results.json and ADVISE.md."""

from __future__ import annotations

import json

import pytest
import torch

from legiq_torch.advise.run import COMPARED, METRICS, batch_layout, replication, run, run_batch
from legiq_torch.advise.settings import AdviseArgs, Arm


def test_every_arm_s_runs_have_their_own_run_ids():
    arms = [Arm(1.0, 0.0), Arm(0.8, 1.0)]
    task_id, run_ids, consistency, likelihood = batch_layout(3, arms, 2)  # B = 2 arms x 2 runs x 3 tasks
    assert task_id.tolist() == [0, 1, 2] * 4
    assert run_ids.tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    assert consistency.tolist() == [1.0] * 6 + [0.8] * 6 and likelihood.tolist() == [0.0] * 6 + [1.0] * 6


@pytest.mark.slow
def test_a_small_batch_gives_every_cell_and_is_deterministic():
    args = AdviseArgs(tasks=("classic", "between"), sizes=(3,), runs=2, consistencies=(1.0,), likelihoods=(1.0,),
                      out="")
    cells, record = run_batch(args, 3, "original")
    again, _ = run_batch(args, 3, "original")
    assert [(c["task"], c["arm"]) for c in cells] == [
        ("classic", "no feedback"), ("classic", "C=1 L=1"), ("between", "no feedback"), ("between", "C=1 L=1"),
        ("all", "no feedback"), ("all", "C=1 L=1")]
    assert set(cells[0]["metrics"]) == set(METRICS) and set(cells[1]["vs_no_feedback"]) == set(COMPARED)
    assert json.dumps(cells) == json.dumps(again)  # NaN (a metric no run has) equal too
    assert record["runs"] == 2 * 2 * 2 and cells[-1]["metrics"]["reward_mean"]["n"] == 4
    assert cells[0]["labels_per_run"]["mean"] == 0 and cells[1]["labels_per_run"]["mean"] > 0
    assert cells[0]["vs_no_feedback"]["reward_mean"]["difference"] == 0.0  # no feedback against itself


def test_the_quick_run_writes_its_document_and_report(tmp_path):
    torch.set_num_threads(1)
    document = run(AdviseArgs(quick=True, out=str(tmp_path / "advise")))
    saved = json.loads((tmp_path / "advise" / "results.json").read_text())
    assert saved["kind"] == "advise" and len(saved["cells"]) == 2 * 3 * 2  # (classic + pooled) x 3 arms x 2 algorithms
    # each size and algorithm on the seed, then again on the held-out seed
    assert [(b["algorithm"], b["seed"]) for b in saved["batches"]] == [("original", 0), ("modified", 0),
                                                                      ("original", 1), ("modified", 1)]
    held = saved["held_out"]
    assert held["seed"] == 1 and len(held["cells"]) == len(saved["cells"]) and held["cells"] != saved["cells"]
    assert [(r["algorithm"], r["size"]) for r in held["replication"]] == [("original", 3), ("modified", 3)]
    assert all(r["found"] >= r["same_sign"] >= r["replicated"] for r in held["replication"])
    report = (tmp_path / "advise" / "ADVISE.md").read_text()
    assert "### original, size 3 (tasks pooled, 4 runs per arm)" in report
    assert f"Whole run {document['wall_seconds']:.0f} s wall, {document['cpu_seconds']:.0f} s CPU" in report
    assert "## Held-out seed" in report and "Every cell ran again with seed 1" in report


def test_replication_counts_the_differences_that_hold_on_the_held_out_seed():
    def cell(task, arm, difference, ci95, likelihood=1.0):  # as welch gives them: excludes_zero from ci95
        return {"task": task, "size": 5, "algorithm": "original", "arm": arm, "likelihood": likelihood,
                "vs_no_feedback": {"reward_mean": {"difference": difference, "ci95": ci95,
                                                   "excludes_zero": ci95[0] > 0 or ci95[1] < 0}}}

    main = [cell("classic", "A", 0.5, [0.2, 0.8]),  # excludes zero: held out same sign, excludes zero: replicated
            cell("behind", "A", 0.4, [0.1, 0.7]),  # excludes zero: held out same sign, includes zero
            cell("between", "A", -0.3, [-0.5, -0.1]),  # excludes zero: held out turns positive
            cell("classic", "B", 0.1, [-0.1, 0.3]),  # includes zero: not counted
            cell("all", "A", 0.9, [0.5, 1.3]),  # the pooled cell: not counted
            cell("classic", "none", 0.2, [0.1, 0.3], likelihood=0.0)]  # no feedback: not counted
    held = [cell("classic", "A", 0.3, [0.1, 0.5]), cell("behind", "A", 0.1, [-0.1, 0.3]),
            cell("between", "A", 0.2, [0.0, 0.4]), cell("classic", "B", -0.4, [-0.6, -0.2]),
            cell("all", "A", 0.0, [-1.0, 1.0]), cell("classic", "none", 0.0, [0.0, 0.0], likelihood=0.0)]
    (row,) = replication(main, held)
    assert (row["found"], row["same_sign"], row["replicated"]) == (3, 2, 1)
    assert row["turned"] == [{"task": "between", "arm": "A", "metric": "reward_mean", "difference": -0.3,
                              "held_out_difference": 0.2}]
