"""Run ids: each run's stream index packs its size, task and run; a spec's whole range is checked before work."""

from __future__ import annotations

import pytest

from legiq_torch.experiment.run_ids import check_run_ids, run_id, task_indices


def test_run_ids_pack_size_task_and_run_and_reject_what_does_not_fit():
    # 9 << 24 | 2 << 20 | 5 = 150994944 + 2097152 + 5
    assert run_id(2, 9, 5) == 150994944 + 2097152 + 5
    assert len({run_id(t, s, r) for t in (0, 15) for s in (3, 255) for r in (0, 2**20 - 1)}) == 8
    for task_index, size, run, name in [(16, 9, 0, "task_index"), (0, 256, 0, "size"), (0, 9, 2**20, "run"),
                                        (-1, 9, 0, "task_index")]:
        with pytest.raises(ValueError, match=f"run_id: {name} must be in"):
            run_id(task_index, size, run)


def test_task_indices_keep_the_papers_tasks_and_number_the_others_by_place():
    assert task_indices(("classic", "behind", "between")) == [0, 1, 2]
    assert task_indices(("corners", "between", "ring3goals")) == [3, 2, 5]  # 3 + place 0, the paper's 2, 3 + place 2


@pytest.mark.parametrize("tasks, sizes, runs, message", [
    (("classic",), (9,), 2**20 + 1, r"runs: 1048577 runs per task and size do not fit the run ids' 20-bit run index"),
    (tuple(f"t{i}" for i in range(1, 15)), (3,), 2, r"tasks: task 't14' would take task index 16, past the run ids'"),
    (("classic",), (256,), 2, r"sizes: expected sizes below 256 \(the run ids' 8-bit size\), got 256"),
])
def test_a_range_that_does_not_fit_the_run_ids_is_refused(tasks, sizes, runs, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        check_run_ids(tasks, sizes, runs)


def test_the_largest_range_that_fits_passes_and_its_last_run_id_exists():
    tasks = tuple(f"t{i}" for i in range(1, 14))  # indices 3 .. 15
    check_run_ids(tasks, (255,), 2**20)
    assert run_id(task_indices(tasks)[-1], 255, 2**20 - 1) == 2**32 - 1
