"""AdviseArgs: the arms and every bad value as one line, without torch."""

from __future__ import annotations

import pytest

from legiq_torch.advise.settings import AdviseArgs, Arm


def test_the_arms_are_no_feedback_then_every_c_and_l():
    arms = AdviseArgs().arms()
    assert arms[0] == Arm(1.0, 0.0) and arms[0].label == "no feedback"
    assert [a.label for a in arms[1:4]] == ["C=0.55 L=0.01", "C=0.55 L=0.1", "C=0.55 L=1"]
    assert len(arms) == 1 + 3 * 3


def test_quick_is_one_small_grid():
    quick = AdviseArgs(quick=True).resolved()
    assert (quick.tasks, quick.sizes, quick.runs, len(quick.arms())) == (("classic",), (3,), 4, 3)


@pytest.mark.parametrize("given, message", [
    (dict(consistencies=(0.0,)), "consistencies: expected a finite number in (0, 1], got 0.0"),
    (dict(consistencies=(1.5,)), "consistencies: expected a finite number in (0, 1], got 1.5"),
    (dict(likelihoods=(0.0,)), "likelihoods: expected a finite number in (0, 1], got 0.0"),
    (dict(likelihoods=(0.1, 0.1)), "likelihoods: expected one or more, each once, got 0.1, 0.1"),
    (dict(algorithms=("greedy",)), "algorithms: expected some of original, modified, got greedy"),
    (dict(runs=1), "runs: expected an integer >= 2, got 1"),
    (dict(seed=1 << 32), "seed: expected an integer in [0, 2**32), got 4294967296"),
    (dict(sizes=(4,)), "no layout for task 'classic' at size 4"),
    (dict(tasks=()), "tasks: expected one or more, each once, got none"),
])
def test_a_bad_value_is_one_line(given, message):
    with pytest.raises(ValueError) as error:
        AdviseArgs(**given)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_the_held_out_seed_must_differ_from_the_seed():
    with pytest.raises(ValueError, match=r"^held_out_seed: expected -1 or an integer in \[0, 2\*\*32\) other than seed 3, got 3$"):
        AdviseArgs(seed=3, held_out_seed=3)
    assert AdviseArgs(held_out_seed=-1).held_out_seed == -1
