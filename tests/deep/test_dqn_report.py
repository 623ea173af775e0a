"""The DQN report (deep/report.py): the parts other sections plug into, and the names it gives the cells."""

from __future__ import annotations

from legiq_torch.deep.arms import PAPER_ARM, factorial_arms, pareto_arms
from legiq_torch.deep.report import PLUGGED_SECTIONS, cell_label, section_plugged


def test_cells_are_named_by_their_arm_or_their_algorithm():
    greedy_uniform = {"algorithm": "legible_dqn", "variant": factorial_arms(2.0)[0].variant}
    assert cell_label(greedy_uniform, beta=2.0) == "greedy, uniform"
    assert cell_label({"algorithm": "legible_dqn", "variant": PAPER_ARM.variant}, 2.0) == "paper, beta=1, least-legible"
    swept = {"algorithm": "modified", "variant": pareto_arms((0.3,))[0].variant}
    assert cell_label(swept, 2.0) == "modified: policy, beta=0.3, least-legible"
    assert cell_label({"algorithm": "original", "variant": {"decay": 0.01}}, 2.0) == "original decay=0.01"
    assert cell_label({"algorithm": "dqn", "variant": {}}, 2.0) == "dqn"


def test_a_plugged_section_is_rendered_from_the_documents_section_or_says_it_did_not_run():
    missing = section_plugged({})
    assert [line for line in missing if line.startswith("## ")] == [heading for _, heading, _, _ in PLUGGED_SECTIONS]
    assert all(text in missing for _, _, _, text in PLUGGED_SECTIONS)
    key, heading, render, text = PLUGGED_SECTIONS[0]
    section = {"settings": {"legibility_weight": 1.0, "task": "classic", "size": 3, "seeds": 2}, "rows": [],
               "workers": 1, "wall_seconds": 1.0}
    lines = section_plugged({key: section})
    assert lines[lines.index(heading) + 2] == render(section)[0] and text not in lines