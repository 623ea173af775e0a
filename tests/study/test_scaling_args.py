"""The scaling study's arguments, checked without torch: counts, layouts, run ids, engine."""

from __future__ import annotations

import pytest

from legiq_torch.study.scaling_args import ScalingArgs


@pytest.mark.parametrize("fields, message", [
    # Before: accepted, and the run failed at the loop whose run id overflowed.
    (dict(sizes=(3,), runs=(2_000_000,), direction_sizes=(3,)),
     r"^runs: 2000000 runs per task and size do not fit the run ids' 20-bit run index"),
    # the reading search runs two seed sets of reading_runs each: 2 * (2**19 + 1) = 1048578 runs
    (dict(reading_runs=2**19 + 1), r"^reading_runs x 2 \(its two seed sets\): 1048578 runs per task and size do not fit"),
    (dict(goal_runs=2**21), r"^goal_runs: 2097152 runs per task and size do not fit"),
    (dict(sizes=(3,), runs=(2.5,), direction_sizes=(3,)), r"^runs: expected an integer >= 1, got 2.5"),
    (dict(tasks=("sub/classic",)), r"^task 'sub/classic': expected a layout's name"),
    (dict(sizes=(3, 7), runs=(4, 4), direction_sizes=(3,)), r"classic_7.txt: no layout for task 'classic' at size 7$"),
    (dict(engine="ray", ray_address="nonsense"), r"^ray_address: expected 'auto', 'local', HOST:PORT"),
    (dict(seed=-1), r"^seed: expected an integer in \[0, 2\*\*32\), got -1"),
])
def test_bad_arguments_are_refused_in_one_line(fields, message):
    with pytest.raises(ValueError, match=message):
        ScalingArgs(**fields)


def test_the_quick_arguments_and_the_defaults_pass():
    assert ScalingArgs().resolved().sizes == (3, 5, 9, 15, 25, 51)
    assert ScalingArgs(quick=True).resolved().runs == (4, 4, 4)
