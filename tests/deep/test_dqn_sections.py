"""The DQN report's ablation and large-grid sections: their settings' checks and their lines, from a document."""

from __future__ import annotations

import pytest

from legiq_torch.deep.dqn_sections import AblationSettings, ablation_lines, large_grid_lines

STAT = {"mean": 0.5, "ci95": [0.25, 0.75]}


def _evaluation(reward):
    return {"reward": {"mean": reward, "ci95": [reward - 1, reward + 1]}, "observer_legibility": STAT,
            "reached_target": {"mean": 1.0, "ci95": [1.0, 1.0]}, "episodes": 4}


def test_ablation_settings_refuse_one_seed_and_no_normalize_setting():
    with pytest.raises(ValueError, match="seeds: expected an integer >= 2, got 1"):
        AblationSettings(seeds=1)
    with pytest.raises(ValueError, match="normalize: expected one or more settings"):
        AblationSettings(normalize=())


def test_ablation_lines_show_each_network_of_each_training_with_the_documents_numbers():
    row = {"normalize": True, "probes": 92, "disagreement": {"random": 0.185, "zero": 0.348},
           "legibility_ties": 0.326, "overrides": 0.022,
           "evaluation": {"trained": _evaluation(8.0), "random": _evaluation(2.0), "zero": _evaluation(3.0)}}
    section = {"settings": {"legibility_weight": 1.0, "task": "classic", "size": 9, "seeds": 8}, "rows": [row],
               "workers": 2, "wall_seconds": 61.4}
    lines = ablation_lines(section)
    assert lines[0].startswith("Legible DQN, policy score at beta = 1, classic 9, 8 seeds;")
    assert "| true | 92 | trained | - |  |  | 8.00 [7.00, 9.00] | 0.500 [0.250, 0.750] | 1.00 [1.00, 1.00] |" in lines
    assert "| true | 92 | zero | 0.348 | 0.326 | 0.022 | 3.00 [2.00, 4.00] | 0.500 [0.250, 0.750] | 1.00 [1.00, 1.00] |" in lines
    assert lines[-1] == "Section wall time 61 s (2 workers)."


def test_large_grid_lines_show_each_agent_and_size_with_the_budget():
    row = {"size": 25, "agent": "legible_dqn", "runs": 15, "found_both_goals": 2 / 15, "episodes": 3.25,
           "late": {"reward": STAT, "observer_legibility": STAT}, "greedy": _evaluation(5.0), "frames": 3000,
           "wall_seconds": 80.2}
    section = {"settings": {"tasks": ["classic", "behind", "between"], "seeds": 5, "frames": 3000,
                            "shaping": [["exploit_score", "policy"]]}, "late_window": 0.2, "rows": [row],
               "workers": 2, "wall_seconds": 170.0}
    lines = large_grid_lines(section)
    assert "3 tasks x 5 seeds, 3,000 frames per run" in lines[0] and "{'exploit_score': 'policy'}" in lines[0]
    assert ("| 25 | legible_dqn | 15 | 0.13 | 3.2 | 0.50 [0.25, 0.75] | 0.500 [0.250, 0.750] | 5.00 [4.00, 6.00] "
            "| 3,000 | 80 |") in lines
