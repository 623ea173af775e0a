"""The structural finding about claim A (section VI.A), checked numerically.

With ``normalize=False`` the legibility score of a candidate next state ``x``
for the target goal ``E`` is, in log space (Algorithm 1, section 3),
``log L(x, E) = [D[E, S'] - (t + 1) + log P(E)] - D[E, x]``. The bracket is the
same for every action of one step, so the exploit choice among actions whose
legibility is known is ``argmax_x (-D[E, x] + log sigmoid(Q))``: a
shortest-known-path policy toward ``E`` in which the other goal never enters.
Only ``normalize=True`` (``L(x, E) / sum_g L(x, g)``) lets the goals compete.

:func:`claim_a_check` draws random steps (distances, Q values, step counts),
scores them with the package's own exploit rule
(:func:`legiq_torch.core.scores.exploit_scores`) and counts how often the choice
equals that argmax, and how often it changes when only the other goal's
distances change, under each reading.

Examples:
    >>> check = claim_a_check(seed=0, cases=200)
    >>> check["matches_shortest_path_rule"], check["changes_with_other_goal"]["normalize=False"]
    (1.0, 0.0)
"""

from __future__ import annotations

import torch

from legiq_torch.core.legibility import log_legibility, log_legibility_normalized
from legiq_torch.core.scores import LegibilityInputs, ShapingOptions, exploit_scores, log_uniform_prior

ACTIONS, GOALS = 4, 2


def _choice(q, d_start, d_next, target, steps_next, normalize: bool) -> torch.Tensor:
    """``[B]`` the exploit action of random steps with every action's legibility known."""
    runs = q.shape[0]
    num_known = torch.full((runs,), GOALS)
    log_prior = log_uniform_prior(num_known, q.dtype)
    gain = d_start[:, :, None] - d_next  # [B, G, A]
    gain_target = gain.gather(1, target[:, None, None].expand(-1, 1, ACTIONS)).squeeze(1)  # [B, A]
    if normalize:
        log_leg = log_legibility_normalized(gain, gain_target, torch.ones_like(gain, dtype=torch.bool))
    else:
        log_leg = log_legibility(gain_target, steps_next, log_prior)
    known = torch.ones(runs, ACTIONS, dtype=torch.bool)
    inputs = LegibilityInputs(torch.zeros(runs, ACTIONS, dtype=torch.int64), known, log_leg, known)
    return exploit_scores(q, inputs, num_known, log_prior, ShapingOptions(normalize=normalize)).argmax(dim=1)


def claim_a_check(seed: int = 0, cases: int = 5000) -> dict:
    """The numerical check of the module docstring on ``cases`` random steps.

    Returns:
        ``{"cases", "matches_shortest_path_rule"}`` (fraction of steps whose
        ``normalize=False`` exploit choice is ``argmax(-D[E, x] + log sigmoid(Q))``)
        and ``"changes_with_other_goal"``: per reading, the fraction whose choice
        changes when only the other goal's distances are redrawn.
    """
    generator = torch.Generator().manual_seed(seed)
    q = torch.randn(cases, ACTIONS, generator=generator, dtype=torch.float64) * 3.0
    d_next = torch.randint(0, 12, (cases, GOALS, ACTIONS), generator=generator).to(torch.float64)
    d_start = torch.randint(4, 16, (cases, GOALS), generator=generator).to(torch.float64)
    target = torch.randint(0, GOALS, (cases,), generator=generator)
    steps_next = torch.randint(1, 30, (cases,), generator=generator)
    other = 1 - target
    redrawn = d_next.clone()
    redrawn[torch.arange(cases), other] = torch.randint(0, 12, (cases, ACTIONS), generator=generator).to(torch.float64)
    d_target = d_next.gather(1, target[:, None, None].expand(-1, 1, ACTIONS)).squeeze(1)
    rule = (-d_target + torch.nn.functional.logsigmoid(q)).argmax(dim=1)
    changes = {}
    for normalize in (False, True):
        before = _choice(q, d_start, d_next, target, steps_next, normalize)
        after = _choice(q, d_start, redrawn, target, steps_next, normalize)
        changes[f"normalize={normalize}"] = float((before != after).to(torch.float64).mean())
        if not normalize:
            matches = float((before == rule).to(torch.float64).mean())
    return {"cases": cases, "matches_shortest_path_rule": matches, "changes_with_other_goal": changes}
