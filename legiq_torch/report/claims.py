"""The paper's claims (``claims.json``, shipped with the package) decided on a
results document by the rules of :mod:`legiq_torch.report.claim_rules`.

:func:`evaluate_claims` gives one :class:`~legiq_torch.report.claim_items.ClaimRow`
per claim: our numbers, the raw and Holm-adjusted p-values of the comparisons it
names, the TOST of "no difference" claims, the verdict and its rule. The Holm
family is every comparison the claims name (each counted once); the equivalence
tests are a family of their own.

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
from functools import lru_cache
from importlib import resources

from legiq_torch.report.claim_items import P_RULES, TOST_RULES, ClaimRow, Evaluation, claim_cells, holm_in_place
from legiq_torch.report.claim_rules import decide
from legiq_torch.results.schema import find_comparison


@lru_cache(maxsize=1)
def load_claims() -> dict:
    """The claims data file: ``{"about", "alpha", "claims": [...]}``."""
    return json.loads(resources.files(__package__).joinpath("claims.json").read_text())


def _adjust(claims: list[dict], gathered: dict[str, list[dict]]) -> dict[str, int]:
    """Holm over the tests that decide the tallied claims (a test named by several rows
    counted once), then over the tests only the other rows name; returns the family sizes."""
    sizes = {}
    for name, rules, p_key, out_key, id_key in (("difference", P_RULES, "p", "p_holm", "key"),
                                                ("equivalence", TOST_RULES, "equivalence_p", "equivalence_p_holm",
                                                 "equivalence_key")):
        done: dict = {}
        for tallied in (True, False):
            items = [i for c in claims if c["rule"] in rules and c["tally"] == tallied for i in gathered[c["id"]]]
            sizes[f"{name} {'tallied' if tallied else 'other'}"] = holm_in_place(items, p_key, out_key, id_key, done)
    return sizes


def _evaluation(results: dict, reading: str, pair: tuple[dict, dict]) -> Evaluation:
    return Evaluation(results, reading, pair, load_claims()["alpha"])


def holm_families(results: dict, reading: str = "observer", pair: tuple[dict, dict] = ({}, {})) -> dict[str, int]:
    """The sizes of the Holm families of :func:`evaluate_claims` (difference and equivalence
    tests, of the tallied claims and of the others)."""
    claims = load_claims()["claims"]
    return _adjust(claims, _gather(_evaluation(results, reading, pair), claims))


def _gather(ev: Evaluation, claims: list[dict]) -> dict[str, list[dict]]:
    return {c["id"]: ev.items(c, [cell for cell in claim_cells(c, ev.results)
                                  if find_comparison(ev.results, *ev.ids(*cell))])
            for c in claims}


def evaluate_claims(results: dict, reading: str = "observer", pair: tuple[dict, dict] = ({}, {})) -> list[ClaimRow]:
    """Every claim of ``claims.json`` decided on ``results``.

    ``reading`` is the legibility score of the legibility claims (``"observer"``,
    ``"target"`` or ``"agent"``); ``pair`` the variants of the modified and the
    original cells compared (``({}, {})``: the paper's design). With another
    reading only the legibility claims are returned.
    """
    if reading not in ("observer", "target", "agent"):
        raise ValueError(f"reading: expected 'observer', 'target' or 'agent', got {reading!r}")
    ev = _evaluation(results, reading, pair)
    claims = load_claims()["claims"]
    gathered = _gather(ev, claims)
    _adjust(claims, gathered)
    if reading != "observer":  # only the legibility claims change with the reading
        claims = [c for c in claims if "{reading}" in c["metric"]]
    return [decide(ev, claim, gathered[claim["id"]]) for claim in claims]
