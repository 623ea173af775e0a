"""The paper's claims (``claims.json``, shipped with the package) decided on a
results document by the rules of :mod:`legiq_torch.report.claim_rules`.

:func:`evaluate_claims` gives one :class:`~legiq_torch.report.claim_items.ClaimRow`
per claim: our numbers, the raw and Holm-adjusted p-values of the comparisons it
names, the TOST of "no difference" claims, the verdict and its rule, under a
rule set of :mod:`legiq_torch.report.rule_sets` (which tests form a Holm family,
which margins, whether exact tests count; the declared one by default).
:func:`verdicts_by_rule_set` decides every claim under each rule set and
:func:`tally` counts the verdicts of the tallied ones.

The same rows are evaluated for another *reading* (the legibility score
``"target"`` or ``"agent"``) or another pair of cells (e.g. the modified with
``normalize=True``, or at the original's decay, against the original), and on
replicates, for the sensitivity and stability tables.

Examples:
    >>> [c["id"] for c in load_claims()["claims"]][:4]
    ['A1', 'A2', 'A3', 'A4']
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from importlib import resources

from legiq_torch.report.claim_items import P_RULES, TOST_RULES, ClaimRow, Evaluation, claim_cells, holm_in_place
from legiq_torch.report.claim_rules import decide
from legiq_torch.report.rule_sets import DECLARED, RULE_SETS, RuleSet, degenerate
from legiq_torch.report.verdicts import VERDICTS
from legiq_torch.results.schema import find_comparison


@lru_cache(maxsize=1)
def load_claims() -> dict:
    """The claims data file: ``{"about", "alpha", "claims": [...]}``."""
    return json.loads(resources.files(__package__).joinpath("claims.json").read_text())


def _families(claims: list[dict], gathered: dict[str, list[dict]], rules: tuple[str, ...],
              scope: str) -> list[tuple[bool, list[dict]]]:
    """The Holm families of the claims decided by ``rules``: ``(tallied, items)``, one per claim
    (``scope="claim"``), or the tallied claims' items, then the other claims' (``"table"``)."""
    decided = [c for c in claims if c["rule"] in rules]
    if scope == "claim":
        return [(c["tally"], gathered[c["id"]]) for c in decided]
    return [(tallied, [i for c in decided if c["tally"] == tallied for i in gathered[c["id"]]])
            for tallied in (True, False)]


def _adjust(claims: list[dict], gathered: dict[str, list[dict]], rules: RuleSet) -> dict[str, int]:
    """Holm over the families of ``rules`` (:mod:`legiq_torch.report.rule_sets`), a test named by
    several items of one family counted once; degenerate tests left out where ``rules`` say (their
    adjusted p is their exact p), equivalence tests unadjusted where they say.

    Returns the sizes: the tests in the tallied and in the other claims' families (``"difference
    tallied"``, ``"equivalence other"``, ...; a test in two families counted in each), the families
    with a test (``"families"``) and the distinct degenerate tests left out (``"difference
    degenerate"``, ``"equivalence degenerate"``)."""
    sizes = {"families": 0}
    for name, tests, p_key, out_key, id_key in (("difference", P_RULES, "p", "p_holm", "key"),
                                                ("equivalence", TOST_RULES, "equivalence_p", "equivalence_p_holm",
                                                 "equivalence_key")):
        sizes[f"{name} tallied"] = sizes[f"{name} other"] = 0
        adjusted = name == "difference" or rules.equivalence_holm
        done: dict = {}
        left_out = set()
        for tallied, items in _families(claims, gathered, tests, rules.holm):
            tested = [i for i in items if id_key in i]
            exact = [rules.drop_degenerate and degenerate(i) for i in tested]
            for i, unadjusted in zip(tested, exact):
                if unadjusted or not adjusted:
                    i[out_key] = i.get(p_key, math.nan)
            left_out |= {i[id_key] for i, unadjusted in zip(tested, exact) if unadjusted}
            if not adjusted:
                continue
            family = [i for i, unadjusted in zip(tested, exact) if not unadjusted]
            size = holm_in_place(family, p_key, out_key, id_key, {} if rules.holm == "claim" else done)
            sizes[f"{name} {'tallied' if tallied else 'other'}"] += size
            sizes["families"] += size > 0
        sizes[f"{name} degenerate"] = len(left_out)
    return sizes


def _evaluation(results: dict, reading: str, pair: tuple[dict, dict], rules: RuleSet) -> Evaluation:
    return Evaluation(results, reading, pair, load_claims()["alpha"], rules)


def holm_families(results: dict, reading: str = "observer", pair: tuple[dict, dict] = ({}, {}),
                  rules: RuleSet = DECLARED) -> dict[str, int]:
    """The sizes of the Holm families of :func:`evaluate_claims` under ``rules`` (difference and
    equivalence tests of the tallied claims and of the others, the families, the degenerate tests)."""
    claims = load_claims()["claims"]
    return _adjust(claims, _gather(_evaluation(results, reading, pair, rules), claims), rules)


def _gather(ev: Evaluation, claims: list[dict]) -> dict[str, list[dict]]:
    return {c["id"]: ev.items(c, [cell for cell in claim_cells(c, ev.results)
                                  if find_comparison(ev.results, *ev.ids(*cell))])
            for c in claims}


def evaluate_claims(results: dict, reading: str = "observer", pair: tuple[dict, dict] = ({}, {}),
                    rules: RuleSet = DECLARED) -> list[ClaimRow]:
    """Every claim of ``claims.json`` decided on ``results`` under ``rules``.

    ``reading`` is the legibility score of the legibility claims (``"observer"``,
    ``"target"`` or ``"agent"``); ``pair`` the variants of the modified and the
    original cells compared (``({}, {})``: the paper's design); ``rules`` the rule set
    (:data:`~legiq_torch.report.rule_sets.DECLARED`, the project's). With another
    reading only the legibility claims are returned.
    """
    if reading not in ("observer", "target", "agent"):
        raise ValueError(f"reading: expected 'observer', 'target' or 'agent', got {reading!r}")
    ev = _evaluation(results, reading, pair, rules)
    claims = load_claims()["claims"]
    gathered = _gather(ev, claims)
    _adjust(claims, gathered, rules)
    if reading != "observer":  # only the legibility claims change with the reading
        claims = [c for c in claims if "{reading}" in c["metric"]]
    return [decide(ev, claim, gathered[claim["id"]]) for claim in claims]


def verdicts_by_rule_set(results: dict, rule_sets: tuple[RuleSet, ...] = RULE_SETS) -> dict[str, list[ClaimRow]]:
    """The claim rows of ``results`` under each rule set, by its name."""
    return {rules.name: evaluate_claims(results, rules=rules) for rules in rule_sets}


def tally(rows: list[ClaimRow], reading: dict | None = None) -> dict[str, int]:
    """How many tallied claims of ``rows`` have each verdict (every verdict named, zeros included).

    ``reading`` is a tally reading of ``claims.json`` (``"replace"``: a tallied id by the row
    read in its place; ``"drop"``: ids left out of the tally).

    Examples:
        >>> from legiq_torch.report.claim_items import ClaimRow
        >>> rows = [ClaimRow(i, "", "", "", "", "", verdict, "", tally=t) for i, verdict, t in
        ...         (("B1", "agrees", True), ("B1m", "opposite", False), ("C2f", "partly", True))]
        >>> tally(rows)["agrees"], tally(rows, {"replace": {"B1": "B1m"}, "drop": ["C2f"]})["opposite"]
        (1, 1)
    """
    reading = reading or {}
    by_id = {r.id: r for r in rows}
    replace, drop = reading.get("replace", {}), set(reading.get("drop", []))
    counted = [by_id[replace.get(r.id, r.id)] for r in rows if r.tally and r.id not in drop]
    return {name: sum(r.verdict == name for r in counted) for name in VERDICTS}
