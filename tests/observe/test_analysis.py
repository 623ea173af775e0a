import numpy as np
import pytest

from legiq_torch.observe.analysis import (ParticipantBootstrap, answer_records, calibration, effect_estimates,
                                          study_results)
from legiq_torch.observe.design import StudyDesign
from support_observe import tiny_study


def _by(study, algorithm, episode):
    return next(s for s in study["stimuli"] if s["algorithm"] == algorithm and s["episode"] == episode)


def test_an_answer_is_joined_with_what_the_participant_never_saw():
    study = tiny_study()
    stimulus = _by(study, "modified", 3)  # cells 1 4 7 6, explore 1 0 1, goal 0, early
    rows = [{"number": 7, "stimulus": stimulus["id"], "step": 1, "goal": 0, "confidence": 0.6, "mode": "explore",
             "mode_confidence": 0.5},
            {"number": 2, "stimulus": stimulus["id"], "step": 2, "goal": 1, "confidence": 0.9, "mode": "exploit",
             "mode_confidence": 1.0}]
    records = answer_records(study, rows)
    assert records["participant"].tolist() == [1, 0]  # numbers 2, 7 -> 0, 1
    assert records["quarter"].tolist() == [1, 2]  # 4 * 1 / 3 = 1.33, 4 * 2 / 3 = 2.67
    assert records["goal_correct"].tolist() == [True, False]
    assert records["truly_exploit"].tolist() == [False, True]  # explore flags of moves 1 and 2: 1, 0
    assert records["exploit_score"].tolist() == [0.25, 1.0]  # 0.5 - 0.5 / 2, 0.5 + 1 / 2
    # the model's P(goal 0) at cell 4 (step 1) and cell 7 (step 2): softmax(3 - 2, 3 - 2), softmax(3 - 1, 3 - 1)
    assert records["model_true"].tolist() == [0.5, 0.5] and records["known_goals"].tolist() == [-1, -1]


def _records(participant, correct, algorithm="original", score=None, exploit=None):
    n = len(participant)
    return {"participant": np.array(participant), "goal_correct": np.array(correct, dtype=bool),
            "algorithm": np.array([algorithm] * n) if isinstance(algorithm, str) else np.array(algorithm),
            "exploit_score": np.array(score if score is not None else [0.5] * n),
            "truly_exploit": np.array(exploit if exploit is not None else [True] * n, dtype=bool)}


def test_the_mean_weights_answers_and_the_bootstrap_resamples_whole_participants():
    # participant 0: 2 of 2 right; participant 1: 0 of 1. The mean of answers: 2 / 3.
    records = _records([0, 0, 1], [True, True, False])
    boot = ParticipantBootstrap(2, draws=400, seed=0)
    value, draws = boot.mean(records, records["goal_correct"], np.ones(3, dtype=bool))
    assert value == pytest.approx(2 / 3)
    # A draw of participant 0 twice gives 1, of 1 twice 0, of both 2/3: nothing else.
    assert set(np.round(draws, 6)) <= {1.0, 0.0, round(2 / 3, 6)}
    assert boot.weights.sum(axis=1).tolist() == [2] * 400
    assert boot.interval(draws) == (0.0, 1.0)


def test_the_auc_counts_ties_half():
    # positives scored 0.9, 0.8; negatives 0.7, 0.8: pairs 0.9>0.7, 0.9>0.8, 0.8>0.7, 0.8=0.8 (half): 3.5 / 4.
    records = _records([0, 1, 2, 3], [True] * 4, score=[0.9, 0.8, 0.7, 0.8], exploit=[True, True, False, False])
    value, draws = ParticipantBootstrap(4, draws=50, seed=1).auc(records, np.ones(4, dtype=bool))
    assert value == 0.875 and draws.shape == (50,)
    assert np.nanmin(draws) >= 0 and np.nanmax(draws) <= 1


def test_calibration_bins_the_model_and_weighs_the_gaps():
    # model 0.1 (2 answers, 1 right: 0.5), model 0.9 (2 answers, both right: 1.0):
    # ECE = 2/4 * |0.5 - 0.1| + 2/4 * |1.0 - 0.9| = 0.2 + 0.05.
    records = {**_records([0, 1, 0, 1], [True, False, True, True]), "model_true": np.array([0.1, 0.1, 0.9, 0.9]),
               "confidence": np.array([0.5, 0.7, 0.9, 1.0])}
    result = calibration(records, ParticipantBootstrap(2, draws=20))
    assert [(b["low"], b["model"], b["human"]["mean"], b["confidence"]) for b in result["bins"]] == [
        (0.0, 0.1, 0.5, pytest.approx(0.6)), (0.8, 0.9, 1.0, pytest.approx(0.95))]
    assert result["expected_calibration_error"] == pytest.approx(0.25)


def test_the_results_document_holds_every_table_with_intervals():
    study, design = tiny_study(), StudyDesign(per_group=1, pauses=1)
    rows = []
    for number in range(6):
        for q in design.plan(study, number):
            truth = next(s for s in study["stimuli"] if s["id"] == q.stimulus)
            rows.append({"number": number, "trial": q.trial, "step": q.step, "stimulus": q.stimulus,
                         "goal": truth["goal"] if number % 2 else 0, "confidence": 0.8, "mode": "exploit",
                         "mode_confidence": 0.5})
    results = study_results(study, design.to_dict(), rows, [], draws=200)
    assert (results["participants"], results["complete_participants"], results["answers"]) == (6, 6, 24)
    assert [(r["algorithm"], r["phase"]) for r in results["goal"]] == [
        ("original", "early"), ("original", "late"), ("modified", "early"), ("modified", "late")]
    assert len(results["goal_by_quarter"]) == 16 and results["known_goals"] == []
    names = [e["effect"] for e in results["effects"]]
    assert names[0] == "goal accuracy, modified - original" and len(names) == 5  # no goals known recorded
    assert all(e["ci95"][0] <= e["mean"] <= e["ci95"][1] for e in results["effects"] if np.isfinite(e["mean"]))
    with pytest.raises(ValueError, match="no answers yet"):
        study_results(study, design.to_dict(), [], [])


def test_the_known_goals_effect_compares_all_goals_known_with_some():
    records = {**_records([0, 1, 0, 1], [True, True, False, True]), "phase": np.array(["late"] * 4),
               "said_exploit": np.ones(4, dtype=bool), "known_goals": np.array([2, 2, 1, 0]),
               "all_known": np.array([True, True, False, False])}
    effects = {e["effect"]: e for e in effect_estimates(records, ParticipantBootstrap(2, draws=50))}
    # all known: 2 of 2 right; some (1 known, not the 0-known answer): 0 of 1; difference 1.
    assert effects["goal accuracy, all goals known - some, original"]["mean"] == 1.0
