"""AdvisedLearner: without feedback it is the existing learners bit for bit; a perfect teacher makes the
original learner reach the optimum sooner; labels from a person go in through give_label."""

from __future__ import annotations

import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.agents.advised_learners import AdvisedLearner, per_run_rates
from legiq_torch.agents.learners import LegibleQLearner, OriginalQLearner
from legiq_torch.core.config import paper_config

LEARNERS = {"original": OriginalQLearner, "modified": LegibleQLearner}


def _same_records(a, b) -> bool:
    """Every record column equal, NaN equal to NaN (the legibility gains of unknown goals)."""
    return all(torch.equal(a[k].nan_to_num(nan=-7.0), b[k].nan_to_num(nan=-7.0)) if a[k].is_floating_point()
               else torch.equal(a[k], b[k]) for k in a.keys())


@pytest.mark.parametrize("algorithm, size", [("original", 3), ("modified", 3),
                                             pytest.param("original", 5, marks=pytest.mark.slow),
                                             pytest.param("modified", 5, marks=pytest.mark.slow)])
def test_no_feedback_learns_bit_for_bit_as_the_existing_learner(algorithm, size):
    task, config = paper_task("behind", size), paper_config(algorithm, size, episodes=40)
    plain = LEARNERS[algorithm](task, config, runs=6, seed=11)
    advised = AdvisedLearner(task, config, runs=6, seed=11, consistency=0.8, likelihood=0.0)
    a, b = plain.run(progress=False), advised.run(progress=False)
    assert a.steps == b.steps and _same_records(a.records, b.records)
    for name in ("q", "feedback", "distances", "known", "episode", "clock"):
        assert torch.equal(getattr(plain.agent, name), getattr(advised.agent, name)), name
    assert int(advised.labels.sum()) == 0 and not advised.advice.any()


def _late_steps(learner) -> list[float]:
    """Each run's mean episode length over its last 10 episodes."""
    records = learner.run(progress=False).records
    active, episode = records["active"], records["episode"].long()
    late = active & (episode >= learner.config.episodes - 10)
    return (late.sum(dim=0).double() / 10).tolist()


@pytest.mark.slow
def test_a_perfect_teacher_brings_the_original_learner_to_the_optimum_sooner():
    # classic 5: start (0, 2), goals (4, 0) and (4, 4), each 6 steps away: the optimum is 6 steps an episode.
    # The size-5 schedule over 30 episodes: eps 0.7 e^(-0.05 e) is still 0.17 at the last (e = 29).
    task, config = paper_task("classic", 5), paper_config("original", 5, episodes=30)
    none = _late_steps(AdvisedLearner(task, config, runs=4, seed=5, consistency=1.0, likelihood=0.0))
    perfect = _late_steps(AdvisedLearner(task, config, runs=4, seed=5, consistency=1.0, likelihood=1.0))
    assert none == [7.5, 8.8, 7.3, 8.4]
    assert perfect == [6.0, 6.4, 6.2, 6.0]  # the explore steps (eps 0.17) keep a few runs above 6
    assert all(p < n for p, n in zip(perfect, none))


def test_labels_are_deterministic_per_seed_and_differ_across_seeds():
    task, config = paper_task("classic", 3), paper_config("modified", 3, episodes=20)
    runs = [AdvisedLearner(task, config, runs=3, seed=seed, consistency=0.8, likelihood=0.5) for seed in (1, 1, 2)]
    for learner in runs:
        learner.run(progress=False)
    assert torch.equal(runs[0].advice, runs[1].advice) and torch.equal(runs[0].labels, runs[1].labels)
    assert not torch.equal(runs[0].advice, runs[2].advice)
    assert runs[0].advice.shape == (3, 2, 9, 4)  # modified: one row per goal


def test_a_person_s_label_goes_into_its_goal_s_row_and_shapes_the_next_choice():
    task = paper_task("classic", 3)
    original = AdvisedLearner(task, paper_config("original", 3), runs=2, consistency=1.0)
    original.give_label(1, 1, 0, False)
    original.give_label(1, 1, 0, False)
    original.give_label(1, 1, 1, True)
    assert original.advice[1, 0, 1].tolist() == [-2, 1, 0, 0] and original.labels.tolist() == [0, 3]
    modified = AdvisedLearner(task, paper_config("modified", 3), runs=2, consistency=1.0)
    modified.give_label(0, 4, 3, True, goal=1)
    assert modified.advice[0, 1, 4, 3] == 1 and int(modified.advice.abs().sum()) == 1


@pytest.mark.parametrize("call, message", [
    (dict(run=2, cell=0, action=0, right=True), "run: expected an integer in [0, 2), got 2"),
    (dict(run=0, cell=9, action=0, right=True), "cell: expected an integer in [0, 9), got 9"),
    (dict(run=0, cell=0, action=4, right=True), "action: expected an integer in [0, 4), got 4"),
    (dict(run=0, cell=0, action=0, right=1), "right: expected True or False, got 1"),
    (dict(run=0, cell=0, action=0, right=True, goal=0), "goal: the original algorithm's advice has one row"),
])
def test_a_bad_label_is_one_line_naming_the_value(call, message):
    learner = AdvisedLearner(paper_task("classic", 3), paper_config("original", 3), runs=2)
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        learner.give_label(**call)
    assert not learner.advice.any()


def test_the_modified_learner_needs_the_goal_a_label_judges_by():
    learner = AdvisedLearner(paper_task("classic", 3), paper_config("modified", 3), runs=1)
    with pytest.raises(ValueError, match=r"^goal: expected the goal the label judges by, an integer in \[0, 2\), "
                                         "got None"):
        learner.give_label(0, 0, 0, True)


def test_bad_rates_and_another_backend_are_refused():
    with pytest.raises(ValueError, match=r"^consistency: expected values in \(0, 1\], got \[0.0\]"):
        per_run_rates("consistency", 0.0, 3, low_open=True)
    with pytest.raises(ValueError, match=r"^likelihood: expected one value or 3 per-run values, got 2"):
        per_run_rates("likelihood", [0.1, 0.2], 3, low_open=False)
    learner = AdvisedLearner(paper_task("classic", 3), paper_config("original", 3), runs=1)
    with pytest.raises(ValueError, match=r"^backend: an AdvisedLearner learns on the torch loop only, got 'compiled'"):
        learner.run(backend="compiled")
    for refused in (learner.policy, learner.run_rollout):
        with pytest.raises(ValueError, match=r"^(policy|run_rollout): an AdvisedLearner's choice reads its advice"):
            refused()


def test_a_run_stopped_and_resumed_learns_as_one_run():
    task, config = paper_task("between", 3), paper_config("original", 3)
    whole = AdvisedLearner(task, config, runs=3, seed=4, consistency=0.8, likelihood=0.3)
    whole.run(progress=False)
    parts = AdvisedLearner(task, config, runs=3, seed=4, consistency=0.8, likelihood=0.3)
    parts.run(progress=False, max_batched_steps=100)
    parts.run(progress=False)
    assert torch.equal(whole.advice, parts.advice) and torch.equal(whole.agent.q, parts.agent.q)
    assert torch.equal(whole.labels, parts.labels)
