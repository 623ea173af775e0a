"""Layouts with more goals than the paper's two, placed by a stated rule.

Two families, for odd sizes ``N >= 3`` and ``G >= 1`` goals (docs/algorithms.md section 1):

* **edge** (``edge{G}goals_{N}``), the paper's *classic* with ``G`` goals:
  the start at the top centre ``(0, N // 2)``, the goals on the bottom row at
  the columns ``floor(i * (N - 1) / (G - 1) + 1/2)``, ``i = 0 .. G - 1``
  (evenly spaced from corner to corner, symmetric about the centre column).
  ``G = 2`` is *classic* itself. The goals are at unequal distances from the
  start, ``N - 1 + |column - N // 2|``: the corners are the farthest.
* **ring** (``ring{G}goals_{N}``): the start in the centre ``(R, R)``,
  ``R = N // 2``, and the goals on the ``4R`` cells exactly ``R`` steps from
  it (the diamond ``|dr| + |dc| = R``, which touches the middle of each
  edge), at the positions ``floor(i * 4R / G + 1/2)`` of the walk around the
  diamond clockwise from its top cell ``(0, R)``. Every goal is ``R`` steps
  from the start and no shortest path to one passes another, so no goal is
  nearer than another: a uniform prior is also the observer's first guess.

:func:`write_layouts` writes every family for :data:`GOAL_COUNTS` x
:data:`SIZES` into a folder (the package's ``core/layouts/``, with the header
comment every layout there has); ``python scripts/goal_layouts.py`` runs it.
A test checks that the committed files equal :func:`layout_text`.

Examples:
    >>> print(layout_text("ring", 5, 4), end="")
    # ring4goals 5x5: 4 goals on the cells 2 steps from the centre start, evenly spaced around them.
    # S start, G goal (numbered in reading order), . free, # wall.
    ..G..
    .....
    G.S.G
    .....
    ..G..
    >>> edge_cells(9, 3)  # (start, goals): the top centre; the bottom corners and centre
    (4, (72, 76, 80))
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Sequence

from legiq_torch.core.tasks import Task, parse_layout

FAMILIES = ("edge", "ring")
GOAL_COUNTS = (3, 4, 6)
SIZES = (9, 15, 25)
LEGEND = "# S start, G goal (numbered in reading order), . free, # wall."


def _check(size: int, num_goals: int, most: int, family: str) -> None:
    if isinstance(size, bool) or not isinstance(size, int) or size < 3 or size % 2 == 0:
        raise ValueError(f"size: expected an odd integer >= 3, got {size!r}")
    if isinstance(num_goals, bool) or not isinstance(num_goals, int) or not 1 <= num_goals <= most:
        raise ValueError(f"num_goals: expected an integer in [1, {most}] for the {family} layout of size {size}, "
                         f"got {num_goals!r}")


def _evenly(count: int, span: float) -> list[int]:
    """``floor(i * span + 1/2)`` for ``i = 0 .. count - 1`` (round half up)."""
    return [math.floor(i * span + 0.5) for i in range(count)]


def edge_cells(size: int, num_goals: int) -> tuple[int, tuple[int, ...]]:
    """``(start, goals)`` cells of the edge layout: the top centre; goals evenly along the bottom row."""
    _check(size, num_goals, size, "edge")
    columns = [size // 2] if num_goals == 1 else _evenly(num_goals, (size - 1) / (num_goals - 1))
    return size // 2, tuple((size - 1) * size + c for c in columns)


def ring_cells(size: int, num_goals: int) -> tuple[int, tuple[int, ...]]:
    """``(start, goals)`` cells of the ring layout: the centre; goals evenly around the cells ``N // 2`` steps away.

    Examples:
        >>> ring_cells(5, 4)  # the middle of each edge
        (12, (2, 10, 14, 22))
    """
    radius = size // 2
    _check(size, num_goals, 4 * radius, "ring")
    goals = []
    for k in _evenly(num_goals, 4 * radius / num_goals):
        side, j = divmod(k, radius)
        # Clockwise from the top: top -> right -> bottom -> left -> top, (dr, dc) with |dr| + |dc| = R.
        dr, dc = ((j - radius, j), (j, radius - j), (radius - j, -j), (-j, j - radius))[side]
        goals.append((radius + dr) * size + radius + dc)
    return radius * size + radius, tuple(sorted(goals))


def layout_name(family: str, num_goals: int) -> str:
    """The task name of a generated layout, e.g. ``ring4goals`` (its file is ``{name}_{N}.txt``)."""
    if family not in FAMILIES:
        raise ValueError(f"family: expected one of {', '.join(map(repr, FAMILIES))}, got {family!r}")
    return f"{family}{num_goals}goals"


def layout_text(family: str, size: int, num_goals: int) -> str:
    """The layout file of ``family`` at ``size`` with ``num_goals`` goals: header comment, then the rows."""
    name = layout_name(family, num_goals)
    if family == "edge":
        start, goals = edge_cells(size, num_goals)
        about = f"{num_goals} goals evenly along the bottom edge, the start at the top centre (the classic layout's rule)"
    else:
        start, goals = ring_cells(size, num_goals)
        about = f"{num_goals} goals on the cells {size // 2} steps from the centre start, evenly spaced around them"
    cells = ["."] * (size * size)
    cells[start] = "S"
    for goal in goals:
        cells[goal] = "G"
    rows = ["".join(cells[r * size : (r + 1) * size]) for r in range(size)]
    return "\n".join([f"# {name} {size}x{size}: {about}.", LEGEND, *rows]) + "\n"


def layout_family(name: str) -> tuple[str, int]:
    """``(family, num_goals)`` of a generated layout's task name, e.g. ``("ring", 4)`` for ``ring4goals``.

    Examples:
        >>> layout_family("edge6goals")
        ('edge', 6)
    """
    for family in FAMILIES:
        count = name.removeprefix(family).removesuffix("goals")
        if name.startswith(family) and name.endswith("goals") and count.isdigit():
            return family, int(count)
    raise ValueError(f"name: expected a generated layout name such as 'ring4goals' or 'edge3goals', got {name!r}")


def generated_task(name: str, size: int) -> Task:
    """The task of the generated layout ``name`` (e.g. ``ring4goals``) at any odd ``size``, not only the
    committed ones (tests use small grids).

    Examples:
        >>> generated_task("ring6goals", 5).num_goals
        6
    """
    family, num_goals = layout_family(name)
    return parse_layout(layout_text(family, size, num_goals), source=f"{name}_{size}", name=name)


def generated_layouts(
    families: Sequence[str] = FAMILIES, goal_counts: Sequence[int] = GOAL_COUNTS, sizes: Sequence[int] = SIZES
) -> dict[str, str]:
    """``{file name: text}`` of every family x goal count x size."""
    return {
        f"{layout_name(family, g)}_{n}.txt": layout_text(family, n, g)
        for family in families for g in goal_counts for n in sizes
    }


def write_layouts(folder: str | Path, **selection) -> list[Path]:
    """Writes :func:`generated_layouts` (``selection`` its arguments) into ``folder``; returns the paths."""
    folder = Path(folder)
    paths = []
    for file_name, text in generated_layouts(**selection).items():
        path = folder / file_name
        path.write_text(text)
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> None:
    """``python scripts/goal_layouts.py [--out DIR]``: writes the generated layouts (default: the
    package's layout folder ``core/layouts/``, their one source)."""
    parser = argparse.ArgumentParser(description="Write the layouts with 3, 4 and 6 goals (edge and ring families).")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "layouts",
                        help="folder to write into (default: the package's layout folder, core/layouts)")
    args = parser.parse_args(argv)
    if not args.out.is_dir():
        parser.error(f"--out: {args.out} is not a folder")
    for path in write_layouts(args.out):
        print(path)


if __name__ == "__main__":
    main()
