"""The reading search (legiq_torch.study.readings): the space without decays, the two seed sets, the
distance, its noise floor and the per-claim agreement, each on numbers written out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from legiq_torch.core.config import ALGORITHMS
from legiq_torch.experiment.run_ids import run_id
from legiq_torch.experiment.spec import ExperimentSpec
from legiq_torch.report.verdicts import AGREES, NO_DATA, NOT_RUN
from legiq_torch.results.result_cells import FOUND
from legiq_torch.results.schema import cell_id
from legiq_torch.study.readings import (
    MODIFIED_ONLY,
    PAPER_DECAYS,
    bootstrap_distances,
    claim_agreement,
    decay_settings,
    default_reading,
    exclusive_pairs,
    paper_distance,
    reading_jobs,
    reading_space,
    reading_variant,
    search_readings,
    search_settings,
)


def test_distance_is_the_root_mean_square_of_deviations_in_margins():
    # z = (0.5 - 0.4) / 0.1 = 1, (0.12 - 0.12) / 0.03 = 0, (-0.6 - -0.3) / 0.1 = -3:
    # sqrt((1 + 0 + 9) / 3) = sqrt(10 / 3) = 1.8257...
    deviations = {"A2": (0.5, 0.4, 0.1), "B1": (0.12, 0.12, 0.03), "C1b": (-0.6, -0.3, 0.1)}
    assert paper_distance(deviations) == pytest.approx(math.sqrt(10 / 3))
    # a figure we could not compute is left out: sqrt((1 + 9) / 2) = sqrt(5)
    assert paper_distance({**deviations, "B1": (math.nan, 0.12, 0.03)}) == pytest.approx(math.sqrt(5))
    assert math.isnan(paper_distance({"B1": (math.nan, 0.12, 0.03)}))


def test_a_reading_crosses_the_open_options_and_never_the_decays():
    space = reading_space()
    # distances, normalize, q_squash, unknown_score, min_goals: 2 values each: 2**5 = 32, no decay among them
    assert len(space) == 32 and len({tuple(r.items()) for r in space}) == 32
    assert not any(k.startswith("decay") for r in space for k in r)
    readings = search_readings()
    assert readings[0] == default_reading() == {"distances": "paper", "normalize": False, "q_squash": "logistic",
                                                "unknown_score": "prior", "min_goals": 2}
    assert sorted(map(str, readings)) == sorted(map(str, space)) and search_readings(4) == readings[:4]
    # the decay axis: 5 x 5 pairs, the paper's first; the search runs it for the defaults' options only
    assert len(decay_settings()) == 25 and decay_settings()[0] == PAPER_DECAYS
    settings = search_settings(readings)
    assert len(settings) == 32 + 24 and all(r == default_reading() for r, d in settings if d != PAPER_DECAYS)


def test_the_originals_variant_leaves_out_the_options_it_ignores():
    reading = {**default_reading(), "min_goals": 1}
    original, modified = (reading_variant(reading, a, 9) for a in ALGORITHMS)
    assert original == {"distances": "paper", "normalize": False, "decay": 0.0}  # the paper's size-9 decay
    assert all(k in modified for k in MODIFIED_ONLY) and modified["decay"] == 0.01
    assert reading_variant(reading, "modified", 9, {**PAPER_DECAYS, "decay_modified": 0.025})["decay"] == 0.025


def test_the_held_out_set_runs_other_streams_than_the_selection_set():
    spec = ExperimentSpec(runs=1, tasks=("classic",), sizes=(3,), controls=False, ablation=False, workers=1)
    settings = [(r, PAPER_DECAYS) for r in search_readings(2)]
    selection, held_out = (reading_jobs(spec, settings, 5, k * 5) for k in (0, 1))
    first = {c.first_run for _, batch in held_out for c in batch}
    assert {c.first_run for _, batch in selection for c in batch} == {0} and first == {5}
    # runs 0-4 and 5-9 of classic 3: ten streams, none shared
    streams = {run_id(0, 3, c.first_run + r) for jobs in (selection, held_out) for _, batch in jobs for c in batch
               for r in range(c.runs)}
    assert len(streams) == 10
    # the modified's two readings (min_goals 2, 1) and the original's one shared configuration
    assert sorted(len(batch) for _, batch in selection) == [1, 2]


def _cells(values: dict) -> list[dict]:
    """Cells of the defaults' reading at classic 3, 5, 9 with ``values[(size, algorithm)] = {metric: runs}``."""
    reading = default_reading()
    return [{"id": cell_id("classic", size, algorithm, reading_variant(reading, algorithm, size)),
             "runs": len(next(iter(v.values()))), "values": v} for (size, algorithm), v in values.items()]


