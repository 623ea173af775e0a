import json
from pathlib import Path

import pytest
import torch

from legiq_torch.core.tasks import paper_task
from legiq_torch.observe.stimuli import (cell_stimuli, fresh_cells, layout_record, phase_of, results_cells,
                                         study_document)
from support_observe import EPISODES, tiny_cells, tiny_study


def test_phase_splits_a_run_s_episodes_in_halves():
    # 50 episodes: 0 .. 24 early (2 * 24 = 48 < 50), 25 .. 49 late.
    assert [phase_of(e, 50) for e in (0, 24, 25, 49)] == ["early", "early", "late", "late"]
    assert [phase_of(e, 5) for e in (2, 3)] == ["early", "late"]  # 2 * 2 = 4 < 5, 2 * 3 = 6


def test_a_layout_record_freezes_distances_and_the_model_posterior():
    task = paper_task("classic", 3)
    record = layout_record(task)
    assert (record["start"], record["goals"], record["walls"]) == (1, [6, 8], [])
    # goal 0 (cell 6) from cell 2: 2 -> 5 -> 4 -> 3 -> 6, 4 steps; from goal 1's cell: unreachable.
    assert record["distances"][0][2] == 4 and record["distances"][0][8] is None
    # P(g | start -> 3) = softmax(V_g(1) - V_g(3)) = softmax(3 - 1, 3 - 3) = (e^2, 1) / (e^2 + 1).
    expected = torch.tensor([2.0, 0.0]).softmax(0).tolist()
    assert record["posterior"][3] == pytest.approx(expected, abs=1e-6)
    assert torch.allclose(torch.tensor(record["posterior"], dtype=torch.float64),
                          task.observer_posterior().double(), atol=1e-6)


def test_cell_stimuli_keep_goal_episodes_with_two_to_max_moves():
    cell = {"task": "classic", "size": 3, "algorithm": "original", "episodes": 50, "trajectory": [
        {"episode": 0, "cells": [1, 4], "explore": [0], "goal": 0},  # one move: too short to pause
        {"episode": 1, "cells": [1, 4, 7], "explore": [1, 0], "goal": -1},  # no goal
        {"episode": 30, "cells": [1, 4, 7, 6], "explore": [0, 1, 0], "goal": 0},
        {"episode": 31, "cells": [1, 2, 5, 4, 7, 6], "explore": [1] * 5, "goal": 0}]}  # 5 moves
    kept = cell_stimuli(cell, max_moves=4)
    assert [(s["episode"], s["phase"], s["moves"], s["known_goals"]) for s in kept] == [(30, "late", 3, None)]


def test_a_study_s_ids_are_shuffled_by_its_seed_and_reveal_nothing():
    study = tiny_study(seed=0)
    assert sorted(s["id"] for s in study["stimuli"]) == [f"s{i:03d}" for i in range(len(EPISODES))]
    assert tiny_study(seed=0) == study
    order = [(s["algorithm"], s["episode"]) for s in sorted(study["stimuli"], key=lambda s: s["id"])]
    other = [(s["algorithm"], s["episode"]) for s in sorted(tiny_study(seed=1)["stimuli"], key=lambda s: s["id"])]
    assert order != other and order != list(EPISODES)
    assert set(study["layouts"]) == {"classic_3"} and study["algorithms"] == ["modified", "original"]


def test_no_usable_episode_and_no_trajectory_cell_are_one_line_errors():
    with pytest.raises(ValueError, match="no recorded episode ended in a goal with 2 to 40 moves in the 1 cell"):
        study_document([{"task": "classic", "size": 3, "algorithm": "original", "episodes": 5, "trajectory": []}],
                       seed=0, source={})
    with pytest.raises(ValueError, match="expected a results document"):
        results_cells({"schema": 1}, None, None)
    with pytest.raises(ValueError, match="no cell with recorded trajectories for tasks .'between'. and sizes any"):
        results_cells({"cells": tiny_cells()}, ["between"], None)
    assert len(results_cells({"cells": tiny_cells()}, ["classic"], [3])) == 2


@pytest.mark.slow
def test_fresh_runs_record_the_goals_known_and_both_phases():
    cells = fresh_cells(1, ["classic"], [3], seed=0)
    assert [(c["algorithm"], c["run"]) for c in cells] == [("original", 0), ("modified", 0)]
    study = study_document(cells, seed=0, source={"runs": 1})
    assert {s["phase"] for s in study["stimuli"]} == {"early", "late"}
    assert all(isinstance(s["known_goals"], int) and 0 <= s["known_goals"] <= 2 for s in study["stimuli"])
    assert fresh_cells(1, ["classic"], [3], seed=0) == cells  # deterministic for a seed


def test_the_committed_results_document_freezes_into_a_study():
    results = json.loads((Path(__file__).resolve().parents[2] / "reports" / "results.json").read_text())
    study = study_document(results_cells(results, None, [3]), seed=0, source={"from": "reports/results.json"})
    groups = {(s["algorithm"], s["phase"]) for s in study["stimuli"]}
    assert groups == {(a, p) for a in ("original", "modified") for p in ("early", "late")}
    assert set(study["layouts"]) == {"behind_3", "between_3", "classic_3"}
    assert all(s["known_goals"] is None and 2 <= s["moves"] <= 40 for s in study["stimuli"])
