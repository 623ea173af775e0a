"""The experiment's spec: its checks, the stream of each run, and the batched loops it is cut into."""

from __future__ import annotations

import pickle

import pytest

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


@pytest.mark.parametrize("fields, message", [
    # Each was accepted (runs=3.0 failed later, inside a loop; sizes=(3.0,) looked for classic_3.0.txt).
    (dict(runs=True), "runs: expected an integer >= 1, got True"),
    (dict(runs=3.0), "runs: expected an integer >= 1, got 3.0"),
    (dict(sizes=(3.0,)), "sizes: expected an integer >= 1, got 3.0"),
    (dict(replicates=1.5), "replicates: expected an integer >= 0, got 1.5"),
    (dict(tasks=("classic", "classic")), "tasks: expected each once, got classic more than once"),
    (dict(sizes=(3, 3)), "sizes: expected each once, got 3 more than once"),
])
def test_non_integer_and_repeated_fields_are_refused_in_one_line(fields, message):
    with pytest.raises(ValueError, match=f"^{message}$"):
        ExperimentSpec(**{"sizes": (3,), **fields})


def test_replicates_past_the_run_ids_are_refused_before_any_loop():
    # 3501 x 300 = 1050300 runs per task > 2**20 = 1048576; before, loop 1,402 raised inside the run.
    with pytest.raises(ValueError, match=r"^runs x \(1 \+ replicates\): 1050300 runs per task and size do not fit"):
        ExperimentSpec(runs=300, replicates=3500, sizes=(3,))
    ExperimentSpec(runs=256, replicates=4095, sizes=(3,))  # 4096 x 256 = 2**20: the last that fits
