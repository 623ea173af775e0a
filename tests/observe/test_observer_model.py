import math

import numpy as np
import pytest

from legiq_torch.observe.observer_model import ObserverModel, observer_probabilities, participant_rng, question_features
from support_observe import tiny_study


@pytest.fixture(scope="module")
def layouts():
    return tiny_study()["layouts"]


def test_the_goal_posterior_at_beta_one_is_the_project_s_model_observer(layouts):
    # Path 1 -> 0 -> 3: V_0(1) - V_0(3) = 3 - 1 = 2, V_1(1) - V_1(3) = 3 - 3 = 0: softmax(2, 0).
    features = question_features(layouts, [("classic_3", [1, 0, 3], 2)])
    goal, _ = observer_probabilities(features, 1.0)
    assert goal[0] == pytest.approx([math.e ** 2 / (math.e ** 2 + 1), 1 / (math.e ** 2 + 1)])
    assert goal[0] == pytest.approx(layouts["classic_3"]["posterior"][3], abs=1e-6)
    sharp, _ = observer_probabilities(features, 3.0)  # softmax(6, 0)
    assert sharp[0, 0] == pytest.approx(1 / (1 + math.e ** -6))


def test_the_exploit_posterior_of_one_move_written_out(layouts):
    # From cell 1, the moves up (stays at 1), down (4), left (0), right (2). V_0 = (3, 2, 2, 4) and
    # V_1 = (3, 2, 4, 2): pi_g(down | 1) = e^-2 / (e^-3 + 2 e^-2 + e^-4) for both goals.
    # L_exploit = 0.5 pi_0 + 0.5 pi_1 = pi, L_explore = 1/4: P(exploit) = pi / (pi + 1/4).
    pi = math.e ** -2 / (math.e ** -3 + 2 * math.e ** -2 + math.e ** -4)
    features = question_features(layouts, [("classic_3", [1, 4, 7], 1)])
    goal, exploit = observer_probabilities(features, 1.0)
    assert goal[0] == pytest.approx([0.5, 0.5]) and exploit[0] == pytest.approx(pi / (pi + 0.25))
    # Up bumps into the wall and stays: only the up move leads 1 -> 1, pi_g(up) = e^-3 / (...).
    stay = question_features(layouts, [("classic_3", [1, 1, 4], 1)])
    up = math.e ** -3 / (math.e ** -3 + 2 * math.e ** -2 + math.e ** -4)
    assert observer_probabilities(stay, 1.0)[1][0] == pytest.approx(up / (up + 0.25))


def test_answering_one_question_at_a_time_draws_what_answering_all_at_once_does(layouts):
    questions = [("classic_3", [1, 4, 7, 8], step) for step in (1, 2)] + [("classic_3", [1, 0, 3, 6], 2)]
    model, goals = ObserverModel(noise=0.3), np.array([2, 2, 2])
    together = model.answers(question_features(layouts, questions), goals, 1.5, participant_rng(0, 4))
    rng = participant_rng(0, 4)
    apart = [model.answers(question_features(layouts, [q]), goals[:1], 1.5, rng)[0] for q in questions]
    assert together == apart
    assert all(set(a) == {"goal", "confidence", "mode", "mode_confidence"} for a in apart)


def test_noise_one_answers_at_random_and_noise_zero_follows_the_posterior(layouts):
    questions = [("classic_3", [1, 0, 3, 6], 2)] * 400  # P(goal 0) = e^2 / (e^2 + 1) = 0.881 at beta 1
    features, goals = question_features(layouts, questions), np.full(400, 2)
    lapses = ObserverModel(noise=1.0).answers(features, goals, 1.0, participant_rng(1, 0))
    assert {a["confidence"] for a in lapses} == {0.5} and {a["mode_confidence"] for a in lapses} == {0.0}
    assert 0.4 < np.mean([a["goal"] == 0 for a in lapses]) < 0.6
    rational = ObserverModel(noise=0.0).answers(features, goals, 1.0, participant_rng(1, 0))
    assert 0.84 < np.mean([a["goal"] == 0 for a in rational]) < 0.92
    assert {a["confidence"] for a in rational if a["goal"] == 0} == {0.88}


def test_a_participant_s_rationality_spreads_round_the_model_s():
    model = ObserverModel(rationality=2.0, spread=0.0)
    assert model.draw_rationality(participant_rng(0, 0)) == 2.0
    spread = [ObserverModel(rationality=2.0, spread=0.5).draw_rationality(participant_rng(0, k)) for k in range(200)]
    assert 1.6 < float(np.exp(np.mean(np.log(spread)))) < 2.4 and np.std(np.log(spread)) == pytest.approx(0.5, abs=0.08)
    with pytest.raises(ValueError, match=r"noise: expected a number in \[0, 1\], got 2"):
        ObserverModel(noise=2)
