"""A study's stimuli: recorded learning episodes frozen into a study document.

The episodes come from a results document's recorded trajectories (each main cell's first and
last episodes that ended in a goal, ``cell["trajectory"]``) or from fresh learning runs of the
project's learners. Each becomes one stimulus: its layout, the cells it visited, the flag of each
move that explored, the goal it ended in, its algorithm and learning phase (``early``: an episode
in the first half of its run's episodes, else ``late``) and, from fresh runs, the number of goals
the agent knew (``None`` where the source did not record it). The algorithm, the phase, the flags
and the goal are what the study measures against: the participant never sees them.

The document also freezes each layout's moves ``[S][A]``, goal distances ``[G][S]`` (``None`` for unreachable)
and the project's model observer, :meth:`~legiq_torch.core.tasks.Task.observer_posterior`
``[S][G]``, so that serving, simulating and reporting need no torch and give the same numbers
whatever the code later computes. Stimulus ids are ``s000``, ``s001``, ... in an order shuffled
with the study's seed, so an id says nothing about its algorithm.

Examples:
    >>> episode = {"episode": 40, "cells": [1, 4, 7], "explore": [0, 0], "goal": 0}
    >>> cell = {"task": "classic", "size": 3, "algorithm": "modified", "episodes": 50, "trajectory": [episode]}
    >>> study = study_document([cell], seed=0, source={"from": "example"})
    >>> [(s["id"], s["layout"], s["phase"], s["moves"]) for s in study["stimuli"]]
    [('s000', 'classic_3', 'late', 2)]
    >>> study["layouts"]["classic_3"]["goals"], study["layouts"]["classic_3"]["posterior"][7]
    ([6, 8], [0.5, 0.5])
"""

from __future__ import annotations

import math
import random

import torch

from legiq_torch.agents.learners import make_learner
from legiq_torch.core.config import paper_config
from legiq_torch.core.tasks import Task, layout_task
from legiq_torch.results.metrics import TRAJECTORY_EPISODES, run_episodes, taken_steps

STUDY_KIND = "legiq-observe-study"
STUDY_SCHEMA = 1
MIN_MOVES = 2  # a stimulus pauses after at least one move and before its last


def phase_of(episode: int, episodes: int) -> str:
    """``early`` for an episode in the first half of a run's ``episodes``, else ``late``.

    Examples:
        >>> phase_of(24, 50), phase_of(25, 50)
        ('early', 'late')
    """
    return "early" if 2 * episode < episodes else "late"


def layout_record(task: Task) -> dict:
    """What a study freezes of ``task``: size, start, goals, walls, the next cell of each move
    ``[S][A]``, distances ``[G][S]`` (``None``: unreachable) and the model observer's posterior ``[S][G]``."""
    distances = [[None if math.isinf(d) else int(d) for d in row] for row in task.distances.tolist()]
    posterior = [[round(p, 6) for p in row] for row in task.observer_posterior().tolist()]
    return {"task": task.name, "size": task.size, "start": task.start, "goals": list(task.goals),
            "walls": sorted(task.walls), "transitions": task.transitions().tolist(), "distances": distances,
            "posterior": posterior}


def cell_stimuli(cell: dict, max_moves: int) -> list[dict]:
    """The stimuli (without ids) of one cell's recorded ``trajectory``: its episodes with
    ``MIN_MOVES .. max_moves`` moves that ended in a goal."""
    out = []
    for episode in cell.get("trajectory") or ():
        moves = len(episode["cells"]) - 1
        if episode["goal"] < 0 or not MIN_MOVES <= moves <= max_moves:
            continue
        out.append({"layout": f"{cell['task']}_{cell['size']}", "algorithm": cell["algorithm"],
                    "phase": phase_of(episode["episode"], cell["episodes"]), "episode": episode["episode"],
                    "run": cell.get("run", 0), "cells": list(episode["cells"]),
                    "explore": [int(flag) for flag in episode["explore"]], "goal": episode["goal"],
                    "known_goals": episode.get("known_goals"), "moves": moves})
    return out


def study_document(cells: list[dict], seed: int, source: dict, max_moves: int = 40) -> dict:
    """The frozen study of the recorded trajectories of ``cells`` (results-document cells, or
    :func:`fresh_cells`'): its stimuli with shuffled ids and the layouts they need."""
    stimuli = [s for cell in cells for s in cell_stimuli(cell, max_moves)]
    if not stimuli:
        raise ValueError(f"stimuli: no recorded episode ended in a goal with {MIN_MOVES} to {max_moves} moves "
                         f"in the {len(cells)} cell(s) given")
    algorithms = sorted({s["algorithm"] for s in stimuli})
    random.Random(seed).shuffle(stimuli)
    for index, stimulus in enumerate(stimuli):
        stimulus["id"] = f"s{index:03d}"
    layouts = {}
    for name in sorted({s["layout"] for s in stimuli}):
        task, size = name.rsplit("_", 1)
        layouts[name] = layout_record(layout_task(task, int(size)))
    return {"kind": STUDY_KIND, "schema": STUDY_SCHEMA, "seed": seed, "source": source,
            "algorithms": algorithms, "layouts": layouts, "stimuli": stimuli}


def results_cells(results: dict, tasks: list[str] | None, sizes: list[int] | None) -> list[dict]:
    """The main cells of a results document that recorded trajectories, of ``tasks`` and ``sizes``
    (every one when ``None``); a one-line ``ValueError`` for a document that holds none."""
    cells = results.get("cells") if isinstance(results, dict) else None
    if not isinstance(cells, list):
        raise ValueError("--from: expected a results document (legiq reproduce's results.json) with a 'cells' list")
    chosen = [c for c in cells if isinstance(c, dict) and c.get("trajectory")
              and (tasks is None or c.get("task") in tasks) and (sizes is None or c.get("size") in sizes)]
    if not chosen:
        raise ValueError(f"--from: no cell with recorded trajectories for tasks {tasks or 'any'} and sizes "
                         f"{sizes or 'any'}")
    return chosen


def fresh_cells(runs: int, tasks: list[str], sizes: list[int], seed: int) -> list[dict]:
    """Cells like a results document's, from ``runs`` fresh learning runs of each task, size and
    algorithm (the paper's configuration); each run's first and last episodes that ended in a goal,
    with the goals known at each."""
    torch.set_num_threads(1)
    cells = []
    for size in sizes:
        for name in tasks:
            task = layout_task(name, size)
            for algorithm in ("original", "modified"):
                config = paper_config(algorithm, size)
                records = make_learner(task, config, runs, seed=seed).run(progress=False).records
                for run in range(runs):
                    steps = taken_steps(records[:, run : run + 1], ("episode", "known_goals"))
                    known = dict(zip(steps["episode"].tolist(), steps["known_goals"].tolist()))
                    shown = run_episodes(records, run, shown=TRAJECTORY_EPISODES)
                    cells.append({"task": name, "size": size, "algorithm": algorithm, "episodes": config.episodes,
                                  "run": run, "trajectory": [{**e, "known_goals": known[e["episode"]]} for e in shown]})
    return cells