def _values(legibility: float, exploit_minus_explore: float, found: float, runs: int = 3) -> dict:
    return {"observer/exploit_legibility_both_minus_one": [legibility] * runs,
            "observer/exploit_minus_explore_legibility": [exploit_minus_explore] * runs, FOUND: [found] * runs}


def test_the_noise_floor_of_runs_without_spread_is_the_distance_itself():
    # modified - original at each claim's cell, every run alike, so every resampling gives the same figures:
    # A2 classic 9: 0.5 - 0 = 0.5, z = (0.5 - 0.4) / 0.1 = 1; B1 classic 3: 0.12, z = 0; B2 classic 5: 0.13,
    # z = 0; B3 classic 9: 0.33, z = 0; C1b classic 3: 35 / 50 - 1 = -0.3, z = 0; C1c classic 9:
    # 120 / 200 - 1 = -0.4, z = (-0.4 + 0.3) / 0.1 = -1. sqrt((1 + 0 + 0 + 0 + 0 + 1) / 6) = sqrt(1 / 3)
    cells = _cells({(3, "modified"): _values(0.0, 0.12, 35.0), (3, "original"): _values(0.0, 0.0, 50.0),
                    (5, "modified"): _values(0.0, 0.13, 1.0), (5, "original"): _values(0.0, 0.0, 1.0),
                    (9, "modified"): _values(0.5, 0.33, 120.0), (9, "original"): _values(0.0, 0.0, 200.0)})
    floor = bootstrap_distances(cells, default_reading(), "observer", 5, seed=0)
    np.testing.assert_allclose(floor, [math.sqrt(1 / 3)] * 5)


def test_the_noise_floor_resamples_runs_by_its_seed():
    spread = _values(0.0, 0.0, 1.0, runs=4)
    spread["observer/exploit_minus_explore_legibility"] = [0.0, 0.1, 0.2, 0.3]
    cells = _cells({(3, "modified"): spread, (3, "original"): _values(0.0, 0.0, 1.0, 4),
                    (5, "modified"): _values(0.0, 0.13, 1.0, 4), (5, "original"): _values(0.0, 0.0, 1.0, 4),
                    (9, "modified"): _values(0.4, 0.33, 1.0, 4), (9, "original"): _values(0.0, 0.0, 1.0, 4)})
    a, b = (bootstrap_distances(cells, default_reading(), "observer", 50, seed) for seed in (1, 2))
    np.testing.assert_array_equal(a, bootstrap_distances(cells, default_reading(), "observer", 50, 1))
    assert not np.array_equal(a, b) and len(set(a.tolist())) > 3
    # C1b classic 3 and C1c classic 9: 1 / 1 - 1 = 0, z = (0 + 0.3) / 0.2 = 1.5 and (0 + 0.3) / 0.1 = 3; A2, B2,
    # B3: z = 0; B1: z = (m - 0.12) / 0.03, m the mean of four resampled runs of 0, 0.1, 0.2, 0.3: a multiple of
    # 0.025, never 0.12, so every distance lies above sqrt((1.5**2 + 3**2) / 6)
    lowest = math.sqrt((1.5**2 + 3**2) / 6)
    assert (a >= lowest).all()


def test_claim_agreement_counts_verdicts_and_finds_claims_no_reading_moves():
    scored = [{"verdicts": {"A1": AGREES, "B6": "partly", "C2a": AGREES}},
              {"verdicts": {"A1": "partly", "B6": AGREES, "C2a": AGREES}},
              {"verdicts": {"A1": AGREES, "B6": "partly", "C2a": AGREES}}]
    rows = {r["id"]: r for r in claim_agreement(scored)}
    assert rows["A1"]["agree_fraction"] == pytest.approx(2 / 3) and rows["A1"]["affected"]
    assert rows["B6"]["verdicts"] == {AGREES: 1, "partly": 2}
    assert rows["C2a"] == {"id": "C2a", "agree_fraction": 1.0, "verdicts": {AGREES: 3}, "affected": False,
                           "evaluated": True}
    assert not claim_agreement([{"verdicts": {"A2": NOT_RUN}}, {"verdicts": {"A2": NO_DATA}}])[1]["evaluated"]
    # A1 and B6 each agree under some reading, never under the same one; C2a agrees with both
    assert exclusive_pairs(scored) == [["A1", "B6"]]
