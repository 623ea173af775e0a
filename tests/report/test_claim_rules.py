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
    with pytest.raises(ValueError, match=r"^rule of claim A1: expected one of no-diff, .*, memory, got 'nope'$"):
        decide(Evaluation({"cells": []}, "observer", ({}, {}), 0.05), claim, [])
