"""Golden values of the action-choice rules (docs/algorithms.md section 3), by hand.

Most states are on classic 5: start S' = 2 = (0, 2); goal 0 at 20 = (4, 0),
goal 1 at 24 = (4, 4). With both goals known and D the true BFS steps
(Manhattan here), D[g, S'] = 6 for both goals and P(E) = 1/2, so

    L(x, E) = exp(-(t+1) - D[E, x]) / exp(-D[E, S']) * P(E) = exp(6 - (t+1) - D[E, x]) / 2.

Cells used below (r, c) -> D[goal 0], D[goal 1]:
    1 (0,1) -> 5, 7     2 (0,2) -> 6, 6     3 (0,3) -> 7, 5     7 (1,2) -> 5, 5
    15 (3,0) -> 1, 5    16 (3,1) -> 2, 4
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.core.options import OPTIONS, option
from legiq_torch.core.tables import BatchIndex
from legiq_torch.core.goal_layouts import generated_task
from legiq_torch.core.legibility import (
    TIE_TOLERANCE,
    log_legibility,
    log_legibility_normalized,
    log_softmax,
    tie_break_argmax,
)
from legiq_torch.core.scores import (
    LegibilityInputs,
    ShapingOptions,
    agent_legibility,
    epsilon_table,
    exploit_scores,
    explore_scores,
    legibility_gains,
    legibility_inputs,
    log_prior_table,
    q_values,
)

F64 = torch.float64
E = math.e
INF = math.inf


@pytest.fixture(scope="module")
def classic5():
    return paper_task("classic", 5)


def _index(batch, num_states, num_goals, num_tables=None):
    return BatchIndex.build(batch, num_tables or num_goals, num_states, num_goals)


def _log_leg(cells, steps_next, known=(True, True), normalize=False, dist=None):
    """``[G, K]`` log L(x_k, E) for each goal E as the target, one run on classic 5 (true distances)."""
    task = paper_task("classic", 5)
    d = task.distances if dist is None else dist  # [G, S]
    gain = (d[:, task.start : task.start + 1] - d[:, cells])[None]  # [1, G, K] D[g, S'] - D[g, x]
    known_t = torch.tensor([known])
    log_prior = -known_t.sum(dim=1).clamp(min=1).to(F64).log()  # [1]
    rows = []
    for goal in range(d.shape[0]):
        if normalize:
            usable = known_t[:, :, None] & torch.isfinite(d[:, cells])[None]
            rows.append(log_legibility_normalized(gain, gain[:, goal], usable)[0])
        else:
            rows.append(log_legibility(gain[:, goal], torch.tensor([steps_next]), log_prior)[0])
    return torch.stack(rows)


# --------------------------------------------------------------------------- L(x, E), unnormalised


def test_legibility_after_one_step_down_is_one_half_for_both_goals():
    # x = 7 at t+1 = 1, D = 5 for both: exp(6 - 1 - 5) / 2 = 0.5.
    got = _log_leg([7], 1).exp()
    assert torch.allclose(got, torch.tensor([[0.5], [0.5]], dtype=F64), rtol=0, atol=1e-12)


def test_legibility_after_one_step_left_favours_goal_zero():
    # x = 1 at t+1 = 1: goal 0 D = 5 -> exp(0)/2 = 0.5; goal 1 D = 7 -> exp(-2)/2 = 0.0676676.
    got = _log_leg([1], 1).exp()
    assert got[0, 0].item() == pytest.approx(0.5, abs=1e-12)
    assert got[1, 0].item() == pytest.approx(0.5 * E**-2, abs=1e-12)
    assert got[1, 0].item() == pytest.approx(0.067668, abs=1e-6)


def test_legibility_of_several_candidates_later_in_the_episode():
    # t+1 = 3. x = 16: goal 0 exp(6-3-2)/2 = e/2 = 1.359141, goal 1 exp(6-3-4)/2 = 1/(2e) = 0.183940.
    #          x = 3:  goal 0 exp(6-3-7)/2 = e^-4/2 = 0.009158, goal 1 exp(6-3-5)/2 = e^-2/2 = 0.067668.
    got = _log_leg([16, 3], 3).exp()
    want = torch.tensor([[E / 2, E**-4 / 2], [1 / (2 * E), E**-2 / 2]], dtype=F64)
    assert torch.allclose(got, want, rtol=1e-12, atol=0)
    assert got[0, 0].item() == pytest.approx(1.359141, abs=1e-6)  # L may exceed 1 without normalising


def test_legibility_prior_is_one_with_a_single_known_goal():
    # Only goal 0 known: P = 1; x = 1 at t+1 = 1: exp(6 - 1 - 5) * 1 = 1.0 (not 0.5).
    got = _log_leg([1], 1, known=(True, False)).exp()
    assert got[0, 0].item() == pytest.approx(1.0, abs=1e-12)


def test_legibility_of_an_unknown_distance_is_zero():
    # D[goal 1, 1] unknown (inf): log L = -inf, L = 0.
    d = paper_task("classic", 5).distances.clone()
    d[1, 1] = INF
    got = _log_leg([1], 1, dist=d)
    assert got[1, 0].item() == -INF
    assert got[0, 0].exp().item() == pytest.approx(0.5, abs=1e-12)


# --------------------------------------------------------------------------- Dragan-normalised


def test_normalised_legibility_after_one_step_left():
    # L_norm(1, goal 0) = 0.5 / (0.5 + 0.5 e^-2) = 1 / (1 + e^-2) = 0.880797; goal 1: e^-2 / (1 + e^-2) = 0.119203.
    got = _log_leg([1], 1, normalize=True).exp()
    assert got[0, 0].item() == pytest.approx(1 / (1 + E**-2), abs=1e-12)
    assert got[0, 0].item() == pytest.approx(0.880797, abs=1e-6)
    assert got[1, 0].item() == pytest.approx(0.119203, abs=1e-6)


def test_normalised_legibility_of_candidates_down_and_bottom_left():
    # x = 7: equal distances -> 1/2 each. x = 15 at any t: gains D[S'] - D[x] = 6 - 1 = 5 and 6 - 5 = 1,
    # L_norm(goal 0) = e^5 / (e^5 + e^1) = 1 / (1 + e^-4) = 0.982014 (the step count cancels).
    got = _log_leg([7, 15], 4, normalize=True).exp()
    want = torch.tensor([[0.5, 1 / (1 + E**-4)], [0.5, 1 / (1 + E**4)]], dtype=F64)
    assert torch.allclose(got, want, rtol=0, atol=1e-12)
    assert got[0, 1].item() == pytest.approx(0.982014, abs=1e-6)
    assert torch.allclose(got.sum(dim=0), torch.ones(2, dtype=F64), atol=1e-12)


def test_normalised_legibility_ignores_unknown_goals():
    # Only goal 0 known: it is the whole posterior, L_norm = 1 whatever the distances.
    got = _log_leg([1, 3], 1, known=(True, False), normalize=True).exp()
    assert torch.allclose(got[0], torch.ones(2, dtype=F64), atol=1e-12)


def test_normalised_ties_are_exact_for_equal_gains():
    # Cells 1 and 16 both have gain difference D[1,x] - D[0,x] = 2: identical floats, not merely close.
    got = _log_leg([1, 16], 1, normalize=True)
    assert got[0, 0].item() == got[0, 1].item()


# --------------------------------------------------------------------------- legibility_inputs, agent_legibility


def _inputs_at_start(classic5, target, feedback_edit=None, dist_edit=None, normalize=False, steps=0, cell=2,
                     score="paper", known=(True, True)):
    feedback = classic5.transitions()[None].clone()  # [1, S, A] every transition known
    if feedback_edit:
        feedback_edit(feedback)
    dist = classic5.distances[None].clone()  # [1, G, S]
    if dist_edit:
        dist_edit(dist)
    return legibility_inputs(
        feedback,
        dist,
        torch.tensor([known]),
        torch.tensor([target]),
        torch.tensor([cell]),
        torch.tensor([steps]),
        torch.tensor([classic5.start]),
        -torch.tensor([float(sum(known))], dtype=F64).log(),  # log P(E) = -log |known|
        normalize,
        _index(1, 25, 2),
        score,
    )


def test_legibility_inputs_from_the_start_cell_for_each_target(classic5):
    # From 2 at t = 0 (x reached at t+1 = 1): up -> 2 (off grid, stays), down -> 7, left -> 1, right -> 3.
    # target 0: up exp(6-1-6)/2 = e^-1/2 = 0.183940, down 0.5, left 0.5, right exp(6-1-7)/2 = e^-2/2.
    # target 1: up e^-1/2, down 0.5, left e^-2/2, right 0.5.
    for target, want in [(0, [E**-1 / 2, 0.5, 0.5, E**-2 / 2]), (1, [E**-1 / 2, 0.5, E**-2 / 2, 0.5])]:
        inputs = _inputs_at_start(classic5, target)
        assert inputs.next_cells.tolist() == [[2, 7, 1, 3]]
        assert inputs.feedback_known.tolist() == [[True] * 4]
        assert inputs.legibility_known.tolist() == [[True] * 4]
        assert torch.allclose(inputs.log_legibility.exp(), torch.tensor([want], dtype=F64), rtol=1e-12, atol=0)


def test_legibility_inputs_use_the_step_count(classic5):
    # At cell 11 = (2,1) after t = 2 steps, down -> 16 reached at t+1 = 3: target 0 e/2 = 1.359141.
    inputs = _inputs_at_start(classic5, 0, steps=2, cell=11)
    assert inputs.next_cells[0, 1].item() == 16
    assert inputs.log_legibility[0, 1].exp().item() == pytest.approx(E / 2, rel=1e-12)


def test_legibility_inputs_normalised_from_the_start_cell(classic5):
    # target 0, left -> 1: 1/(1+e^-2) = 0.880797; right -> 3: e^-2/(1+e^-2) = 0.119203; down: 0.5; up (x = 2): 0.5.
    inputs = _inputs_at_start(classic5, 0, normalize=True)
    want = torch.tensor([[0.5, 0.5, 1 / (1 + E**-2), E**-2 / (1 + E**-2)]], dtype=F64)
    assert torch.allclose(inputs.log_legibility.exp(), want, rtol=0, atol=1e-12)


def test_legibility_inputs_mark_unknown_feedback_and_unknown_distance(classic5):
    def forget_right(f):
        f[0, 2, 3] = -1  # F[2, right] never tried

    def forget_cell_1_for_goal_0(d):
        d[0, 0, 1] = INF  # D[goal 0, 1] unknown

    inputs = _inputs_at_start(classic5, 0, feedback_edit=forget_right, dist_edit=forget_cell_1_for_goal_0)
    assert inputs.next_cells.tolist() == [[2, 7, 1, -1]]
    assert inputs.feedback_known.tolist() == [[True, True, True, False]]
    assert inputs.legibility_known.tolist() == [[True, True, False, False]]
    # For target 1, D[goal 1, 1] = 7 is still known, so only "right" is unknown.
    inputs1 = _inputs_at_start(classic5, 1, feedback_edit=forget_right, dist_edit=forget_cell_1_for_goal_0)
    assert inputs1.legibility_known.tolist() == [[True, True, True, False]]


def test_legibility_inputs_without_target_know_no_legibility(classic5):
    inputs = _inputs_at_start(classic5, -1)
    assert inputs.feedback_known.tolist() == [[True] * 4]
    assert inputs.legibility_known.tolist() == [[False] * 4]


# --------------------------------------------------------------------------- option legibility_score
# The direction-aware scores of the move s -> x, on classic 5 with true distances
# (the cells' (D[goal 0], D[goal 1]) are in the module docstring and below).
#
# State A: s = 7 = (1,2) after t = 1 step, target E = 0. Moves: up -> 2 (6, 6),
# down -> 12 = (2,2) (4, 4), left -> 6 = (1,1) (4, 6), right -> 8 = (1,3) (6, 4); D at 7 is (5, 5).
#   paper:    exp(6 - (t+1) - D[0, x]) / 2 = exp(4 - D[0, x]) / 2:
#             up e^-2/2 = 0.067668, down 0.5, left 0.5, right e^-2/2 (down and left tie).
#   progress: prog_g = D[g, 7] - D[g, x]; L = 1 / (1 + exp(prog_1 - prog_0)):
#             up (-1, -1) -> 1/2, down (+1, +1) -> 1/2,
#             left (+1, -1) -> 1/(1 + e^-2) = 0.880797, right (-1, +1) -> 1/(1 + e^2) = 0.119203.
#   posterior_ratio: P(0 | S' -> y) = 1 / (1 + exp(gain_1 - gain_0)), gain_g = D[g, S'] - D[g, y] = 6 - D[g, y]:
#             before (y = 7): gains (1, 1) -> 1/2;
#             up (0, 0) -> 1/2, ratio 1; down (2, 2) -> 1/2, ratio 1;
#             left (2, 0) -> 0.880797, ratio 2/(1 + e^-2) = 1.761594; right (0, 2) -> 0.119203, ratio 0.238406.
_STATE_A = dict(target=0, steps=1, cell=7)
_STATE_A_WANT = {
    "paper": [E**-2 / 2, 0.5, 0.5, E**-2 / 2],
    "progress": [0.5, 0.5, 1 / (1 + E**-2), 1 / (1 + E**2)],
    "posterior_ratio": [1.0, 1.0, 2 / (1 + E**-2), 2 / (1 + E**2)],
}


@pytest.mark.parametrize("score", list(_STATE_A_WANT))
def test_legibility_score_golden_values_of_each_move_on_classic_5(classic5, score):
    inputs = _inputs_at_start(classic5, score=score, **_STATE_A)
    assert inputs.next_cells.tolist() == [[2, 12, 6, 8]]
    assert inputs.legibility_known.tolist() == [[True] * 4]
    got = inputs.log_legibility.exp()
    assert torch.allclose(got, torch.tensor([_STATE_A_WANT[score]], dtype=F64), rtol=1e-12, atol=0)
    rounded = {"paper": [0.067668, 0.5, 0.5, 0.067668], "progress": [0.5, 0.5, 0.880797, 0.119203],
               "posterior_ratio": [1.0, 1.0, 1.761594, 0.238406]}[score]
    assert got[0].tolist() == pytest.approx(rounded, abs=1e-6)


def test_direction_aware_scores_see_a_move_towards_the_other_goal_deep_in_the_targets_region(classic5):
    # State B: s = 15 = (3,0) after t = 5 steps (2 -> 1 -> 0 -> 5 -> 10 -> 15), target E = 0; D at 15 is (1, 5).
    # right -> 16 = (3,1), D (2, 4), heads for goal 1, yet the cell is deep in goal 0's region:
    #   normalised paper score P(0 | S' -> 16): gains (6-2, 6-4) = (4, 2) -> 1/(1 + e^-2) = 0.880797 (stays high);
    #   progress: (1-2, 5-4) = (-1, +1) -> 1/(1 + e^2) = 0.119203 (low: the move heads for goal 1);
    #   posterior_ratio: before, gains (5, 1) -> 1/(1 + e^-4) = 0.982014; ratio 0.880797 / 0.982014 = 0.896929 (< 1).
    # up -> 10 = (2,0), D (2, 6): progress (-1, -1) -> 1/2; posterior (4, 0) -> 0.982014, ratio 1.
    # down -> 20, goal 0 itself: D[goal 1, 20] = inf, so goal 1 leaves the sum and both scores are 1.
    # left -> 15 (the wall of the grid, stays): progress (0, 0) -> 1/2; ratio 1.
    state = dict(target=0, steps=5, cell=15)
    normalized = _inputs_at_start(classic5, normalize=True, **state).log_legibility.exp()[0]
    progress = _inputs_at_start(classic5, score="progress", **state).log_legibility.exp()[0]
    ratio = _inputs_at_start(classic5, score="posterior_ratio", **state).log_legibility.exp()[0]
    assert normalized[3].item() == pytest.approx(0.880797, abs=1e-6)
    assert progress.tolist() == pytest.approx([0.5, 1.0, 0.5, 1 / (1 + E**2)], abs=1e-12)
    assert ratio.tolist() == pytest.approx([1.0, 1.0, 1.0, (1 + E**-4) / (1 + E**-2)], abs=1e-12)
    assert ratio[3].item() == pytest.approx(0.896929, abs=1e-6)


def test_direction_aware_scores_break_the_papers_ties_in_the_exploit_and_explore_choices(classic5):
    # State A with Q = 0 (log sigmoid(0) is the same for every action), keys (3, 2, 1, 0):
    # exploit: the paper's score ties down and left at 0.5 and the keys pick down (2 > 1);
    #          the direction-aware scores prefer left alone (0.880797, ratio 1.761594).
    # explore (least legible): the paper ties up and right at e^-2/2 and the keys pick up (3 > 0);
    #          the direction-aware scores have right alone (0.119203, ratio 0.238406), the move towards goal 1.
    keys = torch.tensor([[3, 2, 1, 0]])
    num_known, log_prior = torch.tensor([2]), torch.tensor([-math.log(2)], dtype=F64)
    for score, exploit, explore in (("paper", 1, 0), ("progress", 2, 3), ("posterior_ratio", 2, 3)):
        inputs = _inputs_at_start(classic5, score=score, **_STATE_A)
        shaped = exploit_scores(torch.zeros(1, 4, dtype=F64), inputs, num_known, log_prior, ShapingOptions())
        assert tie_break_argmax(shaped, keys).item() == exploit, score
        assert tie_break_argmax(explore_scores(inputs, torch.tensor([True])), keys).item() == explore, score


def test_direction_aware_scores_need_the_distance_at_the_current_cell(classic5):
    # D[goal 0, 7] unknown: the move's progress towards the target is unknown, so no action has a
    # direction-aware score (the default prior applies) while the paper's score, of x alone, stays computable.
    def forget_cell_7_for_goal_0(d):
        d[0, 0, 7] = INF

    for score in ("progress", "posterior_ratio"):
        inputs = _inputs_at_start(classic5, dist_edit=forget_cell_7_for_goal_0, score=score, **_STATE_A)
        assert inputs.legibility_known.tolist() == [[False] * 4]
    paper = _inputs_at_start(classic5, dist_edit=forget_cell_7_for_goal_0, **_STATE_A)
    assert paper.legibility_known.tolist() == [[True] * 4]


def test_direction_aware_scores_leave_out_goals_with_an_unknown_distance_and_are_one_alone(classic5):
    # Goal 1 unknown (only goal 0 known): the sums hold the target alone, every score is exactly 1.
    for score in ("progress", "posterior_ratio"):
        inputs = _inputs_at_start(classic5, score=score, known=(True, False), **_STATE_A)
        assert inputs.log_legibility.tolist() == [[0.0] * 4]


def test_legibility_scores_are_per_run_in_a_batch(classic5):
    # Three runs in state A with the scores paper, progress, posterior_ratio (indices 0, 1, 2) and
    # normalize [False, True, False]: each row is the score of its own run (normalize acts on paper only).
    options = ShapingOptions.per_run([ShapingOptions(legibility_score=name) for name in _STATE_A_WANT])
    assert options.legibility_score.tolist() == [0, 1, 2]
    assert ShapingOptions.per_run([ShapingOptions(legibility_score="progress")] * 2).legibility_score == "progress"
    runs = 3
    inputs = legibility_inputs(
        classic5.transitions()[None].expand(runs, -1, -1).clone(),
        classic5.distances[None].expand(runs, -1, -1).clone(),
        torch.ones(runs, 2, dtype=torch.bool),
        torch.zeros(runs, dtype=torch.int64),
        torch.full((runs,), 7),
        torch.ones(runs, dtype=torch.int64),
        torch.full((runs,), classic5.start),
        torch.full((runs,), -math.log(2), dtype=F64),
        torch.tensor([False, True, False]),
        _index(runs, 25, 2),
        options.legibility_score,
    )
    want = torch.tensor(list(_STATE_A_WANT.values()), dtype=F64)
    assert torch.allclose(inputs.log_legibility.exp(), want, rtol=1e-12, atol=0)


def test_per_run_holds_each_option_as_the_registry_says():
    # "per_run": always a [B] tensor (a two-valued choice as bool, True for its second value);
    # "per_run_if_mixed": one value where every run has it, else a [B] tensor.
    batch = ShapingOptions.per_run([ShapingOptions()] * 2)
    assert batch.normalize.tolist() == [False, False] and batch.q_squash.dtype == torch.bool
    assert batch.min_goals.dtype == torch.int64 and batch.legibility_score == "paper"
    assert (batch.legibility_weight, batch.q_temperature) == (1.0, 1.0)  # floats: the beta = tau = 1 fast path
    assert (batch.exploit_score, batch.explore_rule) == ("paper", "least_legible")
    mixed = ShapingOptions.per_run([ShapingOptions(q_temperature=2.0),
                                    ShapingOptions(q_squash="paper", unknown_score="prior_times_q", min_goals=1,
                                                   q_temperature=2.0)])
    assert mixed.q_squash.tolist() == [False, True] and mixed.unknown_score.tolist() == [False, True]
    assert mixed.min_goals.tolist() == [2, 1] and mixed.q_temperature == 2.0
    sweep = ShapingOptions.per_run([ShapingOptions(legibility_weight=beta, exploit_score=score, explore_rule=rule)
                                    for beta, score, rule in ((0.0, "policy", "uniform"), (3.0, "paper", "uniform"))])
    assert sweep.legibility_weight.dtype == torch.float64 and sweep.legibility_weight.tolist() == [0.0, 3.0]
    assert sweep.exploit_score.tolist() == [True, False] and sweep.explore_rule == "uniform"
    with pytest.raises(ValueError, match=r"^options: expected the options of at least one run, got none$"):
        ShapingOptions.per_run([])
    assert ShapingOptions.per_run([ShapingOptions(min_goals=np.int64(1))]).min_goals.dtype == torch.int64


def test_per_run_refuses_a_batch_mixing_a_shared_option():
    # "shared": one value for the whole batch (no shipped option is; beta and tau were, before they went per run).
    shared = dataclasses.replace(option("q_temperature"), batch="shared")
    registry = tuple(shared if o.name == "q_temperature" else o for o in OPTIONS)
    assert ShapingOptions.per_run([ShapingOptions(q_temperature=0.5)] * 2, registry=registry).q_temperature == 0.5
    with pytest.raises(ValueError, match=r"^q_temperature: expected one value for the whole batch, got \[0.5, 1.0\]$"):
        ShapingOptions.per_run([ShapingOptions(), ShapingOptions(q_temperature=0.5)], registry=registry)


def test_run_values_decode_the_per_run_tensors():
    batch = ShapingOptions.per_run([ShapingOptions(), ShapingOptions(q_squash="paper", legibility_score="progress")])
    values = batch.run_values()
    assert values["q_squash"] == ["logistic", "paper"] and values["legibility_score"] == ["paper", "progress"]
    assert values["normalize"] == [False, False] and values["min_goals"] == [2, 2]
    assert values["legibility_weight"] == 1.0
    assert ShapingOptions(q_squash="paper").run_values()["q_squash"] == "paper"


def test_default_beta_and_tau_keep_algorithm_1s_scores_bit_for_bit():
    # beta = tau = 1 as floats (what a config and per_run give) adds no operation to Algorithm 1's score.
    action_value = torch.tensor([[0.3, -1.2, 2.5, 0.0]], dtype=F64)
    inputs = LegibilityInputs(None, None, torch.tensor([[-1.0, -2.5, -0.25, -4.0]], dtype=F64),
                              torch.tensor([[True, False, True, True]]))
    log_prior = torch.tensor([-math.log(2)], dtype=F64)
    got = exploit_scores(action_value, inputs, torch.tensor([2]), log_prior, ShapingOptions())
    want = torch.where(inputs.legibility_known, inputs.log_legibility + torch.nn.functional.logsigmoid(action_value),
                       log_prior[:, None])
    assert torch.equal(got, want)


def _agent_legibility(dist, next_cell, steps_taken, normalize):
    index = _index(1, 25, 2)
    start_cells = index.goal_cells + 2  # classic 5 starts at cell 2
    gains = legibility_gains(dist, start_cells, torch.tensor([next_cell]), index)  # [1, G]
    return gains, agent_legibility(gains, torch.tensor([steps_taken + 1]), normalize)


def test_agent_legibility_of_the_entered_cell(classic5):
    # Entering 1 from the start (t = 0): gains D[g, 2] - D[g, 1] = [6 - 5, 6 - 7] = [1, -1];
    # [L(1, goal 0), L(1, goal 1)] = [exp(1 - 1) / 2, exp(-1 - 1) / 2] = [0.5, 0.067668].
    # Normalised: [0.880797, 0.119203].
    gains, got = _agent_legibility(classic5.distances[None], 1, 0, normalize=False)
    assert gains.tolist() == [[1.0, -1.0]]
    assert torch.allclose(got, torch.tensor([[0.5, E**-2 / 2]], dtype=F64), rtol=1e-12, atol=0)
    _, got_n = _agent_legibility(classic5.distances[None], 1, 0, normalize=True)
    assert torch.allclose(got_n, torch.tensor([[1 / (1 + E**-2), 1 / (1 + E**2)]], dtype=F64), atol=1e-12)


def test_agent_legibility_uses_the_step_of_entry(classic5):
    # Entering 16 at t+1 = 3: gains [6 - 2, 6 - 4] = [4, 2]: [exp(4 - 3) / 2, exp(2 - 3) / 2] = [1.359141, 0.183940].
    _, got = _agent_legibility(classic5.distances[None], 16, 2, normalize=False)
    assert torch.allclose(got, torch.tensor([[E / 2, 1 / (2 * E)]], dtype=F64), rtol=1e-12, atol=0)


def test_agent_legibility_prior_where_distance_unknown_and_nan_for_unknown_goals(classic5):
    # Only goal 0 known (goal 1's row all unknown), D[goal 0, 7] unknown: the Algorithm 1 default
    # P = 1/1 = 1 for goal 0; goal 1 unknown: nan.
    dist = classic5.distances[None].clone()
    dist[0, 0, 7] = INF
    dist[0, 1, :] = INF
    _, got = _agent_legibility(dist, 7, 0, normalize=False)
    assert got[0, 0].item() == 1.0
    assert math.isnan(got[0, 1].item())
    # Both known, D[goal 0, 7] unknown: P = 1/2 for goal 0, goal 1 computed: exp(6 - 5 - 1) / 2 = 0.5.
    dist2 = classic5.distances[None].clone()
    dist2[0, 0, 7] = INF
    _, got2 = _agent_legibility(dist2, 7, 0, normalize=False)
    assert got2[0, 0].item() == 0.5
    assert got2[0, 1].item() == pytest.approx(0.5, abs=1e-12)


def test_legibility_with_three_goals_takes_the_prior_of_the_known_and_sums_over_them():
    # ring3goals at size 5: start 12 = (2,2); goals 0 at 2 = (0,2), 1 at 16 = (3,1), 2 at 18 = (3,3), each 2 away.
    # Up from the start reaches 7 = (1,2) at t+1 = 1, D = (1, 3, 3): gains D[g, 12] - D[g, 7] = (1, -1, -1).
    #   paper, target 0: exp(1 - 1) * P(E) = 1/3 with all three known, 1/2 with goal 2 unknown;
    #   normalised (and progress, s = S' here): 1 / (1 + 2 e^-2) = 0.786986 with three, 1/(1 + e^-2) with two.
    task = generated_task("ring3goals", 5)
    assert (task.start, task.goals) == (12, (2, 16, 18))
    index = BatchIndex.build(1, 3, 25, 3)
    feedback, dist = task.transitions()[None], task.distances[None]

    def up_score(known, normalize=False, score="paper"):
        known = torch.tensor([known])
        log_prior = -known.sum(dim=1).to(F64).log()
        inputs = legibility_inputs(feedback, dist, known, torch.tensor([0]), torch.tensor([12]), torch.tensor([0]),
                                   torch.tensor([12]), log_prior, normalize, index, score)
        return inputs.log_legibility[0, 0].exp().item()

    assert up_score((True, True, True)) == pytest.approx(1 / 3, abs=1e-12)
    assert up_score((True, True, False)) == pytest.approx(1 / 2, abs=1e-12)
    for options in (dict(normalize=True), dict(score="progress")):
        assert up_score((True, True, True), **options) == pytest.approx(1 / (1 + 2 * E**-2), abs=1e-12)
        assert up_score((True, True, True), **options) == pytest.approx(0.786986, abs=1e-6)
        assert up_score((True, True, False), **options) == pytest.approx(1 / (1 + E**-2), abs=1e-12)
    # The agent's recorded score of entering 7 for goal 0: 1/3 (three known), and the prior 1/3 where D is unknown.
    start_cells = index.goal_cells + 12
    gains = legibility_gains(dist, start_cells, torch.tensor([7]), index)  # [1, 3]
    assert gains.tolist() == [[1.0, -1.0, -1.0]]
    assert agent_legibility(gains, torch.tensor([1]), False)[0].tolist() == pytest.approx([1 / 3, E**-2 / 3, E**-2 / 3])
    unknown = dist.clone()
    unknown[0, 0, 7] = INF
    assert agent_legibility(legibility_gains(unknown, start_cells, torch.tensor([7]), index), torch.tensor([1]),
                            False)[0, 0].item() == pytest.approx(1 / 3)


# --------------------------------------------------------------------------- q_values


def test_q_values_read_the_target_goals_table_at_the_cell():
    q = torch.arange(2 * 2 * 3 * 4, dtype=F64).view(2, 2, 3, 4)  # [B=2, Gq=2, S=3, A=4]
    got = q_values(q, torch.tensor([1, 2]), torch.tensor([1, -1]), _index(2, 3, 2))
    # run 0: table 1, cell 1 -> q[0,1,1]; run 1: no target -> table 0, cell 2 -> q[1,0,2].
    assert torch.equal(got, torch.stack([q[0, 1, 1], q[1, 0, 2]]))
    single = q[:, :1].contiguous()  # the original learner's single table
    got1 = q_values(single, torch.tensor([0, 1]), torch.tensor([1, 1]), _index(2, 3, 2, num_tables=1))
    assert torch.equal(got1, torch.stack([q[0, 0, 0], q[1, 0, 1]]))


# --------------------------------------------------------------------------- exploit_scores

# Q = [1, -2, 0, 3]; log sigmoid: ls(1) = -0.3132617, ls(-2) = -2.1269280, ls(0) = -0.6931472, ls(3) = -0.0485874.
Q = torch.tensor([[1.0, -2.0, 0.0, 3.0]], dtype=F64)
LS = {1: -0.31326168751822286, -2: -2.1269280110429727, 0: -math.log(2), 3: -0.04858735157374196,
      -1: -1.3132616875182228, 2: -0.1269280110429725, -3: -3.048587351573742}
# Legibility known for actions 0 and 1 only: L = 0.5 and e^-2/2.
LOG_L = torch.tensor([[math.log(0.5), -2 + math.log(0.5), -7.0, -7.0]], dtype=F64)  # -7: garbage where unknown
LEG_KNOWN = torch.tensor([[True, True, False, False]])
INPUTS = LegibilityInputs(None, None, LOG_L, LEG_KNOWN)
HALF = math.log(0.5)


def _prior(num_known):
    """log P(E) = -log max(n, 1) per run, as the learner passes it."""
    return -torch.tensor(num_known).clamp(min=1).to(F64).log()


def test_log_prior_table_hand_values():
    # n = 0, 1, 2, 3 known goals: -log 1, -log 1, -log 2, -log 3.
    assert torch.allclose(log_prior_table(3, F64), torch.tensor([0.0, 0.0, -math.log(2), -math.log(3)], dtype=F64))


def test_logsigmoid_hand_values():
    assert torch.allclose(torch.nn.functional.logsigmoid(torch.tensor([1.0, -2.0, 0.0, 3.0], dtype=F64)),
                          torch.tensor([LS[1], LS[-2], LS[0], LS[3]], dtype=F64), atol=1e-12)


def test_exploit_score_with_both_goals_known_is_log_legibility_plus_log_sigmoid_q_or_log_prior():
    # a0: log 0.5 + ls(1); a1: -2 + log 0.5 + ls(-2); a2, a3: log P = log 1/2 (Algorithm 1's default).
    got = exploit_scores(Q, INPUTS, torch.tensor([2]), _prior([2]), ShapingOptions())
    want = torch.tensor([[HALF + LS[1], -2 + HALF + LS[-2], HALF, HALF]], dtype=F64)
    assert torch.allclose(got, want, atol=1e-12)
    # Exponentiated: [0.5 * 0.731059 = 0.365529, ..., 0.5, 0.5]: the prior beats the legible action here.
    assert got.exp()[0, 0].item() == pytest.approx(0.365529, abs=1e-6)


def test_exploit_score_prior_times_q_multiplies_the_default_by_sigmoid_q():
    # a2: log 0.5 + ls(0); a3: log 0.5 + ls(3).
    got = exploit_scores(Q, INPUTS, torch.tensor([2]), _prior([2]), ShapingOptions(unknown_score="prior_times_q"))
    want = torch.tensor([[HALF + LS[1], -2 + HALF + LS[-2], HALF + LS[0], HALF + LS[3]]], dtype=F64)
    assert torch.allclose(got, want, atol=1e-12)


def test_exploit_score_paper_squash_uses_sigmoid_of_minus_q():
    # 1/(1+e^q): a0 log 0.5 + ls(-1); a1 -2 + log 0.5 + ls(2); prior_times_q a2 ls(0), a3 ls(-3).
    got = exploit_scores(Q, INPUTS, torch.tensor([2]), _prior([2]), ShapingOptions(q_squash="paper"))
    assert torch.allclose(got, torch.tensor([[HALF + LS[-1], -2 + HALF + LS[2], HALF, HALF]], dtype=F64), atol=1e-12)
    both = ShapingOptions(q_squash="paper", unknown_score="prior_times_q")
    got2 = exploit_scores(Q, INPUTS, torch.tensor([2]), _prior([2]), both)
    assert torch.allclose(got2[0, 2:], torch.tensor([HALF + LS[0], HALF + LS[-3]], dtype=F64), atol=1e-12)


def test_exploit_score_below_min_goals_is_plain_q():
    got = exploit_scores(Q, INPUTS, torch.tensor([1]), _prior([1]), ShapingOptions(min_goals=2))
    assert torch.equal(got, Q)
    got3 = exploit_scores(Q, INPUTS, torch.tensor([2]), _prior([2]), ShapingOptions(min_goals=3))
    assert torch.equal(got3, Q)


def test_exploit_score_with_min_goals_one_shapes_from_the_first_goal():
    # One known goal, min_goals = 1: P = 1, log P = 0 for unknown legibility.
    got = exploit_scores(Q, INPUTS, torch.tensor([1]), _prior([1]), ShapingOptions(min_goals=1))
    want = torch.tensor([[HALF + LS[1], -2 + HALF + LS[-2], 0.0, 0.0]], dtype=F64)
    assert torch.allclose(got, want, atol=1e-12)


def test_exploit_score_with_no_goal_known_is_all_zeros_even_with_nonzero_q():
    for min_goals in (1, 2):
        got = exploit_scores(Q, INPUTS, torch.tensor([0]), _prior([0]), ShapingOptions(min_goals=min_goals))
        assert torch.equal(got, torch.zeros_like(Q))


def test_exploit_scores_are_per_run_in_a_batch():
    q = Q.expand(3, -1)
    inputs = LegibilityInputs(None, None, LOG_L.expand(3, -1), LEG_KNOWN.expand(3, -1))
    got = exploit_scores(q, inputs, torch.tensor([2, 1, 0]), _prior([2, 1, 0]), ShapingOptions())
    assert torch.allclose(got[0], torch.tensor([HALF + LS[1], -2 + HALF + LS[-2], HALF, HALF], dtype=F64), atol=1e-12)
    assert torch.equal(got[1], Q[0])
    assert torch.equal(got[2], torch.zeros(4, dtype=F64))


# --------------------------------------------------------------------------- explore_scores


def _explore(feedback_known, leg_known, log_leg, has_target=True, keys=(0, 1, 2, 3)):
    inputs = LegibilityInputs(None, torch.tensor([feedback_known]), torch.tensor([log_leg], dtype=F64),
                              torch.tensor([leg_known]))
    scores = explore_scores(inputs, torch.tensor([has_target]))
    return tie_break_argmax(scores, torch.tensor([keys])).item()


LOG_LEG = [-1.0, -3.0, -2.0, -0.5]  # least legible: action 1


@pytest.mark.parametrize("keys", [(0, 1, 2, 3), (3, 2, 1, 0), (9, 0, 9, 9)])
def test_explorer_takes_unknown_feedback_first(keys):
    # Only action 2 untried: it wins whatever the keys, though action 1 is the least legible.
    assert _explore([True, True, False, True], [True, True, False, True], LOG_LEG, keys=keys) == 2


def test_explorer_breaks_ties_among_untried_actions_with_keys():
    assert _explore([False, True, False, True], [False] * 4, LOG_LEG, keys=(5, 9, 7, 0)) == 2
    assert _explore([False, True, False, True], [False] * 4, LOG_LEG, keys=(8, 9, 7, 0)) == 0


@pytest.mark.parametrize("keys", [(0, 1, 2, 3), (3, 2, 1, 0)])
def test_explorer_then_takes_unknown_distance(keys):
    # All feedback known, D[E, x] unknown for action 3 only.
    assert _explore([True] * 4, [True, True, True, False], LOG_LEG, keys=keys) == 3


@pytest.mark.parametrize("keys", [(0, 1, 2, 3), (3, 0, 1, 2)])
def test_explorer_then_takes_the_least_legible_action(keys):
    # log L = [-1, -3, -2, -0.5]: minimum at action 1.
    assert _explore([True] * 4, [True] * 4, LOG_LEG, keys=keys) == 1


def test_explorer_least_legible_ties_go_to_the_keys():
    log_leg = [-3.0, -1.0, -3.0, -2.0]
    assert _explore([True] * 4, [True] * 4, log_leg, keys=(1, 5, 2, 9)) == 2
    assert _explore([True] * 4, [True] * 4, log_leg, keys=(3, 5, 2, 9)) == 0


@pytest.mark.parametrize("keys", [(0, 1, 2, 3), (3, 2, 1, 0), (1, 3, 0, 2)])
def test_explorer_without_target_is_uniform_over_all_actions(keys):
    # No target: every (known) action scores the same, so the largest key wins.
    got = _explore([True] * 4, [False] * 4, LOG_LEG, has_target=False, keys=keys)
    assert got == max(range(4), key=lambda a: keys[a])


def test_explorer_without_target_still_prefers_untried_actions():
    assert _explore([True, False, True, True], [False] * 4, LOG_LEG, has_target=False, keys=(9, 0, 9, 9)) == 1


# --------------------------------------------------------------------------- ties


def test_tie_break_takes_the_largest_key_among_maximisers():
    scores = torch.tensor([[0.0, 1.0, 1.0, 0.5], [2.0, 2.0, 2.0, 2.0]])
    keys = torch.tensor([[99, 3, 7, 50], [4, 8, 1, 6]])
    # Row 0: maximisers 1 and 2 -> key 7 -> action 2 (action 0's key 99 does not count). Row 1: all tie -> key 8.
    assert tie_break_argmax(scores, keys).tolist() == [2, 1]


def test_tie_break_tolerance_is_inclusive_within_and_exclusive_beyond():
    assert TIE_TOLERANCE == 1e-9
    keys = torch.tensor([[1, 2, 3, 4]])
    within = torch.tensor([[0.0, 1.0, 1.0 - 0.5e-9, 0.0]], dtype=F64)
    beyond = torch.tensor([[0.0, 1.0, 1.0 - 1e-8, 0.0]], dtype=F64)
    assert tie_break_argmax(within, keys).item() == 2  # 1 - 5e-10 ties with 1: larger key 3 wins
    assert tie_break_argmax(beyond, keys).item() == 1  # 1 - 1e-8 is strictly worse


def test_tie_break_equal_keys_take_the_first_maximiser():
    assert tie_break_argmax(torch.tensor([[0.0, 1.0, 1.0, 1.0]]), torch.tensor([[9, 5, 5, 2]])).item() == 1


def test_tie_break_with_negative_infinity_scores_picks_a_finite_one():
    scores = torch.tensor([[-INF, -3.0, -INF, -3.0]])
    assert tie_break_argmax(scores, torch.tensor([[9, 1, 9, 2]])).item() == 3


# --------------------------------------------------------------------------- epsilon


def test_epsilon_schedule_hand_values():
    # 0.7 exp(-0.05 e): e = 0 -> 0.7, e = 10 -> 0.7 e^-0.5 = 0.424571, e = 49 -> 0.7 e^-2.45 = 0.060379;
    # entry E = 50 serves finished runs.
    got = epsilon_table(50, 0.7, 0.05)
    assert got.dtype == F64 and got.shape == (51,)
    want = torch.tensor([0.7, 0.7 * math.exp(-0.5), 0.7 * math.exp(-2.45)], dtype=F64)
    assert torch.allclose(got[[0, 10, 49]], want, rtol=1e-15, atol=0)
    assert got[10].item() == pytest.approx(0.424571, abs=1e-6)
    assert torch.equal(epsilon_table(100, 0.7, 0.0), torch.full((101,), 0.7, dtype=F64))


# --------------------------------------------------------------------------- exploit_score="policy"

def _classic3_start_inputs(right_known=True):
    """The legibility inputs of classic 3 at its start S' = 1 = (0, 1), step t = 0, target E = goal 0
    at 6 = (2, 0), both goals known (P(E) = 1/2), every move from S' tried, D the true steps:
    up stays at 1 (D[0, 1] = 3), down to 4 (D = 2), left to 0 (D = 2), right to 2 (D = 4)."""
    task = paper_task("classic", 3)
    feedback = torch.full((1, 9, 4), -1, dtype=torch.int64)
    feedback[0, 1] = torch.tensor([1, 4, 0, 2 if right_known else -1])
    return legibility_inputs(feedback, task.distances[None].to(F64), torch.tensor([[True, True]]), torch.tensor([0]),
                             torch.tensor([1]), torch.tensor([0]), torch.tensor([1]), torch.tensor([-math.log(2)], dtype=F64),
                             False, _index(1, 9, 2))


# Q[E, S', :] = [0, 0.5, 0, 1.5]: learned from an early path that went right (not the way to goal 0).
Q3 = torch.tensor([[0.0, 0.5, 0.0, 1.5]], dtype=F64)


def _policy_action(beta, tau=1.0, inputs=None, keys=(0, 1, 2, 3)):
    inputs = _classic3_start_inputs() if inputs is None else inputs
    options = ShapingOptions(exploit_score="policy", legibility_weight=beta, q_temperature=tau)
    scores = exploit_scores(Q3, inputs, torch.tensor([2]), torch.tensor([-math.log(2)], dtype=F64), options)
    return scores, tie_break_argmax(scores, torch.tensor([keys])).item()


def test_policy_score_golden_values_on_classic_3():
    # log L(x, 0) = D[0, S'] - D[0, x] - (t + 1) + log P(E) = 3 - D[0, x] - 1 - log 2:
    #   up 3 - 3 - 1 = -1 - log 2 = -1.693147; down, left 3 - 2 - 1 = -log 2 = -0.693147; right -2 - log 2 = -2.693147.
    inputs = _classic3_start_inputs()
    log_l = [-1 - math.log(2), -math.log(2), -math.log(2), -2 - math.log(2)]
    assert inputs.legibility_known.all()
    assert torch.allclose(inputs.log_legibility, torch.tensor([log_l], dtype=F64), rtol=0, atol=1e-12)
    # softmax(Q): e^Q = [1, 1.648721, 1, 4.481689], sum 8.130410, log 2.095611, so
    # log_softmax(Q) = Q - 2.095611 = [-2.095611, -1.595611, -2.095611, -0.595611].
    log_sum = math.log(1 + math.exp(0.5) + 1 + math.exp(1.5))
    assert log_sum == pytest.approx(2.095611, abs=1e-6)
    log_pi = [-log_sum, 0.5 - log_sum, -log_sum, 1.5 - log_sum]
    # beta = 1: scores [-3.788759, -2.288759, -2.788759, -3.288759] -> down (1), the legible way to goal 0.
    scores, action = _policy_action(1.0)
    want = [p + l for p, l in zip(log_pi, log_l)]
    assert want == pytest.approx([-3.788759, -2.288759, -2.788759, -3.288759], abs=1e-6)
    assert torch.allclose(scores, torch.tensor([want], dtype=F64), rtol=0, atol=1e-12) and action == 1
    # Right against down: -0.595611 - 2.693147 beta against -1.595611 - 0.693147 beta: equal at beta = 1/2, so
    # beta = 0.3 keeps Q's right (scores [-2.603556, -1.803556, -2.303556, -1.403556]) and beta = 0.7 goes down.
    scores, action = _policy_action(0.3)
    assert scores[0].tolist() == pytest.approx([-2.603556, -1.803556, -2.303556, -1.403556], abs=1e-6) and action == 3
    assert _policy_action(0.7)[1] == 1
    # tau = 0.5: log_softmax(2Q) = 2Q - log(1 + e + 1 + e^3) = 2Q - 3.210998; the switch moves to beta = 1.
    log_sum_2 = math.log(2 + math.e + math.exp(3))
    assert log_sum_2 == pytest.approx(3.210998, abs=1e-6)
    scores, action = _policy_action(0.7, tau=0.5)
    want = [2 * q - log_sum_2 + 0.7 * l for q, l in zip(Q3[0].tolist(), log_l)]
    assert torch.allclose(scores, torch.tensor([want], dtype=F64), rtol=0, atol=1e-12) and action == 3
    assert _policy_action(1.3, tau=0.5)[1] == 1


def test_policy_score_gives_an_unknown_legibility_the_prior():
    # F[S', right] unknown: l = log P(E) = -log 2, as an optimal move's at t = 0, so right keeps Q's lead at any beta.
    inputs = _classic3_start_inputs(right_known=False)
    assert inputs.legibility_known.tolist() == [[True, True, True, False]]
    for beta in (0.0, 0.7, 3.0, 100.0):
        scores, action = _policy_action(beta, inputs=inputs)
        assert scores[0, 3].item() == pytest.approx(1.5 - math.log(2 + math.exp(0.5) + math.exp(1.5)) - beta * math.log(2))
        assert action == 3


def test_policy_score_reads_neither_q_squash_nor_unknown_score():
    inputs = _classic3_start_inputs(right_known=False)
    prior = torch.tensor([-math.log(2)], dtype=F64)
    scores = [exploit_scores(Q3, inputs, torch.tensor([2]), prior, ShapingOptions(exploit_score="policy", **changed))
              for changed in ({}, {"q_squash": "paper"}, {"unknown_score": "prior_times_q"})]
    assert torch.equal(scores[0], scores[1]) and torch.equal(scores[0], scores[2])


@pytest.mark.parametrize("tau", [0.5, 1.0, 3.0])
def test_policy_score_at_beta_zero_is_exactly_the_greedy_argmax_of_q(tau):
    # Random Q rows with exact ties (values on a coarse grid) and random legibility inputs: the choice at
    # beta = 0 is tie_break_argmax(Q), whatever the keys, the legibility or tau.
    generator = torch.Generator().manual_seed(0)
    runs = 2000
    q = torch.randint(0, 5, (runs, 4), generator=generator).to(F64) * 0.75 - 1.0
    inputs = LegibilityInputs(None, None, -torch.rand(runs, 4, generator=generator, dtype=F64) * 5,
                              torch.rand(runs, 4, generator=generator) < 0.7)
    keys = torch.randint(0, 1000, (runs, 4), generator=generator)
    options = ShapingOptions(exploit_score="policy", legibility_weight=0.0, q_temperature=tau)
    scores = exploit_scores(q, inputs, torch.full((runs,), 2), torch.full((runs,), -math.log(2), dtype=F64), options)
    assert torch.equal(tie_break_argmax(scores, keys), tie_break_argmax(q, keys))
    assert ((q == q.amax(dim=1, keepdim=True)).sum(dim=1) > 1).sum() > 300  # ties were decided by the keys


def test_policy_score_at_large_beta_takes_the_most_legible_move():
    generator = torch.Generator().manual_seed(1)
    runs = 2000
    q = torch.rand(runs, 4, generator=generator, dtype=F64) * 10
    log_l = -torch.randint(0, 8, (runs, 4), generator=generator).to(F64)  # whole-number log L: ties among them
    inputs = LegibilityInputs(None, None, log_l, torch.ones(runs, 4, dtype=torch.bool))
    keys = torch.randint(0, 1000, (runs, 4), generator=generator)
    options = ShapingOptions(exploit_score="policy", legibility_weight=1.0e4)
    chosen = tie_break_argmax(exploit_scores(q, inputs, torch.full((runs,), 2), torch.zeros(runs, dtype=F64), options),
                              keys)
    most_legible = log_l == log_l.amax(dim=1, keepdim=True)  # [runs, 4]
    assert most_legible.gather(1, chosen[:, None]).all()
    # Among equally legible moves Q decides: the legible move of highest Q.
    best_q = torch.where(most_legible, q, -math.inf).argmax(dim=1)
    assert torch.equal(chosen, best_q)
    assert (most_legible.sum(dim=1) > 1).sum() > 300


def test_policy_score_below_min_goals_is_greedy_and_with_no_goal_zeros():
    options = ShapingOptions(exploit_score="policy", legibility_weight=0.3, q_temperature=0.5)
    q = Q.expand(2, -1)
    inputs = LegibilityInputs(None, None, LOG_L.expand(2, -1), LEG_KNOWN.expand(2, -1))
    got = exploit_scores(q, inputs, torch.tensor([1, 0]), _prior([1, 0]), options)
    assert torch.equal(got[0], Q[0]) and torch.equal(got[1], torch.zeros(4, dtype=F64))


def test_a_batch_mixing_betas_taus_and_scores_per_run_scores_each_run_as_alone_bit_for_bit():
    settings = [dict(exploit_score=score, legibility_weight=beta, q_temperature=tau, q_squash=squash)
                for score, beta, tau, squash in (("policy", 0.0, 0.5, "logistic"), ("policy", 0.3, 1.0, "paper"),
                                                 ("paper", 1.0, 1.0, "logistic"), ("paper", 3.0, 0.5, "paper"),
                                                 ("policy", 1.0, 1.0, "logistic"))]
    runs = len(settings)
    generator = torch.Generator().manual_seed(2)
    q = torch.randn(runs, 4, generator=generator, dtype=F64) * 3
    inputs = LegibilityInputs(None, None, -torch.rand(runs, 4, generator=generator, dtype=F64) * 4,
                              torch.rand(runs, 4, generator=generator) < 0.6)
    num_known, prior = torch.full((runs,), 2), _prior([2] * runs)
    batch = ShapingOptions.per_run([ShapingOptions(**s) for s in settings])
    assert batch.legibility_weight.tolist() == [0.0, 0.3, 1.0, 3.0, 1.0] and batch.exploit_score.dtype == torch.bool
    got = exploit_scores(q, inputs, num_known, prior, batch)
    for b, setting in enumerate(settings):
        alone = exploit_scores(q[b : b + 1], LegibilityInputs(None, None, inputs.log_legibility[b : b + 1],
                                                              inputs.legibility_known[b : b + 1]),
                               num_known[:1], prior[b : b + 1], ShapingOptions(**setting))
        assert torch.equal(got[b : b + 1], alone), setting


def test_log_softmax_hand_values_and_torchs():
    # [0, 0, log 2, 0]: e^v = [1, 1, 2, 1], sum 5: [1/5, 1/5, 2/5, 1/5].
    got = log_softmax(torch.tensor([[0.0, 0.0, math.log(2), 0.0]], dtype=F64))
    assert torch.allclose(got.exp(), torch.tensor([[0.2, 0.2, 0.4, 0.2]], dtype=F64), rtol=0, atol=1e-15)
    values = torch.randn(500, 4, generator=torch.Generator().manual_seed(3), dtype=F64) * 20
    assert torch.allclose(log_softmax(values), torch.log_softmax(values, dim=1), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- explore_rule="uniform"


def test_uniform_explore_rule_scores_every_action_alike_alone_or_per_run():
    inputs = LegibilityInputs(None, torch.tensor([[False, True, True, True]] * 2),
                              torch.tensor([LOG_LEG] * 2, dtype=F64), torch.tensor([[False, True, True, True]] * 2))
    has_target = torch.tensor([True, True])
    assert torch.equal(explore_scores(inputs, has_target, "uniform"), torch.zeros(2, 4, dtype=F64))
    per_run = explore_scores(inputs, has_target, torch.tensor([True, False]))
    assert torch.equal(per_run[0], torch.zeros(4, dtype=F64))
    assert torch.equal(per_run[1], explore_scores(inputs, has_target)[1])  # least legible: untried action 0 first
    keys = torch.tensor([[0, 1, 2, 3], [0, 1, 2, 3]])
    assert tie_break_argmax(per_run, keys).tolist() == [3, 0]  # uniform: the largest key; least legible: untried
