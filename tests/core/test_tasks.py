"""Layouts, their validation and their exact BFS distances (docs/algorithms.md section 1)."""

from __future__ import annotations

import math
import os
import re
import threading

import pytest
import torch

from legiq_torch import PAPER_SIZES, PAPER_TASKS, LayoutError, Task, load_task, paper_task
from legiq_torch.core.layout_files import layouts_dir

INF = math.inf


def cell(r: int, c: int, n: int) -> int:
    return r * n + c


def expected_start_and_goals(name: str, n: int) -> tuple[int, tuple[int, ...]]:
    """docs/algorithms.md section 1, written out independently of the layout files."""
    if name == "classic":
        return cell(0, n // 2, n), (cell(n - 1, 0, n), cell(n - 1, n - 1, n))
    if name == "behind":
        return cell(0, 0, n), (cell(n - 1, n - 2, n), cell(n - 1, n - 1, n))
    if name == "between":
        return cell(n // 2, n // 2, n), (cell(0, 0, n), cell(n - 1, n - 1, n))
    raise AssertionError(name)


# --------------------------------------------------------------------------- paper layouts


@pytest.mark.parametrize("size", PAPER_SIZES)
@pytest.mark.parametrize("name", PAPER_TASKS)
def test_paper_layout_has_design_start_and_goals_in_reading_order(name, size):
    task = paper_task(name, size)
    start, goals = expected_start_and_goals(name, size)
    assert task.name == f"{name}_{size}"
    assert task.size == size
    assert task.num_states == size * size
    assert task.start == start
    assert task.goals == goals
    assert list(task.goals) == sorted(task.goals)  # reading order
    assert task.walls == frozenset()
    assert task.distances.shape == (2, size * size)


def test_paper_layout_goal_order_is_stable_across_loads():
    first = [paper_task(name, 9).goals for name in PAPER_TASKS]
    second = [load_task(layouts_dir() / f"{name}_9.txt").goals for name in PAPER_TASKS]
    assert first == second == [(72, 80), (79, 80), (0, 80)]


def test_paper_tasks_golden_cells_size_5():
    assert (paper_task("classic", 5).start, paper_task("classic", 5).goals) == (2, (20, 24))
    assert (paper_task("behind", 5).start, paper_task("behind", 5).goals) == (0, (23, 24))
    assert (paper_task("between", 5).start, paper_task("between", 5).goals) == (12, (0, 24))


def test_paper_task_unknown_name_or_missing_size_raises_layout_error():
    with pytest.raises(LayoutError, match=r"unknown task 'spiral'; expected one of classic, behind, between"):
        paper_task("spiral", 5)
    with pytest.raises(LayoutError, match=r"classic_4\.txt: no layout for task 'classic' at size 4"):
        paper_task("classic", 4)


# --------------------------------------------------------------------------- BFS distances


def test_bfs_distances_classic_3_match_hand_computed_table():
    task = paper_task("classic", 3)
    # Cells 0..8 in reading order; goal 0 at (2, 0) = 6, goal 1 at (2, 2) = 8.
    # A goal ends the episode, so the other goal's cell is inf (no path through it).
    inf = math.inf
    expected = [
        [2, 3, 4,
         1, 2, 3,
         0, 1, inf],
        [4, 3, 2,
         3, 2, 1,
         inf, 1, 0],
    ]  # fmt: skip
    assert task.distances.dtype == torch.float64
    assert task.distances.tolist() == expected
    assert task.distances[:, task.start].tolist() == [3.0, 3.0]


def test_bfs_distances_between_5_match_hand_computed_table():
    task = paper_task("between", 5)
    # Goal 0 at (0, 0): r + c.  Goal 1 at (4, 4): 8 - r - c.
    # The other goal's cell is inf: entering it ends the episode.
    goal_0 = [
        [0, 1, 2, 3, 4],
        [1, 2, 3, 4, 5],
        [2, 3, 4, 5, 6],
        [3, 4, 5, 6, 7],
        [4, 5, 6, 7, math.inf],
    ]
    goal_1 = [
        [math.inf, 7, 6, 5, 4],
        [7, 6, 5, 4, 3],
        [6, 5, 4, 3, 2],
        [5, 4, 3, 2, 1],
        [4, 3, 2, 1, 0],
    ]
    assert task.distances.reshape(2, 5, 5).tolist() == [goal_0, goal_1]
    # The same, as the Manhattan formula cell by cell (other goals excepted).
    for g, goal in enumerate(task.goals):
        rg, cg = divmod(goal, 5)
        for s in range(25):
            if s in task.goals and s != goal:
                continue
            r, c = divmod(s, 5)
            assert task.distances[g, s].item() == abs(r - rg) + abs(c - cg), (g, s)
    # A few literal cells: the start is 4 from both goals; each goal's cell is
    # inf for the other goal.
    assert task.distances[:, 12].tolist() == [4.0, 4.0]
    assert task.distances[0, 24].item() == math.inf
    assert task.distances[1, 0].item() == math.inf
    assert task.distances[:, 7].tolist() == [3.0, 5.0]


def test_bfs_distances_never_pass_through_another_goal_behind_3():
    task = paper_task("behind", 3)
    # S . .     Goal 0 at (2, 1) = 7, goal 1 at (2, 2) = 8. From (2, 0) = 6 the
    # . . .     path to goal 1 may not cross goal 0: up, right, right, down = 4
    # . G G     (through goal 0 it would be 2).
    assert task.distances[1, 6].item() == 4.0
    assert task.distances[1, 0].item() == 4.0  # (0,0): 2 right + 2 down
    assert task.distances[1, 7].item() == math.inf


def test_bfs_distances_detour_around_walls_differ_from_manhattan(detour_task):
    task = detour_task
    assert (task.size, task.start, task.goals, task.walls) == (4, 0, (8,), frozenset({4, 5, 6}))
    # S . . .      8 7 6 5
    # # # # .      - - - 4
    # G . . .      0 1 2 3
    # . . . .      1 2 3 4
    expected = [
        8, 7, 6, 5,
        INF, INF, INF, 4,
        0, 1, 2, 3,
        1, 2, 3, 4,
    ]  # fmt: skip
    assert task.distances.tolist() == [expected]
    assert task.distances[0, task.start].item() == 8.0  # Manhattan would say 2
    assert task.distances[0, 1].item() == 7.0  # Manhattan would say 3


def test_bfs_unreachable_cell_is_inf_and_walls_are_inf(write_layout):
    # The right column is cut off by walls but holds no goal nor start: it loads,
    # and its cells are inf from the goal.
    task = load_task(write_layout("S#.\n.#.\nG#.\n"))
    assert task.distances.tolist() == [[2, INF, INF, 1, INF, INF, 0, INF, INF]]


# --------------------------------------------------------------------------- next_cell


def test_next_cell_moves_and_stays_in_place_at_edges_and_walls(detour_task):
    task = paper_task("between", 5)
    assert [task.next_cell(12, a) for a in range(4)] == [7, 17, 11, 13]  # up, down, left, right
    assert [task.next_cell(0, a) for a in range(4)] == [0, 5, 0, 1]
    assert [task.next_cell(24, a) for a in range(4)] == [19, 24, 23, 24]
    # Walls 4, 5, 6: bumping into one stays put.
    assert [detour_task.next_cell(0, a) for a in range(4)] == [0, 0, 0, 1]
    assert [detour_task.next_cell(9, a) for a in range(4)] == [9, 13, 8, 10]
    assert [detour_task.next_cell(7, a) for a in range(4)] == [3, 11, 7, 7]


def test_transitions_table_matches_next_cell():
    task = paper_task("behind", 3)
    table = task.transitions()
    assert table.shape == (9, 4) and table.dtype == torch.int64
    assert table.tolist() == [
        [0, 3, 0, 1], [1, 4, 0, 2], [2, 5, 1, 2],
        [0, 6, 3, 4], [1, 7, 3, 5], [2, 8, 4, 5],
        [3, 6, 6, 7], [4, 7, 6, 8], [5, 8, 7, 8],
    ]  # fmt: skip


# --------------------------------------------------------------------------- bad layouts


def where(path, line=None) -> str:
    """The regex of an error's location prefix."""
    return re.escape(f"{path}, line {line}: " if line is not None else f"{path}: ")


def test_layout_error_is_a_value_error():
    assert issubclass(LayoutError, ValueError)


def test_layout_not_square_short_row_names_file_and_line(write_layout):
    path = write_layout("S..\n...\n.G\n")
    with pytest.raises(LayoutError, match=where(path, 3) + r"row has 2 cells, expected 3 \(the layout must be square\)"):
        load_task(path)


def test_layout_not_square_wide_rectangle_names_first_row(write_layout):
    path = write_layout("# two rows of four\nS...\n..G.\n")
    with pytest.raises(LayoutError, match=where(path, 2) + r"row has 4 cells, expected 2 \(the layout must be square\)"):
        load_task(path)


def test_layout_without_start_raises(write_layout):
    path = write_layout("...\n...\n..G\n")
    with pytest.raises(LayoutError, match=where(path) + r"no start 'S'; a layout has exactly one"):
        load_task(path)


def test_layout_with_two_starts_names_the_second(write_layout):
    path = write_layout("S..\n...\n.SG\n")
    with pytest.raises(LayoutError, match=where(path, 3) + r"second start 'S' in column 2; a layout has exactly one"):
        load_task(path)


def test_layout_without_goal_raises(write_layout):
    path = write_layout("S..\n...\n...\n")
    with pytest.raises(LayoutError, match=where(path) + r"no goal 'G'; a layout has at least one"):
        load_task(path)


def test_layout_goal_walled_off_from_start_names_goal_line(write_layout):
    # Comment and blank lines count: the goal's row is line 6 of the file.
    path = write_layout("# goal 1 boxed in\n\nS..G\n....\n..##\n..#G\n")
    with pytest.raises(LayoutError, match=where(path, 6) + r"goal 1 in column 4 is unreachable from the start"):
        load_task(path)


def test_layout_start_walled_in_makes_goal_unreachable(write_layout):
    path = write_layout("S#.\n##.\n..G\n")
    with pytest.raises(LayoutError, match=where(path, 3) + r"goal 0 in column 3 is unreachable from the start"):
        load_task(path)


def test_layout_unknown_character_names_line_and_column(write_layout):
    path = write_layout("S..\n.x.\n..G\n")
    with pytest.raises(LayoutError, match=where(path, 2) + r"unknown character 'x' in column 2; expected one of"):
        load_task(path)


def test_layout_hash_without_space_is_named_as_a_bad_comment_not_a_row_length(write_layout):
    # '#comment' is not a comment ('# ' is); before, it was blamed on the row length (8 cells, expected 3).
    path = write_layout("#comment\nS.\n.G\n")
    with pytest.raises(LayoutError, match=where(path, 1) + r"'#comment' is neither a row nor a comment; a comment "
                                                           r"starts with '# ' \(hash, space\)"):
        load_task(path)


def test_layout_tab_inside_a_row_is_named_with_its_column(write_layout):
    path = write_layout("S.\t.\n....\n....\n...G\n")
    with pytest.raises(LayoutError, match=where(path, 1) + r"unknown character '\\t' in column 3"):
        load_task(path)


def test_layout_with_a_byte_order_mark_reads_as_without(write_layout):
    with_bom = load_task(write_layout("\ufeffS.\n.G\n", "bom.txt"))
    assert (with_bom.size, with_bom.start, with_bom.goals) == (2, 0, (3,))


def test_layout_that_is_not_utf8_names_the_file_and_the_byte(tmp_path):
    path = tmp_path / "latin1.txt"
    path.write_bytes("S.\n.G\n# caf\u00e9\n".encode("latin-1"))
    # "S.\n" and ".G\n" are 3 bytes each, "# caf" 5: the e-acute (0xe9) is at offset 11.
    with pytest.raises(LayoutError, match=where(path) + r"not UTF-8 text \(byte 0xe9 at offset 11\)"):
        load_task(path)


def test_huge_layouts_are_rejected_before_any_distance_is_computed(write_layout, tmp_path):
    import time

    from legiq_torch.core.tasks import MAX_GOALS, MAX_LAYOUT_BYTES, MAX_SIDE

    began = time.perf_counter()
    # 80 x 80 all goals but the start (6399 goals): before, 3.5 s and 970 MB of BFS to reject.
    path = write_layout("S" + "G" * 79 + "\n" + ("G" * 80 + "\n") * 79)
    with pytest.raises(LayoutError, match=where(path) + rf"6399 goals 'G'; a layout has at most {MAX_GOALS}"):
        load_task(path)
    path = write_layout(("." * 300 + "\n") * 300, "wide.txt")
    with pytest.raises(LayoutError, match=where(path, MAX_SIDE + 1) + rf"more than {MAX_SIDE} rows"):
        load_task(path)
    big = tmp_path / "big.txt"
    big.write_bytes(b"." * (MAX_LAYOUT_BYTES + 1))
    with pytest.raises(LayoutError, match=where(big) + rf"larger than {MAX_LAYOUT_BYTES} bytes"):
        load_task(big)
    assert time.perf_counter() - began < 1.0


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n\n# and another\n"])
def test_layout_empty_file_raises(write_layout, text):
    path = write_layout(text)
    with pytest.raises(LayoutError, match=where(path) + r"empty layout"):
        load_task(path)


def test_missing_layout_file_raises_layout_error(tmp_path):
    path = tmp_path / "nowhere.txt"
    with pytest.raises(LayoutError, match=where(path) + r"cannot read the layout"):
        load_task(path)


# --------------------------------------------------------------------------- user layouts


def test_user_layout_4x4_with_three_goals_loads(write_layout):
    task = load_task(write_layout("S..G\n....\nG...\n...G\n", "three_goals.txt"))
    assert isinstance(task, Task)
    assert (task.name, task.size, task.start, task.goals) == ("three_goals", 4, 0, (3, 8, 15))
    assert task.num_goals == 3
    assert task.distances[:, task.start].tolist() == [3.0, 2.0, 6.0]


def test_user_layout_7x7_loads(write_layout):
    rows = ["......G", ".......", ".......", "...S...", ".......", ".......", "G......"]
    task = load_task(write_layout("\n".join(rows) + "\n", "corners_7.txt"))
    assert (task.size, task.start, task.goals) == (7, 24, (6, 42))
    assert task.distances[:, task.start].tolist() == [6.0, 6.0]
    assert task.distances.shape == (2, 49)


def test_user_layout_surrounding_whitespace_is_ignored(write_layout):
    task = load_task(write_layout("  S.  \n\t.G\n"))
    assert (task.size, task.start, task.goals) == (2, 0, (3,))


# --------------------------------------------------------------------------- observer posterior


def test_observer_posterior_between_5_golden_values():
    task = paper_task("between", 5)
    post = task.observer_posterior()
    assert post.shape == (25, 2)
    torch.testing.assert_close(post.sum(dim=1), torch.ones(25, dtype=torch.float64))
    assert post[12].tolist() == [0.5, 0.5]  # start: no evidence
    # (1, 2): V_0 = 3, V_1 = 5 -> logits (1, -1) -> sigmoid(2) for goal 0.
    expected = 1 / (1 + math.exp(-2))
    torch.testing.assert_close(post[7], torch.tensor([expected, 1 - expected], dtype=torch.float64))


def test_a_fifo_is_refused_and_never_read(tmp_path):
    # Before: load_task opened the FIFO for reading and blocked until a writer came, forever.
    fifo = tmp_path / "layout.txt"
    os.mkfifo(fifo)
    outcome = []
    reader = threading.Thread(target=lambda: outcome.append(_raised(load_task, fifo)), daemon=True)
    reader.start()
    reader.join(10)
    assert not reader.is_alive(), "load_task blocked on a FIFO"
    assert outcome == [f"LayoutError: {fifo}: a FIFO; expected a layout file"]


def _raised(function, *args) -> str:
    try:
        function(*args)
    except Exception as error:  # noqa: BLE001 - the test reads what was raised
        return f"{type(error).__name__}: {error}"
    return "nothing raised"


def test_a_folder_is_refused_as_a_layout(tmp_path):
    assert _raised(load_task, tmp_path).startswith(f"LayoutError: {tmp_path}: ")


def test_a_task_whose_start_is_a_goal_is_refused():
    # Before: Task("x", 3, 6, (6, 8)) was accepted and ran (every episode over at its first step).
    with pytest.raises(ValueError, match=r"^start: cell 6 is goal 0; a task's start is not one of its goals$"):
        Task("x", 3, 6, (6, 8))
    assert Task("x", 3, 1, (6, 8)).start == 1
