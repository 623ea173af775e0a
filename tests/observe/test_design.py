from collections import Counter

import pytest

from legiq_torch.observe.design import Question, StudyDesign, group_key
from support_observe import tiny_study


def _study(per_group_size: int = 3, moves: int = 6) -> dict:
    groups = [("original", "early"), ("original", "late"), ("modified", "early"), ("modified", "late")]
    return {"seed": 7, "stimuli": [{"id": f"s{4 * i + j:03d}", "algorithm": a, "phase": p, "moves": moves}
                                   for i in range(per_group_size) for j, (a, p) in enumerate(groups)]}


def test_each_participant_sees_per_group_of_each_group_in_blocks_of_one_each():
    study, design = _study(), StudyDesign(per_group=2, pauses=1)
    by_id = {s["id"]: s for s in study["stimuli"]}
    for participant in range(5):
        trials = design.trials(study, participant)
        assert len(trials) == 8 and len({s["id"] for s in trials}) == 8  # no stimulus twice
        for block in (trials[:4], trials[4:]):
            assert sorted(group_key(s) for s in block) == sorted(group_key(s) for s in study["stimuli"][:4])
        assert all(by_id[s["id"]] is s for s in trials)


def test_across_participants_every_stimulus_of_a_group_is_seen_equally_often():
    # 3 stimuli a group, 1 per participant: participants 0, 1, 2 take positions 0, 1, 2 of each
    # shuffled group, so 3 participants see each stimulus exactly once (6: twice).
    study, design = _study(), StudyDesign(per_group=1, pauses=1)
    seen = Counter(s["id"] for k in range(6) for s in design.trials(study, k))
    assert set(seen.values()) == {2} and len(seen) == 12


def test_the_order_is_random_per_participant_and_the_same_for_the_same_one():
    study, design = _study(), StudyDesign(per_group=3, pauses=2)
    assert design.plan(study, 3) == design.plan(study, 3)
    orders = {tuple(group_key(s) for s in design.trials(study, k)) for k in range(8)}
    assert len(orders) > 1  # blocks come in different orders for different participants


def test_pauses_are_distinct_sorted_steps_after_the_first_move_and_before_the_goal():
    study, design = _study(moves=6), StudyDesign(per_group=3, pauses=3)
    plan = design.plan(study, 0)
    assert all(isinstance(q, Question) for q in plan)
    for trial in range(12):
        steps = [q.step for q in plan if q.trial == trial]
        assert len(steps) == 3 and steps == sorted(set(steps)) and 1 <= steps[0] and steps[-1] <= 5
    short = _study(moves=2)  # two moves: the one pause is after move 1
    assert {q.step for q in StudyDesign(per_group=1, pauses=3).plan(short, 0)} == {1}


def test_a_design_asking_more_of_a_group_than_the_study_holds_is_refused():
    with pytest.raises(ValueError, match=r"per_group: 3 stimuli .* fewer of \{'modified/early': 2, "):
        StudyDesign(per_group=3).check(tiny_study())
    StudyDesign(per_group=2).check(tiny_study())
    with pytest.raises(ValueError, match="pauses: expected an integer in"):
        StudyDesign(pauses=0)
