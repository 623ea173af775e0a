"""The rule table of the claims: every rule of claims.json has its function, an unknown one is named."""

from __future__ import annotations

import pytest

from legiq_torch.report import verdicts as v
from legiq_torch.report.claim_items import Evaluation
from legiq_torch.report.claim_rules import RULE_DECIDERS, decide
from legiq_torch.report.claims import load_claims


def test_every_rule_has_its_text_and_its_function():
    assert sorted(RULE_DECIDERS) == sorted(v.RULES)
    assert {c["rule"] for c in load_claims()["claims"]} <= set(RULE_DECIDERS)


def test_an_unknown_rule_is_named_in_a_one_line_error():
    claim = {**load_claims()["claims"][0], "rule": "nope"}
    with pytest.raises(ValueError, match=r"^rule of claim A1: expected one of no-diff, .*, memory, trend, got 'nope'$"):
        decide(Evaluation({"cells": []}, "observer", ({}, {}), 0.05), claim, [])


def test_memory_compares_what_each_algorithm_needs_not_the_harness_state():
    # Classic 3 (S = 9, A = 4, G = 2). Plain Q-learning: Q 9 x 4 float32 = 144 B and the cell, step and
    # episode counters, 3 x 8 B: 168 B. The modified: Q 2 x 9 x 4 float32 = 288, F 9 x 4 int64 = 288,
    # D 2 x 9 float32 = 72, known 2, the visit clock 9 x 8 = 72 and 6 int64 counters 48: 770 B; 770 / 168 = 4.58.
    # The harness gives both every table: 770 vs 626 B per run, 1.23x, which read "partly" before.
    cells = [{"id": f"classic 3 {a}", "task": "classic", "size": 3, "algorithm": a, "variant": {}, "role": "main",
              "config": {"dtype": "float32"}, "state_bytes_per_run": b} for a, b in (("modified", 770.0),
                                                                                    ("original", 626.0))]
    claim = next(c for c in load_claims()["claims"] if c["id"] == "M1")
    row = decide(Evaluation({"cells": cells}, "observer", ({}, {}), 0.05), claim, [])
    assert row.ours.startswith("3: 770 vs 168 bytes (4.58x); harness 770 vs 626") and row.verdict == v.AGREES


def test_the_claims_read_as_the_paper_says():
    claims = {c["id"]: c for c in load_claims()["claims"]}
    # A3 "the highest differences": the modified higher, not the largest |mod - orig| of either sign.
    assert claims["A3"]["sign"] == 1
    # R1 (abstract) is VI.C.2's "last 80% of episodes" at size 9, so it restates C2e-C2g, untallied.
    r1 = claims["R1"]
    assert (r1["slices"], r1["tally"], r1["restates"]) == ([2, 3, 4, 5], False, "C2e, C2f, C2g")
    assert r1["cells"] == [claims[i]["cells"][0] for i in ("C2e", "C2f", "C2g")]


def test_the_trend_claim_tests_the_modifieds_per_run_slopes_against_zero_in_every_cell():
    # VII, "the robot became more legible over time" (D5). Classic 3: slopes 0.1, 0.2, 0.3, mean 0.2, s 0.1,
    # t = 0.2 / (0.1 / sqrt 3) = 3.46 on 2 df, p 0.074; behind 3: 0.2, 0.3 three times each, t = 11.2 on
    # 5 df, p 1e-4. Holm over the two: 2 x 1e-4 and 0.074: only behind rises significantly: partly.
    def cell(task, values):
        return {"id": f"{task} 3 modified", "task": task, "size": 3, "algorithm": "modified", "variant": {},
                "role": "main", "values": {"exploit_legibility_trend": values}}

    results = {"spec": {"tasks": ["classic", "behind"], "sizes": [3]},
               "cells": [cell("classic", [0.1, 0.2, 0.3]), cell("behind", [0.2, 0.3] * 3)]}
    claim = next(c for c in load_claims()["claims"] if c["id"] == "D5")
    row = decide(Evaluation(results, "observer", ({}, {}), 0.05), claim, [])
    assert row.ours == "classic 3: +0.200 [-0.048, +0.448]; behind 3: +0.250 [+0.193, +0.307]"
    assert row.p_raw == "0.0742; <1e-4" and row.verdict == v.PARTLY and claim["tally"]
    assert decide(Evaluation({"spec": {}, "cells": []}, "observer", ({}, {}), 0.05), claim, []).verdict == v.NO_DATA
