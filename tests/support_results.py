"""A small real results document shared by the report and plot tests."""

from __future__ import annotations

import re
from pathlib import Path

import torch

from legiq_torch.experiment.run import ExperimentSpec, run_experiment

SMALL = ExperimentSpec(runs=6, sizes=(3, 5), sweep_runs=3, workers=1)


def run_single_threaded(spec: ExperimentSpec) -> dict:
    """``run_experiment(spec)`` with torch on one thread, restored after."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return run_experiment(spec, progress=False)
    finally:
        torch.set_num_threads(threads)


def small_results() -> dict:
    """Every task at sizes 3 and 5, 6 runs, the controls and the ablation (at 5)."""
    return run_single_threaded(SMALL)


def edit_one_value(path: Path, by: float = 0.123) -> None:
    """Adds ``by`` to the first metric mean written in the JSON file ``path`` (a checkpoint of any format)."""
    text = path.read_text()
    value = re.search(r'"mean": (-?[0-9.]+(?:e-?[0-9]+)?)', text)
    path.write_text(text[:value.start(1)] + repr(float(value[1]) + by) + text[value.end(1):])
