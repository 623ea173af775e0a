"""The targets' rows of the bench: each figure against its target (hand-made measurements, the arithmetic
written out), and a quick ``--targets-only`` run that writes them into BENCH.md."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from legiq_torch.bench.targets import anchor_ratios, target_rows

ROOT = Path(__file__).resolve().parents[2]


def _targets() -> dict:
    def loop(algorithm, batch, speed, record=False, tally=False):
        return {"backend": "compiled x2", "algorithm": algorithm, "batch": batch, "steps_per_second": speed,
                "record": record, "tally": tally}

    return {
        "threads": 2, "environment": {"cpus": 2, "loadavg": 1.0},
        "anchor": [{"backend": "anchor x2", "algorithm": "plain Q-learning", "batch": 1024, "steps_per_second": 100e6}],
        "loops": [loop("original", 1024, 60e6), loop("modified", 1024, 19e6)],
        "record": loop("modified", 1024, 15.2e6, record=True),
        "tally": loop("original", 1024, 36e6, tally=True),
        "cells": {"runs": 150, "seconds": 0.8, "loop_seconds": 0.5},
        "import_torch_process_seconds": 2.5, "reproduce_process_seconds": 4.1,
        "help_seconds": {"--help": 0.2, "reproduce --bogus": 0.6},
        "memory": {"runs": 2000, "peak_rss_bytes": 1.6e9, "seconds": 30.0},
        "large": [{"algorithm": "modified", "size": 51, "seconds": 0.08, "loop_seconds": 0.05}],
    }


def test_each_target_is_met_or_not_as_its_figure_says():
    rows = {row["name"]: row for row in target_rows(_targets())}
    # 60 M >= 60 M and 60 / 100 = 0.60x >= 0.5x: met
    assert rows["original classic 9, B = 1,024, compiled x2"]["value"] == "60.0 M, 0.60x"
    assert rows["original classic 9, B = 1,024, compiled x2"]["met"] is True
    assert rows["modified classic 9, B = 1,024, compiled x2"]["met"] is False  # 19 M < 20 M
    assert rows["the 18 paper cells x 150 runs in-process, metrics included, warm"]["met"] is True  # 0.8 <= 0.8
    # 4.1 s > 2.5 + 1.5 = 4.0 s: not met
    assert rows["`legiq reproduce --no-ablation --no-controls --no-figures` as a process"]["met"] is False
    assert rows["`legiq --help` as a process"]["met"] is True and rows["`legiq reproduce --bogus` as a process"]["met"] is False
    assert rows["the 2000-run N = 9 case"]["value"] == "1.60 GB (30.0 s)" and rows["the 2000-run N = 9 case"]["met"] is False
    assert rows["N = 51, one run (modified), loop + metrics"]["met"] is True  # 0.08 <= 0.33 / 4 = 0.0825


def test_the_anchor_ratios_and_recordings_cost():
    ratios = dict(anchor_ratios(_targets()))
    assert ratios["original compiled x2 / the anchor (plain Q-learning), classic 9, B=1024"] == pytest.approx(0.6)
    assert ratios["modified compiled x2 / the anchor (plain Q-learning), classic 9, B=1024"] == pytest.approx(0.19)
    assert ratios["modified record=True / record=False, B=1024"] == pytest.approx(0.8)  # 15.2 / 19
    assert ratios["original tally=True (its model tracked) / without, B=1024"] == pytest.approx(0.6)  # 36 / 60


def test_the_anchor_with_random_ties_is_reported_beside_the_target_and_does_not_decide_it():
    drawn = {"backend": "anchor x2", "algorithm": "plain Q-learning, random ties", "batch": 1024,
             "steps_per_second": 80e6}
    targets = {**_targets(), "loops": [{**_targets()["loops"][0], "steps_per_second": 45e6}],
               "anchor_random_ties": [drawn]}
    row = {r["name"]: r for r in target_rows(targets)}["original classic 9, B = 1,024, compiled x2"]
    # 45 / 100 = 0.45x the anchor: not met, though 45 / 80 = 0.56x the anchor with random ties
    assert row["value"] == "45.0 M, 0.45x (0.56x with random ties)" and row["met"] is False
    ratios = dict(anchor_ratios(targets))
    assert ratios["original compiled x2 / the anchor with random ties, classic 9, B=1024"] == pytest.approx(0.5625)


def test_a_refused_memory_case_is_a_target_not_met():
    targets = {**_targets(), "memory": {"runs": 2000, "refused": "not enough memory: ..."}}
    row = {r["name"]: r for r in target_rows(targets)}["the 2000-run N = 9 case"]
    assert row["met"] is False and row["value"] == "refused: not enough memory: ..."


@pytest.mark.slow
def test_bench_quick_targets_only_writes_the_targets_and_the_anchor(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench.py"), "--quick", "--targets-only",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr
    for needle in ("anchor x", "record=True", "tally=True", "18 cells", "as a process", "peak RSS", "one run N=9"):
        assert needle in done.stdout, needle
    report = (tmp_path / "BENCH.md").read_text()
    for heading in ("## Targets (issue 24", "## Compiled learners beside the anchor", "## Ratios"):
        assert heading in report
    assert "| anchor x" in report and "/ the anchor (plain Q-learning)" in report
    assert "| compiled x" in report and "original tally=True |" in report
    assert "## Fast loop, classic 9" not in report  # the sections of the whole bench are not measured
