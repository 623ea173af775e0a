"""The layout files' names and folder, without torch: the paper's tasks and sizes, the folder of
layout files (``$LEGIQ_LAYOUTS`` or the package's) and the names and sizes it holds.

:mod:`legiq_torch.core.tasks` reads a layout into a :class:`~legiq_torch.core.tasks.Task`; this module
only names them, so that the console commands check ``--tasks``, ``--sizes`` and ``LEGIQ_LAYOUTS``
before they load torch.

Examples:
    >>> layout_names()[:3], available_sizes("classic")[:3]
    (['classic', 'behind', 'between'], [3, 5, 9])
    >>> check_task_name("sub/classic")
    Traceback (most recent call last):
    legiq_torch.core.layout_files.LayoutError: task 'sub/classic': expected a layout's name (the {name} of a file {name}_{size}.txt in the layouts' folder), without '/' or a leading '.'
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from legiq_torch.core.options import check_integer

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

PAPER_TASKS = ("classic", "behind", "between")
"""The paper's three tasks (their layouts ``core/layouts/{task}_{size}.txt``)."""
PAPER_SIZES = (3, 5, 9)
"""The paper's grid sizes ``N`` (an ``N x N`` grid)."""


class LayoutError(ValueError):
    """A layout file that does not describe a valid task."""


def layouts_dir() -> Traversable:
    """The folder of layout files: ``$LEGIQ_LAYOUTS``, else the package data ``legiq_torch/core/layouts/``
    (their one source, found through ``importlib.resources`` in a checkout and installed alike).

    Raises:
        LayoutError: ``LEGIQ_LAYOUTS`` names no folder.

    Examples:
        >>> layouts_dir().joinpath("classic_3.txt").is_file()
        True
    """
    override = os.environ.get("LEGIQ_LAYOUTS")
    if override:
        if not Path(override).is_dir():
            raise LayoutError(f"LEGIQ_LAYOUTS: {override} is not a folder; expected the folder of layout files")
        return Path(override)
    if os.environ.get("LEGIQ_ENVS"):  # the variable's former name: refused rather than silently ignored
        raise ValueError("LEGIQ_ENVS: renamed LEGIQ_LAYOUTS (the folder of layout files); set that instead")
    return resources.files(__package__).joinpath("layouts")


def check_task_name(name: str) -> None:
    """Raises :class:`LayoutError` unless ``name`` can name a layout file of :func:`layouts_dir`: a
    non-empty string without a ``/`` (a path would reach outside the folder, and a cell id or a
    figure named after the task would become a path) that does not start with ``.``."""
    if not isinstance(name, str) or not name or "/" in name or os.sep in name or "\0" in name or name.startswith("."):
        raise LayoutError(f"task {name!r}: expected a layout's name (the {{name}} of a file {{name}}_{{size}}.txt in "
                          "the layouts' folder), without '/' or a leading '.'")


def layout_path(name: str, size: int) -> Traversable:
    """The layout file ``{name}_{size}.txt`` of :func:`layouts_dir`, or a :class:`LayoutError` naming
    what is missing: an unknown task (with the names there), or the task's layout at ``size``.

    Examples:
        >>> layout_path("classic", 3).name
        'classic_3.txt'
        >>> layout_path("classic", 7)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        legiq_torch.core.layout_files.LayoutError: .../classic_7.txt: no layout for task 'classic' at size 7
    """
    check_task_name(name)
    path = layouts_dir() / f"{name}_{size}.txt"
    if not path.is_file():
        names = layout_names()
        if name not in names:
            raise LayoutError(f"unknown task {name!r}; expected one of {', '.join(names)}")
        raise LayoutError(f"{path}: no layout for task {name!r} at size {size}")
    return path


def check_grids(tasks: tuple[str, ...], sizes: tuple[int, ...]) -> None:
    """Raises a one-line ``ValueError`` unless each of ``tasks`` and ``sizes`` is given once (one or
    more), every size is an integer of at least 2, and every task has a layout at every size.

    Examples:
        >>> check_grids(("classic",), (3, 3))
        Traceback (most recent call last):
        ValueError: sizes: expected one or more, each once, got 3, 3
    """
    for name, values in (("tasks", tasks), ("sizes", sizes)):
        if not values or len(set(values)) < len(values):
            raise ValueError(f"{name}: expected one or more, each once, got {', '.join(map(str, values)) or 'none'}")
    for size in sizes:
        check_integer("sizes", size, minimum=2)
    for name in tasks:
        for size in sizes:
            layout_path(name, size)  # raises naming an unknown task or a missing layout


def layout_rows(text: str) -> list[tuple[int, str]]:
    """The rows of a layout's text with their line numbers: its lines, stripped, less the empty ones and
    the comments (a line that starts with ``# ``, hash and space; a row may start with a wall ``#``).

    Examples:
        >>> layout_rows("# a comment\\n.S.\\n\\n#G#\\n")
        [(2, '.S.'), (4, '#G#')]
    """
    rows = []
    for number, raw in enumerate(text.removeprefix("\ufeff").splitlines(), start=1):
        line = raw.strip()
        if line and not line.startswith("# "):
            rows.append((number, line))
    return rows


def goal_count(name: str, size: int) -> int:
    """The goals ``G`` of the layout of task ``name`` at ``size`` (its rows' ``G`` cells), read without
    parsing the task (:func:`~legiq_torch.core.tasks.parse_layout` checks the rest).

    Examples:
        >>> goal_count("classic", 3)
        2
    """
    return sum(line.count("G") for _, line in layout_rows(layout_path(name, size).read_text()))


def _layout_files() -> list[tuple[str, int]]:
    """``(task name, size)`` of every ``{name}_{size}.txt`` in :func:`layouts_dir`."""
    found = []
    for path in layouts_dir().iterdir():
        stem, _, suffix = Path(path.name).stem.rpartition("_")
        if path.name.endswith(".txt") and stem and suffix.isdigit():
            found.append((stem, int(suffix)))
    return found


def layout_names() -> list[str]:
    """The task names with a layout file, the paper's first, then the others sorted."""
    others = sorted({name for name, _ in _layout_files()} - set(PAPER_TASKS))
    return list(PAPER_TASKS) + others


def available_sizes(name: str) -> list[int]:
    """The sizes with a layout file for task ``name``."""
    return sorted(size for stem, size in _layout_files() if stem == name)
