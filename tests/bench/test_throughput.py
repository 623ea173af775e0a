"""The benchmark script in its quick mode (figures only; no timed assertions)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from legiq_torch.bench.throughput import kept_dqn_section
from legiq_torch.deep.report import BENCH_BEGIN, BENCH_END

ROOT = Path(__file__).resolve().parents[2]


def test_bench_quick_prints_every_section_and_writes_bench_md(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench.py"), "--quick", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    for needle in ("fast loop  original", "fast loop  modified", "rollout", "reference", "reproduction",
                   "modified fast loop / plain Python", "fast loop / env.rollout", "plain Python / batched"):
        assert needle in done.stdout, needle
    report = (tmp_path / "BENCH.md").read_text()
    for heading in ("## Fast loop, classic 9", "## Fast loop vs grid size", "## TorchRL", "## Plain-Python reference",
                    "## Reproduction", "## Ratios"):
        assert heading in report
    assert (tmp_path / "figures" / "bench_throughput.png").stat().st_size > 1000


def test_a_bench_run_keeps_the_dqn_runs_section_of_bench_md(tmp_path):
    path = tmp_path / "BENCH.md"
    assert kept_dqn_section(path) == ""  # no file yet
    path.write_text(f"# Benchmark\n\nold rows\n\n{BENCH_BEGIN}\n## DQN training\n\n| dqn | 9 |\n{BENCH_END}\n")
    assert kept_dqn_section(path) == f"\n{BENCH_BEGIN}\n## DQN training\n\n| dqn | 9 |\n{BENCH_END}\n"
    path.write_text("# Benchmark\n\nno DQN section\n")
    assert kept_dqn_section(path) == ""
