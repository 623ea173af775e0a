"""The rule sets the claims are decided under (finding 3 of issue 23): declared margins, a Holm
family per claim, exact tests out of the families, and the verdicts under each set side by side."""

from __future__ import annotations

import pytest

from legiq_torch.report import verdicts as v
from legiq_torch.report.claims import evaluate_claims, holm_families, load_claims, tally
from legiq_torch.report.rule_sets import DECLARED, PAPER_ERROR, PER_TABLE, RULE_SETS, RuleSet, claim_margin
from legiq_torch.report.run_sections import section_claims
from legiq_torch.results.result_cells import compare_cells, summarize_cell
from legiq_torch.results.schema import cell_id

# Classic 5, 20 runs a side. Reward slice 1: the original fails one episode share (one run at 8.0,
# nineteen at 10.0), the modified seven (seven at 8.0): Welch p = 0.0192, TOST within 0.5 p = 0.66.
# Slices 2-5: every run at 10.0 on both sides, an exact difference of 0 (Welch p 1, TOST p 0).
SLICE_1 = {"original": [8.0] + [10.0] * 19, "modified": [8.0] * 7 + [10.0] * 13}
SLICE_1_P = 0.019171875090717466
# Exploit - explore legibility, a non-exact test that B2 names (classic 5, about +0.13).
LEGIBILITY = {"original": [0.1, 0.2, 0.3, 0.2] * 5, "modified": [0.2, 0.3, 0.4, 0.3] * 5}


def _cell(algorithm: str) -> dict:
    values = {f"reward_slice_{j}": SLICE_1[algorithm] if j == 1 else [10.0] * 20 for j in range(1, 6)}
    values["observer/exploit_minus_explore_legibility"] = LEGIBILITY[algorithm]
    return summarize_cell({"id": cell_id("classic", 5, algorithm), "task": "classic", "size": 5,
                           "algorithm": algorithm, "variant": {}, "role": "main", "runs": 20, "episodes": 100,
                           "config": {"dtype": "float32"}, "values": values, "sums": {}})


@pytest.fixture(scope="module")
def results() -> dict:
    original, modified = _cell("original"), _cell("modified")
    return {"spec": {"tasks": ["classic"], "sizes": [5]}, "cells": [original, modified],
            "comparisons": [compare_cells(modified, original, "main", pairs=False)]}


def _row(results: dict, claim_id: str, rules: RuleSet):
    return next(r for r in evaluate_claims(results, rules=rules) if r.id == claim_id)


def test_the_declared_margin_is_a_quarter_of_the_claimed_effect_with_its_rationale_in_claims_json():
    claims = {c["id"]: c for c in load_claims()["claims"]}
    # A1: a quarter of Fig. 6's 0.4 = 0.1; B6: a quarter of Fig. 7's 0.12 = 0.03; C1e: a quarter of 30% = 7.5%;
    # C2a: a twentieth of the reward of one success, 10 / 20 = 0.5.
    assert [claim_margin(claims[i], DECLARED) for i in ("A1", "B6", "C1e", "C2a")] == pytest.approx(
        [0.1, 0.03, 0.075, 0.5])
    assert [claim_margin(claims[i], PER_TABLE) for i in ("A1", "B6", "C1e", "C2a")] == [0.05, 0.05, 0.20, 0.5]
    assert [claim_margin(claims[i], PAPER_ERROR) for i in ("A1", "B6", "C1e", "C2a")] == pytest.approx(
        [0.1, 0.03, 0.10, 0.5])
    assert "quarter" in load_claims()["margins"]
    for c in claims.values():
        if c["rule"] in ("no-diff", "most-equivalent"):
            assert {"fraction", "effect", "effect_of", "fixed"} <= set(c["margin"]), c["id"]


def test_exact_tests_leave_the_holm_family_so_they_do_not_inflate_the_others(results):
    # Declared: slice 1 is a family of one, Holm p = raw p = 0.0192 < 0.05, so it differs while the exact
    # slices are equivalent: partly. Per-table: Holm over the 5 slices, 5 x 0.0192 = 0.096: undecided, the
    # exact slices equivalent: underpowered (C2b's verdict in REPORT.md before the rules were declared).
    declared, per_table = _row(results, "C2b", DECLARED), _row(results, "C2b", PER_TABLE)
    assert declared.items[0]["p_holm"] == pytest.approx(SLICE_1_P)
    assert per_table.items[0]["p_holm"] >= 5 * SLICE_1_P - 1e-12
    assert (declared.verdict, per_table.verdict) == (v.PARTLY, v.UNDERPOWERED)
    assert [i["p_holm"] for i in declared.items[1:]] == [1.0] * 4  # exact: unadjusted
    sizes = holm_families(results, rules=DECLARED)
    assert (sizes["difference degenerate"], sizes["equivalence degenerate"]) == (4, 4)


def test_each_claim_is_its_own_holm_family(results):
    # B2's legibility test is in the per-table family with C2b's slices; in the declared set it is not.
    per_table, declared = holm_families(results, rules=PER_TABLE), holm_families(results, rules=DECLARED)
    assert per_table["difference tallied"] == 6 and per_table["families"] == 2  # 6 tests; 1 + 1 of TOST
    assert declared["difference tallied"] == 2  # C2b's slice 1 and B2's test, one family each
    b2 = _row(results, "B2", DECLARED)
    assert b2.items[0]["p_holm"] == b2.items[0]["p"]


def test_the_paper_error_set_runs_each_equivalence_test_at_alpha(results):
    row = _row(results, "C2b", PAPER_ERROR)
    assert all(i["equivalence_p_holm"] == i["equivalence_p"] for i in row.items)


def test_tally_counts_every_verdict_and_reads_the_sensitivity_rows_in_place(results):
    rows = evaluate_claims(results)
    counts = tally(rows)
    assert set(counts) == set(v.VERDICTS) and sum(counts.values()) == sum(r.tally for r in rows)
    reading = load_claims()["tally_readings"][0]
    assert reading["replace"] == {"B1": "B1m", "B2": "B2m", "B3": "B3m"}
    assert sum(tally(rows, reading).values()) == sum(counts.values())


def test_the_claim_table_shows_the_three_rule_sets_side_by_side_and_marks_the_changes(results):
    lines = section_claims(results, evaluate_claims(results))
    header = next(line for line in lines if line.startswith("| id |"))
    assert "| verdict (declared) | per-table | paper-error | rule sets |" in header
    c2b = next(line for line in lines if line.startswith("| C2b |"))
    assert "| **partly** | underpowered | partly | **changes** |" in c2b
    assert sum(line.startswith(("| declared", "| per-table", "| paper-error")) for line in lines) == 5


def test_a_rule_set_names_a_bad_choice_in_one_line():
    with pytest.raises(ValueError, match=r"^holm: expected one of claim, table, got 'cell'$"):
        RuleSet("x", "x", holm="cell", equivalence_holm=True, margins="declared", drop_degenerate=True)
    assert [r.name for r in RULE_SETS] == ["declared", "per-table", "paper-error"]
