"""The benchmark script in its quick mode: every measurement's line and BENCH.md's sections (no timed assertions)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_bench_quick_prints_every_section_and_writes_bench_md(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench.py"), "--quick", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    for needle in ("fast loop  original", "fast loop  modified", "rollout", "reference", "reproduction",
                   "modified fast loop / plain Python", "fast loop / env.rollout", "plain Python / batched"):
        assert needle in done.stdout, needle
    report = (tmp_path / "BENCH.md").read_text()
    document = json.loads((tmp_path / "bench.json").read_text())  # BENCH.md is drawn from it
    assert f"Process peak RSS at the end: {document['peak_rss_bytes'] / 2**20:.0f} MiB." in report
    for heading in ("## Fast loop, classic 9", "## Fast loop vs grid size", "## TorchRL", "## Plain-Python reference",
                    "## Reproduction", "## Ratios", "## Targets (issue 24", "## Compiled learners beside the anchor"):
        assert heading in report
    assert (tmp_path / "figures" / "bench_throughput.png").stat().st_size > 1000
