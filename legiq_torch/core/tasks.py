"""Grid tasks: layouts read from text files, with their exact goal distances.

A layout is an ASCII map, one grid row a line: ``S`` the start, ``G`` a goal,
``.`` a free cell, ``#`` a wall. A line starting with ``# `` (hash, space) is a
comment (a grid row never holds a space); blank lines, whitespace around a
row and a leading UTF-8 byte-order mark are ignored. A file is UTF-8 text of
at most ``MAX_LAYOUT_BYTES``, at most ``MAX_SIDE`` rows and ``MAX_GOALS`` goals
(checked before any distance is computed). Goals are numbered in
reading order (top to bottom, left to right), which gives the paper's order
for its three tasks (docs/algorithms.md section 1).

Examples:
    >>> task = paper_task("classic", 3)
    >>> task.start, task.goals
    (1, (6, 8))
    >>> task.distances[:, task.start].tolist()  # V_g(start), BFS steps
    [3.0, 3.0]
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import stat
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from legiq_torch.core.layout_files import PAPER_TASKS, LayoutError, layout_path, layout_rows

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

# Row and column offsets of the actions 0 up, 1 down, 2 left, 3 right.
ACTION_OFFSETS = ((-1, 0), (1, 0), (0, -1), (0, 1))
NUM_ACTIONS = len(ACTION_OFFSETS)
_CELLS = {"S", "G", ".", "#"}
MAX_SIDE = 255  # run ids hold the size in 8 bits (experiment.run_id)
MAX_GOALS = 32  # the paper's tasks have 2 and 3; every step scores each goal
MAX_LAYOUT_BYTES = 1 << 20  # far above a 255 x 255 grid with comments


@dataclass(frozen=True)
class Task:
    """A square grid with one start, ``G >= 1`` goals and optional walls.

    Attributes:
        name: the task's name (the layout file's stem by default).
        size: ``N``, the grid side; cells are ``s = r * N + c``.
        start: the start cell.
        goals: the goal cells, goal ``g`` at ``goals[g]``.
        walls: the blocked cells.
        distances: ``[G, S]`` float tensor, exact BFS steps ``V_g(s)`` from each
            cell to each goal over paths that enter no other goal (entering a
            goal ends the episode); ``inf`` where unreachable, on walls and on
            the other goals' cells.
    """

    name: str
    size: int
    start: int
    goals: tuple[int, ...]
    walls: frozenset[int] = frozenset()
    distances: torch.Tensor = field(repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        if self.start in self.goals:
            raise ValueError(f"start: cell {self.start} is goal {self.goals.index(self.start)}; "
                             "a task's start is not one of its goals")

    @property
    def num_states(self) -> int:
        return self.size * self.size

    @property
    def num_goals(self) -> int:
        return len(self.goals)

    def next_cell(self, cell: int, action: int) -> int:
        """The cell reached by ``action`` from ``cell`` (in place off the grid or into a wall)."""
        return _next_cell(self.size, self.walls, cell, action)

    def transitions(self) -> torch.Tensor:
        """``[S, A]`` int64 table of next cells."""
        return move_table(self.size, self.walls)

    def observer_posterior(self) -> torch.Tensor:
        """``[S, G]`` observer legibility ``P(g | start -> s)`` (docs/algorithms.md section 5).

        The Dragan posterior with exact distances and a uniform prior:
        ``softmax_g(V_g(start) - V_g(s) - C(start -> s))``; the path cost
        ``C`` is the same for every goal and cancels, so it is left out.
        Cells from which some goal is unreachable get the limit of the
        softmax (that goal's probability is 0).
        """
        v = self.distances  # [G, S]
        logits = v[:, self.start : self.start + 1] - v  # [G, S]
        return torch.softmax(logits, dim=0).T.contiguous().nan_to_num(0.0)


def task_signature(task: Task) -> int:
    """A 63-bit fingerprint of ``task``'s layout (size, start, goals, walls): equal for equal
    layouts, different (up to hash collisions) for any other, so a mismatch of task, size or
    goal count between an agent and an env shows."""
    layout = repr((task.size, task.start, tuple(task.goals), tuple(sorted(task.walls))))
    return int.from_bytes(hashlib.blake2b(layout.encode(), digest_size=8).digest(), "little") >> 1


def _next_cell(size: int, walls: frozenset[int], cell: int, action: int) -> int:
    r, c = divmod(cell, size)
    dr, dc = ACTION_OFFSETS[action]
    nr, nc = r + dr, c + dc
    if not (0 <= nr < size and 0 <= nc < size) or nr * size + nc in walls:
        return cell
    return nr * size + nc


def move_table(size: int, walls: frozenset[int]) -> torch.Tensor:
    """``[S, A]`` int64: the cell each action leads to from each cell, :func:`_next_cell`'s rule for all
    cells at once (in place off the grid or into a wall).

    Examples:
        >>> move_table(2, frozenset({3})).tolist()  # cells 0 1 / 2 #; actions up, down, left, right
        [[0, 2, 0, 1], [1, 1, 0, 1], [0, 2, 2, 2], [1, 3, 2, 3]]
    """
    cells = torch.arange(size * size)
    offsets = torch.tensor(ACTION_OFFSETS)  # [A, 2] row and column offsets
    rows, cols = (cells // size)[:, None] + offsets[:, 0], (cells % size)[:, None] + offsets[:, 1]  # [S, A]
    inside = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
    moved = torch.where(inside, rows * size + cols, cells[:, None])
    blocked = torch.isin(moved, torch.tensor(sorted(walls), dtype=torch.int64))
    return torch.where(blocked, cells[:, None], moved)


def bfs_distances(size: int, goals: tuple[int, ...], walls: frozenset[int]) -> torch.Tensor:
    """Exact shortest-path steps ``[G, S]`` from every cell to every goal (a copy of the grid's, which is
    computed once per process: a plain BFS over N = 51 took 3-6 ms of every one-run cell)."""
    return _bfs(size, tuple(goals), frozenset(walls)).clone()


@functools.lru_cache(maxsize=256)
def _bfs(size: int, goals: tuple[int, ...], walls: frozenset[int]) -> torch.Tensor:
    """:func:`bfs_distances`, computed."""
    num_states = size * size
    # Moves are symmetric on a grid (off-grid and walls only ever block), so BFS
    # outward from the goal over free cells gives the steps from each cell to it.
    # Entering any goal ends the episode, so no path passes through another
    # goal: those cells stay at inf (the agent standing there intended them).
    moves = move_table(size, walls).tolist()  # [S][A]
    rows = []
    for goal in goals:
        dist = [math.inf] * num_states
        dist[goal] = 0.0
        queue = deque([goal])
        while queue:
            cell = queue.popleft()
            for nxt in moves[cell]:
                if dist[nxt] == math.inf and nxt not in goals:
                    dist[nxt] = dist[cell] + 1.0
                    queue.append(nxt)
        rows.append(dist)
    return torch.tensor(rows, dtype=torch.float64)


def parse_layout(text: str, source: str = "<string>", name: str | None = None) -> Task:
    """Parses a layout's text into a :class:`Task`; ``source`` names it in errors.

    Raises:
        LayoutError: the text is empty, not square, has an unknown character,
            no start or several, no goal, or a goal unreachable from the start.
    """

    def fail(line: int | None, problem: str) -> LayoutError:
        where = f"{source}, line {line}" if line is not None else source
        return LayoutError(f"{where}: {problem}")

    rows: list[tuple[int, str]] = []
    for number, line in layout_rows(text):
        unknown = next(((c, char) for c, char in enumerate(line) if char not in _CELLS), None)
        if unknown is not None:
            c, char = unknown
            if line.startswith("#"):
                raise fail(number, f"{line[:20]!r} is neither a row nor a comment; a comment starts with '# ' "
                                   "(hash, space)")
            raise fail(number, f"unknown character {char!r} in column {c + 1}; expected one of 'S', 'G', '.', '#'")
        rows.append((number, line))
        if len(rows) > MAX_SIDE:
            raise fail(number, f"more than {MAX_SIDE} rows; a layout is at most {MAX_SIDE} x {MAX_SIDE}")
    if not rows:
        raise fail(None, "empty layout: expected N lines of N cells from 'S', 'G', '.', '#'")
    size = len(rows)
    start = None
    goals: list[int] = []
    walls: set[int] = set()
    for r, (number, line) in enumerate(rows):
        if len(line) != size:
            raise fail(number, f"row has {len(line)} cells, expected {size} (the layout must be square)")
        for c, char in enumerate(line):
            cell = r * size + c
            if char == "S":
                if start is not None:
                    raise fail(number, f"second start 'S' in column {c + 1}; a layout has exactly one")
                start = cell
            elif char == "G":
                goals.append(cell)
            elif char == "#":
                walls.add(cell)
    if start is None:
        raise fail(None, "no start 'S'; a layout has exactly one")
    if not goals:
        raise fail(None, "no goal 'G'; a layout has at least one")
    if len(goals) > MAX_GOALS:
        raise fail(None, f"{len(goals)} goals 'G'; a layout has at most {MAX_GOALS}")
    distances = bfs_distances(size, tuple(goals), frozenset(walls))
    for g, goal in enumerate(goals):
        if math.isinf(distances[g, start].item()):
            r, c = divmod(goal, size)
            raise fail(rows[r][0], f"goal {g} in column {c + 1} is unreachable from the start")
    return Task(name or "layout", size, start, tuple(goals), frozenset(walls), distances)


def load_task(path: str | os.PathLike | Traversable) -> Task:
    """Loads a layout file (a path or a package resource) into a :class:`Task` named after the file's stem.

    Examples:
        >>> load_task(layout_path("between", 5)).start
        12
    """
    if isinstance(path, str):
        path = Path(path)
    try:
        data = _read_layout_bytes(path)
    except OSError as error:
        raise LayoutError(f"{path}: cannot read the layout ({error.strerror})") from None
    if len(data) > MAX_LAYOUT_BYTES:
        raise LayoutError(f"{path}: larger than {MAX_LAYOUT_BYTES} bytes; a layout is at most {MAX_SIDE} x {MAX_SIDE}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise LayoutError(f"{path}: not UTF-8 text (byte 0x{data[error.start]:02x} at offset {error.start})") from None
    return parse_layout(text, source=str(path), name=Path(path.name).stem)


_FILE_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


def _read_layout_bytes(path: Path | Traversable) -> bytes:
    """At most ``MAX_LAYOUT_BYTES + 1`` bytes of the layout file ``path``. A path on disk is opened without
    blocking and read only when it is a regular file: a FIFO would block the read forever."""
    if not isinstance(path, Path):  # a Traversable of the installed package (perhaps inside a zip)
        with path.open("rb") as handle:
            return handle.read(MAX_LAYOUT_BYTES + 1)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    with open(fd, "rb") as handle:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")
            raise LayoutError(f"{path}: {kind}; expected a layout file")
        return handle.read(MAX_LAYOUT_BYTES + 1)


def paper_task(name: str, size: int) -> Task:
    """One of the paper's tasks, ``name`` in ``PAPER_TASKS``, from the layout ``{name}_{size}.txt``.

    Any size with a layout file works (the repository ships 3, 5, 9 and a few
    larger ones); a missing file raises a :class:`LayoutError` naming it.
    """
    if name not in PAPER_TASKS:
        raise LayoutError(f"unknown task {name!r}; expected one of {', '.join(PAPER_TASKS)}")
    return layout_task(name, size)


def layout_task(name: str, size: int) -> Task:
    """The task of any layout file ``{name}_{size}.txt`` in :func:`~legiq_torch.core.layout_files.layouts_dir`
    (:func:`~legiq_torch.core.layout_files.layout_path`): the paper's
    tasks, and the others there (``classic3goals``, ``corners``, the generated
    ``edge{G}goals`` and ``ring{G}goals`` of :mod:`legiq_torch.core.goal_layouts`).

    Examples:
        >>> layout_task("ring4goals", 9).num_goals
        4
    """
    return load_task(layout_path(name, size))
