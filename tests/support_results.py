"""A small real results document shared by the report and plot tests."""

from __future__ import annotations

from legiq_torch.experiment import ExperimentSpec, run_experiment

SMALL = ExperimentSpec(runs=6, sizes=(3, 5), sweep_runs=3, workers=1)


def small_results() -> dict:
    """Every task at sizes 3 and 5, 6 runs, the controls and the ablation (at 5)."""
    return run_experiment(SMALL, progress=False)
