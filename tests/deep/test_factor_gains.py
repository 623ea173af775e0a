"""The 2x2's factor gains and their Holm family, on tiny hand-made cells (golden values worked out below)."""

from __future__ import annotations

import math

import pytest

from legiq_torch.deep.factor_gains import (
    FACTOR_GAINS,
    arm_cell_ids,
    factor_comparisons,
    holm_family,
    matched_comparator,
    section_factors,
)
from legiq_torch.results.result_cells import compare_cells

LEG, REWARD = "observer/exploit_legibility", "reward_slice_5"
# Each 2x2 arm's three runs (greedy uniform, greedy least-legible, shaped uniform, shaped least-legible):
# standard deviation 1 in every arm, means 1, 2, 4, 11; every run's late reward 10.
RUNS = ([0.0, 1.0, 2.0], [1.0, 2.0, 3.0], [3.0, 4.0, 5.0], [10.0, 11.0, 12.0])


def _cell(cell_id: str, values: list[float], task="classic", size=9, algorithm="legible_dqn", decay=0.01,
          variant=None) -> dict:
    return {"id": cell_id, "task": task, "size": size, "algorithm": algorithm, "decay": decay,
            "variant": variant or {}, "values": {LEG: values, REWARD: [10.0] * len(values)}}


def _document() -> dict:
    cells = [_cell(i, v) for i, v in zip(arm_cell_ids("classic", 9, 1.0), RUNS)]
    comparisons = factor_comparisons(cells, ["classic"], [9], beta=1.0)
    family = holm_family(comparisons, [LEG, REWARD])
    modified = _cell("classic 9 modified", [2.0, 3.0, 4.0], algorithm="modified")
    original = _cell("classic 9 original", [0.0, 1.0, 2.0], algorithm="original", decay=0.0)
    at_mod = _cell("classic 9 original decay=0.01", [1.0, 2.0, 3.0], algorithm="original", variant={"decay": 0.01})
    comparisons += [compare_cells(modified, original, "main", pairs=False),
                    compare_cells(modified, at_mod, "matched decay", pairs=False)]
    return {"args": {"legibility_weight": 1.0, "q_temperature": 1.0, "tasks": ["classic"], "sizes": [9]},
            "cells": cells + [modified, original, at_mod], "comparisons": comparisons, "factor_family": family}


def test_each_factor_gain_is_its_arms_welch_difference():
    document = _document()
    gains = {c["factor"]: c["metrics"][LEG] for c in document["comparisons"] if c["kind"] == "factor"}
    # a - b of FACTOR_GAINS' arms: 4 - 1, 11 - 2, 2 - 1, 11 - 4. Welch with sd 1 and 3 runs each:
    # se = sqrt(1/3 + 1/3) = 0.8165, dof = (2/3)^2 / (2 * (1/3)^2 / 2) = 4, t_0.975,4 = 2.7764,
    # half-width 2.7764 * 0.8165 = 2.2670.
    assert [gains[name]["difference"] for name, _, _ in FACTOR_GAINS] == [3.0, 9.0, 1.0, 7.0]
    for name, _, _ in FACTOR_GAINS:
        low, high = gains[name]["ci95"]
        assert low == pytest.approx(gains[name]["difference"] - 2.2670, abs=1e-4)
        assert high == pytest.approx(gains[name]["difference"] + 2.2670, abs=1e-4)


def test_holm_adjusts_the_factor_family_only_and_skips_tests_without_a_p_value():
    ps = [0.01, 0.04, 0.03, 0.005, math.nan]
    comparisons = [{"kind": "factor", "metrics": {"m": {"p": p}}} for p in ps]
    comparisons.append({"kind": "main", "metrics": {"m": {"p": 0.001}}})  # the tabular comparator: not in the family
    assert holm_family(comparisons, ["m"]) == 4
    # Holm over m = 4, ascending: 0.005 * 4 = 0.02; 0.01 * 3 = 0.03; 0.03 * 2 = 0.06; 0.04 * 1 = 0.04 -> 0.06
    # (each adjusted p at least the one before it).
    adjusted = [c["metrics"]["m"]["p_holm"] for c in comparisons[:5]]
    assert adjusted[:4] == pytest.approx([0.03, 0.06, 0.06, 0.02]) and math.isnan(adjusted[4])
    assert "p_holm" not in comparisons[5]["metrics"]["m"]


def test_the_family_counts_every_gain_and_metric_and_holm_decides_the_marks():
    document = _document()
    assert document["factor_family"] == 8  # 4 gains x 2 metrics
    # Raw p (t with 4 dof): gains 3, 9, 1, 7 -> 0.0213, 0.00039, 0.288, 0.00102; the rewards' equal runs give p 1.
    # Holm over 8: 0.00039 * 8 = 0.0031, 0.00102 * 7 = 0.0071, 0.0213 * 6 = 0.128, ...: only +9 and +7 pass.
    lines = section_factors(document)
    row = next(line for line in lines if line.startswith("| classic | 9 | exploit legibility |"))
    assert row.split(" | ")[3:7] == ["+3.000 [+0.733, +5.267]", "+9.000 [+6.733, +11.267] *",
                                     "+1.000 [-1.267, +3.267]", "+7.000 [+4.733, +9.267] *"]
    assert row.endswith("| +1.000 [-1.267, +3.267] |")  # the tabular comparator at matched decay: 3 - 2
    assert "over the family of 8 tests" in lines[2]
    assert "* exploitation at least-legible exploration: Holm-significant in 1 of 2 task-size-metric rows (1 up, " \
           "0 down)." in lines
    assert "* exploration at greedy exploitation: Holm-significant in 0 of 2 task-size-metric rows (0 up, 0 down)." \
           in lines


def test_the_comparator_is_the_matched_decay_difference_not_the_papers_design():
    document = _document()
    assert matched_comparator(document, "classic", 9)["b"] == "classic 9 original decay=0.01"
    document["comparisons"] = [c for c in document["comparisons"] if c["kind"] != "matched decay"]
    assert matched_comparator(document, "classic", 9) is None  # the decays differ: no stand-in
