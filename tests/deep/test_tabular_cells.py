"""The tabular cells beside the DQN arms: the comparator at matched decay (read from the reference where
it ran them, else run here) and the Pareto sweep with the DQN arms' options."""

from __future__ import annotations

import json

import pytest

from legiq_torch.deep.tabular_cells import comparator_ids, tabular_cells


def _reference(tmp_path, episodes: int) -> str:
    ids = comparator_ids("classic", 9, 0.01)
    cells = [{"id": i, "episodes": episodes} for i in ids] + [{"id": "classic 9 modified decay=0.0", "episodes": episodes}]
    comparisons = [{"a": ids[0], "b": ids[1], "kind": "main"}, {"a": ids[0], "b": ids[2], "kind": "matched decay"},
                   {"a": "classic 9 modified decay=0.0", "b": ids[1], "kind": "matched decay"},  # not the arms' decay
                   {"a": ids[2], "b": ids[1], "kind": "decay effect"}]
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"cells": cells, "comparisons": comparisons}))
    return str(path)


def test_the_comparator_is_read_from_the_reference_where_it_ran_the_same_episodes(tmp_path):
    cells, comparisons, sources = tabular_cells(["classic"], [9], [200], 150, (), 0, _reference(tmp_path, 200), False)
    # the modified, the original, the original at the modified's decay 0.01 (the one the DQN arms run)
    assert [c["id"] for c in cells] == ["classic 9 modified", "classic 9 original", "classic 9 original decay=0.01"]
    assert [(c["b"], c["kind"]) for c in comparisons] == [("classic 9 original", "main"),
                                                          ("classic 9 original decay=0.01", "matched decay")]
    assert sources == {"9": str(tmp_path / "results.json")}


@pytest.mark.slow
def test_the_comparator_and_the_sweep_run_here_where_the_reference_ran_other_episodes(tmp_path):
    reference = _reference(tmp_path, 200)
    cells, comparisons, sources = tabular_cells(["classic"], [3], [5], 2, (0.0, 1.0), 2, reference, False)
    assert [c["id"] for c in cells] == [
        "classic 3 modified", "classic 3 original", "classic 3 original decay=0.05",
        "classic 3 modified exploit_score=policy legibility_weight=0.0 explore_rule=least_legible",
        "classic 3 modified exploit_score=policy legibility_weight=1.0 explore_rule=least_legible"]
    assert all(c["episodes"] == 5 and c["runs"] == 2 for c in cells)
    assert cells[3]["config"]["exploit_score"] == "policy" and cells[3]["config"]["legibility_weight"] == 0.0
    assert [(c["id"], c["kind"]) for c in comparisons] == [
        ("classic 3 modified - classic 3 original", "main"),
        ("classic 3 modified - classic 3 original decay=0.05", "matched decay")]
    assert sources == {"3": "run here: 2 runs, 5 episodes"}
