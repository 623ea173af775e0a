"""The scaling study (legiq_torch.study.scaling): the scaling rule, the schedules, the run chunks,
and the command end to end (with the reading search of legiq_torch.study.readings)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from legiq_torch.core.config import PAPER_SCHEDULE
from legiq_torch.cli.scaling_command import main
from legiq_torch.experiment.run import loop_peak_bytes
from legiq_torch.experiment.spec import Configuration, ExperimentSpec
from legiq_torch.study.scaling import (
    pack_jobs,
    run_jobs,
    scaled_schedule,
    scaling_config,
    scaling_jobs,
    schedule_decay,
)
from legiq_torch.study.scaling_args import ScalingArgs

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("size, episodes, max_steps", [
    (3, 50, 25),  # 25 * (3 - 1) = 50; ceil(12.5 * 2) = 25: the paper's table
    (5, 100, 50),  # 25 * 4 = 100; 12.5 * 4 = 50
    (9, 200, 100),  # 25 * 8 = 200; 12.5 * 8 = 100
    (4, 75, 38),  # 25 * 3 = 75; ceil(12.5 * 3) = ceil(37.5) = 38
    (15, 350, 175),  # 25 * 14 = 350; 12.5 * 14 = 175
    (25, 600, 300),  # 25 * 24 = 600; 12.5 * 24 = 300
    (51, 1250, 625),  # 25 * 50 = 1250; 12.5 * 50 = 625
])
def test_scaling_rule_is_linear_in_n_minus_one(size, episodes, max_steps):
    assert scaled_schedule(size) == {"episodes": episodes, "max_steps": max_steps}


def test_scaling_rule_passes_through_every_size_of_the_papers_table():
    for size, row in PAPER_SCHEDULE.items():
        assert scaled_schedule(size) == {"episodes": row["episodes"], "max_steps": row["max_steps"]}


@pytest.mark.parametrize("size", [1, 2.5, True])
def test_scaling_rule_rejects_a_size_that_is_not_an_integer_of_at_least_two(size):
    with pytest.raises(ValueError, match="size: expected an integer >= 2"):
        scaled_schedule(size)


def test_matched_schedule_gives_both_algorithms_the_modifieds_decay():
    # the paper's decays at 9 (and beyond): original 0, modified 0.01
    assert [schedule_decay(a, 51, "paper") for a in ("original", "modified")] == [0.0, 0.01]
    assert [schedule_decay(a, 51, "matched") for a in ("original", "modified")] == [0.01, 0.01]
    assert scaling_config("original", 25, "matched").decay == 0.01
    assert scaling_config("original", 25).episodes == 600
    with pytest.raises(ValueError, match="schedule: expected one of paper, matched, got 'both'"):
        schedule_decay("original", 9, "both")


def test_run_chunks_keep_their_seeds_and_merge_into_the_unchunked_cell():
    spec = ExperimentSpec(runs=1, tasks=("classic",), sizes=(3,), controls=False, ablation=False, workers=1)
    configuration = Configuration(scaling_config("modified", 3), runs=5)
    per_run = loop_peak_bytes(spec, (3, [Configuration(configuration.config, runs=1)]))
    chunked = pack_jobs(spec, 3, [configuration], max_bytes=2 * per_run)
    assert [[(c.first_run, c.runs) for c in batch] for _, batch in chunked] == [[(0, 2)], [(2, 2)], [(4, 1)]]
    (whole,), _ = run_jobs(spec, pack_jobs(spec, 3, [configuration]), progress=False)
    (merged,), loops = run_jobs(spec, chunked, progress=False)
    assert merged["runs"] == whole["runs"] == 5 and len(loops) == 3
    np.testing.assert_equal(merged["values"], whole["values"])  # nan where a run has no value, in both


def test_arguments_reject_a_runs_list_that_does_not_match_the_sizes():
    with pytest.raises(ValueError, match=r"runs: expected one count per size \(2\), got 3"):
        ScalingArgs(sizes=(3, 5), runs=(4, 4, 4))


def test_command_line_exits_2_with_one_line_for_a_bad_argument(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--sizes", "3,5", "--runs", "4"])
    assert stop.value.code == 2
    assert capsys.readouterr().err == "legiq scaling: error: runs: expected one count per size (2), got 1\n"


@pytest.mark.slow
def test_quick_script_writes_the_document_the_figures_and_the_report(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "scaling.py"), "--quick", "--no-progress",
                           "--out", str(tmp_path)], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    document = json.loads((tmp_path / "scaling.json").read_text())
    assert [r["size"] for r in document["runs"]] == [3, 5, 9]
    # schedules x tasks x sizes x metrics: 2 * 3 * 3 * 4 differences
    assert len(document["differences"]) == 2 * 3 * 3 * 4
    assert {c["size"] for c in document["costs"]} == {3, 5, 9}
    assert all(c["seconds_per_run"] > 0 and c["state_bytes_per_run"] > 0 for c in document["costs"])
    readings = document["readings"]
    assert readings["scored"] == 4 and len(readings["all"]) == 4 * 3  # three legibility scores each
    distances = [r["selection"]["distance"] for r in readings["all"] if math.isfinite(r["selection"]["distance"])]
    assert distances == sorted(distances)  # ranked on the selection runs
    assert readings["seed_sets"] == {"selection": [0, 4], "held_out": [4, 8]}
    assert all(r["held_out"]["distance"] != r["selection"]["distance"] for r in readings["all"][:3])
    assert len(readings["decays"]["settings"]) == 25 * 3 and readings["noise_floor"]["resamples"] == 20
    report = (tmp_path / "SCALING.md").read_text()
    assert [layout["goals"] for layout in document["goals"]["layouts"]] == [2, 3, 3, 4, 4, 6, 6]
    # per layout: 5 metrics mod - orig; per direction score and size: 5 metrics against the original and the paper's
    assert len(document["goals"]["differences"]) == 7 * 5
    assert len(document["direction"]["differences"]) == 2 * 1 * 2 * 5
    for heading in ("## The run", "## Larger worlds", "## The reading that reproduces the paper",
                    "## More than two goals", "## Direction-aware legibility"):
        assert heading in report
    for name in ("scaling_differences.png", "scaling_cost.png", "scaling_readings.png"):
        assert (tmp_path / "figures" / name).stat().st_size > 1000
        assert f"figures/{name}" in report


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # with tests/experiment/test_ray_engine.py: one Ray instance at a time
def test_ray_engine_runs_the_studys_jobs_to_the_same_cells():
    import ray  # the test extra installs it

    local_spec = ExperimentSpec(runs=1, tasks=("classic",), sizes=(3,), controls=False, ablation=False, workers=1)
    jobs = scaling_jobs(local_spec, {3: 3})
    local, _ = run_jobs(local_spec, jobs, progress=False)
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        on_ray, loops = run_jobs(replace(local_spec, workers=0, engine="ray"), jobs, progress=False)
    finally:
        ray.shutdown()
    assert [c["id"] for c in on_ray] == [c["id"] for c in local] and len(loops) == len(jobs)
    np.testing.assert_equal([c["values"] for c in on_ray], [c["values"] for c in local])
