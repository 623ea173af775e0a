"""The Q-observer (docs/algorithms.md section 7): golden values by hand on classic 5, and its laws.

Classic 5: start S' = 2 = (0, 2), goal 0 at 20 = (4, 0), goal 1 at 24 = (4, 4); actions
0 up, 1 down, 2 left, 3 right. A hand-built pair of Q tables (zeros elsewhere) and
tau_obs = 1/2, so the softmax logits are 2 Q:

    cell 2 (0, 2): Q_0 = [0, 1, 1,   0]    (down and left lead to goal 0)
                   Q_1 = [0, 1, 0,   1]    (down and right lead to goal 1)
    cell 1 (0, 1): Q_0 = [0, 1, 1/2, 0]
                   Q_1 = [0, 1/2, 0, 1/2]

The path: left from cell 2 (to cell 1), then down from cell 1 (to cell 6).
"""

from __future__ import annotations

import math

import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.core.q_observer import (
    check_observer_temperature,
    goal_log_policy,
    goal_q_rows,
    path_log_posterior,
    step_log_posterior,
    taken_log_policy,
)

F64 = torch.float64
E = math.e
UP, DOWN, LEFT, RIGHT = range(4)
TAU_OBS = 0.5
EXACT = dict(rtol=0.0, atol=1e-12)


def _classic5_tables() -> torch.Tensor:
    """``[1, 2, 25, 4]`` the hand-built Q tables of the module docstring."""
    task = paper_task("classic", 5)
    assert (task.size, task.start, task.goals) == (5, 2, (20, 24))
    q = torch.zeros(1, 2, task.num_states, 4, dtype=F64)
    q[0, 0, 2] = torch.tensor([0.0, 1.0, 1.0, 0.0])
    q[0, 1, 2] = torch.tensor([0.0, 1.0, 0.0, 1.0])
    q[0, 0, 1] = torch.tensor([0.0, 1.0, 0.5, 0.0])
    q[0, 1, 1] = torch.tensor([0.0, 0.5, 0.0, 0.5])
    return q


def _policies(cell: int) -> torch.Tensor:
    """``[G, A]`` log pi_g(. | cell) of the hand-built tables."""
    return goal_log_policy(goal_q_rows(_classic5_tables(), torch.tensor([cell]), 2), TAU_OBS)[0]


BOTH = torch.tensor([True, True])


def test_golden_softmax_of_the_goal_policies_on_classic_5():
    # Cell 2: logits 2 Q are [0, 2, 2, 0] and [0, 2, 0, 2]; both sum to Z = 2 + 2 e^2.
    z = 2 + 2 * E**2
    expected_2 = torch.tensor([[1 / z, E**2 / z, E**2 / z, 1 / z],
                               [1 / z, E**2 / z, 1 / z, E**2 / z]], dtype=F64)
    # Cell 1: logits [0, 2, 1, 0] (Z0 = 2 + e + e^2) and [0, 1, 0, 1] (Z1 = 2 + 2 e).
    z0, z1 = 2 + E + E**2, 2 + 2 * E
    expected_1 = torch.tensor([[1 / z0, E**2 / z0, E / z0, 1 / z0],
                               [1 / z1, E / z1, 1 / z1, E / z1]], dtype=F64)
    torch.testing.assert_close(_policies(2).exp(), expected_2, **EXACT)
    torch.testing.assert_close(_policies(1).exp(), expected_1, **EXACT)


def test_golden_step_posterior_of_each_action_on_classic_5():
    # Cell 2: P(g | s, a) = pi_g(a) / (pi_0(a) + pi_1(a)); Z is common, so from the numerators
    # up 1 : 1, down e^2 : e^2, left e^2 : 1, right 1 : e^2.
    goal_0 = [1 / 2, 1 / 2, E**2 / (E**2 + 1), 1 / (1 + E**2)]
    expected_2 = torch.tensor([goal_0, [1 - p for p in goal_0]], dtype=F64)  # [G, A]
    torch.testing.assert_close(step_log_posterior(_policies(2), BOTH).exp(), expected_2, **EXACT)
    # Cell 1: pi_0 = [1, e^2, e, 1] / Z0 and pi_1 = [1, e, 1, e] / Z1.
    z0, z1 = 2 + E + E**2, 2 + 2 * E
    pi_0, pi_1 = [1 / z0, E**2 / z0, E / z0, 1 / z0], [1 / z1, E / z1, 1 / z1, E / z1]
    goal_0 = [p0 / (p0 + p1) for p0, p1 in zip(pi_0, pi_1)]
    expected_1 = torch.tensor([goal_0, [p1 / (p0 + p1) for p0, p1 in zip(pi_0, pi_1)]], dtype=F64)
    torch.testing.assert_close(step_log_posterior(_policies(1), BOTH).exp(), expected_1, **EXACT)


