"""The experiment's spec: its checks, the stream of each run, and the batched loops it is cut into."""

from __future__ import annotations

import pickle

import pytest

from legiq_torch.experiment.run_ids import run_id
from legiq_torch.experiment.spec import MAX_BATCH_RUNS, ExperimentSpec, experiment_jobs


def test_jobs_are_picklable_batches_within_the_run_limit_and_distances_alone():
    jobs = experiment_jobs(ExperimentSpec())
    pickle.dumps(jobs)
    for size, configurations in jobs:
        assert sum(c.runs for c in configurations) * 3 <= MAX_BATCH_RUNS
        assert len({c.config.algorithm for c in configurations}) == 1
        if any(dict(c.variant).get("distances") for c in configurations):
            assert len(configurations) == 1
    nine = [job for job in jobs if job[0] == 9]
    assert len(nine) == 4  # two shaping/decay batches and the distances loop of the modified, one original


def test_bad_specs_raise_errors_naming_the_problem():
    with pytest.raises(ValueError, match="runs"):
        ExperimentSpec(runs=0)
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        ExperimentSpec(tasks=("nope",))
    with pytest.raises(ValueError, match="no layout for task 'classic' at size 7"):
        ExperimentSpec(sizes=(7,))
    with pytest.raises(ValueError, match="q_squash"):
        ExperimentSpec(options={"q_squash": "sideways"})
    with pytest.raises(ValueError, match=r"tasks, sizes: expected sequences such as \('classic',\)"):
        ExperimentSpec(tasks="classic")  # before: "unknown task 'c'"
    with pytest.raises(ValueError, match=r"seed: expected an integer in \[0, 2\*\*32\), got -1"):
        ExperimentSpec(seed=-1)
    with pytest.raises(ValueError, match="sweep_runs: expected an integer >= 0, got -1"):
        ExperimentSpec(sweep_runs=-1)


def test_run_ids_pack_size_task_and_run_and_reject_what_does_not_fit():
    # 9 << 24 | 2 << 20 | 5 = 150994944 + 2097152 + 5
    assert run_id(2, 9, 5) == 150994944 + 2097152 + 5
    assert len({run_id(t, s, r) for t in (0, 15) for s in (3, 255) for r in (0, 2**20 - 1)}) == 8
    for task_index, size, run, name in [(16, 9, 0, "task_index"), (0, 256, 0, "size"), (0, 9, 2**20, "run"),
                                        (-1, 9, 0, "task_index")]:
        with pytest.raises(ValueError, match=f"run_id: {name} must be in"):
            run_id(task_index, size, run)
