"""A teaching session: numbered moves as the learner makes them, labels into its advice, the view's summary."""

import pytest
import torch

from legiq_torch.agents.advised_learners import AdvisedLearner
from legiq_torch.core.config import paper_config
from legiq_torch.core.tasks import paper_task
from legiq_torch.observe.teach_checks import TeachRefused
from legiq_torch.observe.teach_sessions import TeachingSession


def _session(algorithm="original", seed=0, consistency=0.8):
    return TeachingSession({"task": "classic", "size": 3, "algorithm": algorithm, "seed": seed,
                            "consistency": consistency})


def test_moves_made_a_few_at_a_time_are_those_of_one_unlabelled_run():
    session = _session()
    moves = session.advance(3) + session.advance(4) + session.advance(5)
    assert [m["move"] for m in moves] == list(range(12)) and session.view()["moves"] == 12
    whole = AdvisedLearner(paper_task("classic", 3), paper_config("original", 3), runs=1, seed=0,
                           consistency=0.8).run(progress=False, max_batched_steps=12).records
    assert [(m["cell"], m["action"], m["next_cell"], m["episode"], m["step"]) for m in moves] == [
        tuple(int(whole[f][k, 0]) for f in ("cell", "action", "next_cell", "episode", "step")) for k in range(12)]
    assert moves[0]["cell"] == 1 and moves[0]["target"] == -1  # classic 3 starts at cell 1; the original has no target


def test_a_wrong_label_is_minus_one_in_the_advice_of_the_move_s_cell_and_action():
    session = _session()
    first, second = session.advance(2)
    label = session.label(0, right=False)
    assert label == {"move": 0, "episode": 0, "step": 0, "cell": first["cell"], "action": first["action"],
                     "goal": None, "right": False}
    session.take(label)
    session.take(session.label(1, right=True))
    advice = session.learner.advice[0, 0]  # [S, A]
    expected = torch.zeros(9, 4, dtype=torch.int64)
    expected[first["cell"], first["action"]] -= 1
    expected[second["cell"], second["action"]] += 1
    assert torch.equal(advice, expected) and session.view()["labels"] == 2 == int(session.learner.labels[0])


def test_labels_for_moves_not_shown_or_twice_are_refused_and_change_nothing():
    session = _session()
    with pytest.raises(TeachRefused, match=r"^move 0: not shown \(the session has shown no move yet\)$"):
        session.label(0, right=True)
    session.advance(3)
    with pytest.raises(TeachRefused, match=r"^move 3: not shown \(the session has shown moves 0 to 2\)$"):
        session.label(3, right=True)
    session.take(session.label(2, right=False))
    with pytest.raises(TeachRefused, match=r"^move 2: already labelled"):
        session.label(2, right=True)
    assert int(session.learner.advice.abs().sum()) == 1


def test_the_modified_algorithm_keeps_a_label_under_the_episode_s_target_goal():
    session = _session("modified")
    moves = session.advance(16)
    before = next(m for m in moves if m["target"] < 0)  # episode 0: no goal known yet
    with pytest.raises(TeachRefused, match=f"^move {before['move']}: made before the agent knew any goal"):
        session.label(before["move"], right=False)
    aimed = next(m for m in moves if m["target"] >= 0)
    session.take(session.label(aimed["move"], right=False))
    assert int(session.learner.advice[0, aimed["target"], aimed["cell"], aimed["action"]]) == -1
    assert int(session.learner.advice.abs().sum()) == 1


def test_the_view_shows_the_unique_greedy_action_per_cell_and_minus_one_where_q_ties():
    session = _session()
    q = session.learner.agent.q  # [1, 1, 9, 4]
    q[0, 0, 3] = torch.tensor([0.0, 2.0, 1.0, 0.0])  # down is best: 1
    q[0, 0, 4] = torch.tensor([1.5, 0.0, 1.5, 0.0])  # up and left tie: -1
    view = session.view()
    assert view["greedy"] == [[-1, -1, -1, 1, -1, -1, -1, -1, -1]]
    assert view["value"][0][3:5] == [2.0, 1.5] and view["advice"] == [[[0] * 4] * 9]
    assert (view["cell"], view["episode"], view["episodes"], view["step"], view["done"]) == (1, 0, 50, 0, False)


def test_steps_after_the_last_episode_are_refused():
    session = _session()
    while not session.done:
        session.advance(200)
    assert session.view()["episode"] == 49
    with pytest.raises(TeachRefused, match="^steps: the agent has learned all its 50 episodes; start a new session$"):
        session.advance(1)