def test_golden_step_posterior_with_a_prior_on_classic_5():
    # P(goal 0) = 1/4: left from cell 2 gives (1/4) e^2 : (3/4) 1, so P(goal 0 | 2, left) = e^2 / (e^2 + 3).
    log_prior = torch.tensor([0.25, 0.75], dtype=F64).log()
    posterior = step_log_posterior(_policies(2), BOTH, log_prior).exp()
    torch.testing.assert_close(posterior[:, LEFT], torch.tensor([E**2 / (E**2 + 3), 3 / (E**2 + 3)], dtype=F64),
                               **EXACT)


def test_golden_two_step_path_posterior_on_classic_5():
    # Step 0, left from cell 2: P(goal 0) = e^2 / (e^2 + 1).
    # Step 1, down from cell 1: P(g | path) ∝ pi_g(left | 2) pi_g(down | 1):
    #   goal 0: (e^2 / Z) (e^2 / Z0),  goal 1: (1 / Z) (e / Z1); Z cancels.
    z0, z1 = 2 + E + E**2, 2 + 2 * E
    after_1 = (E**4 / z0) / (E**4 / z0 + E / z1)
    expected = torch.tensor([[E**2 / (E**2 + 1), 1 / (E**2 + 1)], [after_1, 1 - after_1]], dtype=F64)  # [T, G]
    taken = torch.stack([_policies(2)[:, LEFT], _policies(1)[:, DOWN]])  # [T, G]
    torch.testing.assert_close(path_log_posterior(taken, BOTH).exp(), expected, **EXACT)
    # The taken-action gather gives the same rows from the policies and the actions.
    policies = torch.stack([_policies(2), _policies(1)])  # [T, G, A]
    assert torch.equal(taken_log_policy(policies, torch.tensor([LEFT, DOWN])), taken)


def _random_case(seed: int, batch=(5,), goals=3, actions=4):
    generator = torch.Generator().manual_seed(seed)
    return torch.randn(*batch, goals, actions, generator=generator, dtype=F64)


def test_posterior_sums_to_one_over_the_known_goals_and_unknown_goals_get_zero():
    known = torch.tensor([[True, True, True], [True, False, True], [False, True, False], [True, True, False],
                          [False, False, True]])  # [B, G]
    posterior = step_log_posterior(goal_log_policy(_random_case(0), 0.7), known).exp()  # [B, G, A]
    torch.testing.assert_close(posterior.sum(dim=1), torch.ones(5, 4, dtype=F64), rtol=0.0, atol=1e-14)
    assert bool((posterior.masked_select(~known[..., None].expand_as(posterior)) == 0).all())
    assert bool((posterior[4, 2] == 1).all()) and bool((posterior[2, 1] == 1).all())  # one known goal: certain


def test_no_known_goal_gives_minus_infinity_everywhere_not_nan():
    log_posterior = step_log_posterior(goal_log_policy(_random_case(1), 1.0), torch.zeros(5, 3, dtype=torch.bool))
    assert bool(torch.isneginf(log_posterior).all())
    path = path_log_posterior(torch.randn(4, 2, 3, dtype=F64), torch.zeros(2, 3, dtype=torch.bool))
    assert bool(torch.isneginf(path).all())


def test_as_tau_obs_goes_to_zero_the_posterior_goes_to_the_goals_whose_greedy_action_it_is():
    q = torch.tensor([[0.0, 1.0, 2.0, 0.5],    # goal 0: greedy action 2; regret of action 3 is 1.5
                      [2.0, 0.0, 1.0, 1.0],    # goal 1: greedy action 0; regret of action 3 is 1
                      [0.0, 2.0, 1.0, 0.0]], dtype=F64)  # goal 2: greedy action 1; regret of action 3 is 2
    posterior = step_log_posterior(goal_log_policy(q, 1e-6), torch.ones(3, dtype=torch.bool)).exp()  # [G, A]
    # Greedy for exactly one goal: that goal, surely. Greedy for none (action 3): the smallest regret.
    expected = torch.tensor([[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0]], dtype=F64)
    assert torch.equal(posterior, expected)
    # At a large tau_obs the policies flatten and the posterior tends to the prior 1/3.
    flat = step_log_posterior(goal_log_policy(q, 1e6), torch.ones(3, dtype=torch.bool)).exp()
    torch.testing.assert_close(flat, torch.full((3, 4), 1 / 3, dtype=F64), rtol=0.0, atol=1e-6)


