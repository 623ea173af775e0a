"""The Pareto section and figure, generated from a hand-made document."""

from __future__ import annotations

from legiq_torch.deep.arms import PAPER_ARM, pareto_arms
from legiq_torch.deep.pareto import FIGURE, front, paper_point, plot_pareto, section_pareto
from legiq_torch.results.schema import cell_id


def _summary(mean: float, half: float) -> dict:
    return {"mean": mean, "ci95": [mean - half, mean + half]}


def _cell(task: str, algorithm: str, variant: dict, legibility: float, reward: float) -> dict:
    return {"id": cell_id(task, 9, algorithm, variant), "task": task, "size": 9, "algorithm": algorithm,
            "variant": variant, "metrics": {"observer/exploit_legibility": _summary(legibility, 0.02),
                                            "reward_slice_5": _summary(reward, 0.5)}}


def _document(weights=(0.0, 1.0, 10.0)) -> dict:
    cells = []
    for k, arm in enumerate(pareto_arms(weights)):  # legibility up and reward down with beta
        cells.append(_cell("classic", "legible_dqn", arm.variant, 0.70 + 0.05 * k, 10.0 - k))
        cells.append(_cell("classic", "modified", arm.variant, 0.72 + 0.05 * k, 9.5 - k))
    cells += [_cell("classic", "legible_dqn", PAPER_ARM.variant, 0.71, 9.9), _cell("classic", "modified", {}, 0.73, 9.8)]
    return {"args": {"tasks": ["classic"], "sizes": [9], "pareto_weights": list(weights)}, "cells": cells}


def test_each_agents_front_is_its_sweep_in_beta_order_and_its_paper_point_apart():
    document = _document()
    dqn = front(document, "classic", 9, "legible_dqn")
    assert [p["beta"] for p in dqn] == [0.0, 1.0, 10.0]
    assert [p["reward"]["mean"] for p in dqn] == [10.0, 9.0, 8.0]
    assert paper_point(document, "classic", 9, "modified", {})["legibility"]["mean"] == 0.73
    assert paper_point(document, "behind", 9, "modified", {}) is None


def test_the_section_tables_every_point_and_links_the_figure():
    lines = section_pareto(_document())
    assert lines[0] == "## Reward against legibility: the beta sweep" and f"![Pareto front]({FIGURE})" in lines
    assert "| classic | 9 | legible DQN | 10 | 0.800 [0.780, 0.820] | 8.00 [7.50, 8.50] |" in lines
    assert "| classic | 9 | tabular | paper | 0.730 [0.710, 0.750] | 9.80 [9.30, 10.30] |" in lines
    assert sum(line.startswith("| classic | 9 |") for line in lines) == 8  # 3 betas and the paper point, two agents


def test_the_figure_is_drawn_from_the_document_and_left_out_without_a_sweep(tmp_path):
    path = plot_pareto(_document(), tmp_path)
    assert path == tmp_path / FIGURE and path.stat().st_size > 10_000
    document = _document(weights=())
    assert plot_pareto(document, tmp_path / "none") is None and section_pareto(document) == []
