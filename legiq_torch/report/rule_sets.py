"""The rule sets the claims are decided under: which tests form a Holm family, whether
the equivalence tests are adjusted, which margin a "no difference" claim is tested
against, and whether exact (degenerate) tests join the families.

:data:`DECLARED` is the project's rule set, the one the claim table's headline verdicts
use; :data:`PER_TABLE` (the report's rules before they were declared) and
:data:`PAPER_ERROR` are the two named alternatives printed beside it, so that a verdict
that depends on the choice shows (:data:`RULE_SETS`).

* **Holm families.** ``"claim"``: each claim's difference tests are one family, its
  equivalence tests another (a claim is a statement of its own; the tests of other claims
  do not make it harder to show). ``"table"``: one family over every difference test the
  tallied claims name (each test once), one over those only the other rows name, and the
  same for the equivalence tests.
* **Equivalence tests adjusted or not.** A claim that *every* item is equivalent is an
  intersection-union test: it holds only if each TOST does, so each may be run at alpha
  without adjustment (Berger 1982); ``equivalence_holm=False`` does so.
* **Margins** of the "no difference" claims (``claims.json``: each holds ``fraction``,
  ``effect``, ``fixed`` and, where the paper states one, ``paper_error``):
  ``"declared"`` is ``fraction * |effect|``, a quarter of the effect the paper reports as
  a difference on the same metric (the paper's own margins of error, 0.1 of 0.4 in
  Fig. 6 and 0.03 of 0.12 in Fig. 7, are exactly that quarter); ``"fixed"`` the numbers
  the report used before (0.05, 0.5, 20%); ``"paper"`` the paper's stated margin of error
  where it states one, else the declared margin.
* **Degenerate tests** compare two groups without spread (zero variance on both sides,
  e.g. every run at the full reward of 10 in a late slice): their difference is exact
  (p 1 where the means are equal, 0 where they are not) and so is their equivalence test.
  ``drop_degenerate`` leaves them out of every family; their adjusted p is the exact p.

Examples:
    >>> [r.name for r in RULE_SETS]
    ['declared', 'per-table', 'paper-error']
    >>> no_diff = {"margin": {"fraction": 0.25, "effect": 0.4, "fixed": 0.05, "paper_error": 0.1}}
    >>> [claim_margin(no_diff, r) for r in RULE_SETS]
    [0.1, 0.05, 0.1]
    >>> degenerate({"difference": 0.0, "ci95": [0.0, 0.0]}), degenerate({"difference": 0.1, "ci95": [0.0, 0.2]})
    (True, False)
"""

from __future__ import annotations

from dataclasses import dataclass

from legiq_torch.report.verdicts import finite

HOLM_SCOPES = ("claim", "table")
MARGIN_CHOICES = ("declared", "fixed", "paper")


@dataclass(frozen=True)
class RuleSet:
    """One way of deciding the claims (see the module docstring)."""

    name: str  # the key printed in the report
    title: str  # what it is, in a few words
    holm: str  # one of HOLM_SCOPES
    equivalence_holm: bool  # Holm-adjust the equivalence tests (False: each TOST at alpha)
    margins: str  # one of MARGIN_CHOICES
    drop_degenerate: bool  # exact tests left out of the Holm families

    def __post_init__(self) -> None:
        if self.holm not in HOLM_SCOPES:
            raise ValueError(f"holm: expected one of {', '.join(HOLM_SCOPES)}, got {self.holm!r}")
        if self.margins not in MARGIN_CHOICES:
            raise ValueError(f"margins: expected one of {', '.join(MARGIN_CHOICES)}, got {self.margins!r}")


DECLARED = RuleSet("declared", "a Holm family per claim, margins a quarter of the claimed effect, exact tests "
                   "out of the families", holm="claim", equivalence_holm=True, margins="declared",
                   drop_degenerate=True)
PER_TABLE = RuleSet("per-table", "per-table Holm, fixed margins (the rules before they were declared)",
                    holm="table", equivalence_holm=True, margins="fixed", drop_degenerate=False)
PAPER_ERROR = RuleSet("paper-error", "no Holm on the equivalence tests, margin = the paper's stated error",
                      holm="claim", equivalence_holm=False, margins="paper", drop_degenerate=True)
RULE_SETS = (DECLARED, PER_TABLE, PAPER_ERROR)


def claim_margin(claim: dict, rules: RuleSet) -> float | None:
    """The margin of ``claim`` under ``rules``: a number of ``claims.json`` as it is (the paper's own
    margin of a "about v" claim), a margin record by ``rules.margins``; ``None`` where it has none."""
    margin = claim.get("margin")
    if not isinstance(margin, dict):
        return margin
    if rules.margins == "fixed":
        return margin["fixed"]
    if rules.margins == "paper" and "paper_error" in margin:
        return margin["paper_error"]
    return margin["fraction"] * abs(margin["effect"])


def degenerate(item: dict) -> bool:
    """Whether ``item``'s test compares two groups without spread: its interval has zero width."""
    lo, hi = item.get("ci95", [None, None])
    return finite(lo) and finite(hi) and lo == hi
