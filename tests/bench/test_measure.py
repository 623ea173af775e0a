"""The benchmark script in its quick mode: every measurement's line and BENCH.md's sections (no timed assertions)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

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


@pytest.mark.parametrize("backends, torch_reproduction, expected", [
    (("torch", "compiled"), True, [("torch", 0), ("compiled", 0), ("compiled", 2)]),  # the full bench
    (("torch", "compiled"), False, [("compiled", 0), ("compiled", 2)]),  # the quick one leaves the slow loop out
    (("torch",), False, [("torch", 0)]),  # --backend torch: the torch loop still, being the only one
    (("torch", "cuda"), True, [("torch", 0), ("cuda", 0)]),  # --device cuda: no compiled (CPU) reproduction
])
def test_the_timed_reproductions_follow_the_benched_backends(monkeypatch, backends, torch_reproduction, expected):
    # Before: the backends came from a list of their own, so --device cuda timed a compiled reproduction and
    # failed (backend='compiled' runs on the CPU), and --backend torch timed the compiled one anyway.
    from legiq_torch.bench import measure

    ran = []
    monkeypatch.setattr(measure, "ExperimentSpec", SimpleNamespace)  # no GPU needed to name the cuda backend
    monkeypatch.setattr(measure, "run_experiment", lambda spec, progress: ran.append((spec.backend, spec.workers))
                        or {"workers": max(spec.workers, 1), "loops": [], "cells": []})
    spec = measure.BenchSpec(backends=backends, torch_reproduction=torch_reproduction, process_timing=False)
    measure.reproduction_rows(spec, log=lambda line: None)
    assert ran == expected
