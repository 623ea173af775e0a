"""Helpers shared by the tests: plain-Python checks (independent of the package's tensor
code) and the layouts of the checks that must hold for any number of goals."""

from __future__ import annotations

import math
from collections import deque

from legiq_torch import Task, layout_task
from legiq_torch.core.goal_layouts import generated_task

# The same env, learner and metric checks for G = 2, 3, 4 and 6 goals: the paper's classic,
# then layouts of legiq_torch.core.goal_layouts on small grids (the committed ones start at size 9).
ANY_GOALS = ("classic_5", "ring3goals_5", "edge4goals_5", "ring6goals_5")


def goals_task(layout: str) -> Task:
    """The task ``"{name}_{size}"``: its file in legiq_torch/core/layouts/, else the generated layout at that size."""
    name, _, size = layout.rpartition("_")
    try:
        return layout_task(name, int(size))
    except ValueError:
        return generated_task(name, int(size))


def bfs_over_known(feedback, goal_cell: int, num_states: int) -> list[float]:
    """Steps to ``goal_cell`` over the observed moves ``s -> F[s][a]`` (BFS backwards from the goal)."""
    preds = [[] for _ in range(num_states)]
    for s in range(num_states):
        for x in feedback[s]:
            if x >= 0:
                preds[x].append(s)
    dist = [math.inf] * num_states
    dist[goal_cell] = 0.0
    queue = deque([goal_cell])
    while queue:
        c = queue.popleft()
        for p in preds[c]:
            if dist[p] == math.inf:
                dist[p] = dist[c] + 1.0
                queue.append(p)
    return dist
