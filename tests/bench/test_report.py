"""The benchmark's report: BENCH.md keeps the DQN run's section between its markers."""

from __future__ import annotations

from legiq_torch.bench.report import BENCH_BEGIN, BENCH_END, kept_dqn_section


def test_a_bench_run_keeps_the_dqn_runs_section_of_bench_md(tmp_path):
    path = tmp_path / "BENCH.md"
    assert kept_dqn_section(path) == ""  # no file yet
    path.write_text(f"# Benchmark\n\nold rows\n\n{BENCH_BEGIN}\n## DQN training\n\n| dqn | 9 |\n{BENCH_END}\n")
    assert kept_dqn_section(path) == f"\n{BENCH_BEGIN}\n## DQN training\n\n| dqn | 9 |\n{BENCH_END}\n"
    path.write_text("# Benchmark\n\nno DQN section\n")
    assert kept_dqn_section(path) == ""
