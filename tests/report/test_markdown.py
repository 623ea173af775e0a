"""The claims data, their evaluation and the generated REPORT.md."""

from __future__ import annotations

import copy
import math
import re

import pytest

from legiq_torch.report import verdicts as v
from legiq_torch.report.claims import evaluate_claims, holm_families, load_claims
from legiq_torch.report.markdown import render_report, write_report
from legiq_torch.report.rule_sets import PER_TABLE
from legiq_torch.results.schema import main_comparison

# One pytest-xdist worker runs them all (--dist loadgroup): the tests share the session's small results and
# figures with test_figures.py.
pytestmark = pytest.mark.xdist_group("small_report")


@pytest.fixture(scope="module")
def results(small_report_results) -> dict:
    return small_report_results


@pytest.fixture(scope="module")
def report(results, small_report_figures) -> tuple[str, list]:
    out, figures = small_report_figures  # the figures test_figures.py compares with those of two workers
    path = write_report(results, out, figures)
    return path.read_text(), figures


def test_every_claim_names_its_rule_section_paper_text_and_numbers():
    claims = load_claims()["claims"]
    assert len({c["id"] for c in claims}) == len(claims)
    for c in claims:
        assert c["rule"] in v.RULES and c["section"] and c["paper"] and isinstance(c["tally"], bool)
        if c["rule"] == "magnitude":
            assert isinstance(c["value"], float) and c["margin"] > 0
        if c["rule"] in ("no-diff", "most-equivalent"):
            assert c["margin"]["fraction"] * c["margin"]["effect"] > 0 and c["margin"]["fixed"] > 0
        if not c["tally"]:
            assert c.get("restates") or c.get("sensitivity"), c["id"]


def test_one_row_per_claim_with_a_known_verdict(results):
    rows = evaluate_claims(results)
    assert [r.id for r in rows] == [c["id"] for c in load_claims()["claims"]]
    assert all(r.verdict in v.VERDICTS for r in rows)


def test_claims_at_size_9_say_not_run(results):
    rows = {r.id: r for r in evaluate_claims(results)}
    for claim_id in ("A2", "B3", "C1c", "C2e", "R1"):
        assert rows[claim_id].verdict == v.NOT_RUN


def test_holm_p_is_at_least_the_raw_p_and_the_family_counts_each_test_once(results):
    rows = evaluate_claims(results)
    items = [i for r in rows if r.rule in ("no-diff", "direction", "magnitude", "most-direction") for i in r.items
             if math.isfinite(i.get("p", math.nan))]
    assert items and all(i["p_holm"] >= i["p"] - 1e-12 for i in items)
    decided = {i["key"] for r in rows if r.tally and r.rule in ("no-diff", "direction", "magnitude")
               for i in r.items if math.isfinite(i["p"])}
    assert holm_families(results, rules=PER_TABLE)["difference tallied"] == len(decided)


def test_no_difference_rows_show_their_equivalence_tests(results):
    for row in evaluate_claims(results):
        if row.rule == "no-diff" and row.verdict != v.NOT_RUN:
            assert "margin" in row.equivalence and "Holm" in row.equivalence, row.id


def test_a_claim_follows_the_comparison_in_the_results(results):
    changed = copy.deepcopy(results)
    item = main_comparison(changed, "behind", 3)["metrics"]["observer/exploit_legibility_both_minus_one"]
    item.update(difference=0.5, ci95=[0.45, 0.55], p=1e-12)
    row = next(r for r in evaluate_claims(changed) if r.id == "A1")
    assert "+0.500 [+0.450, +0.550]" in row.ours and row.verdict in (v.PARTLY, v.DISAGREES)


def test_other_readings_decide_only_the_legibility_claims(results):
    rows = evaluate_claims(results, "agent")
    assert {r.group for r in rows} <= {"A", "B", "D"} and rows
    with pytest.raises(ValueError, match="reading: expected 'observer', 'target' or 'agent', got 'nope'"):
        evaluate_claims(results, "nope")


@pytest.mark.slow
def test_report_has_the_claim_table_with_p_values_verdicts_and_rules(report):
    text, _ = report
    header = ("| id | section | claim | paper | ours | p raw | p Holm | equivalence (TOST) | verdict (declared) | "
              "per-table | paper-error | rule sets | rule | tallied |")
    assert header in text
    ids = [c["id"] for c in load_claims()["claims"]]
    for claim_id in ids:
        assert re.search(rf"^\| {re.escape(claim_id)} \|", text, re.M), claim_id
    assert "Tally of the" in text and "Rule sets (`legiq_torch.report.rule_sets`):" in text


def test_the_tally_counts_only_the_independent_claims(results, report):
    text, _ = report
    tallied = [r for r in evaluate_claims(results) if r.tally]
    assert f"Tally of the {len(tallied)} independent claims" in text


def test_report_has_the_controls_and_the_structural_finding(report):
    text, _ = report
    assert "## Controls" in text and "share remaining" in text
    assert "### The decay sweep" in text and "`normalize=True` at every size" in text
    assert "argmax_x (-D[E, x] + log sigmoid(Q(x)))" in text
    assert "changes the choice in 0.0% of them with `normalize=False`" in text


def test_report_lists_what_was_run_and_every_loop(results, report):
    text, _ = report
    assert "Learning runs" in text and "6 (the paper: 150)" in text
    assert text.count("| 5 | modified |") >= 1 and "normalize=True" in text


def test_report_links_only_to_figures_that_exist(report):
    text, figures = report
    names = {p.name for p in figures}
    linked = re.findall(r"\]\(figures/([^)]+)\)", text)
    assert linked and set(linked) <= names


def test_report_is_deterministic_for_the_same_results(results, tmp_path):
    assert render_report(results, tmp_path) == render_report(copy.deepcopy(results), tmp_path)


def test_report_shows_the_dropped_share_beside_the_legibility_numbers(report):
    text, _ = report
    assert "dropped (orig / mod)" in text and "dropped (default / variant)" in text


def test_verdict_stability_counts_each_claims_verdict_over_the_replicates(tmp_path):
    from legiq_torch.experiment.run import ExperimentSpec, run_experiment

    spec = ExperimentSpec(runs=4, tasks=("classic", "behind"), sizes=(3,), controls=False, ablation=False,
                          replicates=2, workers=1)
    text = render_report(run_experiment(spec, progress=False), tmp_path)
    section = text[text.index("## Verdict stability"):]
    assert "| id | verdict (main runs) | verdicts (replicates) | most frequent | holds in |" in section
    assert re.search(r"^\| B1 \| [a-z ]+ \| [a-z ]+, [a-z ]+ \| [a-z ]+ \| [123] of 3 \|$", section, re.M)
