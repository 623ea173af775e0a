"""The layouts with 3, 4 and 6 goals: the placement rules, and the committed files equal the generator's."""

from __future__ import annotations

import pytest

from legiq_torch import layout_task, paper_task
from legiq_torch.core.goal_layouts import (
    GOAL_COUNTS,
    SIZES,
    edge_cells,
    generated_layouts,
    generated_task,
    layout_family,
    layout_text,
    main,
    ring_cells,
)
from legiq_torch.core.layout_files import layouts_dir


def test_the_committed_layouts_are_the_generators_output():
    layouts = generated_layouts()
    assert len(layouts) == 2 * len(GOAL_COUNTS) * len(SIZES) == 18
    for file_name, text in layouts.items():
        path = layouts_dir() / file_name
        assert path.is_file(), f"{file_name} is not committed; run python scripts/goal_layouts.py"
        assert path.read_text() == text, f"{file_name} differs from the generator; run python scripts/goal_layouts.py"


def test_edge_goals_are_evenly_spaced_along_the_bottom_row():
    # N = 9: columns floor(i * 8 / (G - 1) + 1/2): G = 3 -> 0, 4, 8; G = 4 -> 0, 2.67 -> 3, 5.33 -> 5, 8;
    # G = 6 -> 0, 1.6 -> 2, 3.2 -> 3, 4.8 -> 5, 6.4 -> 6, 8. The bottom row starts at cell 72; the start is 4.
    for num_goals, columns in ((3, [0, 4, 8]), (4, [0, 3, 5, 8]), (6, [0, 2, 3, 5, 6, 8])):
        start, goals = edge_cells(9, num_goals)
        assert start == 4 and goals == tuple(72 + c for c in columns)


def test_edge_layout_with_two_goals_is_the_papers_classic():
    for size in (5, 9, 15):
        classic = paper_task("classic", size)
        assert edge_cells(size, 2) == (classic.start, classic.goals)


def test_ring_goals_are_the_same_number_of_steps_from_the_centre_start():
    # N = 9, R = 4: the walk of 16 cells clockwise from (0, 4); G = 3 takes positions 0, 5.33 -> 5, 10.67 -> 11:
    # (0, 4) = 4, (5, 7) = 52, (5, 1) = 46.
    assert ring_cells(9, 3) == (40, (4, 46, 52))
    for num_goals in GOAL_COUNTS:
        for size in SIZES:
            task = layout_task(f"ring{num_goals}goals", size)
            assert task.distances[:, task.start].tolist() == [size // 2] * num_goals


def test_edge_goals_are_farther_at_the_corners():
    # edge4goals_9: goals at columns 0, 3, 5, 8 of row 8, the start at (0, 4): 8 + |c - 4| = 12, 9, 9, 12.
    task = layout_task("edge4goals", 9)
    assert task.distances[:, task.start].tolist() == [12.0, 9.0, 9.0, 12.0]


def test_every_generated_layout_loads_with_its_goal_count_and_header():
    for file_name, text in generated_layouts().items():
        name, size = file_name.removesuffix(".txt").rsplit("_", 1)
        task = layout_task(name, int(size))
        assert task.num_goals == layout_family(name)[1] and task.size == int(size)
        assert text.startswith(f"# {name} {size}x{size}: ")


def test_generated_task_builds_any_odd_size():
    task = generated_task("ring6goals", 5)
    assert (task.size, task.num_goals, task.start) == (5, 6, 12)
    # R = 2: 8 cells around the centre, positions floor(i * 8/6 + 1/2) = 0, 1, 3, 4, 5, 7 of the clockwise walk
    # from (0, 2): (0, 2), (1, 3), (3, 3), (4, 2), (3, 1), (1, 1).
    assert layout_text("ring", 5, 6).splitlines()[2:] == ["..G..", ".G.G.", "..S..", ".G.G.", "..G.."]


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: edge_cells(8, 3), r"size: expected an odd integer >= 3, got 8"),
        (lambda: edge_cells(5, 6), r"num_goals: expected an integer in \[1, 5\] for the edge layout of size 5, got 6"),
        (lambda: ring_cells(5, 9), r"num_goals: expected an integer in \[1, 8\] for the ring layout of size 5, got 9"),
        (lambda: layout_text("spiral", 9, 3), r"family: expected one of 'edge', 'ring', got 'spiral'"),
        (lambda: layout_family("ring4"), r"name: expected a generated layout name"),
    ],
)
def test_bad_arguments_are_named(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_the_script_writes_every_layout_into_a_folder(tmp_path, capsys):
    main(["--out", str(tmp_path)])
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(generated_layouts())
    assert capsys.readouterr().out.count("\n") == 18
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "missing")])
