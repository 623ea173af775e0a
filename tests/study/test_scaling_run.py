"""The scaling study's run: every part's loops are planned and checked before any of them runs."""

from __future__ import annotations

import pytest

from legiq_torch.cli.scaling_command import main
from legiq_torch.experiment.local_engine import NotEnoughMemory
from legiq_torch.study import scaling_run
from legiq_torch.study.scaling_args import ScalingArgs

QUICK = ScalingArgs(quick=True, progress=False)


def test_the_plan_holds_every_part_and_fits_here():
    plan = scaling_run.check_plan(QUICK)
    # The readings: one spec per seed set (selection, held out); the goals section: one spec per goal count of
    # its layouts (G = 2, 3, 4, 6).
    assert {part: len(specs) for part, specs in plan.items()} == {"study": 1, "readings": 2, "goals": 4, "direction": 1}
    assert all(jobs for specs in plan.values() for _, jobs in specs)


@pytest.mark.slow
def test_a_loop_that_cannot_fit_is_refused_before_any_work(monkeypatch, capsys):
    # Before: each part checked its own loops when it started, after the parts before it had run.
    ran = []
    monkeypatch.setattr(scaling_run, "available_bytes", lambda: 2**20)  # 1 MiB free
    monkeypatch.setattr(scaling_run, "run_jobs", lambda *args, **kwargs: ran.append(args))
    with pytest.raises(NotEnoughMemory, match="not enough memory: the largest loop"):
        scaling_run.run(QUICK)
    with pytest.raises(SystemExit) as stop:
        main(["--quick", "--no-progress", "--out", "unused"])
    assert stop.value.code == 2 and ran == []
    err = capsys.readouterr().err
    assert err.startswith("legiq scaling: error: not enough memory: the largest loop") and err.count("\n") == 1