def test_equal_q_rows_give_the_prior():
    row = _random_case(2, batch=(), goals=1)  # [1, A]
    q = row.expand(3, 4)  # [G, A], every goal the same row
    known = torch.tensor([True, False, True])
    uniform = step_log_posterior(goal_log_policy(q, 0.3), known).exp()
    torch.testing.assert_close(uniform, torch.tensor([0.5, 0.0, 0.5], dtype=F64)[:, None].expand(3, 4),
                               rtol=0.0, atol=1e-15)
    log_prior = torch.tensor([0.2, 0.5, 0.3], dtype=F64).log()  # over the known goals: 0.4, 0, 0.6
    with_prior = step_log_posterior(goal_log_policy(q, 0.3), known, log_prior).exp()
    torch.testing.assert_close(with_prior, torch.tensor([0.4, 0.0, 0.6], dtype=F64)[:, None].expand(3, 4),
                               rtol=0.0, atol=1e-15)


def test_path_posterior_is_the_normalised_product_of_the_steps_restarting_each_episode():
    generator = torch.Generator().manual_seed(3)
    steps, runs, goals = 6, 2, 3
    taken = torch.log_softmax(torch.randn(steps, runs, goals, 4, generator=generator, dtype=F64), dim=-1)[..., 0]
    first = torch.tensor([[True, True], [False, False], [False, True], [True, False], [False, False], [False, True]])
    prior = torch.tensor([[0.5, 0.3, 0.2], [0.1, 0.1, 0.8]], dtype=F64)  # [B, G]
    known = torch.tensor([[True, True, True], [True, False, True]])  # [B, G]
    got = path_log_posterior(taken, known, first, prior.log()).exp()  # [T, B, G]
    for b in range(runs):
        product = None
        for t in range(steps):
            product = taken[t, b].exp() if first[t, b] else product * taken[t, b].exp()  # prod_k pi_g(a_k | s_k)
            joint = prior[b] * product * known[b]
            torch.testing.assert_close(got[t, b], joint / joint.sum(), rtol=0.0, atol=1e-14)
    # With a uniform prior the path posterior is the normalised product of the step posteriors.
    steps_posterior = step_log_posterior(taken[..., None], known[None].expand(steps, -1, -1))[..., 0]  # [T, B, G]
    one_episode = path_log_posterior(taken, known)
    torch.testing.assert_close(one_episode, path_log_posterior(steps_posterior, known), rtol=0.0, atol=1e-12)


def test_the_tabular_adapter_reads_every_goals_row_of_each_runs_cell():
    q = torch.arange(2 * 3 * 5 * 4, dtype=F64).view(2, 3, 5, 4)  # run b, goal g, cell s: 60b + 20g + 4s + a
    rows = goal_q_rows(q, torch.tensor([4, 1]), 3)
    assert rows.shape == (2, 3, 4)
    assert rows[1, 2].tolist() == [60 + 40 + 4 + a for a in range(4)]
    assert torch.equal(rows[0], q[0, :, 4])


@pytest.mark.parametrize("bad", [0, -1.0, math.inf, math.nan, True, "1"])
def test_tau_obs_must_be_a_finite_real_above_zero(bad):
    with pytest.raises(ValueError, match=r"^tau_obs: expected a finite number > 0, got"):
        goal_log_policy(torch.zeros(2, 4), bad)
    with pytest.raises(ValueError, match="tau_obs"):
        check_observer_temperature(bad)


def test_shapes_are_checked_with_one_line_errors():
    policy = goal_log_policy(torch.zeros(5, 2, 4), 1.0)  # [B, G, A]
    cases = [
        (lambda: goal_log_policy(torch.zeros(4), 1.0), "goal_q: expected Q rows"),
        (lambda: step_log_posterior(policy, torch.ones(5, 3, dtype=torch.bool)),
         r"known: expected a bool tensor \[..., 2\]"),
        (lambda: step_log_posterior(policy, torch.ones(5, 2)), "known: expected a bool"),
        (lambda: step_log_posterior(policy, torch.ones(5, 2, dtype=torch.bool), torch.zeros(5, 3)), "log_prior"),
        (lambda: taken_log_policy(policy, torch.zeros(4, dtype=torch.long)), r"action: expected shape \(5,\)"),
        (lambda: path_log_posterior(torch.zeros(3), torch.ones(3, dtype=torch.bool)), "taken: expected"),
        (lambda: path_log_posterior(torch.zeros(3, 5, 2), torch.ones(2, dtype=torch.bool),
                                    torch.ones(3, 4, dtype=torch.bool)),
         r"first: expected a bool tensor \(3, 5\)"),
        (lambda: path_log_posterior(torch.zeros(3, 5, 2), torch.ones(2, dtype=torch.bool), torch.ones(3, 5)),
         "first: expected a bool tensor"),
        (lambda: goal_q_rows(torch.zeros(5, 1, 9, 4), torch.zeros(5, dtype=torch.long), 2),
         "original agent's single table"),
        (lambda: goal_q_rows(torch.zeros(5, 2, 9, 4), torch.zeros(4, dtype=torch.long), 2), "cell: expected one cell"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message) as error:
            call()
        assert "\n" not in str(error.value)
